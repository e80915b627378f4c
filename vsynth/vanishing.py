"""Vanishing points: least-squares intersection of two or more image lines."""

from __future__ import annotations

import numpy as np

from ._checks import _as_float_array, _require_finite, check_homogeneous
from .conventions import homogeneous, normalizing_similarity
from .errors import DegenerateConfiguration, InvalidInput

_RANK_TOL = 1e-12


def line_through(p, q) -> np.ndarray:
    """Homogeneous lines ``p × q`` through pairs of ``(L, 2)`` points → ``(L, 3)``."""
    return np.cross(homogeneous(p), homogeneous(q))


def vanishing_point_from_lines(lines) -> np.ndarray:
    """Least-squares common point of L >= 2 homogeneous image lines ``(L, 3)``.

    Each line is scaled to a unit normal, so for a finite point the residual ``l·x`` is its
    distance to the line; the point minimising their sum of squares (algebraically) is the
    smallest right singular vector. Returns a unit homogeneous 3-vector (possibly at
    infinity). Condition pixel lines first, or use :func:`vanishing_point_from_segments`.
    """
    L = check_homogeneous(lines, "lines", min_n=2)
    normal = np.linalg.norm(L[:, :2], axis=1)
    if np.any(normal == 0):
        raise InvalidInput(f"lines: row {int(np.argmin(normal))} is the line at infinity, not an image line")
    L = L / normal[:, None]
    _, s, vt = np.linalg.svd(L)
    if s[1] <= _RANK_TOL * s[0]:
        raise DegenerateConfiguration("lines: all lines coincide, their intersection is not determined")
    return vt[-1] / np.linalg.norm(vt[-1])


def vanishing_point_from_segments(segments) -> np.ndarray:
    """Vanishing point of L >= 2 image segments ``(L, 2, 2)`` (two endpoints each), pixels.

    The endpoints are conditioned by :func:`~vsynth.conventions.normalizing_similarity`
    before intersecting, and the result is mapped back. Returns a unit homogeneous 3-vector.
    """
    S = _as_float_array(segments, "segments")
    if S.ndim != 3 or S.shape[1:] != (2, 2) or S.shape[0] < 2:
        raise InvalidInput(f"segments: expected shape (L >= 2, 2, 2), got {S.shape}")
    _require_finite(S, "segments")
    length = np.linalg.norm(S[:, 1] - S[:, 0], axis=1)
    if np.any(length == 0):
        raise InvalidInput(f"segments: segment {int(np.argmin(length))} has zero length")
    T = normalizing_similarity(S.reshape(-1, 2))
    p = homogeneous(S[:, 0]) @ T.T
    q = homogeneous(S[:, 1]) @ T.T
    v = np.linalg.solve(T, vanishing_point_from_lines(np.cross(p, q)))
    return v / np.linalg.norm(v)
