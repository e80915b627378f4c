"""Which planes are parallel: the homology test of two plane homographies.

For two planes π, ω the map ``H = A(ω)⁻¹ A(π)`` of image i onto itself is a planar homology
whose vertex is the epipole and whose axis is the image of the line π ∩ ω. For parallel
planes that line is at infinity, so the axis is their vanishing line: the vanishing points
of the image segments lying on either plane must be on it. Pairs whose homology is nearly
the identity (``|μ − 1|``, its characteristic ratio, small: planes too close, or motion
parallel to them) are rejected as degenerate. With 3D points the normals decide as well.
Two accepted pairs must finally give one A∞ (the pencil test of
:func:`vsynth.infinite.infinite_homography_from_parallel_planes`).

:func:`parallel_pairs` applies the rules of :data:`REJECTIONS` in order: the first that
rejects a pair gives its reason; a pair no rule rejects is accepted.

Public (validate, then call the worker) → worker: :func:`parallel_pairs` →
:func:`decide_pairs`, :func:`segments_on_plane` → :func:`plane_segments`,
:func:`fixed_point_sine` → :func:`homology_fixed_sine`. :func:`pairs_for_pln`, the choice of
the pairs that give A∞ among the accepted ones, is a worker shared by the real-data and the
photographs-only front ends.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ._checks import check_generator, check_homogeneous, check_matrix, check_nonsingular, check_points, check_segments
from ._guards import sine
from .conventions import homogeneous, normalizing_similarity
from .errors import DegenerateConfiguration, InvalidInput, VSynthError
from .homography import MIN_HOMOLOGY_STRENGTH, homology_ratio
from .infinite import infinite_homography_from_parallel_planes, pencil_residual
from .planes import Plane
from .vanishing import VanishingPair, cluster_segments, vanishing_line_sine

#: Largest sine by which a vanishing point of the planes' segments may miss being a fixed
#: point of their homology (on its axis) for a parallel pair.
MAX_AXIS_SINE = 0.02
#: Largest angle (degrees) between the 3D normals of two planes for them to count as parallel.
MAX_NORMAL_ANGLE_DEG = 8.0
#: Largest sine between the vanishing lines of two planes under an A∞ for them to count as
#: parallel in that geometry (measured on the corridor: 0.02-0.06 parallel, above 0.5 not).
MAX_VANISHING_LINE_SINE = 0.1


@dataclass
class PairDecision:
    """Why two planes were, or were not, accepted as parallel."""

    a: int
    b: int
    accepted: bool
    strength: float  # |μ − 1| of their homology
    axis_sines: list = field(default_factory=list)  # of the vanishing points on the planes
    normal_angle_deg: float | None = None
    reason: str = ""


@dataclass(frozen=True)
class Limits:
    """The thresholds of the test."""

    max_normal_angle_deg: float = MAX_NORMAL_ANGLE_DEG
    min_strength: float = MIN_HOMOLOGY_STRENGTH
    max_axis_sine: float = MAX_AXIS_SINE


def normal_angle_deg(a: Plane, b: Plane) -> float:
    """Angle between the (sign-free) unit 3D normals of two planes, in degrees."""
    if a.normal is None or b.normal is None:
        raise InvalidInput("a, b: both planes need 3D normals (planes_from_points3d)")
    return float(np.degrees(np.arccos(min(1.0, abs(a.normal @ b.normal)))))


def fixed_point_sine(vp, A_pi, A_omega, frame) -> float:
    """How far a vanishing point (3,) of image i is from being fixed by the homology of π, ω:
    the sine between ``A(π) v`` and ``A(ω) v`` (rays of image j, conditioned by ``frame``).

    The fixed points of a homology are its axis and its vertex; for parallel planes every
    vanishing point of the planes is on the axis, so both homographies take it to one point.
    (This avoids computing the axis itself, ill-conditioned when the vertex — the epipole —
    lies near it, as under forward motion along the planes.)"""
    (vp,) = check_homogeneous(vp, "vp")
    A_pi, A_omega = check_matrix(A_pi, "A_pi", (3, 3)), check_matrix(A_omega, "A_omega", (3, 3))
    return homology_fixed_sine(vp, A_pi, A_omega, check_nonsingular(check_matrix(frame, "frame", (3, 3)), "frame"))


def homology_fixed_sine(vp, A_pi, A_omega, frame) -> float:
    """Worker of :func:`fixed_point_sine`."""
    return sine(frame @ (A_pi @ vp), frame @ (A_omega @ vp))


def segments_on_plane(plane: Plane, seg_i, seg_j, tol: float = 1.5, *, epipole_j=None,
                      min_epipole_distance: float = 40.0) -> np.ndarray:  # fmt: skip
    """Matched segments (L, 2, 2) lying on a plane: both endpoints of the segment in image i,
    moved by the plane homography, fall within ``tol`` pixels of the matched segment's line
    in image j.

    Parallax moves a point along its epipolar line, so the test says nothing for a segment
    whose line runs through the epipole: with ``epipole_j`` (3,) given, segments whose line
    in image j passes within ``min_epipole_distance`` pixels of it are left out."""
    seg_i = check_segments(seg_i, "seg_i", min_n=0)
    seg_j = check_segments(seg_j, "seg_j", min_n=0, n=len(seg_i))
    e = None if epipole_j is None else check_matrix(epipole_j, "epipole_j", (3,))
    _check_plane(plane, "plane")
    return plane_segments(plane, seg_i, seg_j, tol, epipole_j=e, min_epipole_distance=min_epipole_distance)


def plane_segments(plane: Plane, seg_i, seg_j, tol=1.5, *, epipole_j=None, min_epipole_distance=40.0) -> np.ndarray:
    """Worker of :func:`segments_on_plane`."""
    ends = homogeneous(seg_i.reshape(-1, 2)) @ plane.homography.T
    ends = (ends[:, :2] / ends[:, 2:]).reshape(-1, 2, 2)
    lines = np.cross(homogeneous(seg_j[:, 0]), homogeneous(seg_j[:, 1]))
    lines /= np.linalg.norm(lines[:, :2], axis=1, keepdims=True)
    dist = np.abs(np.einsum("lk,lek->le", lines, homogeneous(ends.reshape(-1, 2)).reshape(-1, 2, 3)))
    usable = np.linalg.norm(seg_i[:, 1] - seg_i[:, 0], axis=1) > 15
    if epipole_j is not None:
        e = epipole_j
        reach = np.abs(lines @ e) / max(abs(e[2]), 1e-12)  # distance from the epipole to each line
        usable &= reach > min_epipole_distance
    return np.flatnonzero((dist.max(axis=1) < tol) & usable)


def _check_plane(p, name: str) -> None:
    if not isinstance(p, Plane):
        raise InvalidInput(f"{name}: expected a Plane (vsynth.planes), got {type(p).__name__}")
    check_matrix(p.homography, f"{name}.homography", (3, 3))


# ------------------------------------------------------------------------- the rules


def _normals_apart(d: PairDecision, a: Plane, b: Plane, limits: Limits) -> str | None:
    if d.normal_angle_deg is not None and d.normal_angle_deg > limits.max_normal_angle_deg:
        return f"normals {d.normal_angle_deg:.1f}° apart"
    return None


def _orientations_differ(d: PairDecision, a: Plane, b: Plane, limits: Limits) -> str | None:
    if a.orientation is not None and b.orientation is not None and a.orientation != b.orientation:
        return f"different orientations (vanishing points {a.orientation} and {b.orientation})"
    return None


def _degenerate(d: PairDecision, a: Plane, b: Plane, limits: Limits) -> str | None:
    if d.strength < limits.min_strength:
        return f"homology nearly the identity (|μ−1| = {d.strength:.3f} < {limits.min_strength}): degenerate"
    return None


def _off_the_axis(d: PairDecision, a: Plane, b: Plane, limits: Limits) -> str | None:
    if d.normal_angle_deg is None and d.axis_sines and max(d.axis_sines) > limits.max_axis_sine:
        return f"a vanishing point of their segments is not on the homology axis (sine {max(d.axis_sines):.3f})"
    return None


def _too_few_directions(d: PairDecision, a: Plane, b: Plane, limits: Limits) -> str | None:
    if d.normal_angle_deg is None and len(d.axis_sines) < 2:
        return f"{len(d.axis_sines)} vanishing point(s) from segments on the planes; two directions are needed"
    return None


#: The rules of the test, in order; the first that returns a reason rejects the pair.
REJECTIONS = (_normals_apart, _orientations_differ, _degenerate, _off_the_axis, _too_few_directions)


def _acceptance(d: PairDecision) -> str:
    if d.normal_angle_deg is not None:
        reason = f"parallel: normals {d.normal_angle_deg:.1f}° apart"
        if d.axis_sines:
            reason += f" (vanishing points of their segments off the homology axis by sines ≤ {max(d.axis_sines):.3f})"
        return reason
    return (
        f"parallel: the vanishing points of their segments are on the homology axis (sines ≤ {max(d.axis_sines):.3f})"
    )


def parallel_pairs(planes: list[Plane], x_i, seg_i, seg_j, rng, *, vanishing=(), epipole_j=None, max_normal_angle_deg: float = MAX_NORMAL_ANGLE_DEG,
                   min_strength: float = MIN_HOMOLOGY_STRENGTH, max_axis_sine: float = MAX_AXIS_SINE) -> list[PairDecision]:  # fmt: skip
    """Decide, for every two planes, whether they are a usable parallel pair (and why).

    x_i : (N, 2) the correspondences of view i (their frame conditions the sines);
    seg_i, seg_j : (L, 2, 2) matched segments. ``vanishing``: the vanishing pairs of all
    matched segments (:func:`vsynth.vanishing.vanishing_point_pairs`); then the vanishing
    points tested for a pair are those with two or more of their segments on the planes
    (else the segments on the planes are clustered anew), and planes found with different
    orientations are not parallel. ``epipole_j``: see :func:`segments_on_plane`."""
    for k, p in enumerate(planes):
        _check_plane(p, f"planes[{k}]")
    x_i = check_points(x_i, "x_i")
    seg_i = check_segments(seg_i, "seg_i", min_n=0)
    seg_j = check_segments(seg_j, "seg_j", min_n=0, n=len(seg_i))
    for k, vp in enumerate(vanishing):
        if not isinstance(vp, VanishingPair):
            raise InvalidInput(f"vanishing[{k}]: expected a VanishingPair, got {type(vp).__name__}")
    e = None if epipole_j is None else check_matrix(epipole_j, "epipole_j", (3,))
    limits = Limits(float(max_normal_angle_deg), float(min_strength), float(max_axis_sine))
    return decide_pairs(list(planes), x_i, seg_i, seg_j, check_generator(rng), list(vanishing), e, limits)


def decide_pairs(planes, x_i, seg_i, seg_j, rng, vanishing, epipole_j, limits: Limits) -> list[PairDecision]:
    """Worker of :func:`parallel_pairs`."""
    frame = normalizing_similarity(x_i)
    on_plane = {p.label: plane_segments(p, seg_i, seg_j, epipole_j=epipole_j) for p in planes}
    decisions = []
    for ia, a in enumerate(planes):
        for b in planes[ia + 1 :]:
            d = PairDecision(a.label, b.label, False, homology_ratio(a.homography, b.homography))
            if a.normal is not None and b.normal is not None:
                d.normal_angle_deg = normal_angle_deg(a, b)
            vps = _vanishing_points_on(np.union1d(on_plane[a.label], on_plane[b.label]), seg_i, vanishing, frame, rng)
            d.axis_sines = [homology_fixed_sine(vp, a.homography, b.homography, frame) for vp in vps]
            d.reason = next((r for rule in REJECTIONS if (r := rule(d, a, b, limits)) is not None), "")
            d.accepted = not d.reason
            if d.accepted:
                d.reason = _acceptance(d)
            decisions.append(d)
    return decisions


def _vanishing_points_on(segs: np.ndarray, seg_i, vanishing, frame, rng) -> list[np.ndarray]:
    """The vanishing points of image i the segments ``segs`` (indices) on two planes give."""
    if vanishing:
        return [vp.vp_i for vp in vanishing if np.isin(vp.segments, segs).sum() >= 2]
    vps = [vp for vp, _ in cluster_segments(seg_i[segs], rng, max_points=2)] if len(segs) >= 2 else []
    if len(vps) == 2 and sine(frame @ vps[0], frame @ vps[1]) < 0.05:
        vps = vps[:1]  # one direction found twice: it says nothing about the second
    return vps


class PlnPairs(NamedTuple):
    """What :func:`pairs_for_pln` chose: ``two`` the pairs whose pencils meet best (or None),
    their ``residual`` (or None), ``pairs`` those two and the other pairs added ([] when the
    residual is too large or their A∞ cannot be made), ``others`` [(pair, sine), …] of the other
    accepted pairs (added when ``sine`` <= :data:`MAX_VANISHING_LINE_SINE`), ``failure`` why
    the A∞ of the two could not be made (or None)."""

    two: list | None
    residual: float | None
    pairs: list
    others: list
    failure: str | None = None


def pairs_for_pln(accepted, H, e_ji, x0_i, x0_j, T, *, apart, max_residual: float) -> PlnPairs:
    """The ``pln`` choice among accepted parallel pairs (a worker: its callers have checked).

    First the two pairs on four planes, ``apart(p, q)`` (of two orientations), whose pencils
    of homographies meet best (smallest Sec. 5.2.2 residual); then, if that residual is at
    most ``max_residual``, each other accepted pair whose planes' vanishing lines under the A∞
    of those two are within :data:`MAX_VANISHING_LINE_SINE` (sine). A degenerate A∞ of the
    two gives no pairs (``failure`` says why), never an exception: the callers go on to the
    other sources of A∞.

    accepted : pairs (a, b) of plane labels; H : label → 3×3 plane homography i → j;
    T : the normalising similarity of the residual and of the sines."""
    best = None
    for p, q in itertools.combinations(accepted, 2):
        if len({*p, *q}) < 4 or not apart(p, q):
            continue
        try:
            r = pencil_residual([(H[p[0]], H[p[1]]), (H[q[0]], H[q[1]])], e_ji, x0_i, x0_j, frame=T)
        except DegenerateConfiguration:  # parallel to each other, or a coincident pair
            continue
        if best is None or r < best[0]:
            best = (r, [p, q])
    if best is None:
        return PlnPairs(None, None, [], [])
    residual, two = best
    if residual > max_residual:
        return PlnPairs(two, residual, [], [])
    try:
        A_inf = infinite_homography_from_parallel_planes(
            [(H[a], H[b]) for a, b in two], e_ji, x0_i, x0_j, frame=T, max_residual=np.inf
        )
        others = [(p, vanishing_line_sine(A_inf, H[p[0]], H[p[1]], e_ji, T)) for p in accepted if p not in two]
    except VSynthError as exc:  # a degenerate A∞ of the two (a point at the epipole…): no pln pairs
        return PlnPairs(two, residual, [], [], str(exc))
    return PlnPairs(two, residual, two + [p for p, sine in others if sine <= MAX_VANISHING_LINE_SINE], others)
