"""The assessment of a fit: geometric tests and the predicted error (vsynth.confidence)."""

import numpy as np
import pytest

from vsynth import DegenerateConfiguration, InvalidInput, ViewSynthesis
from vsynth.confidence import (
    UnreliableFit,
    assess,
    implied_shift,
    rotation_residual,
    structure_inliers,
    t2_limit,
)
from vsynth.resampling import spatial_blocks


def _fit(obs, method, parallel, **extra):
    cues = dict(plane=obs.plane, parallel=parallel, vp_segments_i=obs.segments_i, vp_segments_j=obs.segments_j,
                refine=True, seed=0, **extra)  # fmt: skip
    return ViewSynthesis.fit(obs.x_i, obs.x_j, method=method, **cues), cues


def test_rotation_residual_is_zero_for_a_conjugate_rotation():
    from scipy.spatial.transform import Rotation

    K = np.array([[800.0, 2.0, 310.0], [0.0, 790.0, 250.0], [0.0, 0.0, 1.0]])
    R = Rotation.from_rotvec([0.1, -0.3, 0.2]).as_matrix()
    assert np.abs(rotation_residual(7.0 * K @ R @ np.linalg.inv(K))).max() < 1e-12
    homology = np.eye(3) + np.outer([1.0, 0.5, 0.2], [0.0, 0.0, 0.3])  # eigenvalues 1, 1, 1.06
    assert np.allclose(rotation_residual(homology), np.log(1.06) * np.array([-1 / 3, 2 / 3]))
    assert 13.8 < t2_limit(1000) < 14.0 and 20.0 < t2_limit(24) < 20.2  # Hotelling → χ²(2)


def test_right_angle_planes_labelled_parallel_are_refused(paper):
    """The issue's case: the paper cube with parallel=[[0, 2], [1, 3]] (faces at right angles)
    is accepted by the fit and lands 42 px off at t = 0.5 (RMSE over all 411 points at σ = 1;
    the 80 px of the issue was its worst points). A∞ is then a plane homography of the cube's
    diagonal plane: eigenvalue log-moduli −0.53, +0.91, where a rotation has 0, 0."""
    obs = paper.observe(1.0, np.random.default_rng(3))
    truth = paper.ground_truth([0.5])[0]
    wrong, cues = _fit(obs, "pln", [[0, 2], [1, 3]])
    error = np.sqrt(np.mean(np.sum((wrong.transfer(0.5, dtype=np.float64)[0] - truth) ** 2, axis=1)))
    assert error > 30  # wrong, and the fit itself does not know
    a = assess(wrong, obs.x_i, obs.x_j, replicates=8, **cues)
    assert not a.accepted and a.reason.startswith("rotation test fails")
    with pytest.raises(UnreliableFit, match="rotation test fails") as info:
        a.raise_if_refused()
    assert isinstance(info.value, DegenerateConfiguration) and info.value.assessment is a
    vp = {t.name: t for t in a.tests}
    assert not vp["vanishing point 0"].passed and not vp["vanishing point 2"].passed  # x and z are mapped wrong
    assert vp["vanishing point 1"].passed  # the vertical direction lies in the diagonal plane
    right, cues = _fit(obs, "pln", [[0, 1], [2, 3]])
    a = assess(right, obs.x_i, obs.x_j, max_error=1.0, replicates=8, **cues)
    assert a.accepted and all(t.passed for t in a.tests), a.summary()


@pytest.mark.parametrize(("method", "parallel", "low", "high"), [("pln", [[0, 1], [2, 3]], 0.5, 2.0),
                                                                  ("plnvp", [[0, 1]], 0.5, 2.5)])  # fmt: skip
def test_predicted_error_is_calibrated(paper, method, parallel, low, high):
    """Predicted model RMSE of x(0.5) against the real one (the fit's model transferring the
    exact correspondences, against Eq. 22), σ = 1 px, five noise realisations. Measured
    (seeds 100-104; 12 replicates): pln 0.537 px real RMS against 0.503 predicted on average
    (ratio 1.07; 1.33 over ten seeds); plnvp 2.08 against 1.22 (1.70; 1.43 over ten seeds —
    its two-segment vanishing points are bootstrapped parametrically, and under-predicted)."""
    exact = paper.observe(0.0)
    truth = paper.ground_truth([0.5])[0]
    real, predicted = [], []
    for seed in range(100, 105):
        obs = paper.observe(1.0, np.random.default_rng(seed))
        fit, cues = _fit(obs, method, parallel)
        a = assess(fit, obs.x_i, obs.x_j, replicates=12, max_error=5.0, **cues)
        x_t = fit.transfer([0.5], exact.x_i, exact.x_j, dtype=np.float64)[0]
        real.append(np.sqrt(np.mean(np.sum((x_t - truth) ** 2, axis=1))))
        predicted.append(a.model_rmse)
        assert a.per_point.shape == (len(obs.x_i),) and np.all(a.per_point >= a.per_point_model)
        assert abs(a.predicted_rmse - np.hypot(a.model_rmse, a.noise_rmse)) < 0.05 * a.predicted_rmse
        assert 0.8 < a.sigma < 1.2  # the noise measured from the epipolar residuals (σ = 1)
    ratio = np.sqrt(np.mean(np.square(real))) / np.mean(predicted)
    assert low < ratio < high, (real, predicted)


def test_an_extended_assessment_is_the_assessment_on_all_its_replicates(paper):
    """``extend`` keeps the replicates drawn and draws only the further ones: replicate b is
    the same draw either way, so 6 extended to 12 is the assessment on 12."""
    obs = paper.observe(1.0, np.random.default_rng(1))
    fit, cues = _fit(obs, "pln", [[0, 2], [1, 3]])
    whole = assess(fit, obs.x_i, obs.x_j, replicates=12, max_error=5.0, resample_seed=3, **cues)
    first = assess(fit, obs.x_i, obs.x_j, replicates=6, max_error=5.0, resample_seed=3, **cues)
    calls = []
    more = assess(fit, obs.x_i, obs.x_j, replicates=12, max_error=5.0, resample_seed=3, extend=first,
                  progress=calls.append, **cues)  # fmt: skip
    assert calls == list(range(7, 13))  # only the six further replicates were fitted
    assert more.replicates == 12 and more.failed == whole.failed and len(more.models) == len(whole.models)
    assert more.model_rmse == pytest.approx(whole.model_rmse, rel=1e-12)
    np.testing.assert_allclose(more.per_point_model, whole.per_point_model, rtol=1e-12)
    assert [k.chi2 for k in more.tests] == pytest.approx([k.chi2 for k in whole.tests], rel=1e-9)


def test_a_fit_is_accepted_only_below_the_upper_bound_of_its_predicted_error(paper):
    """The bound is the one-sided 95 % upper limit of the replicates' mean squared distance,
    its definition recomputed here; a limit between the RMS and its bound refuses, naming it."""
    from vsynth.confidence import BOUND_Z, _transfer, structure_inliers

    obs = paper.observe(1.0, np.random.default_rng(0))
    fit, cues = _fit(obs, "plnvp", [[0, 1]])
    a = assess(fit, obs.x_i, obs.x_j, replicates=12, max_error=50.0, **cues)
    ref, inl = _transfer(fit, obs.x_i, obs.x_j, 0.5), structure_inliers(fit)
    s = np.array([np.mean(np.sum((x - ref)[inl] ** 2, axis=1)) for x in a.drawn[3]])
    assert a.failed == 0 and len(s) == 12 and a.accepted
    assert a.model_rmse == pytest.approx(np.sqrt(s.mean()), rel=1e-9)
    assert a.model_bound == pytest.approx(np.sqrt(s.mean() + BOUND_Z * s.std(ddof=1) / np.sqrt(12)), rel=1e-9)
    assert a.model_bound > a.model_rmse
    limit = 0.5 * (a.model_rmse + a.model_bound)
    b = assess(fit, obs.x_i, obs.x_j, replicates=12, max_error=limit, **cues)
    assert not b.accepted and "upper 95 % bound over 12 replicates" in b.reason and f"> {limit:g} px" in b.reason


def test_assess_refuses_a_large_predicted_error_and_checks_its_arguments(paper):
    obs = paper.observe(1.0, np.random.default_rng(0))
    fit, cues = _fit(obs, "plnvp", [[0, 1]])
    a = assess(fit, obs.x_i, obs.x_j, replicates=6, max_error=0.2, **cues)
    assert not a.accepted and a.reason.startswith("predicted error too large") and "> 0.2 px" in a.reason
    model, total = a.predict(fit, obs.x_i[:20], obs.x_j[:20])
    assert model.shape == total.shape == (20,) and np.all(total >= model)
    with pytest.raises(InvalidInput, match="replicates"):
        assess(fit, obs.x_i, obs.x_j, replicates=2, **cues)
    with pytest.raises(InvalidInput, match="max_error"):
        assess(fit, obs.x_i, obs.x_j, max_error=-1.0, **cues)
    with pytest.raises(InvalidInput, match="bound"):
        assess(fit, obs.x_i, obs.x_j, bound="yes", progress=lambda k: pytest.fail("fitted before the check"), **cues)
    for bad, message in (
        (dict(replicates=4.5), "replicates: expected an integer, got 4.5"),
        (dict(max_error=float("nan")), "max_error: expected a positive number of pixels, got nan"),
        (dict(t="0.5"), "t: expected a finite number"),
        (dict(resample_seed=-1), "resample_seed: expected an integer seed"),
        (dict(x_i=obs.x_i[:-1]), "x_i: expected the 411 correspondences the fit was made with, got 410"),
        (dict(x_j=obs.x_j[:, :1]), r"x_j: expected shape \(N, 2\)"),
        (dict(fit="fit"), "fit: expected a ViewSynthesis, got str"),
    ):
        args = dict(fit=fit, x_i=obs.x_i, x_j=obs.x_j, **cues) | bad
        with pytest.raises(InvalidInput, match=message):
            assess(args.pop("fit"), args.pop("x_i"), args.pop("x_j"), **args)


def test_structure_inliers_fence_wrong_matches_and_blocks_are_compact(paper, rng):
    obs = paper.observe(0.5, np.random.default_rng(1))
    x_j = obs.x_j.copy()
    x_j[0] = obs.x_j[0] + 40 * (obs.x_j[0] - obs.x_i[0]) / np.linalg.norm(obs.x_j[0] - obs.x_i[0])  # far along
    fit = ViewSynthesis.fit(obs.x_i, x_j, method="pln", plane=obs.plane, parallel=[[0, 1], [2, 3]])
    ok = structure_inliers(fit)
    assert ok.sum() >= len(ok) - 3
    blocks = spatial_blocks(obs.x_i, obs.plane)
    for lab in range(4):  # each face of 100 points: 8 compact blocks
        b = blocks[obs.plane == lab]
        assert len(np.unique(b)) == 8
    assert len(np.unique(blocks[obs.plane == -1])) == (obs.plane == -1).sum()


def test_a_point_whose_mu_no_neighbour_shares_is_left_out_and_a_depth_edge_is_kept():
    """Two surfaces side by side (μ 0.1 left, 1.0 right: a depth edge), and one point of the
    left with μ 1.0 — inside the scene's range, so no fence in log μ catches it, but none of
    its neighbours is within a factor 3 of it: a match wrong along its epipolar line."""
    from types import SimpleNamespace

    g = np.stack(np.meshgrid(np.arange(10.0), np.arange(6.0)), -1).reshape(-1, 2) * 10
    mu = np.where(g[:, 0] < 50, 0.1, 1.0)
    wrong = 22  # (20, 20): left surface
    mu[wrong] = 1.0
    fit = SimpleNamespace(mu=mu, inliers=np.ones(len(mu), bool), x_i=g)
    ok = structure_inliers(fit)
    assert not ok[wrong] and ok.sum() == len(ok) - 1  # both sides of the edge kept


def test_a_replicate_far_out_among_the_replicates_counts_as_failed():
    """Replicates 0.1-0.3 px from the fit and one 6 px: that one has broken down (more than
    BREAKDOWN_FACTOR medians out); it goes to the failures, not into the spread."""
    from vsynth.confidence import BREAKDOWN_FACTOR, _drop_breakdowns, _model_spread

    ref = np.zeros((5, 2))
    shifted = lambda ds: [ref + [d, 0.0] for d in ds]  # noqa: E731 (x(t) of replicates d px off in x)
    failures = []
    kept = _drop_breakdowns(ref, shifted((0.1, 0.2, 0.15, 0.3, 0.25, 6.0, 0.2)), failures, 0.5, np.ones(5, bool))
    assert kept == [0, 1, 2, 3, 4, 6]
    assert len(failures) == 1 and failures[0].startswith("x(0.5) of a replicate 6 px RMS from the fit's")
    spread = _model_spread(ref, shifted((0.1, 0.2, 0.15, 0.3, 0.25, 0.2)), 5)
    assert np.allclose(spread, np.sqrt(np.mean(np.square([0.1, 0.2, 0.15, 0.3, 0.25, 0.2]))))
    within = shifted((0.1, 0.2, BREAKDOWN_FACTOR * 0.2 - 1e-9))  # at the limit: kept
    assert len(_drop_breakdowns(ref, within, [], 0.5, np.ones(5, bool))) == 3


@pytest.mark.parametrize("workers", [1, 2])
def test_assess_counts_a_broken_down_replicate_with_the_failures(paper, monkeypatch, workers):
    """Replicate 1 fitted to a scene 50 px off: it breaks down, in either number of workers."""
    from vsynth import pipeline
    from vsynth.resampling import replicate_seed

    obs = paper.observe(0.5, np.random.default_rng(0))
    fit, cues = _fit(obs, "pln", [[0, 1], [2, 3]])
    real = pipeline.ViewSynthesis.fit

    def fit_or_break(x_i, x_j, **kwargs):
        off = 50.0 if kwargs["seed"] == replicate_seed(cues.get("seed", 0), 1) else 0.0
        return real(x_i, x_j + [off, 0.0], **kwargs)

    monkeypatch.setattr(pipeline.ViewSynthesis, "fit", fit_or_break)
    a = assess(fit, obs.x_i, obs.x_j, replicates=6, max_error=5.0, workers=workers, **cues)
    assert a.failed == 1 and len(a.models) == 5, a.failures
    assert a.failures[0].startswith("x(0.5) of a replicate ") and "more than 8 times the median" in a.failures[0]
    assert a.accepted and a.model_rmse < 1.0


def test_assess_is_the_same_in_any_number_of_workers(paper):
    obs = paper.observe(0.5, np.random.default_rng(3))
    fit, cues = _fit(obs, "pln", [[0, 1], [2, 3]])
    one, two = (assess(fit, obs.x_i, obs.x_j, replicates=8, workers=w, **cues) for w in (1, 2))
    assert one.model_rmse == two.model_rmse and one.failures == two.failures
    assert all(np.array_equal(a.M, b.M) for a, b in zip(one.models, two.models))
    with pytest.raises(InvalidInput, match="workers"):
        assess(fit, obs.x_i, obs.x_j, replicates=8, workers=0, **cues)


def test_implied_shift_is_small_for_a_right_fit(paper):
    obs = paper.observe(0.5, np.random.default_rng(2))
    fit, _ = _fit(obs, "pln", [[0, 1], [2, 3]])
    assert implied_shift(fit, rotation_residual, 0.5, structure_inliers(fit)) < 0.2


def test_a_replicate_whose_residual_fails_leaves_only_that_test(paper, monkeypatch):
    """A vanishing point's residual that cannot be computed for some replicates: the test is
    made on the others (its T² limit that of 7 samples); with fewer than 4 left it is not made,
    and the assessment's notes say so (no silently dropped test)."""
    import vsynth.conditions as conditions
    from vsynth.errors import DegenerateConfiguration as Degenerate

    obs = paper.observe(1.0, np.random.default_rng(0))
    fit, cues = _fit(obs, "plnvp", [[0, 1]])
    real = conditions.vanishing_residual
    for failing, made in ((1, True), (5, False)):
        calls = []

        def flaky(A_inf, seg_i, seg_j, frame, basis=None, failing=failing, calls=calls):
            calls.append(1)
            if len(calls) <= failing:  # the first replicates of vanishing point 0
                raise Degenerate("segments: parallel in the image")
            return real(A_inf, seg_i, seg_j, frame, basis)

        monkeypatch.setattr(conditions, "vanishing_residual", flaky)
        a = assess(fit, obs.x_i, obs.x_j, replicates=8, max_error=5.0, **cues)
        assert a.failed == 0
        tests = {t.name: t for t in a.tests}
        assert "vanishing point 1" in tests and tests["vanishing point 1"].limit == t2_limit(8)
        if made:
            assert tests["vanishing point 0"].limit == t2_limit(7) and a.notes == []
        else:
            assert "vanishing point 0" not in tests
            assert a.notes == ["vanishing point 0 not tested: only 3 of 8 replicates give its residual"]
            assert "vanishing point 0 not tested" in a.summary()


def test_an_undetermined_predicted_error_is_refused(paper):
    """A NaN model RMSE (no inlier of F with a valid μ) is refused, not accepted because
    NaN > max_error is False."""
    obs = paper.observe(1.0, np.random.default_rng(0))
    fit, cues = _fit(obs, "pln", [[0, 1], [2, 3]])
    a = assess(fit, obs.x_i, obs.x_j, replicates=4, max_error=5.0, **cues)
    assert a.accepted
    a.model_rmse = float("nan")
    assert not a.decide().accepted and a.reason.startswith("predicted error undetermined")


def test_the_largest_seed_gives_valid_replicate_seeds(paper):
    """Seeds up to 2⁶⁴ − 1 are accepted; the replicates' fitting seeds stay within range (the
    bootstrap was 'unstable: 8 of 8 resampled data sets give no fit' above ~1.8e16)."""
    from vsynth._checks import MAX_SEED
    from vsynth.resampling import replicate_seed

    assert replicate_seed(0, 0) == 1 and replicate_seed(3, 5) == 3006  # unchanged for small seeds
    assert all(0 <= replicate_seed(MAX_SEED, b) <= MAX_SEED for b in range(24))
    obs = paper.observe(1.0, np.random.default_rng(0))
    fit, cues = _fit(obs, "pln", [[0, 1], [2, 3]])
    cues["seed"] = MAX_SEED
    a = assess(fit, obs.x_i, obs.x_j, replicates=4, max_error=5.0, **cues)
    assert a.failed == 0 and a.accepted, a.summary()
