"""How far to trust a fitted :class:`~vsynth.ViewSynthesis`: necessary conditions of its
geometry, and its predicted error, from the data alone.

:func:`assess` takes a fit and the data it was fitted to (the same keywords as
``ViewSynthesis.fit``) and

1. **resamples** the data (a bootstrap of the whole estimate, :mod:`vsynth.resampling`:
   each plane's correspondences in spatial blocks, the points off the planes one by one, the
   segments of each vanishing point), refits each replicate with the fit's own method, and transfers the fit's
   correspondences with every replicate to t (default 0.5). The spread of x(t) around the
   fit's own is the **model error** of each point; the **noise term** is the spread of x(t)
   under the fitted model when the correspondences themselves are perturbed by the noise
   measured from their epipolar residuals (σ̂ = 1.4826 · median Sampson distance). The
   predicted RMSE is their quadrature sum, per point and over the inliers of F whose μ is
   positive and no outlier (:func:`structure_inliers`). A replicate whose x(t) lies far out
   among the replicates' (:data:`BREAKDOWN_FACTOR`) has broken down and counts as failed.
2. **tests** (:mod:`vsynth.conditions`) residuals that vanish for the true geometry, each against its own bootstrap
   covariance C (Hotelling's ``T² = rᵀ C⁻¹ r``, refused above its p = 10⁻³ quantile,
   :func:`t2_limit`, when satisfying it would move x(t) by more than
   ``SHIFT_FRACTION · max_error``):

   * *rotation*: with equal intrinsics ``A∞ = K R K⁻¹``; at det 1 its eigenvalues are
     1, e^{±iθ}, so the logarithms of their moduli (smallest, largest) are 0;
   * *vanishing point k*: ``v_j ≅ A∞ v_i`` (tangent coordinates of A∞ v_i about v_j, on
     the unit sphere of the normalised frame);
   * *parallel pair (a, b)*: planes a and b have one vanishing line under A∞ (that of b in
     tangent coordinates about that of a) — the homology ``A(b)⁻¹ A(a)`` of two planes is
     always planar; what parallelism adds is that its axis is the line A∞ says is at
     infinity.

   A replicate whose residual cannot be computed is left out of that test alone; a test
   with fewer than :data:`~vsynth.conditions.MIN_TEST_SAMPLES` replicates, or none for the
   fit itself, is not made (``Assessment.notes`` says why). A fit also fails when more than
   :data:`MAX_FAILED_FRACTION` of its replicates cannot be fitted at all or break down (the
   cues hold only by luck).
3. **refuses** (``accepted = False`` with a one-line ``reason``) a fit that fails a test or
   whose predicted model error, or the upper 95 % bound of that estimate over its replicates
   (:data:`BOUND_Z`), exceeds ``max_error``, or cannot be predicted (no inlier with a valid μ:
   a NaN RMSE is refused, never accepted); :meth:`Assessment.raise_if_refused` turns that
   into :class:`UnreliableFit`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import twins
from ._checks import check_flag, check_integer, check_points, check_positive, check_real, check_seed
from .conditions import P_VALUE, SHIFT_FRACTION, Test, implied_shift, rotation_residual, run_tests, t2_limit  # noqa: F401 (re-exported)
from .errors import DegenerateConfiguration, InvalidInput, VSynthError
from .estimates import CORRECTION_ITERATIONS
from .motion import transfer_rows
from .resampling import replicate_arguments, replicate_seed, resample_segments, spatial_blocks
from .robust import MAD_SIGMA, sampson_distances
from .workers import check_workers, ordered_map

#: Default largest predicted model RMSE of x(t) (pixels) over the inliers for a fit to be
#: accepted: a synthesised point uncertain by more than half a pixel is visibly misplaced
#: (ghosting, crawling edges), and it is the margin of the issue's "within 0.5 px of the
#: camera-matrix floor".
MAX_ERROR_PX = 0.5
#: Replicates of the bootstrap.
REPLICATES = 24
#: Largest fraction of replicates that may fail to fit.
MAX_FAILED_FRACTION = 0.2


class UnreliableFit(DegenerateConfiguration):
    """A fit refused by :func:`assess`: a necessary condition of its geometry fails, or its
    predicted error exceeds the limit. ``assessment`` holds the details."""

    def __init__(self, message: str, assessment=None):
        super().__init__(message)
        self.assessment = assessment


@dataclass
class Assessment:
    """What :func:`assess` found. Pixels; per-point arrays (N,) over the fit's correspondences."""

    accepted: bool
    reason: str
    t: float
    predicted_rmse: float  # model and noise, over the inliers of F
    model_rmse: float  # the spread of the replicates alone
    noise_rmse: float  # the correspondences' own noise through the fitted model
    per_point: np.ndarray  # predicted RMSE of each point (model and noise)
    per_point_model: np.ndarray
    sigma: float  # measured noise of the correspondences (σ̂, px per coordinate)
    tests: list = field(default_factory=list)
    replicates: int = 0
    failed: int = 0
    failures: list = field(default_factory=list)  # messages of failed replicates (distinct)
    max_error: float = MAX_ERROR_PX
    models: list = field(default_factory=list, repr=False)  # the replicate fits
    notes: list = field(default_factory=list)  # the tests not made, and why
    # every replicate drawn (models, used, failure messages, x(t) of the models), before the
    # breakdown rule: for assess's extend
    drawn: tuple = field(default=((), (), (), ()), repr=False)
    # upper one-sided confidence bound of model_rmse from the replicates (:data:`BOUND_Z`);
    # None: the verdict on model_rmse alone
    model_bound: float | None = None

    def unstable(self) -> bool:
        """Whether more than :data:`MAX_FAILED_FRACTION` of the replicates failed or broke down."""
        return self.failed > MAX_FAILED_FRACTION * self.replicates

    def failed_tests(self, ignore=()) -> list:
        """The tests that fail, but those named in ``ignore``."""
        return [k for k in self.tests if not k.passed and k.name not in ignore]

    def decide(self, ignore=()) -> Assessment:
        """Set ``accepted`` and ``reason`` from the replicates, the tests (but those named in
        ``ignore``: cues found wrong elsewhere) and the predicted error; returns self."""
        failed = self.failed_tests(ignore)
        self.accepted, self.reason = True, ""
        if self.unstable():
            self.accepted = False
            self.reason = (f"unstable: {self.failed} of {self.replicates} resampled data sets give no fit or one far out "
                           f"({self.failures[0] if self.failures else ''})")  # fmt: skip
        elif failed:
            worst = max(failed, key=lambda k: k.chi2)
            self.accepted = False
            self.reason = f"{worst.name} test fails (T² {worst.chi2:.1f} > {worst.limit:.1f}): {worst.detail}"
        elif np.isnan(self.model_rmse):  # no inlier of F with a valid μ to predict at
            self.accepted = False
            self.reason = (
                f"predicted error undetermined: no correspondence with a valid μ to predict it at t = {self.t:g}"
            )
        elif not self.model_rmse <= self.max_error:
            self.accepted = False
            self.reason = (f"predicted error too large: model RMSE {self.model_rmse:.3f} px at t = {self.t:g} "
                           f"> {self.max_error:g} px")  # fmt: skip
        elif self.model_bound is not None and not self.model_bound <= self.max_error:
            self.accepted = False
            self.reason = (f"predicted error too large: model RMSE {self.model_rmse:.3f} px at t = {self.t:g}, its "
                           f"upper 95 % bound over {self.replicates - self.failed} replicates {self.model_bound:.3f} "
                           f"> {self.max_error:g} px")  # fmt: skip
        return self

    def raise_if_refused(self) -> Assessment:
        if not self.accepted:
            raise UnreliableFit(self.reason, self)
        return self

    def predict(self, fit, x_i, x_j) -> tuple[np.ndarray, np.ndarray]:
        """Predicted model error and predicted RMSE (with the noise term σ̂) at t of other
        correspondences (N, 2) transferred by ``fit`` → two (N,) arrays, pixels."""
        x_i, x_j = np.asarray(x_i, np.float64), np.asarray(x_j, np.float64)
        ref, moved = _transfer(fit, x_i, x_j, self.t), [_transfer(m, x_i, x_j, self.t) for m in self.models]
        model = _model_spread(ref, moved, len(x_i))
        noise = _noise_spread(fit, ref, x_i, x_j, self.sigma, self.t, np.random.default_rng(0))
        return model, np.sqrt(model**2 + noise**2)

    def summary(self) -> str:
        verdict = "accepted" if self.accepted else f"REFUSED: {self.reason}"
        tests = "; ".join(f"{k.name} T² {k.chi2:.1f}{'' if k.passed else ' FAIL'}" for k in self.tests)
        untested = f" ({'; '.join(self.notes)})" if self.notes else ""
        return (f"predicted RMSE at t = {self.t:g}: {self.predicted_rmse:.3f} px (model {self.model_rmse:.3f}, noise "
                f"{self.noise_rmse:.3f}; σ̂ {self.sigma:.3f} px; {self.replicates - self.failed}/{self.replicates} "
                f"replicates); tests: {tests or 'none'}{untested}; {verdict}")  # fmt: skip


def _transfer(fit, x_i, x_j, t) -> np.ndarray:
    """x(t) of ``fit`` for the correspondences ``x_i, x_j`` (N, 2) → (N, 2), by the float64
    NumPy twins on the host, as :meth:`~vsynth.ViewSynthesis.transfer` computes it (a
    replicate's is computed in its worker process, which may not use the device)."""
    if fit.refine:
        x_i, x_j = twins.sampson_correction(fit.F, x_i, x_j, CORRECTION_ITERATIONS)
    mu = twins.relative_affine_structure(fit.A_inf, fit.epipole, x_i, x_j)
    with np.errstate(all="ignore"):  # a non-finite result is refused below
        x_t = twins.transfer_points(transfer_rows(fit.M, np.array([float(t)])), x_i, mu)[0]
    bad = np.flatnonzero(~np.isfinite(x_t).all(axis=1))
    if len(bad):
        raise DegenerateConfiguration(f"x_i[{bad[0]}]: the point maps to infinity in the virtual view at t = {t:g}")
    return x_t


#: A fit is accepted only when its predicted model RMSE lies below ``max_error`` with
#: one-sided 95 % confidence: the RMS over B replicates is itself an estimate, the mean of
#: their mean squared distances s_b from the fit, with a standard error std(s_b)/√B; the bound
#: is sqrt(mean(s_b) + BOUND_Z · std(s_b)/√B). A verdict on the point estimate alone is a coin
#: toss for a fit at the limit (model house 002-004, guided, seed 6: 0.498 px on 85 replicates,
#: its bound 0.541, measured 2.36 px; docs/photos-only.md, "The refusal threshold").
BOUND_Z = 1.645


def _model_bound(ref, moved, valid) -> float:
    """The upper confidence bound (:data:`BOUND_Z`) of the RMS model spread over ``valid``."""
    if len(moved) < 2 or not valid.any():
        return np.inf
    s = np.array([np.mean(np.sum((x[valid] - ref[valid]) ** 2, axis=1)) for x in moved])
    return float(np.sqrt(np.mean(s) + BOUND_Z * np.std(s, ddof=1) / np.sqrt(len(s))))


def _model_spread(ref, moved, n: int) -> np.ndarray:
    """Per point, the RMS distance of the replicates' x(t) (``moved``) from the fit's (``ref``)."""
    if not moved:
        return np.full(n, np.inf)
    return np.sqrt(np.mean([np.sum((x - ref) ** 2, axis=1) for x in moved], axis=0))


#: A replicate whose x(t) lies more than this many times the median replicate's distance
#: from the fit's (RMS over the structure inliers) has broken down, as a failed fit has: a
#: resample that loses the cue the estimate hinges on (corridor 000-006, plnvp on planes 1
#: and 2: 22 of 24 replicates 0.05-0.64 px from the fit, then 2.3 and 11 px). It is counted
#: with the failures, not in the spread: one such replicate would set the RMS spread alone.
#: Of 24 replicates of a Gaussian spread along a single direction (the heaviest-tailed case;
#: 10⁵ simulated bootstraps), the farthest lies more than 8 medians out in 0.25 % of the
#: bootstraps (more than 5 in 7 %); along two directions, more than 6 in none.
BREAKDOWN_FACTOR = 8.0


def _drop_breakdowns(ref, moved, failures, t, valid):
    """The indices of the replicates (``moved``: their x(t)) that have not broken down; the
    others go to ``failures``."""
    if len(moved) < 3 or not valid.any():
        return list(range(len(moved)))
    with np.errstate(all="ignore"):
        dist = np.array([np.sqrt(np.mean(np.sum((x[valid] - ref[valid]) ** 2, axis=1))) for x in moved])
    dist = np.where(np.isfinite(dist), dist, np.inf)
    limit = BREAKDOWN_FACTOR * float(np.median(dist))
    for d in dist[dist > limit]:
        failures.append(f"x({t:g}) of a replicate {d:.3g} px RMS from the fit's, more than {BREAKDOWN_FACTOR:g} times "
                        f"the median replicate's {limit / BREAKDOWN_FACTOR:.3g} px")  # fmt: skip
    return list(np.flatnonzero(dist <= limit))


def _noise_spread(fit, ref, x_i, x_j, sigma, t, rng, draws: int = 8) -> np.ndarray:
    """Per point, the RMS distance from ``ref`` (the fit's x(t) of x_i, x_j) of x(t) when the
    correspondences are perturbed by σ̂ ``draws`` times."""
    d2 = np.mean(
        [
            np.sum((_transfer(fit, x_i + rng.normal(0, sigma, x_i.shape), x_j + rng.normal(0, sigma, x_j.shape), t) - ref) ** 2, axis=1)
            for _ in range(draws)
        ],
        axis=0,
    )  # fmt: skip
    return np.sqrt(d2)


#: Points whose log μ lies beyond this many interquartile ranges from the quartiles are left
#: out of the overall prediction (a match wrong along its epipolar line: μ = 49 where the
#: scene spans 0.43-1.86 on corridor 002-006), as are points with μ <= 0 (behind a camera).
MU_FENCE_IQR = 3.0
#: So are points whose μ differs by more than the factor MU_NEIGHBOUR_RATIO from that of
#: each of their MU_NEIGHBOURS nearest such points in image i: a match wrong along its
#: epipolar line inside the scene's range (corridor 000-006: μ = 15.2 at (328, 206), its four
#: neighbours within 8 px 0.57-0.60, the scene 0.05-1.44), where a true depth edge leaves
#: a point at least one neighbour on its own surface.
MU_NEIGHBOURS, MU_NEIGHBOUR_RATIO = 4, 3.0


def structure_inliers(fit) -> np.ndarray:
    """(N,) bool: inliers of F whose μ is positive and not an outlier in log μ, over the
    scene or against its neighbours."""
    mu = np.asarray(fit.mu, dtype=np.float64)
    ok = fit.inliers & (mu > 0) & np.isfinite(mu)
    if ok.sum() >= 4:
        q1, q3 = np.percentile(np.log(mu[ok]), [25, 75])
        fence = MU_FENCE_IQR * (q3 - q1)
        with np.errstate(divide="ignore", invalid="ignore"):
            ok &= (np.log(mu) >= q1 - fence) & (np.log(mu) <= q3 + fence)
    idx = np.flatnonzero(ok)
    if len(idx) > MU_NEIGHBOURS:
        from scipy.spatial import cKDTree

        x = np.asarray(fit.x_i, dtype=np.float64)[idx]
        _, near = cKDTree(x).query(x, k=MU_NEIGHBOURS + 1)  # the first is the point itself
        log_mu = np.log(mu[idx])
        jump = np.abs(log_mu[near[:, 1:]] - log_mu[:, None]).min(axis=1)
        ok[idx[jump > np.log(MU_NEIGHBOUR_RATIO)]] = False
    return ok


def measured_sigma(fit, x_i, x_j) -> float:
    """σ̂ per coordinate (pixels) of the correspondences, from their Sampson distances to the
    fit's F over its inliers."""
    p = np.column_stack([x_i, np.ones(len(x_i))])[fit.inliers]
    q = np.column_stack([x_j, np.ones(len(x_j))])[fit.inliers]
    d = sampson_distances(fit.F[None], p, q)[0]
    return float(MAD_SIGMA * np.median(d))


def assess(fit, x_i, x_j, *, t: float = 0.5, max_error: float = MAX_ERROR_PX, replicates: int = REPLICATES,
           resample_seed: int = 0, check_vanishing=(), vanishing_labels=None, progress=None, extend=None,
           workers: int | None = None, bound: bool = True, **cues) -> Assessment:  # fmt: skip
    """Test and bootstrap a fitted ViewSynthesis (see the module docstring).

    Parameters
    ----------
    fit : the :class:`~vsynth.ViewSynthesis`, fitted to ``x_i, x_j`` and ``cues``.
    x_i, x_j : (N, 2) the correspondences given to ``fit`` (pixels, uncorrected).
    cues : the other keywords given to ``ViewSynthesis.fit`` (``plane``, ``parallel``,
        ``vp_segments_i``…, ``refine``, ``threshold``, ``seed``…).
    t : where the error is predicted. max_error : largest predicted model RMSE (pixels).
    replicates : bootstrap size (>= 4). resample_seed : of the resampling.

    Raises InvalidInput naming the argument (checked before any work); the other cues are
    checked by the replicates' own fits.
    check_vanishing : further ``(seg_i (L, 2, 2), seg_j)`` or ``(label, seg_i, seg_j)``
        vanishing points to test A∞ against (those of ``vp_segments_i/j`` are tested too).
    vanishing_labels : names of the ``vp_segments`` vanishing points in the tests (default
        0, 1, …; further checks continue the count unless labelled).
    progress : optional callable ``progress(k)`` after each replicate (a progress bar).
    extend : an Assessment of this fit by this call with fewer replicates (same seed, t and
        cues): its replicates are kept and only the further ones drawn (replicate b is the
        same draw in either).
    workers : processes the replicates are fitted in (default: every available core; the
        result is the same for any number, :mod:`vsynth.workers`).
    bound : the verdict on the upper 95 % bound of the predicted model error too (default);
        False: on the estimate alone (a screen, whose few replicates bound it loosely).
    """
    from .pipeline import ViewSynthesis

    if not isinstance(fit, ViewSynthesis):
        raise InvalidInput(f"fit: expected a ViewSynthesis, got {type(fit).__name__}")
    replicates = check_integer(replicates, "replicates", low=4)
    if extend is not None:
        replicates = max(replicates, extend.replicates)
    max_error, t = check_positive(max_error, "max_error", "pixels"), check_real(t, "t")
    resample_seed = check_seed(resample_seed, "resample_seed")
    workers, bound = check_workers(workers), check_flag(bound, "bound")
    n = len(fit.x_i)
    x_i, x_j = check_points(x_i, "x_i"), check_points(x_j, "x_j")
    for name, x in (("x_i", x_i), ("x_j", x_j)):
        if len(x) != n:
            raise InvalidInput(f"{name}: expected the {n} correspondences the fit was made with, got {len(x)}")
    cues = {k: v for k, v in cues.items() if v is not None}
    fit_cues = {k: v for k, v in cues.items() if k not in ("method", "motion")}
    sigma = measured_sigma(fit, x_i, x_j)
    labels = cues.get("plane")
    blocks = spatial_blocks(x_i, np.asarray(labels), resample_seed) if labels is not None else None
    models, used, failures, moved = ([], [], [], []) if extend is None else (list(k) for k in extend.drawn)

    def replicate(b: int):  # → (idx, model, its x(t)) or (idx, the reason it gave no fit, None)
        rng = np.random.default_rng([resample_seed, b])
        idx, args = replicate_arguments(rng, n, fit_cues, sigma, blocks)
        args["seed"] = replicate_seed(args.get("seed", 0), b)
        try:
            model = ViewSynthesis.fit(x_i[idx], x_j[idx], method=fit.method, motion=fit.motion, **args)
            return idx, model, _transfer(model, x_i, x_j, t)
        except VSynthError as exc:
            return idx, str(exc), None
        except np.linalg.LinAlgError as exc:  # a resample whose SVD does not converge
            return idx, f"{type(exc).__name__} in the pipeline: {exc}", None

    first = 0 if extend is None else extend.replicates
    for b, (idx, out, x_t) in enumerate(ordered_map(replicate, range(first, int(replicates)), workers), first):
        if x_t is None:
            failures.append(out)
        else:
            models.append(out)
            used.append((idx, b))
            moved.append(x_t)
        if progress is not None:
            progress(b + 1)
    inl = structure_inliers(fit)
    drawn = (tuple(models), tuple(used), tuple(failures), tuple(moved))
    ref = _transfer(fit, x_i, x_j, t)
    keep = _drop_breakdowns(ref, moved, failures, t, inl)
    models, used = [models[k] for k in keep], [used[k] for k in keep]
    model = _model_spread(ref, [moved[k] for k in keep], n)
    upper = _model_bound(ref, [moved[k] for k in keep], inl) if bound else None
    noise = _noise_spread(fit, ref, x_i, x_j, sigma, t, np.random.default_rng([resample_seed, 99]))
    total = np.sqrt(model**2 + noise**2)
    rms = lambda a: float(np.sqrt(np.mean(a[inl] ** 2)))  # noqa: E731
    fitted = list(zip(cues["vp_segments_i"], cues["vp_segments_j"])) if cues.get("vp_segments_i") is not None else []
    labels = list(range(len(fitted))) if vanishing_labels is None else list(vanishing_labels)
    if len(labels) != len(fitted):
        raise InvalidInput(
            f"vanishing_labels: expected {len(fitted)} labels, one per vanishing point, got {len(labels)}"
        )
    checks = [(lab, np.asarray(a), np.asarray(b)) for lab, (a, b) in zip(labels, fitted)]
    for k, c in enumerate(check_vanishing):
        checks.append(tuple(c) if len(c) == 3 else (len(fitted) + k, *c))
    notes: list = []
    tests = (
        run_tests(fit, models, used, cues, checks, x_i, x_j, sigma, t, inl, max_error, resample_segments, notes)
        if len(models) >= 4
        else []
    )
    out = Assessment(True, "", float(t), rms(total), rms(model), rms(noise), total, model, sigma, tests,
                     int(replicates), len(failures), sorted(set(failures)), float(max_error), models, notes,
                     drawn, upper)  # fmt: skip
    return out.decide()


__all__ = ["BOUND_Z", "Assessment", "MAX_ERROR_PX", "Test", "UnreliableFit", "assess", "measured_sigma",
           "rotation_residual"]  # fmt: skip
