"""Completion of the μ field: the fill kernels against their NumPy twins, the exact plane μ
on a textureless planar region, the background side in an occlusion hole, and the whole
chain (sweep, then completion) on the textured planar scene."""

import numpy as np
import pytest
import warp as wp
from vsynth.kernels import completion as kc

from vsynth import InvalidInput
from vsynth import fill_twins as tw
from vsynth.completion import Completion, CompletionParameters, complete_structure, fit_planes, resolve_visibility
from vsynth.matching import SweepMatcher
from vsynth.planar_scene import planar_pair
from vsynth.planefit import _photometric_fit, transfer_rate

DEV = "cpu"


def _dev(a, dtype):
    return wp.array(np.ascontiguousarray(a, dtype=dtype).ravel(), device=DEV)


def _transfer(A, e, mu):
    H, W = mu.shape
    v, u = np.mgrid[0:H, 0:W].astype(float)
    q = np.stack([u, v, np.ones_like(u)], -1) @ np.asarray(A).T + mu[..., None] * np.asarray(e)
    return q[..., :2] / q[..., 2:]


@pytest.fixture(scope="module")
def scene():
    return planar_pair((96, 128), seed=5)


def _random_field(rng, H, W):
    mu = rng.uniform(0.4, 1.6, H * W).astype(np.float32)
    confident = (rng.random(H * W) < 0.3).astype(np.int32)
    label = np.where(rng.random(H * W) < 0.7, rng.integers(0, 3, H * W), -1).astype(np.int32)
    edge = rng.random(H * W).astype(np.float32) * 0.1
    return mu, confident, label, edge


def test_fill_scan_matches_twin_in_every_direction():
    rng = np.random.default_rng(0)
    H, W = 7, 11
    mu, confident, label, edge = _random_field(rng, H, W)
    hits = [wp.zeros(8 * H * W, dtype=dt, device=DEV) for dt in (wp.float32, wp.int32, wp.int32, wp.float32)]
    inputs = [_dev(mu, np.float32), _dev(confident, np.int32), _dev(label, np.int32), _dev(edge, np.float32)]
    for k, (dr, dc) in enumerate(kc.SCAN_DIRECTIONS):
        lines = H if dr == 0 else W if dc == 0 else H + W - 1
        wp.launch(kc.fill_scan, dim=lines, inputs=[*inputs, W, H, dr, dc, 5, k * H * W], outputs=hits, device=DEV)
        want = tw.fill_scan(mu, confident, label, edge, W, H, dr, dc, 5)
        for got, w in zip(hits, want):
            np.testing.assert_allclose(got.numpy()[k * H * W : (k + 1) * H * W], w, atol=1e-7)


def test_fill_combine_and_jumps_match_twins():
    rng = np.random.default_rng(1)
    H, W = 9, 12
    mu, confident, label, edge = _random_field(rng, H, W)
    hits = [wp.zeros(8 * H * W, dtype=dt, device=DEV) for dt in (wp.float32, wp.int32, wp.int32, wp.float32)]
    inputs = [_dev(mu, np.float32), _dev(confident, np.int32), _dev(label, np.int32), _dev(edge, np.float32)]
    for k, (dr, dc) in enumerate(kc.SCAN_DIRECTIONS):
        lines = H if dr == 0 else W if dc == 0 else H + W - 1
        wp.launch(kc.fill_scan, dim=lines, inputs=[*inputs, W, H, dr, dc, 6, k * H * W], outputs=hits, device=DEV)
    planes = rng.normal(0, 0.01, (3, 3)) + [0, 0, 1]
    conf = rng.random(H * W).astype(np.float32)
    outs = [wp.empty(H * W, dtype=wp.float32, device=DEV), wp.empty(H * W, dtype=wp.float32, device=DEV),
            wp.empty(H * W, dtype=wp.int32, device=DEV)]  # fmt: skip
    args = [W, 0.03, 0.2, 3, 0.1, 0.2, 0.05]
    wp.launch(kc.fill_combine, dim=H * W, inputs=[inputs[0], _dev(conf, np.float32), inputs[1], *hits,
              wp.array(planes, dtype=wp.vec3d, device=DEV), *args], outputs=outs, device=DEV)  # fmt: skip
    want = tw.fill_combine(mu, conf, confident, *(h.numpy() for h in hits), planes, *args)
    np.testing.assert_array_equal(outs[2].numpy(), want[2])
    np.testing.assert_allclose(outs[0].numpy(), want[0], rtol=1e-6)
    np.testing.assert_allclose(outs[1].numpy(), want[1], rtol=1e-6)
    assert set(np.unique(want[2])) >= {0, 1, 2}  # the random field exercises the three rules
    A = np.eye(3) + rng.normal(0, 0.01, (3, 3))
    e = np.array([3.0, 0.5, 0.01])
    jump = wp.empty(H * W, dtype=wp.int32, device=DEV)
    wp.launch(kc.structure_jumps, dim=H * W, inputs=[inputs[0], inputs[1], W, H, wp.mat33d(*A.ravel()), wp.vec3d(*e),
              1.5], outputs=[jump], device=DEV)  # fmt: skip
    np.testing.assert_array_equal(jump.numpy(), tw.structure_jumps(mu, confident, W, H, A, e, 1.5))
    lone = wp.empty(H * W, dtype=wp.int32, device=DEV)
    wp.launch(kc.isolated_matches, dim=H * W, inputs=[inputs[0], inputs[1], W, H, wp.mat33d(*A.ravel()),
              wp.vec3d(*e), 1.5, 2], outputs=[lone], device=DEV)  # fmt: skip
    np.testing.assert_array_equal(lone.numpy(), tw.isolated_matches(mu, confident, W, H, A, e, 1.5, 2))


def test_visibility_violations_match_twin():
    rng = np.random.default_rng(11)
    (H, W), (Hb, Wb) = (24, 30), (26, 28)
    A = np.eye(3) + rng.normal(0, 0.01, (3, 3))
    A_b = np.linalg.inv(A)
    mu, mu_b = (rng.uniform(0.0, 2.0, n).astype(np.float32) for n in (H * W, Hb * Wb))
    ok, ok_b = ((rng.random(n) < 0.6).astype(np.int32) for n in (H * W, Hb * Wb))
    # the second epipole sends some points behind view b or to near-infinite coordinates
    for e, some in ((np.array([3.0, 0.5, 0.01]), True), (np.array([3.0, 0.5, -0.5]), False)):
        out = wp.empty(H * W, dtype=wp.int32, device=DEV)
        args = [W, H, _dev(mu_b, np.float32), _dev(ok_b, np.int32), Wb, Hb, wp.mat33d(*A.ravel()), wp.vec3d(*e),
                wp.mat33d(*A_b.ravel()), wp.vec3d(*(-A_b @ e)), 1.0, 2.0]  # fmt: skip
        wp.launch(kc.visibility_violations, dim=H * W, inputs=[_dev(mu, np.float32), _dev(ok, np.int32), *args],
                  outputs=[out], device=DEV)  # fmt: skip
        want = tw.visibility_violations(mu, ok, W, H, mu_b, ok_b, Wb, Hb, A, e, A_b, -A_b @ e, 1.0, 2.0)
        np.testing.assert_array_equal(out.numpy(), want)
        if some:
            assert 0 < want.sum() < (1 - ok).sum()  # the random fields exercise the rule both ways


def _square_over_plane():
    """A near square (μ = 3) over a far plane (μ = 1) under a sideways step, x_b = x + 4μ: view a's
    8 px strip right of the square (cols 30–37) is hidden in view b, view b's left of it (cols
    24–31) in view a; both strips unmatched."""
    H, W = 40, 60
    mu_a, mu_b = np.ones((H, W), np.float32), np.ones((H, W), np.float32)
    mu_a[10:30, 20:30] = 3.0
    mu_b[10:30, 32:42] = 3.0
    src_a, src_b = np.zeros((H, W), np.uint8), np.zeros((H, W), np.uint8)
    src_a[10:30, 30:38] = 2
    src_b[10:30, 24:32] = 2
    return mu_a, src_a, mu_b, src_b


def test_a_fill_in_front_of_what_the_other_view_sees_is_refused():
    mu_a, src_a, mu_b, src_b = _square_over_plane()
    wrong = mu_a.copy()
    wrong[10:30, 30:38] = 3.0  # the square carried across its occlusion strip (a fattened match or a plane)
    A, e = np.eye(3), np.array([4.0, 0.0, 0.0])
    make = lambda mu, src: Completion(mu, np.where(src == 0, 1.0, 0.05).astype(np.float32), src,  # noqa: E731
                                      np.zeros((0, 3)), np.full(mu.shape, -1, np.int32))  # fmt: skip
    a, b = resolve_visibility(make(wrong, src_a.copy()), make(mu_b.copy(), src_b.copy()), A, e, device=DEV)
    np.testing.assert_array_equal(a.mu, mu_a)  # the strip is the far plane again, in two passes
    np.testing.assert_array_equal(b.mu, mu_b)  # view b's strip, filled right (farther), is left alone
    assert (a.source[10:30, 30:38] == 2).all() and (a.confidence[10:30, 30:38] == 0.05).all()
    np.testing.assert_array_equal(b.source, src_b)
    one = CompletionParameters(visibility_rounds=1)
    a1, _ = resolve_visibility(make(wrong, src_a.copy()), make(mu_b.copy(), src_b.copy()), A, e, one, device=DEV)
    assert (a1.mu[10:30, 34:38] == 1).all() and (a1.mu[14:26, 30:34] == 3).all()  # a 9 px window reaches 4 px
    off = CompletionParameters(visibility_px=0.0)
    a0, _ = resolve_visibility(make(wrong, src_a.copy()), make(mu_b.copy(), src_b.copy()), A, e, off, device=DEV)
    np.testing.assert_array_equal(a0.mu, wrong)


def test_planes_are_recovered_from_noisy_mu():
    rng = np.random.default_rng(2)
    truth = np.array([[1e-3, -5e-4, 0.6], [-8e-4, 2e-4, 1.2]])
    x = rng.uniform(0, 200, (4000, 2))
    which = (x[:, 0] > 100).astype(int)
    mu = np.einsum("nk,nk->n", np.column_stack([x, np.ones(len(x))]), truth[which]) + rng.normal(0, 1e-3, len(x))
    outlier = rng.random(len(x)) < 0.2
    mu[outlier] = rng.uniform(0.4, 1.6, int(outlier.sum()))
    found = fit_planes(x, mu, np.full(len(x), 10.0), CompletionParameters(), 283.0)  # 10 px per unit μ
    assert len(found) >= 2
    X = np.column_stack([x, np.ones(len(x))])
    for k, v in enumerate(truth):  # each true plane is found to the noise: 1e-3 μ, 0.01 px
        on = (which == k) & ~outlier
        assert min(np.abs(X[on] @ (f - v)).max() for f in found) < 2e-3


def test_a_textureless_planar_region_gets_its_exact_plane(scene):
    """Exact μ on the textured pixels, nothing on the flat patch: the patch takes its card's
    plane μ = vᵀx to the rounding of float32."""
    A, e = scene.model.A_inf, scene.model.epipole
    mu = np.nan_to_num(scene.mu_i).astype(np.float32)
    conf = (np.isfinite(scene.mu_i) & ~scene.flat_i).astype(np.float32)
    c = complete_structure(mu, conf, scene.image_i, A, e)
    flat = scene.flat_i
    assert flat.sum() > 500 and np.all(c.source[flat] == 1)
    err = np.linalg.norm(_transfer(A, e, c.mu) - _transfer(A, e, scene.mu_i), axis=-1)
    assert err[flat].max() < 1e-4  # measured 3e-7 px: the plane fitted to exact μ, stored in float32
    assert np.all(c.confidence[flat] == CompletionParameters().plane_confidence)
    assert np.all(c.mu[conf > 0] == mu[conf > 0]) and np.all(c.confidence[conf > 0] == 1)


def test_an_occlusion_hole_is_filled_from_the_background_side():
    """A near square (μ 1.5) over a far plane (μ 0.5) with a hole straddling its left edge:
    the hole takes the far μ on both sides of the edge — occlusion holes belong to the
    surface behind — and the plane of the far region where it is planar."""
    H, W = 60, 80
    mu = np.full((H, W), 0.5, np.float32)
    mu[20:40, 40:60] = 1.5
    image = np.full((H, W), 0.3, np.float32)
    image[20:40, 40:60] = 0.8
    conf = np.ones((H, W), np.float32)
    conf[25:35, 35:44] = 0  # the hole: 5 px of background, 4 px of the square
    A, e = np.eye(3), np.array([1.0, 0.0, 0.0])  # x_b = x + μ (1, 0): 1 px of transfer per unit μ
    c = complete_structure(mu, conf, image, A, e)
    hole = conf == 0
    np.testing.assert_allclose(c.mu[hole][c.mu[hole] < 1.0], 0.5, atol=1e-5)
    assert np.all(c.mu[25:35, 35:40] == pytest.approx(0.5, abs=1e-5))  # the background part: background
    assert np.all(c.confidence[hole] < 0.5) and np.all(c.source[hole] > 0)


def test_the_sweep_then_completion_fills_the_flat_patch_with_its_plane(scene):
    m = SweepMatcher(scene.model, scene.image_i.shape, scene.image_j.shape, device=DEV)
    res = m.match(scene.image_i, scene.image_j)
    g = m.geometry[0]
    c = complete_structure(res.mu_i, res.conf_i, scene.image_i, g.A, g.e)
    err = np.linalg.norm(_transfer(g.A, g.e, c.mu) - _transfer(g.A, g.e, np.nan_to_num(scene.mu_i)), axis=-1)
    filled = scene.flat_i & (c.source == 1)
    assert filled.sum() > 0.5 * scene.flat_i.sum()
    # the plane fitted to matched μ: measured median 0.028 px, worst 0.036 px (the rest of the patch,
    # 41 %, is its rim, matched with part of its window on the texture)
    assert np.median(err[filled]) < 0.1 and err[filled].max() < 0.25
    visible = scene.visible_i & np.isfinite(scene.mu_i)
    assert np.mean(err[visible] < 1.0) > 0.93  # the whole completed field: measured 0.954 (seeds 0, 1: 0.97-0.98)


def test_completion_checks_its_inputs(scene):
    mu = np.zeros((4, 5), np.float32)
    with pytest.raises(InvalidInput, match="mu, confidence"):
        complete_structure(mu, np.zeros((4, 6)), np.zeros((4, 5)), np.eye(3), np.ones(3))
    with pytest.raises(InvalidInput, match="image"):
        complete_structure(mu, mu, np.zeros((5, 5)), np.eye(3), np.ones(3))


def test_transfer_rate_is_the_derivative_of_the_transfer():
    rng = np.random.default_rng(3)
    A = np.eye(3) + rng.normal(0, 0.01, (3, 3))
    e = np.array([2.0, -1.0, 0.01])
    x = rng.uniform(0, 100, (20, 2))
    mu = rng.uniform(0.5, 1.5, 20)
    h = 1e-6
    q = lambda m: np.column_stack([x, np.ones(20)]) @ A.T + m[:, None] * e  # noqa: E731
    numeric = np.linalg.norm((q(mu + h)[:, :2] / q(mu + h)[:, 2:] - q(mu)[:, :2] / q(mu)[:, 2:]) / h, axis=1)
    np.testing.assert_allclose(transfer_rate(A, e, x, mu), numeric, rtol=1e-5)


def test_every_plane_of_the_ray_cast_corridor_is_found_with_eight_paths():
    """The ray-cast corridor at 7.4° (512 × 384) matched with 8 paths (the GPU default): it has
    10 planes of at least 2 % of its confident pixels; with at most 8 its near left wall found
    none and took a wrong one. μ_i completed against the exact μ_i, in px of transfer."""
    from vsynth.fields import dense_structure
    from vsynth.groundtruth import corridor_pair
    from vsynth.matching import SweepParameters

    pair = corridor_pair(7.4, (512, 384))
    exact = pair.view_synthesis()
    ds = dense_structure(exact.fit, pair.view_i.uint8(), pair.view_j.uint8(), sweep=SweepParameters(directions=8),
                         device=DEV)  # fmt: skip
    A, e = exact.fit.A_inf, exact.fit.epipole
    seen = np.isfinite(exact.mu_i)
    err = np.linalg.norm(_transfer(A, e, ds.mu_i) - _transfer(A, e, np.nan_to_num(exact.mu_i)), axis=-1)[seen]
    # measured: 81 % within 1 px, median 0.23 px (at most 8 planes: 59 %, 0.47 px)
    assert np.mean(err < 1.0) > 0.75 and np.median(err) < 0.3


def test_a_plane_refinement_with_no_usable_pixel_keeps_the_plane(rng):
    """Where the warped pixels have no usable gradient in view b (every sample off it, NaN),
    the refinement stops and keeps v (it once reduced an empty array: a zero --flow)."""
    image = rng.random((40, 50)).astype(np.float32)
    x = np.column_stack([rng.uniform(5, 45, 300), rng.uniform(5, 35, 300)])
    v = np.array([0.0, 0.0, 0.01])
    nan = np.full_like(image, np.nan)
    out, before, after = _photometric_fit(v, x, image, image, nan, nan, np.eye(3), np.array([1.0, 0.0, 0.0]), 5)
    np.testing.assert_array_equal(out, v)
    assert np.isfinite(before) and after == before
