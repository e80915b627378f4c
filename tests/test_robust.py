"""Robust and refined estimators: exact on noise-free data, accurate on noisy data, and
unmoved by gross outliers."""

import numpy as np
import pytest
from conftest import SCENES, TIMES, TRANSFER_TOL, true_fundamental

from vsynth import ViewSynthesis
from vsynth.conventions import apply_homography
from vsynth.fundamental import epipoles_from_fundamental, fundamental_matrix_from_correspondences
from vsynth.infinite import infinite_homography_from_cameras
from vsynth.refine import refine_fundamental
from vsynth.robust import fundamental_matrix_msac, homography_msac, sampson_distances
from vsynth.synthetic import with_outliers


def angle_to(F, F_true):
    a, b = F.ravel() / np.linalg.norm(F), F_true.ravel() / np.linalg.norm(F_true)
    return np.arccos(min(1.0, abs(a @ b)))


def corrupt(obs, rng, fraction=0.2):
    return with_outliers(obs, fraction, rng)


def test_msac_is_exact_without_noise(paper, rng):
    obs = paper.observe(0.0)
    fit = fundamental_matrix_msac(obs.x_i, obs.x_j, rng)
    assert fit.inliers.all() and angle_to(fit.model, true_fundamental(paper)) < 1e-9
    _, e = epipoles_from_fundamental(fit.model)
    on = obs.plane == 1
    h = homography_msac(fit.model, e, obs.x_i[on], obs.x_j[on], rng)
    assert h.inliers.all() and np.abs(apply_homography(h.model, obs.x_i[on]) - obs.x_j[on]).max() < 1e-7


def test_msac_finds_the_outliers(paper, rng):
    obs = paper.observe(1.0, rng)
    bad = with_outliers(obs, 0.3, rng)
    outlier = np.any(bad.x_j != obs.x_j, axis=1)
    fit = fundamental_matrix_msac(bad.x_i, bad.x_j, rng)
    # every inlier kept; an outlier can only slip through within the threshold of its line
    assert fit.inliers[~outlier].mean() > 0.98
    missed = fit.inliers & outlier
    assert (
        sampson_distances(fit.model[None], *(np.c_[x, np.ones(len(x))] for x in (bad.x_i, bad.x_j)))[0][missed]
        < fit.threshold
    ).all()
    assert missed.sum() <= 0.1 * outlier.sum()
    # and F is about as good as from the uncontaminated data (70 % of it): measured by how far
    # the true, noise-free correspondences lie from its epipolar geometry
    exact = paper.observe(0.0)
    p, q = (np.c_[x, np.ones(len(x))] for x in (exact.x_i, exact.x_j))
    clean = fundamental_matrix_from_correspondences(obs.x_i, obs.x_j)
    rms = lambda F: np.sqrt(np.mean(sampson_distances(F[None], p, q) ** 2))  # noqa: E731
    assert rms(fit.model) < 2 * rms(clean), (rms(fit.model), rms(clean))
    e = epipoles_from_fundamental(fit.model)[1]
    on = bad.plane == 0
    h = homography_msac(fit.model, e, bad.x_i[on], bad.x_j[on], rng)
    assert (h.inliers == ~outlier[on]).mean() > 0.95


def test_threshold_is_estimated_from_the_noise(paper, rng):
    for sigma in (0.5, 2.0):
        obs = paper.observe(sigma, rng)
        fit = fundamental_matrix_msac(obs.x_i, obs.x_j, rng)
        # Sampson distance of the true F has the noise's σ; 3σ̂ with a 411-point median: ±15 %
        assert abs(fit.sigma / sigma - 1) < 0.15 and abs(fit.threshold / (3 * sigma) - 1) < 0.2


def test_ml_fundamental_improves_the_eight_point_algorithm(paper, rng):
    exact = paper.observe(0.0)
    p0, q0 = (np.c_[x, np.ones(len(x))] for x in (exact.x_i, exact.x_j))
    rms = lambda F: np.sqrt(np.mean(sampson_distances(F[None], p0, q0) ** 2))  # noqa: E731  distance of the truth
    eight, ml = [], []
    for _ in range(30):
        obs = paper.observe(1.0, rng)
        F8 = fundamental_matrix_from_correspondences(obs.x_i, obs.x_j)
        F = refine_fundamental(F8, obs.x_i, obs.x_j)
        assert np.linalg.matrix_rank(F, tol=1e-10) == 2
        p, q = (np.c_[x, np.ones(len(x))] for x in (obs.x_i, obs.x_j))
        # it lowers the Sampson cost it starts from (up to the solver's tolerance)
        cost_ml, cost_8 = ((sampson_distances(G[None], p, q) ** 2).sum() for G in (F, F8))
        assert cost_ml <= cost_8 * (1 + 1e-9)
        eight.append(rms(F8))
        ml.append(rms(F))
    assert np.mean(ml) < np.mean(eight)  # measured: 5 % closer to the truth at σ = 1 px (40 trials)


@pytest.mark.parametrize("name,scene", SCENES[:4])
@pytest.mark.parametrize("method", ["vp3", "plnvp", "pln"])
def test_refined_pipeline_is_exact_without_noise(name, scene, method):
    obs = scene.observe(0.0)
    vs = ViewSynthesis.fit(obs.x_i, obs.x_j, method=method, refine=True, **obs.fit_arguments())
    assert (
        np.abs(vs.A_inf - infinite_homography_from_cameras(scene.P_i, scene.P_j)).max() < 1e-8 * np.abs(vs.A_inf).max()
    )
    for dtype in (np.float64, np.float32):
        error = np.abs(vs.transfer(TIMES, dtype=dtype) - scene.ground_truth(TIMES)).max()
        assert error < TRANSFER_TOL[dtype]


def test_refined_pipeline_under_noise_and_outliers(paper, rng):
    """σ = 1 px: the refined A∞ is closer to the truth than the algebraic one for plnvp (the
    vanishing point from two edges dominates its error), and 20 % gross outliers change the
    refined transfer by less than the noise does."""
    obj, t = paper.object_index, [0.5, 1.0]
    truth = paper.ground_truth(t, paper.points[obj])
    errors = {k: [] for k in ("algebraic", "refined", "outliers")}
    for trial in range(30):
        obs = paper.observe(1.0, rng)
        for key, o, refine in (
            ("algebraic", obs, False),
            ("refined", obs, True),
            ("outliers", corrupt(obs, rng), True),
        ):
            vs = ViewSynthesis.fit(o.x_i, o.x_j, method="plnvp", refine=refine, seed=trial, **o.fit_arguments())
            x = vs.transfer(t, dtype=np.float64)[:, obj]
            errors[key].append(((x - truth) ** 2).sum(-1).mean(-1))
    rmse = {k: np.sqrt(np.mean(v, axis=0)) for k, v in errors.items()}
    assert rmse["refined"][0] < 0.8 * rmse["algebraic"][0]  # t = 0.5: measured −38 % at 1000 trials
    assert rmse["refined"][1] < rmse["algebraic"][1]  # t = 1: measured −19 %
    assert np.all(rmse["outliers"] < 1.15 * rmse["refined"]), rmse


def test_refine_reports_inliers_and_any_reference_only_fixes_a_gauge(paper, rng):
    """Corrected onto F, even a gross outlier serves as reference: it fixes the scale of e
    and μ (a gauge), not the views — x(t) agrees with the one from a genuine reference."""
    obs = corrupt(paper.observe(0.5, rng), rng, 0.25)
    vs = ViewSynthesis.fit(obs.x_i, obs.x_j, method="pln", refine=True, **obs.fit_arguments())
    assert vs.inliers.sum() < len(obs.x_i) and set(vs.plane_inliers) == {0, 1, 2, 3}
    bad = int(np.flatnonzero(~vs.inliers)[0])
    args = obs.fit_arguments()
    args["reference"] = bad
    args["plane"] = np.where(np.arange(len(obs.x_i)) == bad, -1, obs.plane)
    other = ViewSynthesis.fit(obs.x_i, obs.x_j, method="pln", refine=True, **args)
    assert abs(other.beta - vs.beta) > 1e-3  # a different gauge…
    obj = paper.object_index
    x, y = (v.transfer([0.3, 0.8], dtype=np.float64)[:, obj] for v in (vs, other))
    assert np.abs(x - y).max() < 1e-3  # …the same views (measured 5e-8 px; one plane point fewer)


def _with_mid_planes(scene):
    """The scene plus two planes parallel to the faces: x = 0 (label 4, between planes 0
    and 1) and z = 0 (label 5, between 2 and 3) — midpoints of matching grid points."""
    import dataclasses

    face = {k: scene.points[scene.plane == k] for k in range(4)}
    mids = [(face[0] + face[1]) / 2, (face[2] + face[3]) / 2]
    points = np.vstack([scene.points, *mids])
    plane = np.concatenate([scene.plane, np.full(len(mids[0]), 4), np.full(len(mids[1]), 5)])
    return dataclasses.replace(scene, points=points, plane=plane)


def test_parallel_families_merge_pairs_that_share_a_plane():
    from vsynth.refine import parallel_families

    assert parallel_families([(0, 1), (2, 3)]) == [(0, 1), (2, 3)]
    assert sorted(parallel_families([(0, 1), (2, 3), (1, 4)])) == [(0, 1, 4), (2, 3)]
    assert parallel_families([(0, 1), (2, 3), (1, 2)]) == [(0, 1, 2, 3)]


def test_refined_pln_fits_every_pair_and_family(paper, rng):
    """More parallel pairs than two: exact without noise, and under noise the extra planes
    (mid-planes of the box, each a third member of a family) make A∞ no worse."""
    scene = _with_mid_planes(paper)
    pairs = [(0, 1), (2, 3), (0, 4), (5, 3)]
    obs = scene.observe(0.0)
    args = {**obs.fit_arguments(), "parallel": pairs}
    vs = ViewSynthesis.fit(obs.x_i, obs.x_j, method="pln", refine=True, **args)
    A = infinite_homography_from_cameras(scene.P_i, scene.P_j)
    assert np.abs(vs.A_inf - A).max() < 1e-8 * np.abs(A).max()
    assert np.abs(vs.transfer(TIMES, dtype=np.float64) - scene.ground_truth(TIMES)).max() < TRANSFER_TOL[np.float64]
    two, four = [], []
    for trial in range(10):
        obs = scene.observe(1.0, rng)
        for out, p in ((two, pairs[:2]), (four, pairs)):
            args = {**obs.fit_arguments(), "parallel": p}
            vs = ViewSynthesis.fit(obs.x_i, obs.x_j, method="pln", refine=True, seed=trial, **args)
            out.append(np.linalg.norm(vs.A_inf / np.cbrt(np.linalg.det(vs.A_inf)) - A))
    assert np.mean(four) < np.mean(two)


def test_vanishing_line_sine_tells_parallel_planes(paper):
    from vsynth.conventions import normalizing_similarity
    from vsynth.homography import homography_from_fundamental
    from vsynth.parallel import MAX_VANISHING_LINE_SINE
    from vsynth.vanishing import vanishing_line_sine

    obs = paper.observe(0.0)
    F = true_fundamental(paper)
    _, e = epipoles_from_fundamental(F)
    H = {k: homography_from_fundamental(F, e, obs.x_i[obs.plane == k], obs.x_j[obs.plane == k]) for k in range(4)}
    A, T = infinite_homography_from_cameras(paper.P_i, paper.P_j), normalizing_similarity(obs.x_i, obs.x_j)
    assert vanishing_line_sine(A, H[0], H[1], e, T) < 1e-6
    assert vanishing_line_sine(A, H[2], H[3], e, T) < 1e-6
    assert vanishing_line_sine(A, H[0], H[2], e, T) > 2 * MAX_VANISHING_LINE_SINE  # perpendicular faces: 0.40


def test_refine_rejects_a_pair_that_is_not_parallel(paper, rng):
    """Faces 0 and 2 of the box meet at a right angle: given as parallel, they make one
    family of all four faces, and a plane that cannot share its vanishing line is named."""
    from vsynth.errors import NotParallel

    obs = paper.observe(0.5, rng)
    args = {**obs.fit_arguments(), "parallel": [(0, 1), (2, 3), (0, 2)]}
    with pytest.raises(NotParallel, match="does not fit as parallel") as info:
        ViewSynthesis.fit(obs.x_i, obs.x_j, method="pln", refine=True, **args)
    assert info.value.label in (0, 1, 2, 3)


def test_too_few_inliers_after_the_refit_is_degenerate():
    """A threshold far below the data's precision: the minimal sample's exact zeros make it
    through MSAC, but fewer stay within the threshold after the refit — DegenerateConfiguration
    naming F (it was scipy's ValueError from the ML refinement, found by the fuzz suite)."""
    from vsynth.errors import DegenerateConfiguration
    from vsynth.synthetic import random_scene

    obs = random_scene(np.random.default_rng(1), grid=3, n_object=6).observe(0.0)
    with pytest.raises(DegenerateConfiguration, match=r"^F: only \d inliers within the threshold, at least 8"):
        ViewSynthesis.fit(obs.x_i, obs.x_j, P_i=obs.P_i, P_j=obs.P_j, refine=True, threshold=1.6e-45)


def test_fit_dropping_misfits_drops_the_extra_pair_of_a_misfit_plane(paper):
    """The NotParallel policy of both front ends, in one place: the misfit plane (0 here) is in
    the extra pair (0, 2), which is dropped and the fit repeated on the two true pairs; a
    misfit plane in no extra pair (1, another noise draw) is raised."""
    from vsynth.errors import NotParallel
    from vsynth.pipeline import fit_dropping_misfits

    for seed, label in ((0, 0), (1, 1)):
        obs = paper.observe(0.5, np.random.default_rng(seed))
        args = {k: v for k, v in obs.fit_arguments().items() if k != "parallel"}
        wrong = [(0, 1), (2, 3), (0, 2)]
        if label == 0:
            vs, pairs, dropped = fit_dropping_misfits(obs.x_i, obs.x_j, wrong, method="pln", refine=True, **args)
            assert pairs == [(0, 1), (2, 3)] and [(extra, exc.label) for extra, exc in dropped] == [([(0, 2)], 0)]
            assert np.array_equal(vs.A_inf, ViewSynthesis.fit(obs.x_i, obs.x_j, method="pln", refine=True,
                                                              parallel=pairs, **args).A_inf)  # fmt: skip
        else:
            with pytest.raises(NotParallel) as info:
                fit_dropping_misfits(obs.x_i, obs.x_j, wrong, method="pln", refine=True, **args)
            assert info.value.label == 1
