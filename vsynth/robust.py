"""Robust estimation against gross outliers: MSAC with local optimisation.

Hypotheses are drawn in batches from a seeded generator and scored with MSAC's truncated
quadratic loss, ``Σ min(r², T²)``; each new best is locally optimised (refitted on its
inliers, a few rounds); the number of iterations adapts to the inlier ratio,
``log(1 − confidence) / log(1 − wˢ)``. Without a given threshold the noise scale is
estimated from the data: a first run with a generous threshold, then
``σ̂ = 1.4826 · median |r|`` over its inliers and ``T = 3 σ̂`` (clamped), then the final run.

Estimators:

* :func:`fundamental_matrix_msac` — normalised 8-point hypotheses, Sampson distance;
* :func:`homography_msac` — homographies compatible with F, ``[e_ji]× F + e_ji vᵀ``, from
  3-point hypotheses, transfer distance in image j.

Public (validate, then call the worker) → worker (trusts its inputs; the pipeline calls
these): :func:`fundamental_matrix_msac` → :func:`msac_fundamental`,
:func:`homography_msac` → :func:`msac_homography`. Their refits call the estimators'
workers, so a robust fit validates its inputs once, not once per refit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ._checks import check_correspondences, check_generator, check_matrix, check_positive
from .conventions import homogeneous, normalizing_similarity, skew
from .errors import DegenerateConfiguration, InvalidInput
from .fundamental import eight_point
from .homography import compatible_homography
from .twins import relative_affine_structure

_BATCH = 64


@dataclass(frozen=True)
class RobustFit:
    """Result of a robust fit: the model, its inlier mask and what the search did."""

    model: np.ndarray
    inliers: np.ndarray  # (N,) bool
    threshold: float  # inlier threshold used, in the units of the residuals
    sigma: float  # estimated noise scale of the inliers' residuals
    iterations: int  # hypotheses drawn


def _cost(r: np.ndarray, threshold: float) -> np.ndarray:
    """MSAC's truncated quadratic loss; a non-finite residual scores as an outlier."""
    return np.where(np.isfinite(r), np.minimum(r**2, threshold**2), threshold**2)


def _required_iterations(good: float, confidence: float) -> float:
    """Hypotheses to draw for ``confidence`` of one all-inlier sample, each one with
    probability ``good``."""
    if good <= 0:
        return np.inf
    if good >= 1:
        return 0
    return np.log(1 - confidence) / np.log(1 - good)


def msac(
    n: int,
    sample_size: int,
    hypotheses: Callable[[np.ndarray], np.ndarray],
    residuals: Callable[[np.ndarray], np.ndarray],
    refit: Callable[[np.ndarray, np.ndarray], np.ndarray],
    threshold: float,
    rng: np.random.Generator,
    *,
    confidence: float = 0.999,
    max_iterations: int = 5000,
    min_iterations: int = 2 * _BATCH,
    success: Callable[[float], float] | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Generic MSAC with local optimisation.

    n : number of data; sample_size (< n or == n) : indices per hypothesis.
    hypotheses : (B, sample_size) index array → (B, …) models (NaN where degenerate).
    residuals : (B, …) models → (B, n) absolute residuals.
    refit : ((n,) bool inlier mask, the model it refines) → one model (…), by least squares
        on the inliers.
    success : inlier ratio w → probability that one hypothesis is all-inlier, which sets the
        adaptive number of iterations; default ``w ** sample_size``.

    Returns (model, inliers, iterations).
    """
    success = success or (lambda w: w**sample_size)
    kth = sample_size if sample_size < n else n - 1  # the sample_size smallest keys either way
    best_score, best_model, drawn = np.inf, None, 0
    needed = float(min_iterations)
    while drawn < min(max(needed, min_iterations), max_iterations):
        samples = np.argpartition(rng.random((_BATCH, n)), kth, axis=1)[:, :sample_size]
        models = hypotheses(samples)
        drawn += _BATCH
        r = residuals(models)  # (B,n)
        scores = _cost(r, threshold).sum(axis=1)
        k = int(np.argmin(scores))
        if scores[k] >= best_score:
            continue
        model, score = models[k], scores[k]
        for _ in range(4):  # local optimisation: refit on the inliers while it helps
            inliers = residuals(model[None])[0] < threshold
            if inliers.sum() <= sample_size:
                break
            try:
                candidate = refit(inliers, model)
            except (DegenerateConfiguration, np.linalg.LinAlgError):
                break
            r_c = residuals(candidate[None])[0]
            s_c = _cost(r_c, threshold).sum()
            if s_c >= score:
                break
            model, score = candidate, s_c
        best_score, best_model = score, model
        ratio = float(np.mean(residuals(best_model[None])[0] < threshold))
        needed = _required_iterations(success(ratio), confidence)
    if best_model is None:
        raise DegenerateConfiguration("robust fit: every sample was degenerate")
    inliers = residuals(best_model[None])[0] < threshold
    return best_model, inliers, drawn


#: σ of Gaussian noise from the median absolute value of a 1-D residual (the MAD's factor,
#: 1/0.6745): σ̂ = MAD_SIGMA · median |r|.
MAD_SIGMA = 1.4826

# Gaussian noise of per-coordinate σ gives residual norms whose median is σ·m and whose
# 99.7 % quantile is σ·q: (m, q) for a 1-D residual (half-normal) and a 2-D one (Rayleigh).
_RESIDUAL_LAW = {1: (0.6745, 3.0), 2: (1.1774, 3.41)}


def _robust(n, sample_size, hypotheses, residuals, refit, threshold, rng, min_inliers, what, dof, initial) -> RobustFit:
    """MSAC at a given threshold, or with the threshold estimated from the data."""
    median_factor, quantile = _RESIDUAL_LAW[dof]
    if threshold is None:
        _, inliers, _ = msac(n, sample_size, hypotheses, residuals, refit, initial, rng)
        _require_inliers(inliers, min_inliers, what)  # a refit on too few would not be a fit
        r = residuals(refit(inliers, None)[None])[0][inliers]
        threshold = float(np.clip(quantile * np.median(r) / median_factor, 1e-3 * initial, initial))
    model, inliers, drawn = msac(n, sample_size, hypotheses, residuals, refit, threshold, rng)
    _require_inliers(inliers, min_inliers, what)
    model = refit(inliers, model)
    r = residuals(model[None])[0]
    inliers = r < threshold
    _require_inliers(inliers, min_inliers, what)  # the refit may leave fewer within the threshold
    return RobustFit(model, inliers, threshold, float(np.median(r[inliers])) / median_factor, drawn)


def _require_inliers(inliers: np.ndarray, min_inliers: int, what: str) -> None:
    if inliers.sum() < min_inliers:
        raise DegenerateConfiguration(
            f"{what}: only {int(inliers.sum())} inliers within the threshold, at least {min_inliers} are needed"
        )


def sampson_distances(F: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """First-order geometric distance of correspondences to ``x_jᵀ F x_i = 0``.

    F : (B, 3, 3); p, q : (N, 3) homogeneous points of views i and j → (B, N).
    """
    Fp = p @ F.transpose(0, 2, 1)  # (B,N,3)
    Ftq = q @ F  # (B,N,3)  Fᵀq
    c = (Fp * q).sum(axis=-1)
    return np.abs(c) / np.sqrt(Fp[..., 0] ** 2 + Fp[..., 1] ** 2 + Ftq[..., 0] ** 2 + Ftq[..., 1] ** 2)


def _eight_point_batch(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rank-2 F for each batch of conditioned correspondences: (B, m, 3) ×2 → (B, 3, 3)."""
    design = (q[..., :, None] * p[..., None, :]).reshape(p.shape[0], p.shape[1], 9)
    if design.shape[1] < 9:
        design = np.concatenate([design, np.zeros((design.shape[0], 9 - design.shape[1], 9))], axis=1)
    _, _, vt = np.linalg.svd(design)
    F = vt[:, -1].reshape(-1, 3, 3)
    U, S, Vt = np.linalg.svd(F)
    S[:, 2] = 0
    return U @ (S[:, :, None] * Vt)


def fundamental_matrix_msac(
    x_i, x_j, rng: np.random.Generator, *, threshold: float | None = None, initial_threshold: float = 30.0
) -> RobustFit:
    """F robust to gross outliers: MSAC over 8-point hypotheses, Sampson distance, LO.

    Parameters
    ----------
    x_i, x_j : (N, 2) correspondences, N >= 8.
    rng : seeded generator (the result is reproducible given it).
    threshold : inlier threshold on the Sampson distance, in the units of the points;
        default: estimated from the data (``3 σ̂`` after a first run at ``initial_threshold``).

    Returns
    -------
    RobustFit with ``model`` the (3, 3) F (unit norm) refitted on the inliers.
    """
    x_i, x_j = check_correspondences(x_i, x_j, min_n=8)
    return msac_fundamental(x_i, x_j, check_generator(rng), threshold=_threshold(threshold),
                            initial_threshold=check_positive(initial_threshold, "initial_threshold"))  # fmt: skip


def _threshold(threshold):
    return None if threshold is None else check_positive(threshold, "threshold")


def msac_fundamental(x_i, x_j, rng, *, threshold=None, initial_threshold: float = 30.0) -> RobustFit:
    """Worker of :func:`fundamental_matrix_msac`: x_i, x_j (N, 2) float64, N >= 8."""
    p, q = homogeneous(x_i), homogeneous(x_j)
    T_i, T_j = normalizing_similarity(x_i), normalizing_similarity(x_j)
    pn, qn = p @ T_i.T, q @ T_j.T

    def hypotheses(samples):
        F = _eight_point_batch(pn[samples], qn[samples])
        F = T_j.T @ F @ T_i
        return F / np.linalg.norm(F, axis=(1, 2), keepdims=True)

    def refit(inliers, model=None):
        return eight_point(x_i[inliers], x_j[inliers])

    residuals = lambda F: sampson_distances(F, p, q)  # noqa: E731
    return _robust(len(x_i), 8, hypotheses, residuals, refit, threshold, rng, 8, "F", 1, initial_threshold)


def homography_msac(
    F,
    e_ji,
    x_i,
    x_j,
    rng: np.random.Generator,
    *,
    threshold: float | None = None,
    initial_threshold: float = 30.0,
    dof: int = 2,
) -> RobustFit:
    """The plane homography compatible with F, robust to gross outliers (3-point MSAC).

    ``A = [e_ji]× F + e_ji vᵀ``: three correspondences fix v (``x_iᵀ v = μ₀``, HZ Result
    13.6); residual: transfer distance ``‖x_j − A x_i‖`` in image j. ``dof``: 2 for raw
    correspondences, 1 for corrected ones (their residual runs along the epipolar line),
    which sets how the threshold follows from the estimated noise.

    Returns
    -------
    RobustFit with ``model`` the (3, 3) homography refitted on the inliers.
    """
    F = check_matrix(F, "F", (3, 3))
    e = check_matrix(e_ji, "e_ji", (3,))
    x_i, x_j = check_correspondences(x_i, x_j, min_n=4)
    if dof not in _RESIDUAL_LAW:
        raise InvalidInput(f"dof: expected 1 (corrected correspondences) or 2, got {dof!r}")
    return msac_homography(F, e, x_i, x_j, check_generator(rng), threshold=_threshold(threshold),
                           initial_threshold=check_positive(initial_threshold, "initial_threshold"), dof=dof)  # fmt: skip


def msac_homography(F, e, x_i, x_j, rng, *, threshold=None, initial_threshold: float = 30.0, dof: int = 2) -> RobustFit:
    """Worker of :func:`homography_msac`: F (3, 3), e (3,), x_i, x_j (N, 2) float64, N >= 4."""
    A0 = skew(e) @ F
    with np.errstate(divide="ignore", invalid="ignore"):
        mu0 = relative_affine_structure(A0, e, x_i, x_j)  # (N,) on the plane: vᵀ x_i = μ₀
    p = homogeneous(x_i)

    def hypotheses(samples):
        P = p[samples]  # (B,3,3)
        ok = np.abs(np.linalg.det(P)) > 1e-12 * np.abs(P).max(axis=(1, 2)) ** 3
        v = np.full((len(samples), 3), np.nan)
        v[ok] = np.linalg.solve(P[ok], mu0[samples][ok][..., None])[..., 0]
        return A0[None] + e[None, :, None] * v[:, None, :]

    def residuals(A):
        y = p @ A.transpose(0, 2, 1)  # (B,N,3)
        return np.linalg.norm(y[..., :2] / y[..., 2:] - x_j, axis=-1)

    def refit(inliers, model=None):
        return compatible_homography(F, e, x_i[inliers], x_j[inliers])

    return _robust(
        len(x_i), 3, hypotheses, residuals, refit, threshold, rng, 4, "plane homography", dof, initial_threshold
    )
