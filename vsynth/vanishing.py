"""Vanishing geometry: vanishing points of image segments, their clusters, vanishing lines.

* least-squares intersection of two or more image lines or segments;
* :func:`vanishing_points` — the vanishing points of a set of segments by sequential MSAC
  over directions; :func:`vanishing_point_pairs` — each with its counterpart in the other
  image, from the matched segments;
* :func:`vanishing_line` of a plane given A∞, and :func:`vanishing_line_sine`, the test of
  two planes being parallel in the geometry an A∞ describes.

Public (validate, then call the worker) → worker (trusts its inputs):
:func:`vanishing_point_from_lines` → :func:`intersect_lines`,
:func:`vanishing_point_from_segments` → :func:`intersect_segments`,
:func:`vanishing_points` → :func:`cluster_segments`, :func:`vanishing_point_pairs` →
:func:`pair_vanishing_points`, :func:`vanishing_line` → :func:`plane_vanishing_line`,
:func:`vanishing_line_sine` → :func:`vanishing_lines_sine`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import check_generator, check_homogeneous, check_matrix, check_nonsingular, check_segments
from ._guards import sine
from .conventions import homogeneous, normalizing_similarity
from .errors import DegenerateConfiguration, InvalidInput
from .robust import msac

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


@dataclass
class VanishingPair:
    """A vanishing point seen in both images: from a cluster of matched segments."""

    vp_i: np.ndarray  # (3,) unit homogeneous, image i
    vp_j: np.ndarray  # (3,) image j
    segments: np.ndarray  # indices of the matched segments that meet in it


def vanishing_points(segments, rng, *, max_points: int = 3, min_segments: int = 2, angle_deg: float = 1.5):
    """Vanishing points of image segments (L, 2, 2), clustered by direction (sequential MSAC).

    A segment supports a vanishing point when the direction from its midpoint to the point is
    within ``angle_deg`` of its own. Returns [(vp (3,), segment indices)], most supported first.
    """
    S = check_segments(segments, "segments", min_n=0)
    return cluster_segments(S, check_generator(rng), max_points=int(max_points), min_segments=int(min_segments),
                            angle_deg=float(angle_deg))  # fmt: skip


def cluster_segments(segments, rng, *, max_points: int = 3, min_segments: int = 2, angle_deg: float = 1.5):
    """Worker of :func:`vanishing_points`: segments (L, 2, 2) float64 of non-zero length."""
    remaining = np.arange(len(segments))
    found = []
    mid = segments.mean(axis=1)
    direction = segments[:, 1] - segments[:, 0]
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    lines = np.cross(homogeneous(segments[:, 0]), homogeneous(segments[:, 1]))
    tolerance = np.radians(angle_deg)

    def angles(V, idx):
        """(B, 3) points → (B, n) angle between each segment and the direction from its
        midpoint towards the point (also at infinity)."""
        to = V[:, None, :2] - V[:, None, 2:3] * mid[idx][None]  # (B,n,2)
        norm = np.linalg.norm(to, axis=-1)
        cos = np.abs((to * direction[idx][None]).sum(axis=-1)) / np.maximum(norm, 1e-300)
        return np.arccos(np.clip(cos, 0.0, 1.0))

    def support(v, idx):
        return idx[angles(v[None], idx)[0] < tolerance]

    while len(remaining) >= max(min_segments, 2) and len(found) < max_points:
        idx = remaining

        def hypotheses(samples, idx=idx):
            V = np.cross(lines[idx[samples[:, 0]]], lines[idx[samples[:, 1]]])  # (B,3)
            norm = np.linalg.norm(V, axis=1, keepdims=True)
            with np.errstate(invalid="ignore", divide="ignore"):
                return np.where(norm > 0, V / norm, np.nan)

        def refit(inliers, model, idx=idx):
            return intersect_segments(segments[idx[inliers]])

        try:
            v, inliers, _ = msac(len(idx), 2, hypotheses, lambda V, idx=idx: angles(V, idx), refit, tolerance, rng,
                                 max_iterations=500)  # fmt: skip
        except DegenerateConfiguration:  # every pair of lines coincides
            break
        best = idx[inliers]
        if len(best) < min_segments:
            break
        v = intersect_segments(segments[best])
        best = support(v, remaining)
        if len(best) < min_segments:
            break
        found.append((intersect_segments(segments[best]), best))
        remaining = np.setdiff1d(remaining, best)
    return found


def vanishing_point_pairs(seg_i, seg_j, rng, *, max_points: int = 3) -> list[VanishingPair]:
    """Vanishing points of the matched segments (L, 2, 2) of both images (clustered by
    direction in image i), each with its counterpart in image j from the same segments there."""
    seg_i = check_segments(seg_i, "seg_i", min_n=0)
    seg_j = check_segments(seg_j, "seg_j", min_n=0, n=len(seg_i))
    return pair_vanishing_points(seg_i, seg_j, check_generator(rng), max_points=int(max_points))


def pair_vanishing_points(seg_i, seg_j, rng, *, max_points: int = 3) -> list[VanishingPair]:
    """Worker of :func:`vanishing_point_pairs`."""
    if len(seg_i) < 2:
        return []
    found = []
    for vp, members in cluster_segments(seg_i, rng, max_points=max_points):
        vp_j = intersect_segments(seg_j[members])
        found.append(VanishingPair(vp / np.linalg.norm(vp), vp_j / np.linalg.norm(vp_j), members))
    return found


def vanishing_line(A_inf, A_pi, e_ji) -> np.ndarray:
    """The vanishing line of plane π in image i given A∞: ``A(π) ≅ λ A∞ + e lᵀ`` with both
    homographies compatible with one F, so ``l`` is where they agree (unit, homogeneous).

    A_inf, A_pi : (3, 3) homographies of view i to view j; e_ji : (3,) epipole in image j."""
    A_inf, A_pi = check_matrix(A_inf, "A_inf", (3, 3)), check_matrix(A_pi, "A_pi", (3, 3))
    return plane_vanishing_line(A_inf, A_pi, check_matrix(e_ji, "e_ji", (3,)))


def plane_vanishing_line(A_inf: np.ndarray, A_pi: np.ndarray, e_ji: np.ndarray) -> np.ndarray:
    """Worker of :func:`vanishing_line`."""
    e = e_ji / np.linalg.norm(e_ji)
    P = np.eye(3) - np.outer(e, e)  # removes the column space ē of e lᵀ
    lam = np.sum((P @ A_pi) * (P @ A_inf)) / np.sum((P @ A_inf) ** 2)
    line = e @ (A_pi - lam * A_inf)
    return line / np.linalg.norm(line)


def vanishing_line_sine(A_inf, A_pi, A_omega, e_ji, frame) -> float:
    """Sine between the vanishing lines of π and ω under A∞ (conditioned frame): 0 when the
    pair is parallel in the geometry A∞ describes.

    A_inf, A_pi, A_omega : (3, 3) pixel homographies; e_ji : (3,); frame : (3, 3) similarity."""
    A_inf, A_pi, A_omega = (
        check_matrix(A, n, (3, 3)) for A, n in ((A_inf, "A_inf"), (A_pi, "A_pi"), (A_omega, "A_omega"))
    )
    T = check_nonsingular(check_matrix(frame, "frame", (3, 3)), "frame")
    return vanishing_lines_sine(A_inf, A_pi, A_omega, check_matrix(e_ji, "e_ji", (3,)), T)


def vanishing_lines_sine(A_inf, A_pi, A_omega, e_ji, T) -> float:
    """Worker of :func:`vanishing_line_sine`."""
    T_inv = np.linalg.inv(T)
    lines = [plane_vanishing_line(T @ A_inf @ T_inv, T @ H @ T_inv, T @ e_ji) for H in (A_pi, A_omega)]
    return sine(*lines)
