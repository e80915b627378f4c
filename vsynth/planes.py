"""Plane segmentation for a pair of views, and the test of which planes are parallel.

Two ways to label the correspondences with planes:

* :func:`planes_from_points3d` — as the paper did with its structure-from-motion points:
  sequential RANSAC plane fits in 3D, each validated by a homography RANSAC in the images
  (only the points a plane homography transfers are kept); their 3D normals decide which
  are parallel (the vanishing-point test below is reported beside);
* :func:`planes_from_images` — from the correspondences alone: sequential RANSAC of
  homographies compatible with F, whose hypotheses are planes of the scene's orientations
  when the vanishing points of the matched segments (:func:`vanishing_point_pairs`) are given.

Which planes are parallel (:func:`parallel_pairs`): for two planes π, ω the map
``H = A(ω)⁻¹ A(π)`` of image i onto itself is a planar homology whose vertex is the epipole
and whose axis is the image of the line π ∩ ω. For parallel planes that line is at infinity,
so the axis is their vanishing line: the vanishing points of the image segments lying on
either plane must be on it. Pairs whose homology is nearly the identity (``|μ − 1|``, its
characteristic ratio, small: planes too close, or motion parallel to them) are rejected as
degenerate. With 3D points the normals decide as well. Two accepted pairs must finally give
one A∞ (the pencil test of :func:`vsynth.infinite.infinite_homography_from_parallel_planes`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from .conventions import homogeneous, normalizing_similarity, skew
from .errors import DegenerateConfiguration
from .fundamental import epipoles_from_fundamental
from .homography import homography_from_fundamental
from .robust import homography_msac
from .twins import relative_affine_structure
from .vanishing import vanishing_point_from_segments

#: Smallest |μ − 1| of the homology of two planes for a usable parallel pair.
MIN_HOMOLOGY_STRENGTH = 0.01
#: Largest sine by which a vanishing point of the planes' segments may miss being a fixed
#: point of their homology (on its axis) for a parallel pair.
MAX_AXIS_SINE = 0.02
#: Largest angle (degrees) between the 3D normals of two planes for them to count as parallel.
MAX_NORMAL_ANGLE_DEG = 8.0
#: Largest sine between the vanishing lines of two planes under an A∞ for them to count as
#: parallel in that geometry (measured on the corridor: 0.02-0.06 parallel, above 0.5 not).
MAX_VANISHING_LINE_SINE = 0.1


@dataclass
class Plane:
    """A plane found in a pair of views."""

    label: int
    members: np.ndarray  # indices into the correspondences
    homography: np.ndarray  # (3, 3), x_j ≅ A x_i, compatible with F
    normal: np.ndarray | None = None  # unit 3D normal (3D segmentation only)
    offset: float | None = None  # n·X = offset
    orientation: tuple | None = None  # indices of the vanishing points on its vanishing line (images)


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


def labels_of(planes: list[Plane], n: int) -> np.ndarray:
    labels = np.full(n, -1)
    for p in planes:
        labels[p.members] = p.label
    return labels


def normal_angle_deg(a: Plane, b: Plane) -> float:
    """Angle between the (sign-free) 3D normals of two planes, in degrees."""
    return float(np.degrees(np.arccos(min(1.0, abs(a.normal @ b.normal)))))


def _fit_plane(X: np.ndarray) -> tuple[np.ndarray, float]:
    c = X.mean(axis=0)
    n = np.linalg.svd(X - c)[2][-1]
    return n, float(n @ c)


def dominant_directions(
    segments3d: np.ndarray, rng, *, angle_deg: float = 5.0, min_lines: int = 4, max_directions: int = 3
) -> list[np.ndarray]:
    """Main directions of 3D segments (L, 6) by sequential RANSAC on their unit directions."""
    d = segments3d[:, 3:] - segments3d[:, :3]
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    cos_tol = np.cos(np.radians(angle_deg))
    remaining, found = np.arange(len(d)), []
    while len(remaining) >= min_lines and len(found) < max_directions:
        support = np.abs(d[remaining] @ d[remaining].T) > cos_tol  # every segment as a hypothesis
        best = remaining[support[int(np.argmax(support.sum(axis=1)))]]
        if len(best) < min_lines:
            break
        # principal direction of the supporting segments (sign-free)
        found.append(np.linalg.eigh(d[best].T @ d[best])[1][:, -1])
        remaining = np.setdiff1d(remaining, best)
    return found


def planes_from_points3d(X, x_i, x_j, F, rng, *, threshold: float, normals=None, min_points: int = 12,
                         max_planes: int = 8, pixel_threshold: float = 1.5) -> list[Plane]:  # fmt: skip
    """Sequential 3D plane RANSAC on the points X (N, 3) of the correspondences, each plane
    validated by an F-compatible homography RANSAC on its correspondences (pixels).

    ``normals``: candidate plane normals (e.g. the dominant directions of the set's 3D
    segments, :func:`dominant_directions`); then a hypothesis is a normal and one point, which
    keeps RANSAC from slicing diagonally through several surfaces. Without, three points.
    """
    _, e_ji = epipoles_from_fundamental(F)
    remaining = np.arange(len(X))
    planes = []
    while len(remaining) >= min_points and len(planes) < max_planes:
        best = None
        for _ in range(400):
            if normals:
                n = normals[rng.integers(len(normals))]
                origin = X[rng.choice(remaining)]
            else:
                sample = rng.choice(remaining, 3, replace=False)
                n = np.cross(X[sample[1]] - X[sample[0]], X[sample[2]] - X[sample[0]])
                if np.linalg.norm(n) < 1e-12:
                    continue
                n, origin = n / np.linalg.norm(n), X[sample[0]]
            inliers = remaining[np.abs((X[remaining] - origin) @ n) < threshold]
            if best is None or len(inliers) > len(best[0]):
                best = (inliers, n)
        if best is None or len(best[0]) < min_points:
            break
        best, n = best
        for _ in range(3):  # refit the plane (normal too) to its inliers: a 2° normal error
            n, d = _fit_plane(X[best])  # smears a plane 20 depth units long by 0.7 units
            best = remaining[np.abs(X[remaining] @ n - d) < threshold]
            if len(best) < 3:
                break
        try:
            fit = homography_msac(F, e_ji, x_i[best], x_j[best], rng, threshold=pixel_threshold)
        except DegenerateConfiguration:
            remaining = np.setdiff1d(remaining, best)
            continue
        members = best[fit.inliers]
        remaining = np.setdiff1d(remaining, best)
        if len(members) >= min_points:
            n, d = _fit_plane(X[members])
            planes.append(Plane(len(planes), members, fit.model, n, d))
    return planes


@dataclass
class VanishingPair:
    """A vanishing point seen in both images: from a cluster of matched segments."""

    vp_i: np.ndarray  # (3,) unit homogeneous, image i
    vp_j: np.ndarray  # (3,) image j
    segments: np.ndarray  # indices of the matched segments that meet in it


def vanishing_point_pairs(seg_i, seg_j, rng, *, max_points: int = 3) -> list[VanishingPair]:
    """Vanishing points of the matched segments (clustered by direction in image i), each
    with its counterpart in image j from the same segments there."""
    if len(seg_i) < 2:
        return []
    found = []
    for vp, members in vanishing_points(seg_i, rng, max_points=max_points):
        vp_j = vanishing_point_from_segments(seg_j[members])
        found.append(VanishingPair(vp / np.linalg.norm(vp), vp_j / np.linalg.norm(vp_j), members))
    return found


def _orientation_rows(A0, e, e_ij, vanishing, frame, min_sine):
    """Per vanishing pair, the linear constraint ``v·p = s`` that ``A0 + e vᵀ`` maps p_i to
    p_j — or None where p_i is (nearly) the epipole, which every compatible homography fixes."""
    rows = []
    for vp in vanishing:
        if _sine(frame @ vp.vp_i, frame @ e_ij) < min_sine:
            rows.append(None)
            continue
        a, b = np.cross(vp.vp_j, e), np.cross(vp.vp_j, A0 @ vp.vp_i)  # [p_j]× (A0 p_i + e s) = 0
        rows.append((vp.vp_i, -(a @ b) / (a @ a)))
    return rows


def planes_from_images(x_i, x_j, F, rng, *, vanishing=(), threshold: float = 1.0, min_points: int = 8,
                       max_planes: int = 12, iterations: int = 1000, min_vanishing_sine: float = 0.05) -> list[Plane]:  # fmt: skip
    """Sequential RANSAC of homographies compatible with F on the correspondences (pixels).

    With two or more ``vanishing`` pairs (:func:`vanishing_point_pairs`), the hypotheses are
    planes of the scene's main orientations: a plane whose vanishing line holds two of the
    vanishing points maps both onto their counterparts (so does A∞), which fixes two of the
    three parameters of its homography; one correspondence fixes the third (two where one
    vanishing point is at the epipole). A plane's ``orientation`` records those two vanishing
    points. This keeps hypotheses from slicing through several surfaces, the failure of free
    3-point hypotheses under forward motion, where distant points fit nearly any homography.
    Without, 3-point hypotheses. Planes of one orientation whose homology is nearly the
    identity are one plane found twice and are merged.
    """
    e_ij, e = epipoles_from_fundamental(F)
    A0 = skew(e) @ F
    with np.errstate(divide="ignore", invalid="ignore"):
        mu0 = relative_affine_structure(A0, e, x_i, x_j)  # on a plane: vᵀ x_i = μ₀
    p = homogeneous(x_i)
    frame = normalizing_similarity(x_i)
    rows = _orientation_rows(A0, e, e_ij, vanishing, frame, min_vanishing_sine)
    classes = [((a, b), [r for r in (rows[a], rows[b]) if r is not None])
               for a, b in itertools.combinations(range(len(rows)), 2)]  # fmt: skip
    classes = [(c, r) for c, r in classes if r] or [(None, [])]

    def solve(constraints, idx):
        lhs = np.array([c[0] for c in constraints] + list(p[idx]))
        rhs = np.array([c[1] for c in constraints] + list(mu0[idx]))
        scale = np.linalg.norm(lhs, axis=1)
        v, *_ = np.linalg.lstsq(lhs / scale[:, None], rhs / scale, rcond=None)
        return A0 + np.outer(e, v)

    def residuals(H, idx):
        y = p[idx] @ H.T
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.linalg.norm(y[:, :2] / y[:, 2:] - x_j[idx], axis=1)
        return np.where(np.isfinite(r), r, np.inf)

    remaining, found = np.arange(len(x_i)), []
    while len(remaining) >= max(min_points, 3) and len(found) < max_planes:
        best = None
        for _ in range(iterations):
            orientation, constraints = classes[rng.integers(len(classes))]
            H = solve(constraints, rng.choice(remaining, 3 - len(constraints), replace=False))
            cost = np.minimum(residuals(H, remaining), threshold).sum()  # MSAC
            if np.isfinite(cost) and (best is None or cost < best[0]):
                best = (cost, H, orientation, constraints)
        if best is None:
            break
        _, H, orientation, constraints = best
        members = remaining[residuals(H, remaining) < threshold]
        for _ in range(3):  # refit on the inliers, keeping the orientation
            if len(members) < 3:
                break
            H = solve(constraints, members)
            members = remaining[residuals(H, remaining) < threshold]
        if len(members) < min_points:
            break
        found.append(Plane(len(found), members, homography_from_fundamental(F, e, x_i[members], x_j[members]),
                           orientation=orientation))  # fmt: skip
        remaining = np.setdiff1d(remaining, members)
    return _merge_repeated_planes(found, x_i, x_j, F, e)


def _merge_repeated_planes(planes, x_i, x_j, F, e) -> list[Plane]:
    """Planes of one orientation with a homology nearly the identity: one plane found twice."""
    planes = list(planes)
    for a, b in itertools.combinations(range(len(planes)), 2):
        pa, pb = planes[a], planes[b]
        if pa.orientation == pb.orientation and homology_strength(pa.homography, pb.homography) < MIN_HOMOLOGY_STRENGTH:
            members = np.union1d(pa.members, pb.members)
            merged = Plane(pa.label, members, homography_from_fundamental(F, e, x_i[members], x_j[members]),
                           orientation=pa.orientation)  # fmt: skip
            return _merge_repeated_planes(planes[:a] + [merged] + planes[a + 1 : b] + planes[b + 1 :], x_i, x_j, F, e)
    return [Plane(k, q.members, q.homography, orientation=q.orientation) for k, q in enumerate(planes)]


def homology_strength(A_pi: np.ndarray, A_omega: np.ndarray) -> float:
    """|μ − 1| of the planar homology ``A(ω)⁻¹ A(π)``.

    The homology has a double eigenvalue (its axis: fixed points) and a single one (its
    vertex); μ is their ratio.
    """
    H = np.linalg.solve(A_omega, A_pi)
    w = np.linalg.eigvals(H / np.cbrt(np.linalg.det(H)))
    # the single eigenvalue is the one farthest from the other two
    spread = [abs(w[k] - w[(k + 1) % 3]) + abs(w[k] - w[(k + 2) % 3]) for k in range(3)]
    single = int(np.argmax(spread))
    lam = np.delete(w, single).mean()
    return float(abs(w[single] / lam - 1))


def segments_on_plane(plane: Plane, seg_i: np.ndarray, seg_j: np.ndarray, tol: float = 1.5, *,
                      epipole_j: np.ndarray | None = None, min_epipole_distance: float = 40.0) -> np.ndarray:  # fmt: skip
    """Matched segments lying on a plane: both endpoints of the segment in image i, moved by
    the plane homography, fall within ``tol`` pixels of the matched segment's line in image j.

    Parallax moves a point along its epipolar line, so the test says nothing for a segment
    whose line runs through the epipole: with ``epipole_j`` given, segments whose line in
    image j passes within ``min_epipole_distance`` pixels of it are left out."""
    ends = homogeneous(seg_i.reshape(-1, 2)) @ plane.homography.T
    ends = (ends[:, :2] / ends[:, 2:]).reshape(-1, 2, 2)
    lines = np.cross(homogeneous(seg_j[:, 0]), homogeneous(seg_j[:, 1]))
    lines /= np.linalg.norm(lines[:, :2], axis=1, keepdims=True)
    dist = np.abs(np.einsum("lk,lek->le", lines, homogeneous(ends.reshape(-1, 2)).reshape(-1, 2, 3)))
    usable = np.linalg.norm(seg_i[:, 1] - seg_i[:, 0], axis=1) > 15
    if epipole_j is not None:
        e = np.asarray(epipole_j, dtype=np.float64)
        reach = np.abs(lines @ e) / max(abs(e[2]), 1e-12)  # distance from the epipole to each line
        usable &= reach > min_epipole_distance
    return np.flatnonzero((dist.max(axis=1) < tol) & usable)


def vanishing_points(segments: np.ndarray, rng, *, max_points: int = 3, min_segments: int = 2, angle_deg: float = 1.5):
    """Vanishing points of image segments (L, 2, 2), clustered by direction (sequential RANSAC).

    A segment supports a vanishing point when the direction from its midpoint to the point is
    within ``angle_deg`` of its own. Returns [(vp (3,), segment indices)], most supported first.
    """
    remaining = np.arange(len(segments))
    found = []
    mid = segments.mean(axis=1)
    direction = segments[:, 1] - segments[:, 0]
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    lines = np.cross(homogeneous(segments[:, 0]), homogeneous(segments[:, 1]))
    cos_tol = np.cos(np.radians(angle_deg))

    def support(v, idx):
        to = v[:2][None, :] - v[2] * mid[idx]  # direction from the midpoint towards v (also at infinity)
        norm = np.linalg.norm(to, axis=1)
        cos = np.abs((to * direction[idx]).sum(axis=1)) / np.maximum(norm, 1e-300)
        return idx[cos > cos_tol]

    while len(remaining) >= min_segments and len(found) < max_points:
        best = np.array([], dtype=int)
        for _ in range(200):
            a, b = rng.choice(remaining, 2, replace=False)
            v = np.cross(lines[a], lines[b])
            if np.linalg.norm(v) == 0:
                continue
            s = support(v / np.linalg.norm(v), remaining)
            if len(s) > len(best):
                best = s
        if len(best) < min_segments:
            break
        v = vanishing_point_from_segments(segments[best])
        best = support(v, remaining)
        if len(best) < min_segments:
            break
        found.append((vanishing_point_from_segments(segments[best]), best))
        remaining = np.setdiff1d(remaining, best)
    return found


def _sine(p: np.ndarray, q: np.ndarray) -> float:
    return float(np.linalg.norm(np.cross(p, q)) / (np.linalg.norm(p) * np.linalg.norm(q)))


def fixed_point_sine(vp: np.ndarray, A_pi: np.ndarray, A_omega: np.ndarray, frame: np.ndarray) -> float:
    """How far a vanishing point of image i is from being fixed by the homology of π, ω:
    the sine between ``A(π) v`` and ``A(ω) v`` (rays of image j, conditioned frame).

    The fixed points of a homology are its axis and its vertex; for parallel planes every
    vanishing point of the planes is on the axis, so both homographies take it to one point.
    (This avoids computing the axis itself, ill-conditioned when the vertex — the epipole —
    lies near it, as under forward motion along the planes.)"""
    return _sine(frame @ (A_pi @ vp), frame @ (A_omega @ vp))


def parallel_pairs(planes: list[Plane], x_i, seg_i, seg_j, rng, *, vanishing=(), epipole_j=None, max_normal_angle_deg: float = MAX_NORMAL_ANGLE_DEG,
                   min_strength: float = MIN_HOMOLOGY_STRENGTH, max_axis_sine: float = MAX_AXIS_SINE) -> list[PairDecision]:  # fmt: skip
    """Decide, for every two planes, whether they are a usable parallel pair (and why).

    ``vanishing``: the vanishing pairs of all matched segments (:func:`vanishing_point_pairs`);
    then the vanishing points tested for a pair are those with two or more of their segments
    on the planes (else the segments on the planes are clustered anew), and planes found with
    different orientations are not parallel. ``epipole_j``: see :func:`segments_on_plane`."""
    frame = normalizing_similarity(x_i)
    on_plane = {p.label: segments_on_plane(p, seg_i, seg_j, epipole_j=epipole_j) for p in planes}
    decisions = []
    for ia, a in enumerate(planes):
        for b in planes[ia + 1 :]:
            strength = homology_strength(a.homography, b.homography)
            d = PairDecision(a.label, b.label, False, strength)
            if a.normal is not None and b.normal is not None:
                d.normal_angle_deg = normal_angle_deg(a, b)
            segs = np.union1d(on_plane[a.label], on_plane[b.label])
            if vanishing:
                vps = [vp.vp_i for vp in vanishing if np.isin(vp.segments, segs).sum() >= 2]
            else:
                vps = [vp for vp, _ in vanishing_points(seg_i[segs], rng, max_points=2)] if len(segs) >= 2 else []
                if len(vps) == 2 and _sine(frame @ vps[0], frame @ vps[1]) < 0.05:
                    vps = vps[:1]  # one direction found twice: it says nothing about the second
            d.axis_sines = [fixed_point_sine(vp, a.homography, b.homography, frame) for vp in vps]
            differ = a.orientation is not None and b.orientation is not None and a.orientation != b.orientation
            if d.normal_angle_deg is not None and d.normal_angle_deg > max_normal_angle_deg:
                d.reason = f"normals {d.normal_angle_deg:.1f}° apart"
            elif differ:
                d.reason = f"different orientations (vanishing points {a.orientation} and {b.orientation})"
            elif strength < min_strength:
                d.reason = f"homology nearly the identity (|μ−1| = {strength:.3f} < {min_strength}): degenerate"
            elif d.normal_angle_deg is None and d.axis_sines and max(d.axis_sines) > max_axis_sine:
                d.reason = (
                    f"a vanishing point of their segments is not on the homology axis (sine {max(d.axis_sines):.3f})"
                )
            elif d.normal_angle_deg is None and len(d.axis_sines) < 2:
                d.reason = (
                    f"{len(d.axis_sines)} vanishing point(s) from segments on the planes; two directions are needed"
                )
            else:
                d.accepted = True
                if d.normal_angle_deg is not None:
                    d.reason = f"parallel: normals {d.normal_angle_deg:.1f}° apart"
                    if d.axis_sines:
                        d.reason += f" (vanishing points of their segments off the homology axis by sines ≤ {max(d.axis_sines):.3f})"
                else:
                    d.reason = f"parallel: the vanishing points of their segments are on the homology axis (sines ≤ {max(d.axis_sines):.3f})"
            decisions.append(d)
    return decisions


def vanishing_line(A_inf: np.ndarray, A_pi: np.ndarray, e_ji: np.ndarray) -> np.ndarray:
    """The vanishing line of plane π in image i given A∞: ``A(π) ≅ λ A∞ + e lᵀ`` with both
    homographies compatible with one F, so ``l`` is where they agree (unit, homogeneous)."""
    e = e_ji / np.linalg.norm(e_ji)
    P = np.eye(3) - np.outer(e, e)  # removes the column space ē of e lᵀ
    lam = np.sum((P @ A_pi) * (P @ A_inf)) / np.sum((P @ A_inf) ** 2)
    line = e @ (A_pi - lam * A_inf)
    return line / np.linalg.norm(line)


def vanishing_line_sine(A_inf, A_pi, A_omega, e_ji, frame) -> float:
    """Sine between the vanishing lines of π and ω under A∞ (conditioned frame): 0 when the
    pair is parallel in the geometry A∞ describes."""
    T, T_inv = frame, np.linalg.inv(frame)
    lines = [vanishing_line(T @ A_inf @ T_inv, T @ H @ T_inv, T @ e_ji) for H in (A_pi, A_omega)]
    return _sine(*lines)
