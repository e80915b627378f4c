"""ViewSynthesis end to end: every A∞ source × both ways of getting D, on the paper's scene
and random ones, against the ground truth of Eq. 22."""

import numpy as np
import pytest
from conftest import SCENES, TIMES, TRANSFER_TOL, tilted_scene

from vsynth import DegenerateConfiguration, InvalidInput, NoPrincipalLogarithm, ViewSynthesis
from vsynth.pipeline import METHODS, MOTIONS
from vsynth.synthetic import camera_matrix, look_at


@pytest.fixture(scope="module", params=SCENES, ids=[name for name, _ in SCENES])
def scene(request):
    return request.param[1]


@pytest.mark.parametrize("motion", MOTIONS)
@pytest.mark.parametrize("method", METHODS)
def test_noise_free_transfer_is_exact(scene, method, motion):
    obs = scene.observe(0.0)
    vs = ViewSynthesis.fit(obs.x_i, obs.x_j, method=method, motion=motion, **obs.fit_arguments())
    truth = scene.ground_truth(TIMES)
    for dtype in (np.float64, np.float32):
        x_t = vs.transfer(TIMES, dtype=dtype)
        error = np.linalg.norm(x_t - truth, axis=-1).max()
        assert error < TRANSFER_TOL[dtype], f"{dtype.__name__}: {error:.2e} px"
    # t = 0 returns x_i and t = 1 returns x_j (float64 path)
    x0, x1 = vs.transfer([0.0, 1.0], dtype=np.float64)
    assert np.abs(x0 - obs.x_i).max() < 1e-9 and np.abs(x1 - obs.x_j).max() < 1e-6
    assert abs(np.linalg.det(vs.A_inf) - 1) < 1e-12
    assert abs(vs.mu[vs.reference] - 1) < 1e-9


def test_exposed_geometry(paper):
    obs = paper.observe(0.0)
    vs = ViewSynthesis.fit(obs.x_i, obs.x_j, **obs.fit_arguments())
    assert vs.method == "ppm" and vs.motion == "closed"  # the strongest source by default
    assert np.linalg.norm(vs.F @ vs.e_ij) < 1e-12 and np.linalg.norm(vs.F.T @ vs.e_ji) < 1e-12
    assert np.allclose(vs.M, vs.V @ vs.D) and np.allclose(vs.D[:3, 3], vs.epipole)
    Ms, Mt, Mst = vs.matrix_power([0.3, 0.45, 0.75])
    assert np.abs(Ms @ Mt - Mst).max() < 1e-9 * np.abs(vs.M).max()
    mu = vs.structure(dtype=np.float64)
    assert np.abs(mu - vs.mu).max() < 1e-12
    # dense use: transfer correspondences other than the fitted ones
    x = vs.transfer(0.5, obs.x_i[:5], obs.x_j[:5], dtype=np.float64)
    assert np.abs(x - paper.ground_truth([0.5])[:, :5]).max() < 1e-6
    without_cameras = {k: v for k, v in obs.fit_arguments().items() if k not in ("P_i", "P_j")}
    assert ViewSynthesis.fit(obs.x_i, obs.x_j, **without_cameras).method == "pln"


def test_default_reference_is_off_the_planes(paper):
    obs = paper.observe(0.0)
    args = obs.fit_arguments()
    del args["reference"]
    vs = ViewSynthesis.fit(obs.x_i, obs.x_j, method="pln", **args)
    assert obs.plane[vs.reference] == -1
    assert np.abs(vs.transfer(TIMES, dtype=np.float64) - paper.ground_truth(TIMES)).max() < 1e-6


def test_vanishing_points_on_the_planes_are_skipped(paper):
    obs = paper.observe(0.0)
    vs = ViewSynthesis.fit(obs.x_i, obs.x_j, method="plnvp", **obs.fit_arguments())
    assert vs.vanishing_points_used.tolist() == [0]  # y and z lie in the planes x = ±1
    args = obs.fit_arguments()
    args.update(
        vp_i=obs.vp_i[1:], vp_j=obs.vp_j[1:], vp_segments_i=obs.segments_i[1:], vp_segments_j=obs.segments_j[1:]
    )
    with pytest.raises(DegenerateConfiguration, match="vp_i: every vanishing point lies on the planes"):
        ViewSynthesis.fit(obs.x_i, obs.x_j, method="plnvp", **args)


def fit(obs, **changes):
    args = obs.fit_arguments()
    args.update(changes)
    return ViewSynthesis.fit(args.pop("x_i", obs.x_i), args.pop("x_j", obs.x_j), **args)


def test_bad_input(paper):
    obs = paper.observe(0.0)
    cases = [
        (dict(x_i=obs.x_i[:, :1]), InvalidInput, r"x_i: expected shape \(N, 2\)"),
        (dict(x_j=obs.x_j[:-1]), InvalidInput, "x_j: expected 411 points"),
        (dict(x_i=obs.x_i[:7], x_j=obs.x_j[:7]), InvalidInput, "x_i: at least 8"),
        (dict(x_j=np.where(np.arange(411)[:, None] == 3, np.nan, obs.x_j)), InvalidInput, "x_j: contains NaN"),
        (dict(plane=obs.plane[:-1]), InvalidInput, r"plane: expected shape \(411,\)"),
        (dict(plane=obs.plane - 2), InvalidInput, "plane: labels are >= 0"),
        (dict(parallel=[[0, 1], [2, 7]]), InvalidInput, r"parallel\[1, 1\]: label 7 names no plane"),
        (dict(parallel=[[0, 0], [2, 3]]), InvalidInput, "cannot be parallel to itself"),
        (dict(planes=obs.plane), InvalidInput, r"fit: unknown argument\(s\) \['planes'\]"),
        (dict(parallel=[[0, 1], [1, 3]]), InvalidInput, "four different planes"),
        (dict(parallel=np.array([[0.5, 1], [2, 3]])), InvalidInput, "parallel: expected"),
        (dict(reference=3, method="pln"), InvalidInput, "reference: correspondence 3 lies on plane 0"),
        (dict(reference=411), InvalidInput, "reference: index 411 is out of range"),
        (dict(method="pln", parallel=None, plane=None), InvalidInput, "method: 'pln' needs"),
        (dict(method="nope"), InvalidInput, "method: expected one of"),
        (dict(motion="nope"), InvalidInput, "motion: expected one of"),
        (dict(vp_j=None), InvalidInput, "vp_i, vp_j: give"),
        (dict(vp_j=obs.vp_j[:2]), InvalidInput, "vp_j: expected 3 vectors"),
        (dict(P_i=None), InvalidInput, "P_i, P_j: give both"),
        (dict(P_j=np.eye(3)), InvalidInput, r"P_j: expected shape \(3, 4\)"),
        (
            dict(P_i=None, P_j=None, parallel=None, vp_i=None, vp_j=None, vp_segments_i=None, vp_segments_j=None),
            InvalidInput,
            "no source of A∞",
        ),
        (dict(vp_segments_j=None), InvalidInput, "vp_segments_i, vp_segments_j: give"),
        (dict(vp_segments_j=[np.zeros((1, 2, 2))] * 3), InvalidInput, r"vp_segments_j\[0\]: expected finite \(L >= 2"),
        (dict(threshold=-1.0, refine=True), InvalidInput, "threshold: expected a positive"),
    ]
    for changes, error, message in cases:
        with pytest.raises(error, match=message):
            fit(obs, **changes)


def test_degenerate_configurations(paper):
    obs = tilted_scene(paper).observe(0.0)
    with pytest.raises(DegenerateConfiguration, match="do not meet in one A∞"):
        fit(obs, method="pln")
    obs = paper.observe(0.0)
    u = np.linspace(0, 1, 411)
    with pytest.raises(DegenerateConfiguration, match="do not determine F"):
        fit(obs, x_i=np.column_stack([300 + 900 * u, 200 + 500 * u]), method="ppm")


def test_no_principal_logarithm_at_a_half_turn(paper):
    K = paper.K
    P_i = camera_matrix(K, *look_at((0.3, 0.5, -5.0), (0, 0, 0)))
    P_j = camera_matrix(K, *look_at((-0.3, 0.5, 5.0), (0, 0, 0)))  # facing camera i
    X = paper.points * 0.5
    x_i, x_j = paper.project(X, P_i), paper.project(X, P_j)
    with pytest.raises(NoPrincipalLogarithm, match="closed negative real axis"):
        ViewSynthesis.fit(x_i, x_j, P_i=P_i, P_j=P_j, reference=int(paper.reference))


def test_transfer_arguments(paper):
    obs = paper.observe(0.0)
    vs = ViewSynthesis.fit(obs.x_i, obs.x_j, **obs.fit_arguments())
    with pytest.raises(InvalidInput, match="give both"):
        vs.transfer(0.5, obs.x_i)
    with pytest.raises(InvalidInput, match="t: contains NaN"):
        vs.transfer([0.5, np.nan])


@pytest.mark.parametrize("refine", [False, True])
@pytest.mark.parametrize("method", METHODS)
def test_a_fit_validates_each_input_once(paper, rng, monkeypatch, method, refine):
    """Validation at the public edge only: every array check of vsynth._checks converts through
    as_float_array once, so its calls count the validation passes. A fit with every cue makes
    12 (x_i, x_j, vp_i, vp_j, P_i, P_j and 3 + 3 segment sets), whatever the method or mode —
    MSAC, the refits and the refinement call unchecked workers (before issue 11: 20 to 163)."""
    import vsynth._checks

    calls = []
    original = vsynth._checks.as_float_array
    monkeypatch.setattr(vsynth._checks, "as_float_array", lambda *a, **k: calls.append(a[1]) or original(*a, **k))
    obs = paper.observe(1.0, rng)
    ViewSynthesis.fit(obs.x_i, obs.x_j, method=method, refine=refine, **obs.fit_arguments())
    assert len(calls) == 12, calls
    assert sorted(set(calls)) == sorted(
        ["x_i", "x_j", "vp_i", "vp_j", "P_i", "P_j"] + [f"vp_segments_{v}[{k}]" for v in "ij" for k in range(3)]
    )


def test_an_epipolar_fit_is_estimated_once_and_shared(paper, rng):
    """vsynth real's route: F estimated first (to segment planes with it), then every fit
    reuses it — the same result as a fit that estimates F itself."""
    from vsynth.estimates import estimate_epipolar

    obs = paper.observe(1.0, rng)
    args = obs.fit_arguments()
    for refine in (False, True):
        epipolar = estimate_epipolar(obs.x_i, obs.x_j, refine=refine, seed=3)
        shared = ViewSynthesis.fit(obs.x_i, obs.x_j, method="pln", refine=refine, seed=3, epipolar=epipolar, **args)
        alone = ViewSynthesis.fit(obs.x_i, obs.x_j, method="pln", refine=refine, seed=3, **args)
        assert np.array_equal(shared.M, alone.M) and np.array_equal(shared.inliers, alone.inliers)
        assert np.array_equal(epipolar.F_pixels, alone.F)
    with pytest.raises(InvalidInput, match="epipolar: a refined fit, but refine=False"):
        ViewSynthesis.fit(obs.x_i, obs.x_j, method="pln", epipolar=epipolar, **args)
    with pytest.raises(InvalidInput, match="epipolar: estimated from other correspondences"):
        ViewSynthesis.fit(obs.x_i + 1.0, obs.x_j, method="pln", refine=True, epipolar=epipolar, **args)
    with pytest.raises(InvalidInput, match="threshold: applies to the estimate of F"):
        ViewSynthesis.fit(obs.x_i, obs.x_j, method="pln", refine=True, threshold=2.0, epipolar=epipolar, **args)


def test_view_synthesis_declares_its_fields(paper):
    import dataclasses

    obs = paper.observe(0.0)
    vs = ViewSynthesis.fit(obs.x_i, obs.x_j, method="pln", **obs.fit_arguments())
    names = [f.name for f in dataclasses.fields(ViewSynthesis)]
    assert names == ["F", "e_ij", "e_ji", "A_inf", "epipole", "beta", "D", "V", "M", "x_i", "x_j", "mu", "reference",
                     "method", "motion", "refine", "frame", "inliers", "plane_inliers", "vanishing_points_used"]  # fmt: skip
    with pytest.raises(dataclasses.FrozenInstanceError):
        vs.M = np.eye(4)
    assert repr(vs).startswith("ViewSynthesis(method='pln'")
