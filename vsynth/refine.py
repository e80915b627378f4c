"""Maximum-likelihood refinements with ``scipy.optimize.least_squares``.

* :func:`refine_fundamental` — F minimising the Sampson distances of the inliers (the
  first-order geometric error), in the 7-parameter orthonormal representation
  ``F = U diag(1, s, 0) Vᵀ`` (Bartoli & Sturm), so rank 2 holds throughout; its Jacobian
  is analytic (the signed Sampson distance by F's entries, F by the rotation vectors of U
  and V; checked against central differences in tests/test_refine.py): 8.9 ms against
  15.7 ms with finite differences (medians of 7 in one process, 2026-12-24) from the
  eight-point F of corridor 000-006's 189 SIFT matches.
* :func:`refine_infinite_homography` — A∞ from *all* plane and vanishing-point constraints
  jointly. Every homography compatible with F is ``[e]× F + e vᵀ``; A∞ has ``v∞``, a plane
  ``v_k = v∞ + c_k l_f`` where ``l_f`` (unit) is the vanishing line shared by the planes of
  family f (mutually parallel planes: a parallel pair, or pairs sharing a plane). Residuals,
  all in the units of the points: the transfer error of every plane inlier in image j, and
  for each vanishing point the distances of its segments' endpoints to the lines through
  their midpoints and the vanishing point — ``p_i`` in image i (a parameter), ``A∞ p_i`` in
  image j. Each group of residuals (a plane, a vanishing point's segments in one image) is
  weighted by its own noise level, re-estimated from the fit. Its Jacobian is analytic (the
  transfer's derivative is rank one in each point's plane offset; finite differences took
  half of a ``from_images`` fit).

Public (validate, then call the worker) → worker (trusts its inputs; the pipeline calls
these): :func:`refine_fundamental` → :func:`ml_fundamental`,
:func:`refine_infinite_homography` → :func:`ml_infinite_homography`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares

from ._checks import check_correspondences, check_homogeneous, check_matrix, check_segments
from ._guards import nonsingular_determinant
from .conventions import homogeneous, normalizing_similarity, skew
from .errors import DegenerateConfiguration, InvalidInput
from .twins import relative_affine_structure
from .vanishing import intersect_segments


def refine_fundamental(F0, x_i, x_j) -> np.ndarray:
    """F minimising the Sampson distances of the correspondences (inliers), rank 2.

    F0 : (3, 3) initial estimate; x_i, x_j : (N, 2) with N >= 8. Returns unit-norm F.
    """
    x_i, x_j = check_correspondences(x_i, x_j, min_n=8)
    return ml_fundamental(check_matrix(F0, "F0", (3, 3)), x_i, x_j)


def ml_fundamental(F0: np.ndarray, x_i: np.ndarray, x_j: np.ndarray) -> np.ndarray:
    """Worker of :func:`refine_fundamental`."""
    # Condition with one similarity for both views: Sampson distances scale uniformly, so
    # the minimiser is unchanged and the 7 parameters are of comparable size.
    T = normalizing_similarity(x_i, x_j)
    p, q = homogeneous(x_i) @ T.T, homogeneous(x_j) @ T.T
    T_inv = np.linalg.inv(T)
    U, S, Vt = np.linalg.svd(T_inv.T @ F0 @ T_inv)
    U *= np.linalg.det(U)
    Vt *= np.linalg.det(Vt)

    def unpack(x):
        return U @ _rotation(x[:3]) @ np.diag([1.0, x[6], 0.0]) @ _rotation(x[3:6]).T @ Vt

    def jacobian(x):  # d signed Sampson distances / dx = (d / dF) · (dF / dx), both analytic
        Ra, Rb, D = _rotation(x[:3]), _rotation(x[3:6]), np.diag([1.0, x[6], 0.0])
        left, right = U @ Ra, Rb.T @ Vt
        dF = [U @ dR @ D @ right for dR in _rotation_derivatives(x[:3], Ra)]
        dF += [left @ D @ dR.T @ Vt for dR in _rotation_derivatives(x[3:6], Rb)]
        dF.append(left @ np.diag([0.0, 1.0, 0.0]) @ right)
        return _sampson_gradient(left @ D @ right, p, q) @ np.stack([d.ravel() for d in dF], axis=1)

    x0 = np.r_[np.zeros(6), S[1] / S[0]]
    result = least_squares(lambda x: _signed_sampson(unpack(x), p, q), x0, jac=jacobian, method="lm")
    F = T.T @ unpack(result.x) @ T
    return F / np.linalg.norm(F)


def _rotation(w: np.ndarray) -> np.ndarray:
    """The rotation matrix of the rotation vector ``w`` (3,) (Rodrigues' formula)."""
    theta = float(np.sqrt(w @ w))
    K = skew(w)
    if theta < 1e-8:  # second order: the remaining terms are below double precision
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + np.sin(theta) / theta * K + (1.0 - np.cos(theta)) / theta**2 * K @ K


def _rotation_derivatives(w: np.ndarray, R: np.ndarray) -> list:
    """dR / dw_k (k = 0, 1, 2) of R = :func:`_rotation` (w), as three (3, 3) arrays:
    ``(w_k [w]× + [w × (I − R) e_k]×) R / |w|²`` (Gallego & Yezzi, 2015), ``[e_k]×`` at w = 0."""
    theta2 = float(w @ w)
    if theta2 < 1e-16:
        return list(skew(np.eye(3)))
    K, I_R = skew(w), np.eye(3) - R
    return [(w[k] * K + skew(np.cross(w, I_R[:, k]))) @ R / theta2 for k in range(3)]


def _signed_sampson(F: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N,) Sampson distances of homogeneous points p, q (N, 3) to F, with the sign of
    ``qᵀ F p`` (:func:`vsynth.robust.sampson_distances` without the absolute value: the same
    least-squares cost, smooth across 0)."""
    Fp, Ftq = p @ F.T, q @ F
    return (Fp * q).sum(axis=1) / np.sqrt(Fp[:, 0] ** 2 + Fp[:, 1] ** 2 + Ftq[:, 0] ** 2 + Ftq[:, 1] ** 2)


def _sampson_gradient(F: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(N, 9) derivatives of :func:`_signed_sampson` by the entries of F (row-major):
    r = c / √a with c = qᵀ F p and a = (Fp)₁² + (Fp)₂² + (Fᵀq)₁² + (Fᵀq)₂²."""
    Fp, Ftq = p @ F.T, q @ F
    c = (Fp * q).sum(axis=1)
    a = Fp[:, 0] ** 2 + Fp[:, 1] ** 2 + Ftq[:, 0] ** 2 + Ftq[:, 1] ** 2
    dc = q[:, :, None] * p[:, None, :]  # dc / dF_kl = q_k p_l
    Fp2, Ftq2 = Fp.copy(), Ftq.copy()
    Fp2[:, 2] = Ftq2[:, 2] = 0.0  # the third coordinates are not in a
    da = 2.0 * (Fp2[:, :, None] * p[:, None, :] + q[:, :, None] * Ftq2[:, None, :])  # da / dF_kl
    g = np.sqrt(a)
    return (dc / g[:, None, None] - (c / (2.0 * g**3))[:, None, None] * da).reshape(len(p), 9)


def plane_vector(A0, e, x_i, x_j) -> np.ndarray:
    """v with ``x_j ≅ (A0 + e vᵀ) x_i`` on a plane: least squares of ``x_iᵀ v = μ₀`` (Eq. 11)."""
    mu0 = relative_affine_structure(A0, e, x_i, x_j)
    v, *_ = np.linalg.lstsq(homogeneous(x_i), mu0, rcond=None)
    return v


def compatible_vector(A0, e, A) -> np.ndarray:
    """v with ``λ A ≈ A0 + e vᵀ`` (least squares in λ, v): A projected onto the homographies
    compatible with F."""
    design = np.column_stack([A.ravel(), -np.kron(e[:, None], np.eye(3))])  # vec(λA − e vᵀ) = vec(A0)
    (lam, *v), *_ = np.linalg.lstsq(design, A0.ravel(), rcond=None)
    return np.asarray(v)


@dataclass
class VanishingConstraint:
    """One vanishing-point pair: either its segments in both images, or the points."""

    segments_i: np.ndarray | None = None  # (L, 2, 2)
    segments_j: np.ndarray | None = None  # (L, 2, 2)
    vp_i: np.ndarray | None = None  # (3,)
    vp_j: np.ndarray | None = None  # (3,)
    weight: float = field(default=100.0)  # for bare points: residual = weight · sin(angle)


def _tangent_basis(v: np.ndarray) -> np.ndarray:
    """3×2 orthonormal basis of the plane orthogonal to v."""
    return np.linalg.svd(v[None, :])[2][1:].T


class _Segments:
    """Segments (L, 2, 2) prepared for :meth:`residuals`."""

    def __init__(self, segments: np.ndarray):
        self.a = segments[:, 0]  # (L,2) first endpoints
        self.m = segments.mean(axis=1)  # (L,2) midpoints

    def residuals(self, v: np.ndarray) -> np.ndarray:
        """Distance of each first endpoint to the line through its midpoint and v, ×√2 (both
        endpoints are that far, on either side)."""
        mx, my = self.m[:, 0], self.m[:, 1]
        lx, ly, lz = my * v[2] - v[1], v[0] - mx * v[2], mx * v[1] - my * v[0]  # l = m × v
        return (lx * self.a[:, 0] + ly * self.a[:, 1] + lz) / np.hypot(lx, ly) * np.sqrt(2.0)

    def jacobian(self, v: np.ndarray) -> np.ndarray:
        """d residuals / dv → (L, 3)."""
        mx, my = self.m[:, 0], self.m[:, 1]
        lx, ly, lz = my * v[2] - v[1], v[0] - mx * v[2], mx * v[1] - my * v[0]
        h = np.hypot(lx, ly)
        dist = lx * self.a[:, 0] + ly * self.a[:, 1] + lz
        # dr/dl = √2 (a_h / h − (l·a_h) (lx, ly, 0) / h³), and dl/dv = [m]×
        gx = (self.a[:, 0] - dist * lx / h**2) / h
        gy = (self.a[:, 1] - dist * ly / h**2) / h
        gz = 1.0 / h
        return np.sqrt(2.0) * np.column_stack([gy - gz * my, -gx + gz * mx, gx * my - gy * mx])


class RefinedInfinite(NamedTuple):
    A_inf: np.ndarray  # (3, 3), det 1
    plane_rms: dict  # label → RMS transfer error of the plane's points (units of the points)


def parallel_families(pairs) -> list[tuple[int, ...]]:
    """Pairs of parallel planes merged into families of mutually parallel planes: pairs that
    share a plane are one family (parallelism is transitive)."""
    families: list[set] = []
    for pair in pairs:
        members = {int(k) for k in pair}
        for f in [f for f in families if f & members]:
            families.remove(f)
            members |= f
        families.append(members)
    return [tuple(sorted(f)) for f in families]


def refine_infinite_homography(
    F, e_ji, A_inf0, planes: dict, pairs, vanishing=(), *, reweight: int = 2
) -> RefinedInfinite:
    """A∞ from all plane and vanishing-point constraints jointly (see the module docstring).

    Parameters
    ----------
    F : (3, 3) fundamental matrix; e_ji : (3,) its left epipole.
    A_inf0 : (3, 3) initial A∞ (e.g. an algebraic estimate).
    planes : label → (x_i, x_j) inlier correspondences of that plane (corrected onto F).
    pairs : (a, b) labels of parallel planes, each label a key of ``planes``; pairs sharing a
        plane form one family of mutually parallel planes with one vanishing line.
    vanishing : :class:`VanishingConstraint` per vanishing-point pair.
    reweight : passes re-solved with each group of residuals (a plane; the segments of a
        vanishing point in one image) divided by its own RMS at the previous solution: the
        maximum-likelihood estimate when every group has its own noise level (real planes
        are planar to different degrees). 0: one noise level for all.

    Returns
    -------
    :class:`RefinedInfinite`: A∞ (3, 3) with det 1, compatible with F, and the RMS transfer
    error of each plane's points under the fitted model (its planes sharing A∞ and their
    family's vanishing line).
    """
    F = check_matrix(F, "F", (3, 3))
    e = check_matrix(e_ji, "e_ji", (3,))
    A_inf0 = check_matrix(A_inf0, "A_inf0", (3, 3))
    planes = {k: check_correspondences(*xy, min_n=3, names=(f"planes[{k}][0]", f"planes[{k}][1]"))
              for k, xy in planes.items()}  # fmt: skip
    pairs = [tuple(int(k) for k in pair) for pair in pairs]
    for pair in pairs:
        if len(pair) != 2 or not set(pair) <= set(planes):
            raise InvalidInput(f"pairs: {pair} is not two labels of planes (labels: {sorted(planes)})")
    checked = []
    for v, c in enumerate(vanishing):
        if c.segments_i is not None:
            s_i = check_segments(c.segments_i, f"vanishing[{v}].segments_i")
            s_j = check_segments(c.segments_j, f"vanishing[{v}].segments_j")
            checked.append(VanishingConstraint(segments_i=s_i, segments_j=s_j, weight=c.weight))
        else:
            p_i, p_j = (check_homogeneous(p, f"vanishing[{v}].vp_{w}")[0] for p, w in ((c.vp_i, "i"), (c.vp_j, "j")))
            checked.append(VanishingConstraint(vp_i=p_i, vp_j=p_j, weight=c.weight))
    return ml_infinite_homography(F, e, A_inf0, planes, pairs, checked, reweight=int(reweight))


def ml_infinite_homography(F, e, A_inf0, planes: dict, pairs, vanishing=(), *, reweight: int = 2) -> RefinedInfinite:
    """Worker of :func:`refine_infinite_homography`: validated float64 arrays, pairs of plane
    labels present in ``planes``."""
    A0 = skew(e) @ F
    v_inf0 = compatible_vector(A0, e, A_inf0)
    families = parallel_families(pairs)
    family_init = []
    for family in families:
        offsets = np.array([plane_vector(A0, e, *planes[k]) - v_inf0 for k in family])
        l0 = np.linalg.svd(offsets)[2][0]  # the shared vanishing line, v_k − v∞ ∥ l
        family_init.append((l0, _tangent_basis(l0), offsets @ l0))
    vp_init, segments = [], []
    for c in vanishing:
        if c.segments_i is not None:
            p0 = intersect_segments(c.segments_i)
            vp_init.append((p0, _tangent_basis(p0)))
            segments.append((_Segments(c.segments_i), _Segments(c.segments_j)))
        else:
            vp_init.append((None, None))
            segments.append(None)
    pts = {k: (homogeneous(xi), xj) for k, (xi, xj) in planes.items()}

    def unpack(x):
        v_inf, k = x[:3], 3
        lines = []
        for l0, B, c0 in family_init:
            lp = l0 + B @ x[k : k + 2]
            lines.append((lp / np.linalg.norm(lp), x[k + 2 : k + 2 + len(c0)]))
            k += 2 + len(c0)
        vps = []
        for p0, B in vp_init:
            if p0 is None:
                vps.append(None)
            else:
                p = p0 + B @ x[k : k + 2]
                vps.append(p / np.linalg.norm(p))
                k += 2
        return v_inf, lines, vps

    def groups(x):
        """Residuals, one array per group."""
        v_inf, lines, vps = unpack(x)
        A = A0 + np.outer(e, v_inf)
        out = []
        for family, (lp, cs) in zip(families, lines):
            for label, c in zip(family, cs):
                p, xj = pts[label]
                y = p @ (A + np.outer(e, c * lp)).T
                out.append((y[:, :2] / y[:, 2:] - xj).ravel())
        for con, seg, p in zip(vanishing, segments, vps):
            if p is not None:
                out.append(seg[0].residuals(p))
                out.append(seg[1].residuals(A @ p))
            else:
                u = A @ con.vp_i
                out.append(con.weight * np.cross(u / np.linalg.norm(u), con.vp_j / np.linalg.norm(con.vp_j)))
        return out

    def jacobian(x):
        """d residuals / dx, one (rows of the group, len(x)) array per group (as :func:`groups`)."""
        v_inf, lines, vps = unpack(x)
        A = A0 + np.outer(e, v_inf)
        out, k = [], 3
        for family, (lp, cs), (l0, B, _) in zip(families, lines, family_init):
            raw = l0 + B @ x[k : k + 2]
            dl = (np.eye(3) - np.outer(lp, lp)) @ B / np.linalg.norm(raw)  # d lp / dδ
            for j, (label, c) in enumerate(zip(family, cs)):
                p, _ = pts[label]
                y = p @ (A + np.outer(e, c * lp)).T  # y = A p + e s, s = v∞·p + c lp·p
                g = (e[:2] - y[:, :2] / y[:, 2:] * e[2]) / y[:, 2:]  # (N, 2) dr/ds
                J = np.zeros((len(p), 2, len(x)))
                J[:, :, :3] = g[:, :, None] * p[:, None, :]
                J[:, :, k : k + 2] = g[:, :, None] * (c * p @ dl)[:, None, :]
                J[:, :, k + 2 + j] = g * (p @ lp)[:, None]
                out.append(J.reshape(2 * len(p), len(x)))
            k += 2 + len(cs)
        for con, seg, p, (p0, B) in zip(vanishing, segments, vps, vp_init):
            if p is not None:
                dp = (np.eye(3) - np.outer(p, p)) @ B / np.linalg.norm(p0 + B @ x[k : k + 2])  # d p / dδ
                Ji = np.zeros((len(seg[0].a), len(x)))
                Ji[:, k : k + 2] = seg[0].jacobian(p) @ dp
                gj = seg[1].jacobian(A @ p)  # (L, 3) d r / d(A p)
                Jj = np.zeros((len(seg[1].a), len(x)))
                Jj[:, :3] = (gj @ e)[:, None] * p[None, :]  # A p = A0 p + e (v∞·p)
                Jj[:, k : k + 2] = gj @ A @ dp
                out += [Ji, Jj]
                k += 2
            else:
                u = A @ con.vp_i
                nu = np.linalg.norm(u)
                w = con.vp_j / np.linalg.norm(con.vp_j)
                du = (np.eye(3) - np.outer(u, u) / nu**2) / nu @ np.outer(e, con.vp_i)  # d û / dv∞
                Jv = np.zeros((3, len(x)))
                Jv[:, :3] = -con.weight * skew(w) @ du  # cross(û, w) = −[w]× û
                out.append(Jv)
        return out

    x = np.concatenate([v_inf0] + [np.r_[0.0, 0.0, c0] for _, _, c0 in family_init]
                       + [np.zeros(2) for p0, _ in vp_init if p0 is not None])  # fmt: skip
    initial = groups(x)
    weights = np.ones(len(initial))
    if sum(g.size for g in initial) < x.size:
        raise DegenerateConfiguration("refine: fewer constraints than unknowns for A∞")
    for rounds in range(reweight + 1):
        fun = lambda x, w=weights: np.concatenate([wk * g for wk, g in zip(w, groups(x))])  # noqa: E731
        jac = lambda x, w=weights: np.concatenate([wk * J for wk, J in zip(w, jacobian(x))])  # noqa: E731
        result = least_squares(fun, x, jac=jac, method="lm", x_scale="jac")
        x = result.x
        if rounds < reweight:
            rms = np.array([np.sqrt(np.mean(g**2)) for g in groups(x)])
            floor = 0.25 * np.median(rms)  # no group may be trusted above 4× the typical one
            weights = 1.0 / np.maximum(rms, max(floor, 1e-12))
    A = A0 + np.outer(e, unpack(x)[0])
    det = nonsingular_determinant(A, "refine: the refined infinite homography is singular")
    labels = [k for family in families for k in family]
    rms = {k: float(np.sqrt(np.mean(g**2) * 2)) for k, g in zip(labels, groups(x))}  # per point, both coordinates
    return RefinedInfinite(A / np.cbrt(det), rms)
