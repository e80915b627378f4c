"""Vanishing-point pairs from segments matched across two views, under the epipolar geometry.

A vanishing point is seen in both images: the lines of its segments meet in ``v_i`` in image
i and in ``v_j`` in image j, and ``v_jᵀ F v_i = 0`` (it is a point of the scene, at
infinity). :func:`vanishing_point_pairs` finds them by a sequential RANSAC over the matched
segments — a hypothesis from two matched segments (their lines meet in each image), support
from the matched segments whose lines, in *both* images, pass within a pixel tolerance of the
hypothesis (endpoint distance to the line through the segment's midpoint and the point) —
and refines each pair jointly: ``v_i`` free, ``v_j`` on the epipolar line ``F v_i``, by least
squares on those distances. Hypotheses whose two points violate the epipolar constraint
(two lines that are not parallel in space) are dropped before scoring.

The result is a list of :class:`vsynth.vanishing.VanishingPair`, which the plane segmentation
(:mod:`vsynth.planes`) and the parallel-pair tests (:mod:`vsynth.parallel`) take.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from .conventions import homogeneous, normalizing_similarity
from .vanishing import VanishingPair, vanishing_point_from_segments

#: Largest distance (pixels) of a segment's endpoints from the line through its midpoint and a
#: vanishing point, in either image, for it to support that point.
SUPPORT_TOLERANCE_PX = 1.5
#: Largest sine (conditioned frame) by which a hypothesis may miss the epipolar constraint.
MAX_EPIPOLAR_SINE = 0.02
#: Fewest matched segments for a vanishing point (5 met by chance on corridor 000-004; real
#: directions had 11-88 on the VGG pairs, 7 and below were mostly mixed clusters).
MIN_SEGMENTS = 8


def _endpoint_distance(seg: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Distance of the ends of segments (L, 2, 2) to the lines through their midpoints and
    the homogeneous points v (3,) or (L, 3); (L,)."""
    mid = seg.mean(axis=1)
    half = 0.5 * (seg[:, 1] - seg[:, 0])
    v = np.broadcast_to(v, (len(seg), 3))
    to = v[:, :2] - v[:, 2:] * mid  # direction from the midpoint towards v (also at infinity)
    norm = np.linalg.norm(to, axis=1)
    cross = np.abs(half[:, 0] * to[:, 1] - half[:, 1] * to[:, 0])
    return np.where(norm > 0, cross / np.maximum(norm, 1e-300), np.inf)


def _epipolar_sine(F_n: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """|qᵀ F p| / (‖F p‖ ‖q‖) for (B, 3) conditioned points: 0 when q is on p's epipolar line."""
    line = p @ F_n.T
    return np.abs((line * q).sum(axis=1)) / np.maximum(np.linalg.norm(line, axis=1) * np.linalg.norm(q, axis=1), 1e-300)


def vanishing_point_pairs(seg_i, seg_j, F, rng, *, max_points: int = 4, min_segments: int = MIN_SEGMENTS,
                          tolerance: float = SUPPORT_TOLERANCE_PX, iterations: int = 300) -> list[VanishingPair]:  # fmt: skip
    """Vanishing-point pairs of matched segments (L, 2, 2) of images i and j (row k of each
    is one match), most supported first; ``segments`` of each: indices of its matches."""
    seg_i, seg_j = np.asarray(seg_i, dtype=np.float64), np.asarray(seg_j, dtype=np.float64)
    if len(seg_i) < max(min_segments, 2):
        return []
    T = normalizing_similarity(seg_i.reshape(-1, 2), seg_j.reshape(-1, 2))
    T_inv = np.linalg.inv(T)
    F_n = T_inv.T @ F @ T_inv  # conditioned frame, both images
    lines_i = np.cross(homogeneous(seg_i[:, 0]), homogeneous(seg_i[:, 1])) @ T_inv  # lines map by T⁻ᵀ: l' = l T⁻¹
    lines_j = np.cross(homogeneous(seg_j[:, 0]), homogeneous(seg_j[:, 1])) @ T_inv
    remaining = np.arange(len(seg_i))
    found = []
    while len(remaining) >= max(min_segments, 2) and len(found) < max_points:
        pick = np.array([rng.choice(remaining, 2, replace=False) for _ in range(iterations)])  # (B,2)
        v_i = np.cross(lines_i[pick[:, 0]], lines_i[pick[:, 1]])  # (B,3) conditioned
        v_j = np.cross(lines_j[pick[:, 0]], lines_j[pick[:, 1]])
        ok = (np.linalg.norm(v_i, axis=1) > 0) & (np.linalg.norm(v_j, axis=1) > 0)
        ok &= _epipolar_sine(F_n, v_i, v_j) < MAX_EPIPOLAR_SINE
        best = np.array([], dtype=int)
        for b in np.flatnonzero(ok):
            s = _support(seg_i, seg_j, remaining, T_inv @ v_i[b], T_inv @ v_j[b], tolerance)
            if len(s) > len(best):
                best = s
        if len(best) < min_segments:
            break
        p_i, p_j = _refine(seg_i[best], seg_j[best], F)
        best = _support(seg_i, seg_j, remaining, p_i, p_j, tolerance)
        if len(best) < min_segments:
            break
        p_i, p_j = _refine(seg_i[best], seg_j[best], F)
        found.append(VanishingPair(p_i, p_j, best))
        remaining = np.setdiff1d(remaining, best)
    return found


def _support(seg_i, seg_j, idx, v_i, v_j, tolerance) -> np.ndarray:
    d = np.maximum(_endpoint_distance(seg_i[idx], v_i), _endpoint_distance(seg_j[idx], v_j))
    return idx[d < tolerance]


def _refine(seg_i, seg_j, F) -> tuple[np.ndarray, np.ndarray]:
    """The pair minimising the endpoint distances in both images with ``v_j`` on ``F v_i``
    (pixels; unit homogeneous vectors returned)."""
    v0_i, v0_j = vanishing_point_from_segments(seg_i), vanishing_point_from_segments(seg_j)
    T = normalizing_similarity(seg_i.reshape(-1, 2), seg_j.reshape(-1, 2))
    T_inv = np.linalg.inv(T)
    F_n = T_inv.T @ F @ T_inv
    p0 = T @ v0_i
    p0 /= np.linalg.norm(p0)
    basis = np.linalg.svd(p0[None, :])[2][1:].T  # (3,2) tangent of the sphere at p0

    a, b = np.linalg.svd((F_n @ p0)[None, :])[2][1:]  # fixed basis ⟂ the initial epipolar line

    def points(x):
        p = p0 + basis @ x[:2]
        p /= np.linalg.norm(p)
        q = np.cross(F_n @ p, np.cos(x[2]) * a + np.sin(x[2]) * b)  # on p's epipolar line, infinity too
        return T_inv @ p, T_inv @ q

    q0 = T @ v0_j
    l0 = F_n @ p0
    theta0 = float(np.arctan2(np.cross(l0, b) @ q0, np.cross(l0, a) @ q0))  # the line's point nearest q0

    def residuals(x):
        p, q = points(x)
        return np.concatenate([_signed(seg_i, p), _signed(seg_j, q)])

    x = least_squares(residuals, np.array([0.0, 0.0, theta0]), method="lm").x
    p, q = points(x)
    return p / np.linalg.norm(p), q / np.linalg.norm(q)


def _signed(seg: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Signed endpoint distances (the first endpoint; the second is as far on the other side)."""
    mid = seg.mean(axis=1)
    half = 0.5 * (seg[:, 1] - seg[:, 0])
    to = v[:2][None, :] - v[2] * mid
    norm = np.maximum(np.linalg.norm(to, axis=1), 1e-300)
    return (half[:, 0] * to[:, 1] - half[:, 1] * to[:, 0]) / norm * np.sqrt(2.0)


__all__ = ["vanishing_point_pairs"]
