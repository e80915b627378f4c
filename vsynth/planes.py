"""Plane segmentation for a pair of views: which correspondences lie on which scene plane.

Two ways to label the correspondences with planes:

* :func:`planes_from_points3d` — as the paper did with its structure-from-motion points:
  sequential MSAC plane fits in 3D, each validated by a homography MSAC in the images
  (only the points a plane homography transfers are kept);
* :func:`planes_from_images` — from the correspondences alone: sequential MSAC of
  homographies compatible with F, whose hypotheses are planes of the scene's orientations
  when the vanishing points of the matched segments
  (:func:`vsynth.vanishing.vanishing_point_pairs`) are given.

Every search is :func:`vsynth.robust.msac` (adaptive number of hypotheses, local
optimisation); :func:`dominant_directions` tries every segment, so it has no sampling to
adapt. Which planes are parallel is :mod:`vsynth.parallel`'s business.

Public (validate, then call the worker) → worker: :func:`planes_from_points3d` →
:func:`segment_points3d`, :func:`planes_from_images` → :func:`segment_images`,
:func:`dominant_directions` → :func:`segment_directions`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ._checks import (
    as_float_array,
    check_correspondences,
    check_generator,
    check_matrix,
    check_positive,
    require_finite,
)
from ._guards import sine
from .conventions import homogeneous, normalizing_similarity, skew
from .errors import DegenerateConfiguration, InvalidInput
from .fundamental import epipoles
from .homography import MIN_HOMOLOGY_STRENGTH, compatible_homography, homology_ratio
from .robust import msac, msac_homography
from .twins import relative_affine_structure
from .vanishing import VanishingPair


@dataclass
class Plane:
    """A plane found in a pair of views."""

    label: int
    members: np.ndarray  # indices into the correspondences
    homography: np.ndarray  # (3, 3), x_j ≅ A x_i, compatible with F
    normal: np.ndarray | None = None  # unit 3D normal (3D segmentation only)
    offset: float | None = None  # n·X = offset
    orientation: tuple | None = None  # indices of the vanishing points on its vanishing line (images)


def labels_of(planes: list[Plane], n: int) -> np.ndarray:
    """(n,) plane label of each of n correspondences, -1 off the planes."""
    labels = np.full(n, -1)
    for p in planes:
        labels[p.members] = p.label
    return labels


def _fit_plane(X: np.ndarray) -> tuple[np.ndarray, float]:
    c = X.mean(axis=0)
    n = np.linalg.svd(X - c)[2][-1]
    return n, float(n @ c)


def _check_array(a, name: str, shape_tail: tuple, min_n: int = 0) -> np.ndarray:
    a = as_float_array(a, name)
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail or a.shape[0] < min_n:
        raise InvalidInput(f"{name}: expected shape (>= {min_n}, {', '.join(map(str, shape_tail))}), got {a.shape}")
    require_finite(a, name)
    return a


def dominant_directions(
    segments3d, rng=None, *, angle_deg: float = 5.0, min_lines: int = 4, max_directions: int = 3
) -> list[np.ndarray]:
    """Main directions of 3D segments (L, 6) (two endpoints each) by sequential RANSAC on
    their unit directions, every segment tried as a hypothesis (``rng`` is not used)."""
    S = _check_array(segments3d, "segments3d", (6,))
    if np.any(np.linalg.norm(S[:, 3:] - S[:, :3], axis=1) == 0):
        raise InvalidInput("segments3d: a segment has zero length")
    return segment_directions(S, angle_deg=angle_deg, min_lines=min_lines, max_directions=max_directions)


def segment_directions(segments3d, *, angle_deg=5.0, min_lines=4, max_directions=3) -> list[np.ndarray]:
    """Worker of :func:`dominant_directions`."""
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
    """Sequential 3D plane MSAC on the points X (N, 3) of the correspondences x_i, x_j (N, 2),
    each plane validated by an F-compatible homography MSAC on its correspondences (pixels).

    ``normals``: candidate unit plane normals (3,) (e.g. the dominant directions of the set's
    3D segments, :func:`dominant_directions`); then a hypothesis is a normal and one point,
    which keeps the search from slicing diagonally through several surfaces. Without, three
    points. ``threshold``: distance to the plane in the units of X.
    """
    x_i, x_j = check_correspondences(x_i, x_j)
    X = _check_array(X, "X", (3,))
    if len(X) != len(x_i):
        raise InvalidInput(f"X: expected {len(x_i)} points to match x_i, got {len(X)}")
    if normals:
        normals = [check_matrix(v, f"normals[{k}]", (3,)) for k, v in enumerate(normals)]
    return segment_points3d(X, x_i, x_j, check_matrix(F, "F", (3, 3)), check_generator(rng),
                            threshold=check_positive(threshold, "threshold"), normals=normals or None,
                            min_points=int(min_points), max_planes=int(max_planes),
                            pixel_threshold=check_positive(pixel_threshold, "pixel_threshold", "pixels"))  # fmt: skip


def segment_points3d(X, x_i, x_j, F, rng, *, threshold, normals=None, min_points=12, max_planes=8,
                     pixel_threshold=1.5) -> list[Plane]:  # fmt: skip
    """Worker of :func:`planes_from_points3d`."""
    _, e_ji = epipoles(F)
    normals = None if not normals else np.array(normals)
    remaining = np.arange(len(X))
    planes = []
    while len(remaining) >= max(min_points, 3) and len(planes) < max_planes:
        best = _plane3d(X[remaining], normals, threshold, rng)
        if best is None or best.sum() < min_points:
            break
        best = remaining[best]
        for _ in range(3):  # refit the plane (normal too) to its inliers: a 2° normal error
            n, d = _fit_plane(X[best])  # smears a plane 20 depth units long by 0.7 units
            best = remaining[np.abs(X[remaining] @ n - d) < threshold]
            if len(best) < 3:
                break
        try:
            fit = msac_homography(F, e_ji, x_i[best], x_j[best], rng, threshold=pixel_threshold)
        except DegenerateConfiguration:
            remaining = np.setdiff1d(remaining, best)
            continue
        members = best[fit.inliers]
        remaining = np.setdiff1d(remaining, best)
        if len(members) >= min_points:
            n, d = _fit_plane(X[members])
            planes.append(Plane(len(planes), members, fit.model, n, d))
    return planes


def _plane3d(X: np.ndarray, normals, threshold: float, rng) -> np.ndarray | None:
    """MSAC of one plane n·X = d among the points X (M, 3) → inlier mask, or None."""
    size = 1 if normals is not None else 3

    def hypotheses(samples):
        if normals is not None:  # a normal and one point
            n, origin = normals[rng.integers(len(normals), size=len(samples))], X[samples[:, 0]]
        else:  # three points
            a, b, c = (X[samples[:, k]] for k in range(3))
            n, origin = np.cross(b - a, c - a), a
            norm = np.linalg.norm(n, axis=1, keepdims=True)
            with np.errstate(invalid="ignore", divide="ignore"):
                n = np.where(norm >= 1e-12, n / norm, np.nan)
        return np.column_stack([n, (n * origin).sum(axis=1)])  # (B,4): n, d

    def residuals(models):
        return np.abs(X @ models[:, :3].T - models[:, 3]).T  # (B,M)

    def refit(inliers, model):
        return np.r_[_fit_plane(X[inliers])]

    def success(w):  # the right normal, then one point on its plane; or three points
        return w / len(normals) if normals is not None else w**3

    try:
        _, inliers, _ = msac(len(X), size, hypotheses, residuals, refit, threshold, rng, max_iterations=1000,
                             success=success)  # fmt: skip
    except DegenerateConfiguration:
        return None
    return inliers


def _orientation_rows(A0, e, e_ij, vanishing, frame, min_sine):
    """Per vanishing pair, the linear constraint ``v·p = s`` that ``A0 + e vᵀ`` maps p_i to
    p_j — or None where p_i is (nearly) the epipole, which every compatible homography fixes."""
    rows = []
    for vp in vanishing:
        if sine(frame @ vp.vp_i, frame @ e_ij) < min_sine:
            rows.append(None)
            continue
        a, b = np.cross(vp.vp_j, e), np.cross(vp.vp_j, A0 @ vp.vp_i)  # [p_j]× (A0 p_i + e s) = 0
        rows.append((vp.vp_i, -(a @ b) / (a @ a)))
    return rows


def planes_from_images(x_i, x_j, F, rng, *, vanishing=(), threshold: float = 1.0, min_points: int = 8,
                       max_planes: int = 12, iterations: int = 1000, min_vanishing_sine: float = 0.05) -> list[Plane]:  # fmt: skip
    """Sequential MSAC of homographies compatible with F on the correspondences x_i, x_j
    (N, 2) pixels; ``threshold``: transfer error in image j, pixels; ``iterations``: the most
    hypotheses per plane (the number adapts to the inlier ratio below it).

    With two or more ``vanishing`` pairs (:class:`~vsynth.vanishing.VanishingPair`), the
    hypotheses are planes of the scene's main orientations: a plane whose vanishing line
    holds two of the vanishing points maps both onto their counterparts (so does A∞), which
    fixes two of the three parameters of its homography; one correspondence fixes the third
    (two where one vanishing point is at the epipole). A plane's ``orientation`` records
    those two vanishing points. This keeps hypotheses from slicing through several surfaces,
    the failure of free 3-point hypotheses under forward motion, where distant points fit
    nearly any homography. Without, 3-point hypotheses. Planes of one orientation whose
    homology is nearly the identity are one plane found twice and are merged.
    """
    x_i, x_j = check_correspondences(x_i, x_j)
    for k, vp in enumerate(vanishing):
        if not isinstance(vp, VanishingPair):
            raise InvalidInput(f"vanishing[{k}]: expected a VanishingPair, got {type(vp).__name__}")
    return segment_images(x_i, x_j, check_matrix(F, "F", (3, 3)), check_generator(rng), vanishing=list(vanishing),
                          threshold=check_positive(threshold, "threshold", "pixels"), min_points=int(min_points),
                          max_planes=int(max_planes), iterations=int(iterations),
                          min_vanishing_sine=float(min_vanishing_sine))  # fmt: skip


def segment_images(x_i, x_j, F, rng, *, vanishing=(), threshold=1.0, min_points=8, max_planes=12, iterations=1000,
                   min_vanishing_sine=0.05) -> list[Plane]:  # fmt: skip
    """Worker of :func:`planes_from_images`."""
    e_ij, e = epipoles(F)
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
        H, c = _image_plane(remaining, classes, solve, p, x_j, threshold, rng, iterations)
        if H is None:
            break
        orientation, constraints = classes[c]
        members = remaining[residuals(H, remaining) < threshold]
        for _ in range(3):  # refit on the inliers, keeping the orientation
            if len(members) < 3:
                break
            H = solve(constraints, members)
            members = remaining[residuals(H, remaining) < threshold]
        if len(members) < min_points:
            break
        found.append(Plane(len(found), members, compatible_homography(F, e, x_i[members], x_j[members]),
                           orientation=orientation))  # fmt: skip
        remaining = np.setdiff1d(remaining, members)
    return _merge_repeated_planes(found, x_i, x_j, F, e)


def _image_plane(idx, classes, solve, p, x_j, threshold, rng, iterations):
    """MSAC of one plane among the correspondences ``idx``: a hypothesis is an orientation
    class (its constraints) and the 3 − #constraints correspondences that complete it.
    Models are (10,) rows: the homography, then the class index. → (H, class) or (None, None)."""
    sizes = np.array([3 - len(constraints) for _, constraints in classes])

    def hypotheses(samples):
        cls = rng.integers(len(classes), size=len(samples))
        out = np.empty((len(samples), 10))
        for b, (c, s) in enumerate(zip(cls, samples)):
            out[b, :9] = solve(classes[c][1], idx[s[: sizes[c]]]).ravel()
            out[b, 9] = c
        return out

    def residuals(models):
        y = p[idx] @ models[:, :9].reshape(-1, 3, 3).transpose(0, 2, 1)  # (B,n,3)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.linalg.norm(y[..., :2] / y[..., 2:] - x_j[idx], axis=-1)

    def refit(inliers, model):  # keeping the orientation class
        c = int(model[9])
        return np.r_[solve(classes[c][1], idx[inliers]).ravel(), c]

    def success(w):  # one class is the plane's, then its sizes[c] correspondences on it
        return w ** sizes.max() / len(classes)

    try:
        model, _, _ = msac(len(idx), int(sizes.max()), hypotheses, residuals, refit, threshold, rng,
                           max_iterations=iterations, success=success)  # fmt: skip
    except DegenerateConfiguration:
        return None, None
    if not np.all(np.isfinite(model)):
        return None, None
    return model[:9].reshape(3, 3), int(model[9])


def _merge_repeated_planes(planes, x_i, x_j, F, e) -> list[Plane]:
    """Planes of one orientation with a homology nearly the identity: one plane found twice."""
    planes = list(planes)
    for a, b in itertools.combinations(range(len(planes)), 2):
        pa, pb = planes[a], planes[b]
        if pa.orientation == pb.orientation and homology_ratio(pa.homography, pb.homography) < MIN_HOMOLOGY_STRENGTH:
            members = np.union1d(pa.members, pb.members)
            merged = Plane(pa.label, members, compatible_homography(F, e, x_i[members], x_j[members]),
                           orientation=pa.orientation)  # fmt: skip
            return _merge_repeated_planes(planes[:a] + [merged] + planes[a + 1 : b] + planes[b + 1 :], x_i, x_j, F, e)
    return [Plane(k, q.members, q.homography, orientation=q.orientation) for k, q in enumerate(planes)]
