"""Necessary conditions of a fitted :class:`~vsynth.ViewSynthesis`, each a residual that
vanishes for the true geometry, tested against the spread of bootstrap replicates
(:func:`vsynth.confidence.assess` makes them).

* *rotation* (:func:`rotation_residual`): with equal intrinsics ``A∞ = K R K⁻¹``; at det 1
  its eigenvalues are 1, e^{±iθ}, so the logarithms of their moduli (smallest, largest) are 0;
* *vanishing point*: ``v_j ≅ A∞ v_i`` (tangent coordinates of A∞ v_i about v_j, on the unit
  sphere of the normalised frame; :func:`vanishing_residual`);
* *parallel pair (a, b)*: planes a and b have one vanishing line under A∞
  (:func:`parallel_residual`) — the homology ``A(b)⁻¹ A(a)`` of two planes compatible with F
  is always planar; what parallelism adds is that its axis is the line A∞ puts at infinity.

A residual fails when its Hotelling T² against the replicates' covariance exceeds the
p = :data:`P_VALUE` quantile (:func:`t2_limit`) *and* the nearest model that satisfies it
moves x(t) by more than :data:`SHIFT_FRACTION` of the error limit (:func:`implied_shift`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import VSynthError
from .vanishing import vanishing_line, vanishing_point_from_segments

#: Significance of the geometric tests: a residual is refused when its Hotelling T² against
#: the covariance of n replicates exceeds the 1 − P_VALUE quantile, ``2 (n−1)/(n−2) F(2, n−2)``
#: (20.1 at n = 24; χ² with 2 degrees of freedom, 13.8, as n grows).
P_VALUE = 1e-3


@dataclass
class Test:
    """One necessary condition: its residual, the χ² against its bootstrap covariance."""

    name: str
    residual: np.ndarray
    chi2: float
    passed: bool
    detail: str = ""
    shift: float = 0.0  # RMS px by which x(t) moves when A∞ is made to satisfy it
    limit: float = np.inf  # the T² limit it was held to


def rotation_residual(A_inf: np.ndarray) -> np.ndarray:
    """(smallest, largest) log-modulus of the eigenvalues of A∞ scaled to det 1: both 0 when
    A∞ is similar to a rotation (equal intrinsics)."""
    A = A_inf / np.cbrt(np.linalg.det(A_inf))
    m = np.sort(np.log(np.abs(np.linalg.eigvals(A))))
    return np.array([m[0], m[-1]])


def tangent_basis(about: np.ndarray) -> np.ndarray:
    """(2, 3) orthonormal basis of the tangent plane of the unit sphere at ``about``."""
    return np.linalg.svd((about / np.linalg.norm(about))[None, :])[2][1:]


def _tangent(p: np.ndarray, about: np.ndarray, basis: np.ndarray | None = None) -> np.ndarray:
    """Where the unit direction p lies from the unit direction ``about``, in the tangent
    ``basis`` (2, 3) — fixed by the caller across replicates, so their residuals share axes
    (default: the basis at ``about``). Sign-free: p is flipped to the hemisphere of ``about``."""
    p = p / np.linalg.norm(p)
    about = about / np.linalg.norm(about)
    if p @ about < 0:
        p = -p
    return (tangent_basis(about) if basis is None else basis) @ (p - about)


def vanishing_residual(A_inf, seg_i, seg_j, frame, basis=None) -> np.ndarray:
    """A∞ v_i against v_j (tangent coordinates about v_j, normalised frame); v from segments."""
    v_i, v_j = vanishing_point_from_segments(seg_i), vanishing_point_from_segments(seg_j)
    return _tangent(frame @ (A_inf @ v_i), frame @ v_j, basis)


def parallel_residual(A_inf, F, e_ji, x_i, x_j, on_a, on_b, frame, basis=None) -> np.ndarray:
    """Vanishing line of plane b against plane a's under A∞ (tangent coordinates, normalised
    frame); each plane's homography compatible with F from its inliers."""
    from .homography import homography_from_fundamental

    T, T_inv = frame, np.linalg.inv(frame)
    lines = []
    for on in (on_a, on_b):
        H = homography_from_fundamental(F, e_ji, x_i[on], x_j[on])
        lines.append(vanishing_line(T @ A_inf @ T_inv, T @ H @ T_inv, T @ e_ji))
    return _tangent(lines[1], lines[0], basis)


def transfer_with(fit, A_n: np.ndarray, t: float) -> np.ndarray:
    """x(t) (N, 2) pixels of the fit's (corrected) correspondences were A∞ = ``A_n`` (3, 3,
    the fit's normalised frame, det 1): the fit's epipole and reference, Eqs. 26-29."""
    from .motion import matrix_power, scale_epipole
    from .twins import relative_affine_structure

    T = fit.frame
    p_i, p_j = fit.x_i @ T[:2, :2].T + T[:2, 2], fit.x_j @ T[:2, :2].T + T[:2, 2]
    e = T @ fit.e_ji
    ref = fit.reference
    e_s, _ = scale_epipole(A_n, e / np.linalg.norm(e), p_i[ref], p_j[ref])  # Eqs. 26-27
    mu = relative_affine_structure(A_n, e_s, p_i, p_j)  # Eq. 11
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = A_n, e_s  # Eq. 28
    y = np.column_stack([p_i, np.ones(len(p_i)), mu]) @ matrix_power(M, [t])[0][:3].T  # Eq. 29
    return (y[:, :2] / y[:, 2:] - T[:2, 2]) / T[0, 0]


def implied_shift(fit, constraint, t: float, valid: np.ndarray) -> float:
    """The distance, in the image, from the fit to the models that satisfy ``constraint``:
    the smallest RMS displacement of x(t) over ``valid`` points among the A∞ of its
    compatible family ``A∞ + e vᵀ`` (normalised frame) with ``constraint(A) = 0`` — the size
    of a violated necessary condition where it matters (a violation along directions of A∞
    that x(t) hardly depends on costs nothing)."""
    from scipy.optimize import least_squares

    T = fit.frame
    A = T @ fit.A_inf @ np.linalg.inv(T)
    A /= np.cbrt(np.linalg.det(A))
    e = T @ fit.e_ji
    e /= np.linalg.norm(e)

    def family(v):
        B = A + np.outer(e, v)
        return B / np.cbrt(np.linalg.det(B))

    v = np.zeros(3)
    for _ in range(8):  # Gauss-Newton, minimum-norm steps: onto the constraint
        c = constraint(family(v))
        h = 1e-6
        J = np.column_stack([(constraint(family(v + h * np.eye(3)[k])) - c) / h for k in range(3)])
        step = -np.linalg.lstsq(J, c, rcond=None)[0]
        v += step
        if np.linalg.norm(step) < 1e-10:
            break
    x0 = transfer_with(fit, A, t)[valid]
    n = max(int(valid.sum()), 1)

    def residuals(v):  # displacement (px, RMS-scaled) and the constraint, held by a large weight
        d = (transfer_with(fit, family(v), t)[valid] - x0).ravel() / np.sqrt(n)
        return np.concatenate([d, 1e4 * constraint(family(v))])

    with np.errstate(all="ignore"):
        r0 = residuals(v)
        if np.isfinite(r0).all():
            v = least_squares(residuals, v, method="lm", max_nfev=200).x
    moved = np.linalg.norm(transfer_with(fit, family(v), t)[valid] - x0, axis=1)
    return float(np.sqrt(np.mean(moved**2))) if np.isfinite(moved).all() else np.inf


def _chi2(r: np.ndarray, samples: np.ndarray, floor: float) -> float:
    """rᵀ C⁻¹ r with C the covariance of the replicate residuals about r (floor² added)."""
    d = samples - r
    C = d.T @ d / max(len(d) - 1, 1) + floor**2 * np.eye(len(r))
    return float(r @ np.linalg.solve(C, r))


#: A significant violation fails its test only when making A∞ satisfy it moves x(t) by more
#: than this fraction of ``max_error`` (RMS): under forward motion x(0.5) hardly depends on
#: some directions of A∞ (corridor 000-002: log-moduli −0.055 with x(0.5) within 0.03 px of
#: the cameras' floor), and a condition violated only there does not make the view wrong.
SHIFT_FRACTION = 0.5


def t2_limit(n: int) -> float:
    """Hotelling's T² limit for a 2-vector against the covariance of n samples (P_VALUE)."""
    from scipy.stats import f

    return float(2 * (n - 1) / (n - 2) * f.ppf(1 - P_VALUE, 2, n - 2))


def _test(name, fit, r, samples, constraint, detail, t, valid, max_error) -> Test:
    chi2 = _chi2(r, np.asarray(samples), 1e-5)
    test = Test(name, r, chi2, True, detail)
    test.limit = t2_limit(len(samples))
    if chi2 > test.limit:
        try:
            test.shift = implied_shift(fit, constraint, t, valid)
        except (VSynthError, np.linalg.LinAlgError, ValueError):
            test.shift = np.inf
        test.passed = test.shift <= SHIFT_FRACTION * max_error
        size = f"{test.shift:.2f} px" if test.shift < 100 else "more than 100 px"
        test.detail += f"; satisfying it moves x({t:g}) by {size} RMS"
    return test


#: Fewest replicates whose residual can be computed for a test to be made (a replicate whose
#: residual cannot be computed is left out of that test alone).
MIN_TEST_SAMPLES = 4


def _samples(residual, models, used) -> list:
    """``residual(model, seed)`` of each replicate (``used``: their (indices, seed)), those it
    cannot be computed for left out."""
    out = []
    for m, (_, rng_seed) in zip(models, used):
        try:
            out.append(residual(m, rng_seed))
        except (VSynthError, np.linalg.LinAlgError):
            continue
    return out


def run_tests(fit, models, used, cues, checks, x_i, x_j, sigma, t, valid, max_error, resample,
              notes: list | None = None) -> list[Test]:  # fmt: skip
    """The necessary conditions of ``fit`` against their replicate ``models`` (``used``: their
    (indices, seed)); ``checks``: (label, seg_i, seg_j) vanishing points; ``resample(rng,
    segments, sigma)``: how a vanishing point's segments are redrawn for each replicate. A test
    whose residual cannot be computed for the fit itself, or for fewer than
    :data:`MIN_TEST_SAMPLES` replicates, is not made: why goes to ``notes``."""
    notes = [] if notes is None else notes
    T = fit.frame
    T_inv = np.linalg.inv(T)
    r = rotation_residual(fit.A_inf)
    samples = [rotation_residual(m.A_inf) for m in models]
    detail = f"eigenvalue log-moduli of A∞ {r[0]:+.4f}, {r[1]:+.4f} (0 for equal intrinsics)"
    tests = [_test("rotation", fit, r, samples, rotation_residual, detail, t, valid, max_error)]

    def make(name, residual, own, constraint, detail):
        samples = _samples(residual, models, used)
        if len(samples) < MIN_TEST_SAMPLES:
            notes.append(f"{name} not tested: only {len(samples)} of {len(models)} replicates give its residual")
            return
        tests.append(_test(name, fit, own, samples, constraint, detail, t, valid, max_error))

    for k, (label, seg_i, seg_j) in enumerate(checks):
        name = f"vanishing point {label}"
        try:
            v_i, v_j = T @ vanishing_point_from_segments(seg_i), T @ vanishing_point_from_segments(seg_j)
            basis = tangent_basis(v_j)
            r = _tangent(T @ fit.A_inf @ T_inv @ v_i, v_j, basis)
        except VSynthError as exc:
            notes.append(f"{name} not tested: {exc}")
            continue

        def residual(m, rng_seed, k=k, seg_i=seg_i, seg_j=seg_j, basis=basis):
            rng = np.random.default_rng([rng_seed, 7, k])
            si, sj = resample(rng, seg_i, sigma), resample(rng, seg_j, sigma)
            return vanishing_residual(m.A_inf, si, sj, T, basis)

        angle = np.degrees(np.arcsin(min(1.0, float(np.linalg.norm(r)))))
        constraint = lambda A, v_i=v_i, v_j=v_j, basis=basis: _tangent(A @ v_i, v_j, basis)  # noqa: E731
        make(name, residual, r, constraint, f"A∞ maps it {angle:.2f}° from its match in image j")
    labels, parallel = cues.get("plane"), cues.get("parallel")
    if fit.method in ("pln", "plnvp") and labels is not None and parallel is not None:
        from .homography import homography_from_fundamental

        pairs = np.atleast_2d(np.asarray(parallel))[: (None if fit.method == "pln" else 1)]
        e_n = T @ fit.e_ji
        for a, b in pairs:
            name = f"parallel {int(a)}-{int(b)}"
            on = [fit.plane_inliers.get(int(k), np.asarray(labels) == k) for k in (a, b)]
            try:
                H = [T @ homography_from_fundamental(fit.F, fit.e_ji, x_i[o], x_j[o]) @ T_inv for o in on]
                basis = tangent_basis(vanishing_line(T @ fit.A_inf @ T_inv, H[0], e_n))
                r = parallel_residual(fit.A_inf, fit.F, fit.e_ji, x_i, x_j, *on, T, basis)
            except (VSynthError, np.linalg.LinAlgError) as exc:
                notes.append(f"{name} not tested: {exc}")
                continue

            def residual(m, _seed, on=on, basis=basis):
                return parallel_residual(m.A_inf, m.F, m.e_ji, x_i, x_j, *on, T, basis)

            angle = np.degrees(np.arcsin(min(1.0, float(np.linalg.norm(r)))))
            constraint = lambda A, H=H, b=basis: _tangent(vanishing_line(A, H[1], e_n), vanishing_line(A, H[0], e_n), b)  # noqa: E731
            make(name, residual, r, constraint, f"their vanishing lines under A∞ {angle:.2f}° apart")
    return tests


__all__ = ["MIN_TEST_SAMPLES", "P_VALUE", "SHIFT_FRACTION", "Test", "implied_shift", "parallel_residual", "rotation_residual",
           "run_tests", "t2_limit", "tangent_basis", "transfer_with", "vanishing_residual"]  # fmt: skip
