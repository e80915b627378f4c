"""The sweep matcher: every kernel against its float64 NumPy twin on fresh random inputs,
the aggregation as orchestrated against the plain SGM twin, and exactness on a textured
piecewise-planar scene with known μ."""

import cv2
import numpy as np
import pytest
import warp as wp
from conftest import DEVICES
from vsynth.kernels import matching as mk
from vsynth.kernels import pyramid as pk

from vsynth import InvalidInput, sweepview
from vsynth import matching_twins as tw
from vsynth.matching import DIRECTIONS, SweepMatcher, SweepParameters, _ViewSweep, candidate_step, load_kernels
from vsynth.planar_scene import planar_pair

DEV = "cpu"


def _f32(a):
    return wp.array(np.ascontiguousarray(a, dtype=np.float32).ravel(), device=DEV)


def _run(kernel, dim, inputs, outputs):
    wp.launch(kernel, dim=dim, inputs=inputs, outputs=outputs, device=DEV)
    return [o.numpy() for o in outputs]


@pytest.fixture(scope="module")
def scene():
    return planar_pair((96, 128), seed=3)


@pytest.fixture(scope="module")
def matched(scene):
    m = SweepMatcher(scene.model, scene.image_i.shape, scene.image_j.shape, device=DEV)
    return m, m.match(scene.image_i, scene.image_j)


def _transfer(A, e, mu):
    H, W = mu.shape
    v, u = np.mgrid[0:H, 0:W].astype(float)
    q = np.stack([u, v, np.ones_like(u)], -1) @ np.asarray(A).T + mu[..., None] * np.asarray(e)
    return q[..., :2] / q[..., 2:]


# ------------------------------------------------------------------ kernels against twins


def test_sweep_origin_and_sample_match_twins():
    rng = np.random.default_rng(0)
    H, W, R, Hb, Wb = 9, 13, 2, 11, 12
    prior = rng.uniform(0.5, 2.0, H * W)
    A = np.eye(3) + rng.normal(0, 0.01, (3, 3))
    A[2] = [1e-4, -2e-4, 1.0]
    e = np.array([3.0, 0.5, 0.01])
    n = (H + 2 * R) * (W + 2 * R)
    y = [wp.empty(n, dtype=wp.float32, device=DEV) for _ in range(3)]
    got = _run(mk.sweep_origin, n, [_f32(prior), W, H, R, wp.mat33d(*A.ravel()), wp.vec3d(*e)], y)
    want = tw.sweep_origin(prior.astype(np.float32), W, H, R, A, e)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-6, atol=1e-5)  # float32 storage of float64 values
    image = rng.random(Hb * Wb)
    out = wp.empty(n, dtype=wp.float64, device=DEV)
    for delta in (-0.7, 0.0, 1.3):
        (g,) = _run(mk.sweep_sample, n, [*y, wp.vec3(*e), delta, _f32(image), Wb, Hb, float(R)], [out])
        w = tw.sweep_sample(*(a.astype(np.float64) for a in got), e, delta, image.astype(np.float32), Wb, Hb, R)
        np.testing.assert_array_equal(g < 0, w < 0)
        np.testing.assert_allclose(g, w, atol=2e-4)  # float32 candidate positions: worst seen 3e-5


def test_box_sums_stats_and_zncc_match_twins():
    rng = np.random.default_rng(1)
    H, W, R = 7, 10, 2
    Wp, Hp = W + 2 * R, H + 2 * R
    npad, nrow = Wp * Hp, Wp * H
    warped = rng.random(npad).astype(np.float32)
    warped[rng.random(npad) < 0.05] = -1.0  # outside view b
    image = rng.random(npad).astype(np.float32)
    sums = [wp.zeros(npad, dtype=wp.float32, device=DEV) for _ in range(4)]
    got = _run(mk.box_rows(R), npad - 2 * R, [wp.array(warped.astype(np.float64), device=DEV), _f32(image)], sums)
    want = tw.box_rows(R, warped, image)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, atol=1e-5)
    stats = [wp.empty(nrow, dtype=wp.float32, device=DEV) for _ in range(2)]
    i_sums = [wp.zeros(npad, dtype=wp.float32, device=DEV) for _ in range(4)]
    wp.launch(mk.box_rows(R), dim=npad - 2 * R, inputs=[wp.array(image.astype(np.float64), device=DEV), _f32(image)],
              outputs=i_sums, device=DEV)  # fmt: skip
    mean, var = _run(mk.window_stats(R, Wp), nrow, [i_sums[0], i_sums[1]], stats)
    w_mean, w_var = tw.window_stats(R, *tw.box_rows(R, image, image)[:2], Wp, H)
    np.testing.assert_allclose(mean, w_mean, atol=1e-6)
    np.testing.assert_allclose(var, w_var, atol=1e-6)
    block = wp.zeros(mk.BLOCK * nrow, dtype=wp.uint16, device=DEV)
    t = 3
    (g,) = _run(mk.zncc_cost(R, Wp), nrow, [*sums, stats[0], stats[1], t * nrow, 1e-4], [block])
    w = tw.zncc_cost(R, *want, mean, var, Wp, 1e-4)
    assert np.abs(g[t * nrow : (t + 1) * nrow].astype(int) - w).max() <= 1  # float32 vs float64 rounding: 1 unit
    assert np.all(w[tw._vertical(R, want[3], Wp, H) > 0] == mk.COST_SCALE)


def test_pack_block_matches_twin():
    rng = np.random.default_rng(2)
    N, D = 37, 3 * mk.BLOCK
    block = rng.integers(0, 1000, mk.BLOCK * N).astype(np.uint16)
    cost = rng.integers(0, 1000, N * D).astype(np.uint16)
    d_cost = wp.array(cost, device=DEV)
    wp.launch(mk.pack_block, dim=N, inputs=[wp.array(block, device=DEV), N, mk.BLOCK, D], outputs=[d_cost], device=DEV)
    np.testing.assert_array_equal(d_cost.numpy(), tw.pack_block(block, N, mk.BLOCK, D, cost))


def test_sgm_step_and_front_min_match_twins():
    rng = np.random.default_rng(3)
    H, W, R, D = 6, 9, 1, 2 * mk.BLOCK
    Wp = W + 2 * R
    cost = rng.integers(0, 1001, H * Wp * D).astype(np.uint16)
    image = rng.random((H + 2 * R) * Wp).astype(np.float32)
    for rows, K in ((True, W), (False, H)):
        for parity in (0, 1):
            L_prev = rng.integers(0, 3000, (max(H, W) + 2) * D)
            m_prev = rng.integers(0, 500, K + 2)
            jumps = rng.integers(40, 500, K).astype(np.float64)
            for dc in (-1, 0, 1) if rows else (1, -1):
                base, stride = (2 * Wp + R, 1) if rows else (R + 4, Wp)
                prev, shift = (-(Wp + dc), -dc) if rows else (-dc, 0)
                T_prev, T_cur = mk.L_TYPES[parity], mk.L_TYPES[1 - parity]
                L_cur = wp.zeros(len(L_prev), dtype=T_cur, device=DEV)
                inputs = [wp.array(cost, device=DEV), base, stride, shift, 40, wp.array(L_prev, dtype=T_prev, device=DEV),
                          wp.array(m_prev, dtype=wp.int64, device=DEV), wp.array(jumps, device=DEV)]  # fmt: skip
                wp.launch(mk.sgm_step(D, rows, parity), dim=K * D, inputs=inputs, outputs=[L_cur], device=DEV)
                L = tw.sgm_step(cost, base, stride, shift, D, 40, L_prev[: (K + 2) * D], m_prev, jumps)
                np.testing.assert_array_equal(L_cur.numpy()[D : (K + 1) * D].reshape(K, D), L)
                S0 = rng.integers(0, 20000, H * Wp * D).astype(np.uint16)
                S = wp.array(S0, device=DEV)
                m = wp.zeros(K + 2, dtype=wp.int64, device=DEV)
                out_jumps = wp.zeros(K, dtype=wp.float64, device=DEV)
                nxt = base + (Wp if rows else 1)
                inputs = [L_cur, base, stride, nxt, prev, R * Wp, _f32(image), 40, 500, 0.05, S]
                wp.launch(mk.sgm_front_min(D, parity), dim=K, inputs=inputs, outputs=[m, out_jumps], device=DEV)
                want_m, want_S, want_jumps = tw.sgm_front_min(L_cur.numpy(), D, K, base, stride, nxt, prev, R * Wp,
                                                              image, 40, 500, 0.05, S0)  # fmt: skip
                np.testing.assert_array_equal(m.numpy()[1:-1], want_m)
                np.testing.assert_array_equal(S.numpy(), want_S)
                np.testing.assert_array_equal(out_jumps.numpy(), want_jumps)


@pytest.mark.parametrize(
    "directions, aggregation, D",
    [
        (4, "fronts", 16),
        (8, "fronts", 16),
        (8, "int32", 16),
        (8, "packed", 16),
        (4, "packed", 48),
        (4, "scanlines", 80),
    ],
)  # scanlines up to 64 candidates sum their paths as sweepview.SUMS says; 80: a launch per path
def test_aggregation_matches_plain_sgm(directions, aggregation, D, monkeypatch):
    if aggregation in sweepview.SUM_FORMS:
        monkeypatch.setattr(sweepview, "SUMS", aggregation)
        aggregation = "scanlines"
    rng = np.random.default_rng(4 + directions)
    H, W, R = 7, 11, 2
    load_kernels(R, DEV, [(H, W, D)], aggregation)
    sw = _ViewSweep(H, W, D, R, wp.get_device(DEV))
    cost = rng.integers(0, 1001, (H, W, D))
    image = rng.random((H, W)).astype(np.float32)
    padded = np.zeros((H, W + 2 * R, D), np.uint16)
    padded[:, R : R + W] = cost
    sw.cost.assign(padded.ravel())
    sw.grey.assign(np.pad(image, R, mode="edge").ravel())
    params = SweepParameters(directions=directions, p1=40, p2=400, tau=0.05, aggregation=aggregation)
    sw._aggregate(params)
    got = sw.S.numpy().reshape(H, W + 2 * R, D)[:, R : R + W]
    want = tw.sgm_aggregate(cost, image, DIRECTIONS[:directions], 40, 400, 0.05)
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("dr, dc, D", [(0, 1, 16), (-1, 0, 48), (1, -1, 16), (-1, -1, 48)])
def test_scanline_kernel_matches_twin(dr, dc, D):
    rng = np.random.default_rng(9)
    H, W, R = 6, 8, 1  # D = 48: the candidate loop is not unrolled
    Wp = W + 2 * R
    cost = rng.integers(0, 1001, (H, W, D))
    image = rng.random((H, W)).astype(np.float32)
    padded = np.zeros((H, Wp, D), np.uint16)
    padded[:, R : R + W] = cost
    S = wp.zeros(H * Wp * D, dtype=wp.uint16, device=DEV)
    lines = H if dr == 0 else W if dc == 0 else H + W - 1
    inputs = [wp.array(padded.ravel(), device=DEV), _f32(np.pad(image, R, mode="edge")), W, H, R, dr, dc, 40, 400,
              0.05, wp.zeros(lines * D, dtype=wp.int32, device=DEV)]  # fmt: skip
    wp.launch(mk.sgm_scanline(D), dim=lines, inputs=inputs, outputs=[S], device=DEV)
    got = S.numpy().reshape(H, Wp, D)[:, R : R + W]
    np.testing.assert_array_equal(got, tw.sgm_scanline(cost, image, dr, dc, 40, 400, 0.05))


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("kernel", ["int32", "group-1", "group-4"])
@pytest.mark.parametrize("directions, D", [(8, 16), (4, 48), (8, mk.PATHS_MAX_PLANES)])
def test_all_paths_kernels_match_twin(directions, D, kernel, device):
    """Every path in one launch (L in registers; the GPU's aggregation), summed by int32
    atomics or by int64 atomics on packed words of 4 uint16 lanes: the plain sum over paths,
    on every device."""
    rng = np.random.default_rng(D + directions)
    H, W, R = 6, 9, 1
    Wp = W + 2 * R
    cost = rng.integers(0, 1001, (H, W, D))
    image = rng.random((H, W)).astype(np.float32)
    padded = np.zeros((H, Wp, D), np.uint16)
    padded[:, R : R + W] = cost
    paths, first = [], 0
    for dr, dc in DIRECTIONS[:directions]:
        paths.append((dr, dc, first))
        first += H if dr == 0 else W if dc == 0 else H + W - 1
    grey = wp.array(np.pad(image, R, mode="edge").ravel(), dtype=wp.float32, device=device)
    volume = wp.array(padded.ravel(), device=device)
    table = wp.array(np.array(paths, np.int32), dtype=wp.vec3i, device=device)
    if kernel == "int32":
        S = wp.zeros(H * Wp * D, dtype=wp.int32, device=device)
        inputs = [volume, grey, W, H, R, table, 40, 400, 0.05]
        wp.launch(mk.sgm_paths(D), dim=first, inputs=inputs, outputs=[S], device=device)
    else:
        S = wp.zeros(H * Wp * D, dtype=wp.uint16, device=device)
        inputs = [mk.as_words(volume), grey, W, H, R, table, 40, 400, 0.05]
        group = int(kernel[6:])  # threads of a warp on one scanline (warp shuffles: CUDA beyond 1)
        if group > 1 and device == "cpu":
            pytest.skip("a group of threads on one scanline shares values by CUDA warp shuffles")
        wp.launch(mk.sgm_paths_packed(D, group=group), dim=group * first, inputs=inputs, outputs=[mk.as_words(S)],
                  device=device)  # fmt: skip
    got = S.numpy().reshape(H, Wp, D)[:, R : R + W]
    np.testing.assert_array_equal(got, tw.sgm_aggregate(cost, image, DIRECTIONS[:directions], 40, 400, 0.05))


def test_a_group_of_threads_divides_the_words(monkeypatch):
    monkeypatch.setattr(sweepview, "GROUP", 8)
    assert sweepview._group(48, "cpu") == 1  # the CPU has no warp shuffles
    with pytest.raises(ValueError, match="group 8 must be a power of two ≤ 16 dividing 12 words"):
        mk.sgm_paths_packed(48, group=8)
    with pytest.raises(ValueError, match="group 3"):
        mk.sgm_paths_packed(48, group=3)


def test_words_view_a_uint16_volume_in_place():
    a = wp.array(np.arange(8, dtype=np.uint16), device=DEV)
    words = mk.as_words(a).numpy()
    assert words.dtype == np.int64 and words.tolist() == [0x0003000200010000, 0x0007000600050004]
    with pytest.raises(ValueError, match="multiples of 4"):
        mk.as_words(wp.zeros(6, dtype=wp.uint16, device=DEV))


@pytest.mark.parametrize("D", [2 * mk.BLOCK, 17 * mk.BLOCK])
def test_select_winner_and_structure_match_twins(D):
    rng = np.random.default_rng(5)
    H, W, R = 5, 8, 1  # 17 blocks: the block loop is not unrolled
    N = H * (W + 2 * R)
    S = rng.integers(0, 30000, N * D).astype(np.uint16)
    S.reshape(N, D)[0, :] = 7  # ties: the first index wins
    cost = rng.integers(0, 1001, N * D).astype(np.uint16)
    outs = [wp.empty(N, dtype=wp.float32, device=DEV) for _ in range(4)]
    got = _run(mk.select_winner(D), N, [wp.array(S, device=DEV), wp.array(cost, device=DEV)], outs)
    for g, w in zip(got, tw.select_winner(S, cost, D)):
        np.testing.assert_allclose(g, w, rtol=1e-6)
    var = rng.random(N) * 1e-3
    prior = rng.uniform(0.5, 1.0, H * W)
    outs2 = [wp.empty(H * W, dtype=wp.float32, device=DEV) for _ in range(2)]
    inputs = [*outs[:3], _f32(var), _f32(prior), W, R, 0.01, D, 1e-4, 0.15]
    got = _run(mk.winner_structure, H * W, inputs, outs2)
    want = tw.winner_structure(*(o.numpy() for o in outs[:3]), var.astype(np.float32), prior.astype(np.float32), W,
                               R, 0.01, D, 1e-4, 0.15)  # fmt: skip
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-5, atol=1e-6)


def test_lr_check_matches_twin():
    rng = np.random.default_rng(6)
    H, W = 8, 10
    A = np.eye(3) + rng.normal(0, 0.01, (3, 3))
    e = np.array([2.0, 0.3, 0.002])
    A_inv = np.linalg.inv(A)
    mu_a = rng.uniform(0.5, 1.5, H * W)
    mu_b = rng.uniform(0.5, 1.5, H * W)
    conf = rng.random(H * W)
    outs = [_f32(conf), wp.empty(H * W, dtype=wp.float32, device=DEV)]
    inputs = [_f32(mu_a), W, wp.mat33d(*A.ravel()), wp.vec3d(*e), _f32(mu_b), W, H, wp.mat33d(*A_inv.ravel()),
              wp.vec3d(*(-A_inv @ e)), 0.7]  # fmt: skip
    wp.launch(mk.lr_check, dim=H * W, inputs=inputs + [outs[0]], outputs=[outs[1]], device=DEV)
    c, err = tw.lr_check(mu_a.astype(np.float32), W, A, e, mu_b.astype(np.float32), W, H, A_inv, -A_inv @ e, 0.7,
                         conf.astype(np.float32))  # fmt: skip
    np.testing.assert_allclose(outs[1].numpy(), err, atol=1e-4)
    np.testing.assert_allclose(outs[0].numpy(), c, atol=1e-6)


def test_pyramid_kernels_match_twins():
    rng = np.random.default_rng(7)
    H, W = 9, 12
    colour = rng.integers(0, 256, (H, W, 3)).astype(np.uint8)
    grey = wp.empty(H * W, dtype=wp.float32, device=DEV)
    (g,) = _run(pk.grey_from_channels, H * W, [wp.array(colour.ravel(), device=DEV), 3, 1 / 255], [grey])
    np.testing.assert_allclose(g, tw.grey_from_channels(colour, 3, 1 / 255), atol=1e-6)
    image = rng.random(H * W)
    out = wp.empty((H + 4) * (W + 4), dtype=wp.float32, device=DEV)
    (g,) = _run(pk.pad_replicate, out.shape[0], [_f32(image), W, H, 2], [out])
    np.testing.assert_allclose(g, tw.pad_replicate(image, W, H, 2), atol=1e-7)
    coarse = wp.empty((H // 2) * (W // 2), dtype=wp.float32, device=DEV)
    (g,) = _run(pk.downsample2, coarse.shape[0], [_f32(image), W, W // 2], [coarse])
    np.testing.assert_allclose(g, tw.downsample2(image, W, W // 2), atol=1e-6)
    wide = wp.empty(H * W, dtype=wp.float64, device=DEV)
    (g,) = _run(pk.to_float64, H * W, [_f32(image)], [wide])
    np.testing.assert_array_equal(g, tw.to_float64(image))
    fine = wp.empty(H * W * 4, dtype=wp.float32, device=DEV)
    (g,) = _run(pk.upsample_prior, fine.shape[0], [_f32(image), W, H, 2 * W, -0.25], [fine])
    np.testing.assert_allclose(g, tw.upsample_prior(image, W, H, 2 * W, 2 * H, -0.25), atol=1e-6)


# ------------------------------------------------------------------ the matcher on a scene of known μ


def test_candidate_step_moves_at_most_max_step(scene):
    m = scene.model
    step = candidate_step(m.A_inf, m.epipole, 0.4, 1.6, 128, 96, 1.0)
    mu = np.arange(0.4, 1.6, step)
    v, u = np.mgrid[0:96:5, 0:128:5].astype(float)
    x = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], 1) @ m.A_inf.T
    q = x[:, None, :] + mu[None, :, None] * m.epipole
    moves = np.linalg.norm(np.diff(q[..., :2] / q[..., 2:], axis=1), axis=2)
    assert moves.max() <= 1.0 + 1e-9 and moves.max() > 0.9  # the bound is reached, not loose


def test_sweep_recovers_the_exact_mu_on_textured_pixels(scene, matched):
    m, res = matched
    for view, (mu, conf, gt, vis, flat) in enumerate(
        ((res.mu_i, res.conf_i, scene.mu_i, scene.visible_i, scene.flat_i),
         (res.mu_j, res.conf_j, scene.mu_j, scene.visible_j, scene.flat_j))
    ):  # fmt: skip
        g = m.geometry[view]
        err = np.linalg.norm(_transfer(g.A, g.e, mu) - _transfer(g.A, g.e, np.nan_to_num(gt)), axis=-1)
        textured = vis & ~flat
        good = conf > 0
        # measured (seed 3, 96×128, 4 paths): 91 % of the textured co-visible pixels accepted within 0.5 px
        # (seed 0, 128×160: 86-87 %)
        assert np.mean(good[textured] & (err[textured] < 0.5)) > 0.8
        # of the accepted textured pixels 96-97 % are within 0.5 px; the rest sit at depth edges (more than
        # R + 2 px from one: 96-98 % within 0.25 px, the worst 0.57 / 0.68 px; seed 0: 1.3 px)
        assert np.mean(err[good & textured] < 0.5) > 0.95
        assert np.median(err[good & textured]) < 0.1  # measured 0.037 px (seed 0: 0.025)


def test_sweep_recovers_the_exact_mu_of_the_ray_cast_corridor():
    """The ray-cast corridor (3.7°, 192 × 144) under its exact fit: on the textured pixels
    (9 × 9 grey σ > 5/255) whose matching window lies on one surface and is seen in
    view j — 31 % of view i — the matched μ_i against the exact μ_i, in px of transfer."""
    from scipy.ndimage import maximum_filter, minimum_filter, uniform_filter

    from vsynth.groundtruth import corridor_pair

    pair = corridor_pair(3.7, (192, 144))
    exact = pair.view_synthesis()
    m = SweepMatcher(exact.fit, (144, 192), (144, 192), device=DEV)
    res = m.match(pair.view_i.uint8(), pair.view_j.uint8())
    g = m.geometry[0]
    err = np.linalg.norm(_transfer(g.A, g.e, res.mu_i) - _transfer(g.A, g.e, exact.mu_i), axis=-1)
    grey = pair.view_i.grey().astype(np.float64)
    sigma = np.sqrt(np.maximum(uniform_filter(grey**2, 9) - uniform_filter(grey, 9) ** 2, 0))
    surface = pair.view_i.surface
    one_surface = maximum_filter(surface, 9) == minimum_filter(surface, 9)
    seen = minimum_filter(pair.visible_i2j.astype(np.uint8), 9) > 0
    pixels = (sigma > 5 / 255) & one_surface & seen
    assert pixels.mean() > 0.25  # measured 0.313
    e = err[pixels]
    # measured: 94.7 % within 0.5 px, 99.4 % within 1 px, median 0.134 px; the worst 7.7 px: all 53
    # pixels beyond 1 px (0.6 %) lie on the left wall, seen at a grazing angle (a fronto-parallel
    # window on a strongly slanted surface)
    assert np.mean(e < 0.5) > 0.92 and np.mean(e < 1.0) > 0.98
    assert np.median(e) < 0.2 and e.max() < 10.0


def _distance_to_depth_edges(card):
    edge = np.zeros(card.shape, bool)
    edge[:, 1:] |= card[:, 1:] != card[:, :-1]
    edge[:, :-1] |= card[:, 1:] != card[:, :-1]
    edge[1:] |= card[1:] != card[:-1]
    edge[:-1] |= card[1:] != card[:-1]
    return cv2.distanceTransform((~edge).astype(np.uint8), cv2.DIST_L2, 5)


def test_lr_check_rejects_occluded_pixels(scene, matched):
    m, res = matched
    R = m.params.radius
    for conf, vis, gt, card in (
        (res.conf_i, scene.visible_i, scene.mu_i, scene.card_i),
        (res.conf_j, scene.visible_j, scene.mu_j, scene.card_j),
    ):
        occluded = ~vis & np.isfinite(gt)
        assert occluded.sum() > 200
        accepted = occluded & (conf > 0)
        # measured 57-58 % rejected here (seed 0: 64-83 %); those accepted lie in the band where the
        # window straddles the occluding edge (the nearer surface "fattens" by about the window
        # radius, in both views consistently, which no left–right check sees): at most R + 2 px
        # from a depth edge here (seed 0: R + 3.2)
        assert np.mean(conf[occluded] > 0) < 0.5
        assert _distance_to_depth_edges(card)[accepted].max() <= R + 3


def _off_plane_model(model, shape, slopes):
    """The model under A∞ + e vᵀ, another homography of the same F (as an estimated A∞ is): every μ
    loses vᵀx, v rising by ``slopes`` × the sparse μ span across the image."""
    from types import SimpleNamespace

    H, W = shape
    span = np.ptp(model.mu[model.inliers])
    v = span * np.array([slopes[0] / W, slopes[1] / H, 0.0])
    x = np.column_stack([model.x_i, np.ones(len(model.x_i))])
    return v, SimpleNamespace(A_inf=model.A_inf + np.outer(model.epipole, v), epipole=model.epipole, x_i=model.x_i,
                              x_j=model.x_j, inliers=model.inliers, mu=model.mu - x @ v)  # fmt: skip


def test_the_sweep_tilts_out_a_plane_added_to_the_infinite_homography(scene, matched):
    m, res = matched
    v, off = _off_plane_model(scene.model, scene.image_i.shape, (3.0, -2.0))
    flat = SweepMatcher(off, scene.image_i.shape, scene.image_j.shape, SweepParameters(tilt=False), DEV)
    tilted = SweepMatcher(off, scene.image_i.shape, scene.image_j.shape, device=DEV)
    true, untilted, got = (x.geometry[0].candidates for x in (m, flat, tilted))
    assert untilted > 3 * true  # the added plane widens the constant range ...
    assert got < 1.2 * true  # ... and the tilt takes it out
    assert tilted.plan[0][1][0][2] < flat.plan[0][1][0][2]
    r = tilted.match(scene.image_i, scene.image_j)
    err = np.linalg.norm(_transfer(off.A_inf, off.epipole, r.mu_i) - _transfer(m.geometry[0].A, m.geometry[0].e,
                         np.nan_to_num(scene.mu_i)), axis=-1)  # fmt: skip
    textured, good = scene.visible_i & ~scene.flat_i, r.conf_i > 0
    assert np.mean(good[textured] & (err[textured] < 0.5)) > 0.8  # as under the true A∞; measured 0.91
    assert np.median(err[good & textured]) < 0.1  # measured 0.035 px


def test_a_tilted_sweep_goes_coarse_to_fine(scene, matched):
    m, _ = matched
    _, off = _off_plane_model(scene.model, scene.image_i.shape, (3.0, -2.0))
    fine = SweepMatcher(off, scene.image_i.shape, scene.image_j.shape, SweepParameters(levels=1), DEV)
    assert fine.levels == 1 and np.any(fine.geometry[0].tilt != 0)
    r = fine.match(scene.image_i, scene.image_j)
    err = np.linalg.norm(_transfer(off.A_inf, off.epipole, r.mu_i) - _transfer(m.geometry[0].A, m.geometry[0].e,
                         np.nan_to_num(scene.mu_i)), axis=-1)  # fmt: skip
    textured, good = scene.visible_i & ~scene.flat_i, r.conf_i > 0
    assert np.mean(good[textured] & (err[textured] < 0.5)) > 0.75  # measured 0.87, median 0.056 px


def test_a_tilt_that_saves_little_is_not_taken(scene, matched):
    m, _ = matched
    _, off = _off_plane_model(scene.model, scene.image_i.shape, (0.2, 0.1))
    tilted = SweepMatcher(off, scene.image_i.shape, scene.image_j.shape, device=DEV)
    assert np.all(tilted.geometry[0].tilt == 0) and np.all(tilted.geometry[1].tilt == 0)


def test_plane_prior_matches_its_twin_at_every_level():
    from vsynth.sweepplan import _Geometry, _level_similarity

    rng = np.random.default_rng(7)
    g = _Geometry(np.eye(3), np.ones(3), 0.3, 0.9, 0.01, rng.normal(0, 0.01, 3))
    for level, (H, W) in enumerate(((12, 20), (6, 10), (3, 5))):
        prior = wp.empty(H * W, dtype=wp.float32, device=DEV)
        (got,) = _run(pk.plane_prior, H * W, [W, wp.vec3d(*g.origin(level))], [prior])
        r, c = np.divmod(np.arange(H * W), W)
        full = np.linalg.inv(_level_similarity(level)) @ np.stack([c, r, np.ones(H * W)])  # full-resolution pixels
        np.testing.assert_allclose(got, g.tilt @ full + g.lo, rtol=1e-6, atol=1e-7)


def test_coarse_to_fine_agrees_with_the_full_sweep(scene, matched):
    m, res = matched
    fine = SweepMatcher(scene.model, scene.image_i.shape, scene.image_j.shape, SweepParameters(levels=1), DEV)
    assert fine.levels >= 1 and fine.plan[-1][1][0][2] == 16
    r2 = fine.match(scene.image_i, scene.image_j)
    g = m.geometry[0]
    both = (res.conf_i > 0) & (r2.conf_i > 0) & scene.visible_i & ~scene.flat_i
    d = np.linalg.norm(_transfer(g.A, g.e, res.mu_i) - _transfer(g.A, g.e, r2.mu_i), axis=-1)
    assert np.mean(d[both] < 0.5) > 0.95


def _allocated_bytes(matcher) -> int:
    """Bytes of every Warp array the matcher's per-level buffers hold."""
    total = 0
    for sweep in matcher._sweeps.values():
        for value in vars(sweep).values():
            for a in value if isinstance(value, list) else [value]:
                if isinstance(a, wp.array):
                    total += a.size * wp.types.type_size_in_bytes(a.dtype)
    return total


def test_memory_bytes_counts_every_buffer_of_every_level(scene, matched, monkeypatch):
    m, res = matched
    assert m.memory_bytes() == _allocated_bytes(m) == res.info["memory_bytes"]
    monkeypatch.setattr(sweepview, "SUMS", "int32")
    apart = SweepMatcher(scene.model, scene.image_i.shape, scene.image_j.shape, SweepParameters(aggregation="scanlines"),
                         DEV)  # fmt: skip
    got = apart.match(scene.image_i, scene.image_j)
    assert apart.memory_bytes() == _allocated_bytes(apart)
    np.testing.assert_array_equal(got.mu_i, m.match(scene.image_i, scene.image_j).mu_i)
    fine = SweepMatcher(scene.model, scene.image_i.shape, scene.image_j.shape, SweepParameters(levels=1), DEV)
    fine.match(scene.image_i, scene.image_j)
    assert len(fine._sweeps) == 4  # two views × two levels, all kept
    assert fine.memory_bytes() == _allocated_bytes(fine)


def test_parameters_and_images_are_checked(scene):
    with pytest.raises(InvalidInput, match="directions"):
        SweepParameters(directions=6).checked()
    with pytest.raises(InvalidInput, match="overflow"):
        SweepParameters(p2=9000).checked()
    with pytest.raises(InvalidInput, match="band"):
        SweepParameters(band=10).checked()
    for change, message in [
        (dict(mu_range_i=(1.0, 0.5)), r"mu_range_i: expected None or finite \(lo, hi\) with lo < hi, got \(1.0, 0.5\)"),
        (dict(mu_range_j=(0.0, np.inf)), "mu_range_j: expected None or finite"),
        (dict(mu_range_j=(0.0,)), "mu_range_j: expected None or finite"),
        (dict(margin=-0.1), r"margin: expected a finite number >= 0, got -0.1"),
        (dict(margin=np.nan), "margin: expected a finite number"),
        (dict(percentiles=(99.0, 1.0)), r"percentiles: expected \(lo, hi\) with 0 <= lo < hi <= 100"),
        (dict(percentiles=(-1.0, 50.0)), "percentiles"),
        (dict(percentiles=(1.0, 101.0)), "percentiles"),
        (dict(max_pixels=0), "max_pixels: expected an integer >= 1, got 0"),
        (dict(max_pixels=1e6), "max_pixels: expected an integer >= 1, got 1000000.0"),
        (dict(levels=-1), "levels: expected an integer >= 0, got -1"),
        (dict(levels=1.5), "levels: expected an integer >= 0, got 1.5"),
        (dict(max_planes=512.0), "max_planes: expected an integer"),
        (dict(tilt="yes"), "tilt: expected True or False, got .yes."),
    ]:
        with pytest.raises(InvalidInput, match=message):
            SweepParameters(**change).checked()
    assert SweepParameters(mu_range_i=(0.0, 0.5), levels=0, margin=0.0, percentiles=(0, 100)).checked()
    m = SweepMatcher(scene.model, scene.image_i.shape, scene.image_j.shape, device=DEV)
    with pytest.raises(InvalidInput, match="image_j"):
        m.match(scene.image_i, scene.image_j[:-1])
    bad = scene.image_i.copy()
    bad[3, 4] = np.nan
    with pytest.raises(InvalidInput, match="NaN"):
        m.match(bad, scene.image_j)
    signed = scene.image_i.astype(np.float32) * 2 - 1  # [-1, 1]: its negative greys read as "outside view b"
    with pytest.raises(InvalidInput, match=r"image_i: expected float pixels in \[0, 1\], got values in \[-"):
        m.match(signed, scene.image_j)
    with pytest.raises(InvalidInput, match=r"image_j: expected float pixels in \[0, 1\], got values in \[0.1, 1.9\]"):
        m.match(scene.image_i, scene.image_j.astype(np.float32) * 2)


@pytest.mark.parametrize("device", DEVICES)
def test_a_second_match_leaves_the_first_result_alone(scene, device):
    """The sweep's buffers (and on CUDA the page-locked result the fields are downloaded
    through) serve every match: a result holds copies of them, not views."""
    m = SweepMatcher(scene.model, scene.image_i.shape, scene.image_j.shape, device=device)
    first = m.match(scene.image_i, scene.image_j)
    kept = [a.copy() for a in (first.mu_i, first.conf_i, first.mu_j, first.conf_j)]
    m.match(scene.image_j[:, ::-1].copy(), scene.image_i[:, ::-1].copy())  # another pair, the same shapes
    assert all(np.array_equal(a, b) for a, b in zip(kept, (first.mu_i, first.conf_i, first.mu_j, first.conf_j)))


@pytest.mark.parametrize("device", DEVICES)
def test_a_device_result_holds_the_numpy_one(scene, device):
    """output="device": the same six fields, as new (H, W) arrays on the matcher's device."""
    m = SweepMatcher(scene.model, scene.image_i.shape, scene.image_j.shape, device=device)
    host = m.match(scene.image_i, scene.image_j)
    kept = m.match(scene.image_i, scene.image_j, output="device")
    for name in ("mu_i", "conf_i", "mu_j", "conf_j", "lr_error_i", "lr_error_j"):
        field = getattr(kept, name)
        assert isinstance(field, wp.array) and field.device == wp.get_device(device)
        np.testing.assert_array_equal(field.numpy(), getattr(host, name))
    with pytest.raises(InvalidInput, match=r"output: expected one of \('numpy', 'device'\), got 'torch'"):
        m.match(scene.image_i, scene.image_j, output="torch")


@pytest.mark.parametrize("device", DEVICES)
def test_device_images_match_as_numpy_ones(scene, device):
    """Images already on the matcher's device (Warp arrays, uint8 or float32, grey or colour)
    are read in place and give the fields of the same pixels given as NumPy arrays."""
    m = SweepMatcher(scene.model, scene.image_i.shape, scene.image_j.shape, device=device)
    grey = [
        np.asarray(im, np.float32) / (255.0 if im.dtype == np.uint8 else 1.0) for im in (scene.image_i, scene.image_j)
    ]
    levels = [np.round(g * 255).astype(np.uint8) for g in grey]
    names = ("mu_i", "conf_i", "mu_j", "conf_j", "lr_error_i", "lr_error_j")
    for pair in (grey, [np.repeat(g[..., None], 3, axis=2) for g in grey], levels):
        host = m.match(*pair)
        got = m.match(*(wp.array(g, device=device) for g in pair))
        for name in names:
            np.testing.assert_array_equal(getattr(got, name), getattr(host, name))
    # float64 host images: as their float32 values
    wide, narrow = m.match(*(g.astype(np.float64) for g in grey)), m.match(*grey)
    for name in names:
        np.testing.assert_array_equal(getattr(wide, name), getattr(narrow, name))


def test_device_images_of_the_wrong_kind_are_refused(scene):
    m = SweepMatcher(scene.model, scene.image_i.shape, scene.image_j.shape, device=DEV)
    g = np.asarray(scene.image_i, np.float32) / (255.0 if scene.image_i.dtype == np.uint8 else 1.0)
    good = wp.array(g, dtype=wp.float32, device=DEV)
    with pytest.raises(InvalidInput, match=r"image_j: expected uint8 or float32 pixels on the device, got float64"):
        m.match(good, wp.array(g.astype(np.float64), dtype=wp.float64, device=DEV))
    with pytest.raises(InvalidInput, match=r"image_i: expected \(\d+, \d+\) pixels \(H, W\), got"):
        m.match(wp.array(g[:-1], dtype=wp.float32, device=DEV), good)
    with pytest.raises(InvalidInput, match="image_i: expected an \\(H, W\\) or \\(H, W, C\\) image with C in 1, 3, 4"):
        m.match(wp.array(np.zeros((*g.shape, 2), np.float32), dtype=wp.float32, device=DEV), good)
    with pytest.raises(InvalidInput, match="image_i: expected a contiguous array"):
        m.match(wp.array(np.zeros((g.shape[0], 2 * g.shape[1]), np.float32), dtype=wp.float32, device=DEV)[:, ::2],
                good)  # fmt: skip
    with pytest.raises(InvalidInput, match="image_i: expected a Warp array, a PyTorch tensor or a DLPack exporter"):
        m.match(object(), good)


def test_a_match_into_a_given_result_writes_its_arrays(scene, matched):
    """out=: the fields land in the given arrays (no allocation), the same as a new result."""
    m, _ = matched
    fresh = m.match(scene.image_i, scene.image_j)
    out = m.empty_result()
    arrays = [out.mu_i, out.conf_i, out.mu_j, out.conf_j, out.lr_error_i, out.lr_error_j]
    got = m.match(scene.image_i, scene.image_j, out=out)
    assert got is out and got.info["levels"] == fresh.info["levels"]
    for a, name in zip(arrays, ("mu_i", "conf_i", "mu_j", "conf_j", "lr_error_i", "lr_error_j")):
        assert getattr(out, name) is a
        np.testing.assert_array_equal(a, getattr(fresh, name))
    out.conf_j = out.conf_j[:, :-1]
    with pytest.raises(InvalidInput, match=r"out: conf_j must be a writeable C-contiguous float32 array of shape"):
        m.match(scene.image_i, scene.image_j, out=out)
    with pytest.raises(InvalidInput, match='out: given with output "device"'):
        m.match(scene.image_i, scene.image_j, output="device", out=m.empty_result())
    with pytest.raises(InvalidInput, match="out: expected a SweepResult"):
        m.match(scene.image_i, scene.image_j, out={})
