"""Vanishing points: least-squares intersection of two or more image lines.

Public (validate, then call the worker) → worker (trusts its inputs):
:func:`vanishing_point_from_lines` → :func:`intersect_lines`,
:func:`vanishing_point_from_segments` → :func:`intersect_segments`.
"""

from __future__ import annotations

import numpy as np

from ._checks import check_homogeneous, check_segments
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
    return intersect_lines(L)


def intersect_lines(L: np.ndarray) -> np.ndarray:
    """Worker of :func:`vanishing_point_from_lines`: (L, 3) float64 image lines, L >= 2."""
    L = L / np.linalg.norm(L[:, :2], axis=1)[:, None]
    _, s, vt = np.linalg.svd(L)
    if s[1] <= _RANK_TOL * s[0]:
        raise DegenerateConfiguration("lines: all lines coincide, their intersection is not determined")
    return vt[-1] / np.linalg.norm(vt[-1])


def vanishing_point_from_segments(segments) -> np.ndarray:
    """Vanishing point of L >= 2 image segments ``(L, 2, 2)`` (two endpoints each), pixels.

    The endpoints are conditioned by :func:`~vsynth.conventions.normalizing_similarity`
    before intersecting, and the result is mapped back. Returns a unit homogeneous 3-vector.
    """
    return intersect_segments(check_segments(segments, "segments"))


def intersect_segments(S: np.ndarray) -> np.ndarray:
    """Worker of :func:`vanishing_point_from_segments`: (L, 2, 2) finite float64, L >= 2,
    no segment of zero length."""
    T = normalizing_similarity(S.reshape(-1, 2))
    p = homogeneous(S[:, 0]) @ T.T
    q = homogeneous(S[:, 1]) @ T.T
    v = np.linalg.solve(T, intersect_lines(np.cross(p, q)))
    return v / np.linalg.norm(v)
