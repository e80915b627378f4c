"""The image renderer: splatting kernels against their float64 twins, exact renders of
planar scenes, the render-loop API."""

import numpy as np
import pytest
import warp as wp
from conftest import DEVICES

import vsynth
from vsynth import InvalidInput, gather_twins, kernels
from vsynth import splat_twins as twins
from vsynth.exposure import vignetting
from vsynth.groundtruth import corridor_pair
from vsynth.motion import transfer_matrices
from vsynth.splat import VISIBILITY, RenderPlan, check_frame_times, exposure_at, lens_of, render_view

# ------------------------------------------------------------------ scenes


def translation(shift_u: float, shift_v: float = 0.0) -> np.ndarray:
    """M of a camera translated parallel to its image plane: x(t) = x + t·μ·(shift_u, shift_v)."""
    M = np.eye(4)
    M[:2, 3] = shift_u, shift_v
    return M


def texture(rng, shape, channels=3, dtype=np.float32):
    """A smooth random image in [0.1, 0.9] (uint8: 25 … 230)."""
    h, w = shape
    c, r = np.meshgrid(np.arange(w), np.arange(h))
    out = np.empty((h, w, channels))
    for k in range(channels):
        a, b, p = rng.uniform(0.1, 0.5, 3)
        out[..., k] = 0.5 + 0.2 * np.sin(a * c + p) + 0.2 * np.cos(b * r - p)
    out = out[..., 0] if channels == 1 else out
    return (out * 255).round().astype(np.uint8) if dtype == np.uint8 else out.astype(np.float32)


def gathered(plan) -> np.ndarray:
    """The gathering twin pipeline's frame of a plan just rendered (its sources' positions,
    matrices, weights and exposure are those of its t), in the output's shape."""
    C = plan.channels
    equal = [(np.ones(C), np.zeros(C))] * 2
    gains = equal if plan.exposure is None else exposure_at(*plan.exposure, plan.t)
    sources = [[a.numpy() for a in v["uvzq"]] for v in plan._views]
    views = [(v["image"][0].numpy().reshape(v["n"], C).astype(np.float64), v["mu"].numpy(), v["conf"].numpy(),
              v["shape"], *g) for v, g in zip(plan._views, gains)]  # fmt: skip
    _, weights, _, inverses = plan._host_views[plan._slot]
    top = 255.0 if plan.dtype == np.uint8 else 3.0e38
    out = gather_twins.render(sources, views, inverses, weights, plan.shape, plan.z_tolerance, VISIBILITY, plan.fill,
                              plan.dtype, plan.vignetting, top)  # fmt: skip
    return out.reshape(plan.output.shape)


def near_square(shape=(40, 60), box=(12, 28, 18, 38), mu_near=2.0):
    """A far plane (μ = 1, blue) and a nearer square (μ = mu_near, red): images and μ."""
    h, w = shape
    image = np.zeros((h, w, 3), np.float32)
    image[..., 2] = 0.8
    mu = np.ones(shape, np.float32)
    r0, r1, c0, c1 = box
    image[r0:r1, c0:c1] = (0.9, 0.1, 0.0)
    mu[r0:r1, c0:c1] = mu_near
    return image, mu


@pytest.fixture(scope="module")
def small_corridor():
    """The ray-cast corridor (vsynth.groundtruth) at 128×96, its exact fit and μ fields."""
    pair = corridor_pair(3.7, size=(128, 96))
    exact = pair.view_synthesis()
    mu_i, mu_j = exact.mu_i.astype(np.float32), exact.mu_j.astype(np.float32)
    return pair, exact.fit, pair.view_i.image, pair.view_j.image, mu_i, mu_j


# ------------------------------------------------------------------ kernels against twins


def _launch(kernel, dim, inputs):
    wp.launch(kernel, dim=dim, inputs=inputs, device="cpu")


def test_transform_matches_twin(rng, small_corridor):
    _, model, *_ = small_corridor
    h, w, out = 30, 41, (33, 37)
    mu = rng.uniform(0.2, 2.0, h * w).astype(np.float32)
    mu[::17] = -0.5  # behind view i: takes no part
    mu[5] = 0.0  # at infinity: takes part
    conf = rng.uniform(0, 1, h * w).astype(np.float32)
    conf[::13] = 0.0
    for t in (0.0, 0.4, 1.3):
        m = transfer_matrices(model.M, t)[0]
        mats = wp.array(np.stack([m, m]), dtype=kernels.transfer.mat34d)
        weights = wp.array([0.7, 0.3], dtype=wp.float32)
        uvzq = [wp.empty(h * w, dtype=wp.float32) for _ in range(4)]
        first = 41  # a launch over a slice: its pixels know their index
        inputs = [wp.array(mu[first:]), wp.array(conf[first:]), mats, weights, 1, float(first), float(w), 1 / w]
        _launch(kernels.transform_pixels, h * w - first, [*inputs, float(out[1]), float(out[0]), *uvzq])
        got = [a.numpy()[: h * w - first] for a in uvzq]
        want = [a[first:] for a in twins.transform_pixels(mu, conf, m, 0.3, w, out)]
        valid = want[2] >= 0
        np.testing.assert_array_equal(got[2] >= 0, valid)
        # float32 storage of pixel positions up to ~2e3 px: worst seen 6e-5 px
        np.testing.assert_allclose(got[0], want[0], atol=1e-3)
        np.testing.assert_allclose(got[1], want[1], atol=1e-3)
        np.testing.assert_allclose(got[2][valid], want[2][valid], rtol=1e-6)  # float32 rounding
        np.testing.assert_allclose(got[3], want[3], rtol=1e-6)


def _random_splats(rng, n, out_shape):
    h, w = out_shape
    u = rng.uniform(-3, w + 3, n).astype(np.float32)
    v = rng.uniform(-3, h + 3, n).astype(np.float32)
    z = rng.uniform(0.5, 2.0, n).astype(np.float32)
    z[::11] = -1.0  # takes no part
    u[::29] = np.nan
    q = rng.uniform(0.1, 1.0, n).astype(np.float32)
    return u, v, z, q


def test_depth_matches_twin(rng):
    out = (23, 31)
    u, v, z, _ = _random_splats(rng, 3000, out)
    zbuf = wp.zeros(out[0] * out[1], dtype=wp.float32)
    _launch(kernels.splat_depth, len(u), [wp.array(u), wp.array(v), wp.array(z), out[1], out[0], zbuf])
    expected = twins.splat_depth(u, v, z, out)
    np.testing.assert_array_equal(zbuf.numpy(), expected)  # the max of float32 values: exact
    other = wp.array(rng.uniform(0, 2, zbuf.shape[0]).astype(np.float32))
    want = twins.merge_depth(zbuf.numpy(), other.numpy())
    _launch(kernels.merge_depth, zbuf.shape[0], [zbuf, other])
    np.testing.assert_array_equal(zbuf.numpy(), want)


@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
@pytest.mark.parametrize("lens_k", [None, (-0.3, 0.1)])
def test_colour_and_normalise_match_twins(rng, channels, dtype, lens_k):
    """The colour kernels against their twins, with and without vignetting (k₁, k₂)."""
    out = (21, 26)
    n = 2500
    u, v, z, q = _random_splats(rng, n, out)
    source = (50, 50)  # the n sources as an image (its vignetting)
    rows, cols = np.divmod(np.arange(n), 50)
    v_src = None if lens_k is None else vignetting(lens_k, source, cols, rows)
    rows, cols = np.divmod(np.arange(out[0] * out[1]), out[1])
    v_out = None if lens_k is None else vignetting(lens_k, out, cols, rows)
    image = (rng.integers(0, 256, (n, channels)) if dtype == np.uint8 else rng.random((n, channels))).astype(dtype)
    if dtype == np.uint8:
        image[rng.random((n, channels)) < 0.1] = 255  # clipped channels: at least the output's 255 where they land
    zbuf = twins.splat_depth(u, v, z, out).astype(np.float32)
    k = kernels.colour_kernels(channels)
    acc = wp.zeros(out[0] * out[1], dtype=k.vec)
    inputs = [wp.array(a) for a in (u, v, z, q)] + [wp.array(image.ravel())]
    gain, offset = rng.uniform(0.5, 1.5, channels), rng.uniform(-0.1, 0.1, channels) * (255 if dtype == np.uint8 else 1)
    gain[0] = 0.7  # a darker view: its clipped channels stay clipped
    exposure = np.zeros((4, channels + 1), np.float32)
    exposure[0, :channels], exposure[2, :channels], exposure[3, :channels] = 1.0, gain, offset  # view 1 scaled
    gains = wp.array(exposure, dtype=k.vec)
    lens_out = lens_of(lens_k, out)
    inv_v = wp.array(np.ones(1, np.float32) if lens_k is None else (1 / v_src).astype(np.float32))
    top = 255.0 if dtype == np.uint8 else 3e38
    _launch(k.splat_colour, n, [*inputs, gains, 1, inv_v, int(lens_k is not None), top, lens_out, out[1], out[0], 0.05,
                                wp.array(zbuf), acc])  # fmt: skip
    floor = None
    if dtype == np.uint8:
        floor = twins.clipped_floor(u, v, None if lens_k is None else lambda x, y: vignetting(lens_k, out, x, y))
    want = twins.splat_colour(u, v, z, q, image, out, 0.05, zbuf, exposure[2, :channels], exposure[3, :channels],
                              v_src, floor)  # fmt: skip
    if dtype == np.uint8:  # the clipping did something
        plain = twins.splat_colour(u, v, z, q, image, out, 0.05, zbuf, exposure[2, :channels], exposure[3, :channels],
                                   v_src)  # fmt: skip
        assert not np.allclose(plain, want)
    np.testing.assert_allclose(acc.numpy(), want, rtol=1e-5, atol=1e-4)  # float32 sums of <= ~40 terms
    # normalise, over both lanes (the second lane: the same accumulator again)
    shapes = twins.pyramid_shapes(out)
    (h1, w1), P1 = shapes[1], shapes[1][0] * shapes[1][1]
    acc_b = wp.array(acc.numpy(), dtype=k.vec)
    img_out = wp.zeros(out[0] * out[1] * channels, dtype=wp.uint8 if dtype == np.uint8 else wp.float32)
    level1, reached = wp.zeros(P1, dtype=k.vec), wp.zeros(P1, dtype=wp.uint8)
    offset, lo, hi = (0.5, 0.0, 255.0) if dtype == np.uint8 else (0.0, -3e38, 3e38)
    for first, count in ((0, P1 // 2), (P1 // 2, P1 - P1 // 2)):  # two launches over halves
        inputs = [acc, acc_b, 2, out[1], out[0], w1, first, offset, lo, hi, lens_out, img_out, level1, reached]
        _launch(k.normalise, count, inputs)
    image0, want1, want_bits = twins.normalise(2.0 * want, out, dtype, v_out)
    tol = 1 if dtype == np.uint8 else 1e-5  # float32 normalisation: rounding may go either way
    np.testing.assert_allclose(img_out.numpy().reshape(image0.shape).astype(float), image0, atol=tol)
    np.testing.assert_allclose(level1.numpy(), want1, rtol=1e-5, atol=1e-4)
    np.testing.assert_array_equal(reached.numpy(), want_bits)
    assert not acc.numpy().any() and not acc_b.numpy().any()  # cleared for the next frame
    # push–pull and the hole fill
    levels = [level1] + [wp.zeros(a * b, dtype=k.vec) for a, b in shapes[2:]]
    for i in range(1, len(levels)):
        (hf, wf), (hc, wc) = shapes[i], shapes[i + 1]
        _launch(k.pull, hc * wc, [levels[i - 1], wf, hf, wc, 0, levels[i]])
    for i in range(len(levels) - 1, 0, -1):
        (hf, wf), (hc, wc) = shapes[i], shapes[i + 1]
        half = hf * wf // 2  # two launches over halves
        _launch(k.push, half, [levels[i], wc, hc, wf, 0, levels[i - 1]])
        _launch(k.push, hf * wf - half, [levels[i], wc, hc, wf, half, levels[i - 1]])
    filled = twins.push_pull(want1, shapes[1:])
    np.testing.assert_allclose(level1.numpy(), filled, rtol=1e-5, atol=1e-4)
    _launch(k.fill_holes, P1, [reached, level1, w1, h1, out[1], 0, offset, lo, hi, lens_out, img_out])
    want_img = twins.fill_holes(want_bits, filled, (h1, w1), image0, v_out)
    np.testing.assert_allclose(img_out.numpy().reshape(image0.shape).astype(float), want_img, atol=tol)


def test_inverse_depth_matches_twin(rng):
    out = (23, 31)
    u, v, z, q = _random_splats(rng, 3000, out)
    zbuf = twins.splat_depth(u, v, z, out).astype(np.float32)
    zacc = wp.zeros(out[0] * out[1], dtype=wp.vec2f)
    _launch(kernels.splat_inverse_depth, len(u), [*(wp.array(a) for a in (u, v, z, q)), out[1], out[0], 0.02,
                                                  wp.array(zbuf), zacc])  # fmt: skip
    want = gather_twins.splat_inverse_depth(u, v, z, q, out, 0.02, zbuf)
    assert (want[:, 1] > 0).mean() > 0.5
    np.testing.assert_allclose(zacc.numpy(), want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("channels", [1, 3, 4])
@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
@pytest.mark.parametrize("lens_k", [None, (-0.3, 0.1)])
@pytest.mark.parametrize("lanes", [1, 2])
def test_gather_colour_matches_twin(rng, channels, dtype, lens_k, lanes):
    """Random inverse depths (a quarter of the pixels unreached), two views of other sizes
    under random perspective maps, μ fields that agree with the back-projected points at about
    half of them, random confidences, exposures and clipped pixels."""
    C, out = channels, (19, 23)
    P = out[0] * out[1]
    shapes = [(21, 26), (17, 20)]
    rows, cols = np.divmod(np.arange(P), out[1])
    z = rng.uniform(0.6, 1.4, P)
    zsum = np.stack([z, np.ones(P)], 1) * rng.uniform(0.2, 2.0, (P, 1))
    zsum[rng.random(P) < 0.25] = 0.0
    inverses, views, args = [], [], []
    for h, w in shapes:
        N = np.eye(4)
        N[:2, 3] = rng.uniform(-2, 2, 2)
        N[3, :3] = rng.uniform(-0.01, 0.01, 3)
        N[:3, :3] += rng.uniform(-0.03, 0.03, (3, 3))
        N[:2, :2] *= (h / out[0], w / out[1])
        inverses.append(N)
        X = N @ np.stack([cols, rows, np.ones(P), z])  # where the points fall in the view, and their μ
        mu = rng.uniform(0.5, 1.5, h * w)
        near = np.floor(X[1] / X[2] + 0.5).astype(int) * w + np.floor(X[0] / X[2] + 0.5).astype(int)
        inside = (near >= 0) & (near < h * w) & (rng.random(P) < 0.5)
        mu[near[inside]] = (X[3] / X[2])[inside] * (1 + rng.uniform(-0.03, 0.03, inside.sum()))  # seen: agree
        image = rng.uniform(0, 1, (h * w, C))
        if dtype == np.uint8:
            image = (image * 255).round()
            image[: 2 * w] = 255  # clipped rows
        conf = rng.uniform(0, 1, h * w)
        gain, offset = rng.uniform(0.8, 1.2, C), rng.uniform(-0.05, 0.05, C) * (255 if dtype == np.uint8 else 1)
        views.append((image, mu, conf, (h, w), gain, offset))
        lens = lens_of(lens_k, (h, w))
        args += [wp.array(image.astype(dtype).ravel()), wp.array(mu.astype(np.float32)),
                 wp.array(conf.astype(np.float32)), w, h, lens]  # fmt: skip
    weights = np.array([0.4, 0.6])
    top = 255.0 if dtype == np.uint8 else 3.0e38
    kg = kernels.gather_kernels(C)
    vec = kg.vec
    exposure = np.zeros((4, C + 1), np.float32)
    exposure[0::2, :C] = [v[4] for v in views]
    exposure[1::2, :C] = [v[5] for v in views]
    split = [zsum.astype(np.float32) / lanes] * lanes  # the lanes' sums add up to zsum
    zacc = [wp.array(a, dtype=wp.vec2f) for a in split]
    acc = wp.zeros(P, dtype=vec)
    inputs = [zacc[0], zacc[-1], lanes, out[1], 0, wp.array(np.array(inverses), dtype=kernels.mat44d),
              wp.array(weights.astype(np.float32)), wp.array(exposure, dtype=vec), 2, *args, top,
              lens_of(lens_k, out), 0.05, acc]  # fmt: skip
    _launch(kg.gather_colour, P, inputs)
    want = gather_twins.gather_colour(zsum, out, views, inverses, weights, 0.05, top, lens_k)
    got = acc.numpy()
    assert 0.2 < (want[:, C] > 0).mean() < 0.9  # both branches: seen and not
    scale = 255.0 if dtype == np.uint8 else 1.0
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4 * scale)
    assert not np.any(zacc[0].numpy()) and not np.any(zacc[-1].numpy())  # cleared for the next frame


@pytest.mark.parametrize("resample", ["splat", "gather"])
@pytest.mark.parametrize("threads", [1, 2])
def test_plan_matches_the_twin_pipeline(rng, threads, resample):
    h, w = 29, 35
    image = rng.integers(0, 256, (h, w, 3)).astype(np.uint8)
    mu = rng.uniform(0.5, 1.5, (h, w)).astype(np.float32)
    M = translation(3.0, 1.0)
    M[2, 3], M[0, 1] = 0.01, 0.02  # a little perspective and shear
    conf = rng.uniform(0, 1, (h, w)).astype(np.float32)
    second = dict(image_j=image[::-1].copy(), mu_j=mu[::-1].copy())
    plan = RenderPlan(M, image, mu, conf_i=conf, threads=threads, device="cpu", resample=resample, **second)
    for t in (0.0, 0.3, 0.7, 1.0):
        got = plan.render(t).numpy()
        sources = [[a.numpy() for a in v["uvzq"]] + [v["image"][0].numpy().reshape(h * w, 3)] for v in plan._views]
        want = (
            twins.render(sources, (h, w), plan.z_tolerance, True, np.uint8) if resample == "splat" else gathered(plan)
        )
        np.testing.assert_array_equal(got, want)  # worst seen: 0 grey levels apart


@pytest.mark.parametrize("resample", ["splat", "gather"])
@pytest.mark.parametrize("threads", [1, 2])
def test_vignetting_matches_the_twin_pipeline(rng, threads, resample):
    """With vignetting (k₁, k₂): the twin pipeline with V at the source pixels (one view on two
    lanes: halves, the kernels' index0) and at the output's, views of different sizes; with
    M = I the one view comes back as it is (V / V)."""
    h, w, k = 29, 35, (-0.3, 0.08)
    image = (rng.integers(0, 256, (h, w, 4)) / 255).astype(np.float32)
    mu = rng.uniform(0.5, 1.5, (h, w)).astype(np.float32)
    M = translation(3.0, 1.0)
    M[2, 3] = 0.01
    out = (27, 33)

    def at(shape):
        rows, cols = np.divmod(np.arange(shape[0] * shape[1]), shape[1])
        return vignetting(k, shape, cols, rows)

    second = dict(image_j=image[2:, 1:][::-1].copy(), mu_j=mu[2:, 1:][::-1].copy())
    for views in ({}, second):
        plan = RenderPlan(M, image, mu, threads=threads, device="cpu", shape=out, vignetting=k, resample=resample,
                          **views)  # fmt: skip
        for t in (0.0, 0.6):
            got = plan.render(t).numpy()
            sources = [[a.numpy() for a in v["uvzq"]] + [v["image"][0].numpy().reshape(v["n"], 4), 1.0, 0.0,
                                                         at(v["shape"])] for v in plan._views]  # fmt: skip
            if resample == "splat":
                want = twins.render(sources, out, plan.z_tolerance, True, np.float32, at(out))
            else:
                want = gathered(plan)
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-5)
            plain = RenderPlan(M, image, mu, shape=out, resample=resample, **views).render(t).numpy()
            assert not np.allclose(got, plain, atol=1e-3)
    still = RenderPlan(np.eye(4), image, mu, threads=threads, device="cpu", vignetting=k, resample=resample)
    np.testing.assert_allclose(still.render(0.7).numpy(), image, rtol=0, atol=1e-6)


@pytest.mark.parametrize("resample", ["splat", "gather"])
def test_exposure_moves_from_view_i_to_view_j(rng, resample):
    """With exposure (gain, offset), view j ≈ gain · view i + offset: the twin pipeline with
    each view's gain and offset at t, and t = 1 from view i alone shows view i at view j's
    exposure (t = 0: view i unchanged), per channel."""
    h, w = 29, 35
    image = (rng.integers(0, 200, (h, w, 3)) / 255).astype(np.float32)
    mu = rng.uniform(0.5, 1.5, (h, w)).astype(np.float32)
    M = translation(3.0, 1.0)
    gain, offset = np.array([0.8, 1.0, 1.2]), np.array([10.0, -5.0, 3.0]) / 255
    plan = RenderPlan(M, image, mu, image_j=image[::-1].copy(), mu_j=mu[::-1].copy(), device="cpu",
                      exposure=(gain, offset), resample=resample)  # fmt: skip
    for t in (0.0, 0.3, 1.0):
        got = plan.render(t).numpy()
        sources = [[a.numpy() for a in v["uvzq"]] + [v["image"][0].numpy().reshape(h * w, 3), *g]
                   for v, g in zip(plan._views, exposure_at(gain, offset, t))]  # fmt: skip
        want = (
            twins.render(sources, (h, w), plan.z_tolerance, True, np.float32) if resample == "splat" else gathered(plan)
        )
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-4)  # float32 sums (uint8: exact halves round apart)
    one = RenderPlan(np.eye(4), image, mu, device="cpu", exposure=(gain, offset), resample=resample)
    np.testing.assert_array_equal(one.render(0.0).numpy(), image)
    np.testing.assert_allclose(one.render(1.0).numpy(), image * gain + offset, rtol=0, atol=1e-6)
    (g_i, o_i), (g_j, o_j) = exposure_at(gain, offset, 0.25)
    c_i = np.array([100.0, 50.0, 20.0])
    np.testing.assert_allclose(g_j * (gain * c_i + offset) + o_j, g_i * c_i + o_i)  # one colour, both views


# ------------------------------------------------------------------ exact renders


@pytest.mark.parametrize("resample", ["splat", "gather"])
def test_clipped_pixels_stay_clipped_under_a_darker_exposure_and_vignetting(rng, resample):
    """A uint8 view whose top rows are clipped (255), shown at t = 1 at a darker exposure and
    with vignetting: the clipped pixels stay 255, the others darken; the plan against the
    twin pipeline with the output's V at the splat positions. A float view has no clipping."""
    h, w, k = 29, 35, (-0.3, 0.05)
    image = rng.integers(100, 200, (h, w, 3)).astype(np.uint8)
    image[:6] = 255
    mu = np.broadcast_to(rng.uniform(0.5, 1.5, (h, 1)), (h, w)).astype(np.float32)  # one depth a row: all seen
    M = translation(1.0, 0.0)
    plan = RenderPlan(M, image, mu, device="cpu", exposure=(0.8, -3.0), vignetting=k, resample=resample)
    got = plan.render(1.0).numpy()
    assert (got[:5, 2:] == 255).all() and (got[8:] < 200).all()
    at = lambda shape, x, y: vignetting(k, shape, x, y)  # noqa: E731
    rows, cols = np.divmod(np.arange(h * w), w)
    (g, o), _ = exposure_at(0.8, -3.0, 1.0)
    v = plan._views[0]
    sources = [[a.numpy() for a in v["uvzq"]] + [v["image"][0].numpy().reshape(h * w, 3), g, o, at((h, w), cols, rows)]]
    want = twins.render(sources, (h, w), plan.z_tolerance, True, np.uint8, at((h, w), cols, rows),
                        lambda x, y: at((h, w), x, y)) if resample == "splat" else gathered(plan)  # fmt: skip
    np.testing.assert_allclose(got.astype(float), want, atol=1)  # float32 against float64: a level at most
    flat = RenderPlan(
        M,
        (image / 255.0).astype(np.float32),
        mu,
        device="cpu",
        exposure=(0.8, -3.0 / 255),
        vignetting=k,
        resample=resample,
    ).render(1.0)
    assert (flat.numpy()[:5, 2:] < 0.95).all()  # float: the same light, darkened


@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_t0_is_view_i_and_t1_is_view_j(small_corridor, dtype):
    _, model, img_i, img_j, mu_i, mu_j = small_corridor
    if dtype == np.uint8:
        img_i, img_j = ((a * 255).round().astype(np.uint8) for a in (img_i, img_j))
    conf = np.random.default_rng(0).uniform(0.2, 1.0, mu_i.shape).astype(np.float32)
    frames = render_view(model, img_i, mu_i, [0.0, 1.0], image_j=img_j, mu_j=mu_j, conf_i=conf)
    # M^0 = I exactly: every pixel lands on itself with bilinear weight 1; float32 colour
    # sums divided by their weight may be 1 ulp off
    np.testing.assert_allclose(frames[0], img_i, rtol=0, atol=1e-6)
    np.testing.assert_allclose(frames[1], img_j, rtol=0, atol=1e-6)
    assert frames.dtype == dtype and frames.shape == (2, *img_i.shape)


@pytest.mark.parametrize("resample", ["splat", "gather"])
def test_fronto_parallel_plane_under_translation_shifts_exactly(rng, resample):
    image = texture(rng, (30, 40))
    mu = np.full((30, 40), 1.0, np.float32)
    M = translation(10.0, -5.0)  # x(t) = x + t·(10, −5)
    whole = render_view(M, image, mu, 0.3, resample=resample)  # (3, −1.5) px
    if resample == "splat":  # a bilinear footprint: the mean of the two rows it falls between
        np.testing.assert_allclose(whole[:-2, 3:], 0.5 * (image[1:-1, :-3] + image[2:, :-3]), atol=1e-6)
    else:  # Keys's cubic (a = −1/2) half way: −1/16, 9/16, 9/16, −1/16 of four rows
        cubic = (9 * (image[1:-2, :-3] + image[2:-1, :-3]) - image[:-3, :-3] - image[3:, :-3]) / 16
        np.testing.assert_allclose(whole[:-3, 3:], cubic, atol=1e-6)
    shifted = render_view(M, image, mu, 0.4, resample=resample)  # (4, −2): integer
    np.testing.assert_array_equal(shifted[:-2, 4:], image[2:, :-4])
    # the uncovered border is filled, the rest untouched
    free = render_view(M, image, mu, 0.4, fill=False, resample=resample)
    assert (free[:, :4] == 0).all() and (free[-2:] == 0).all()
    np.testing.assert_array_equal(free[:-2, 4:], shifted[:-2, 4:])


def test_near_square_stays_in_front():
    image, mu = near_square()
    M = translation(4.0)  # far plane moves 4 px, the square 8 px from view i to view j
    image_j, mu_j = near_square(box=(12, 28, 26, 46))
    image_j[mu_j == 1, 1] = 0.3  # view j's far plane a little different: still never inside the square
    for t in (0.25, 0.5, 0.75):
        out = render_view(M, image, mu, t, image_j=image_j, mu_j=mu_j)
        c0 = 18 + int(np.floor(8 * t))
        inside = out[13:27, c0 + 2 : c0 + 9]  # the square's interior at t (≥ 1 px from its edges)
        np.testing.assert_allclose(inside, np.broadcast_to((0.9, 0.1, 0.0), inside.shape), atol=1e-6)


def test_exact_mu_render_against_ray_cast_truth(small_corridor):
    """The exact-μ render of the ray-cast corridor against the ray-cast view of the path, both
    ways of taking the colours: gathering beats the splat."""
    pair, model, img_i, img_j, mu_i, mu_j = small_corridor
    truth = pair.render_at(0.5).image
    psnr = {}
    for resample in ("splat", "gather"):
        out = render_view(model, img_i, mu_i, 0.5, image_j=img_j, mu_j=mu_j, resample=resample)
        psnr[resample] = 10 * np.log10(1 / np.mean((out - truth) ** 2))
    # measured 31.4 / 33.8 dB at 128×96, where depth edges are a larger share of the pixels
    # (512×384: 37.96 / 39.2 dB, docs/images.md)
    assert psnr["splat"] > 31 and psnr["gather"] > psnr["splat"] + 1.5


# ------------------------------------------------------------------ dtypes, holes


@pytest.mark.parametrize("channels", [1, 3, 4])
def test_dtypes_and_channels(rng, channels):
    image = texture(rng, (20, 24), channels)
    mu = np.ones((20, 24), np.float32)
    as_u8 = (image * 255).round().astype(np.uint8)
    f = render_view(translation(2.5), image, mu, 0.5)
    g = render_view(translation(2.5), as_u8, mu, 0.5)
    assert f.dtype == np.float32 and g.dtype == np.uint8 and f.shape == g.shape == image.shape
    np.testing.assert_allclose(g, f * 255, atol=1.0)  # rounding of the uint8 inputs and output
    if channels == 1:  # (H, W, 1) stays (H, W, 1)
        single = render_view(translation(2.5), image[..., None], mu, 0.5)
        assert single.shape == (20, 24, 1)
        np.testing.assert_array_equal(single[..., 0], f)


def test_hole_filling_fills_holes_and_leaves_reached_pixels(rng):
    image = texture(rng, (32, 32))
    mu = np.ones((32, 32), np.float32)
    conf = np.ones((32, 32), np.float32)
    conf[8:20, 10:25] = 0.0  # a hole at t = 0
    filled = render_view(np.eye(4), image, mu, 0.0, conf_i=conf)
    free = render_view(np.eye(4), image, mu, 0.0, conf_i=conf, fill=False)
    hole = conf == 0
    np.testing.assert_array_equal(filled[~hole], image[~hole])
    np.testing.assert_array_equal(free[~hole], image[~hole])
    assert (free[hole] == 0).all()
    assert (filled[hole] >= image.min() - 1e-6).all() and (filled[hole] <= image.max() + 1e-6).all()
    # an image no source reaches: push–pull has nothing, the output is 0
    empty = render_view(np.eye(4), image, mu, 0.0, conf_i=np.zeros_like(conf))
    assert not empty.any()


def test_output_shape_and_odd_sizes(rng):
    image = texture(rng, (17, 23))
    mu = np.ones((17, 23), np.float32)
    out = render_view(np.eye(4), image, mu, 0.0, shape=(19, 21))
    np.testing.assert_array_equal(out[:17, :21], image[:, :21])
    assert out.shape == (19, 21, 3) and np.isfinite(out).all() and (out[17:] > 0).all()
    tiny = render_view(np.eye(4), image[:1, :1], mu[:1, :1], 0.0)
    np.testing.assert_array_equal(tiny, image[:1, :1])


# ------------------------------------------------------------------ render loop


@pytest.mark.parametrize("resample", ["splat", "gather"])
@pytest.mark.parametrize("device", DEVICES)
def test_every_device_renders_and_replays_a_graph(rng, device, resample):
    image = texture(rng, (40, 52), 3, np.uint8)
    mu = np.ones((40, 52), np.float32)
    image_j = image[:, ::-1].copy()  # view j: view i moved 10 px (its first 10 columns unseen in i)
    image_j[:, 10:] = image[:, :-10]
    plan = RenderPlan(translation(10.0), image, mu, image_j=image_j, mu_j=mu, device=device, resample=resample)
    np.testing.assert_array_equal(plan.render(0.0).numpy(), image)
    np.testing.assert_array_equal(plan.render(1.0).numpy(), image_j)
    plan.set_time(0.4)  # a frame captured at one t, replayed at others
    with wp.ScopedCapture(device=device) as capture:
        plan.launch()
    for t in (0.4, 0.8):
        plan.set_time(t)
        wp.capture_launch(capture.graph)
        shift = int(round(10 * t))
        np.testing.assert_array_equal(plan.output.numpy()[:, shift:], image[:, :-shift])
    # with exposure and vignetting: the replays are the direct frames, and those the float64
    # twin pipeline's within 1 level (the twins, not a CPU plan: a CUDA-only Warp has no CPU)
    k, (h, w) = (-0.3, 0.05), image.shape[:2]
    options = dict(image_j=image_j, mu_j=mu, exposure=(0.9, 5.0), vignetting=k)
    lens = RenderPlan(translation(10.0), image, mu, device=device, resample=resample, **options)
    direct = {t: lens.render(t).numpy().copy() for t in (0.35, 0.7)}  # 3.5 and 7 px
    rows, cols = np.divmod(np.arange(h * w), w)
    at = lambda x, y: vignetting(k, (h, w), x, y)  # noqa: E731
    with wp.ScopedCapture(device=device) as capture:
        lens.launch()
    for t in (0.35, 0.7):
        lens.set_time(t)
        wp.capture_launch(capture.graph)
        np.testing.assert_array_equal(lens.output.numpy(), direct[t])
        if resample == "gather":
            want = gathered(lens)
        else:
            sources = [[a.numpy() for a in v["uvzq"]] + [v["image"][0].numpy().reshape(h * w, 3), *g, at(cols, rows)]
                       for v, g in zip(lens._views, exposure_at(0.9, 5.0, t))]  # fmt: skip
            want = twins.render(sources, (h, w), lens.z_tolerance, True, np.uint8, at(cols, rows), at)
        assert np.abs(direct[t].astype(float) - want).max() <= 1


def test_render_view_frames_are_distinct(rng):
    image = texture(rng, (16, 20))
    frames = render_view(translation(8.0), image, np.ones((16, 20), np.float32), [0.0, 0.5])
    np.testing.assert_array_equal(frames[0], image)
    np.testing.assert_array_equal(frames[1][:, 4:], image[:, :-4])


def test_launch_allocates_nothing_and_replays_captured(rng, monkeypatch):
    image = texture(rng, (24, 30))
    mu = rng.uniform(0.8, 1.2, (24, 30)).astype(np.float32)
    plan = RenderPlan(translation(6.0), image, mu, image_j=image, mu_j=mu, device="cpu")
    expected = {t: plan.render(t).numpy().copy() for t in (0.2, 0.6)}
    allocator = wp.get_device("cpu").default_allocator
    calls = []
    original = allocator.allocate
    monkeypatch.setattr(allocator, "allocate", lambda size: calls.append(size) or original(size))
    for t in (0.2, 0.6, 0.2):
        plan.render(t)
    assert calls == []  # no buffer allocated per frame
    monkeypatch.undo()
    plan.set_time(0.2)
    with wp.ScopedCapture(device="cpu") as capture:  # one frame, any t: matrices read at replay
        plan.launch()
    for t in (0.6, 0.2):
        plan.set_time(t)
        plan.output.zero_()
        wp.capture_launch(capture.graph)
        np.testing.assert_array_equal(plan.output.numpy(), expected[t])


def test_torch_tensors_in_and_out_zero_copy(rng):
    torch = pytest.importorskip("torch")
    image = torch.from_numpy(texture(rng, (18, 22), 3, np.uint8))
    mu = torch.ones(18, 22)
    plan = RenderPlan(translation(4.0), image, mu, device="cpu")
    assert plan._views[0]["image"][0].ptr == image.data_ptr() and plan._views[0]["mu"].ptr == mu.data_ptr()
    out = torch.empty(18, 22, 3, dtype=torch.uint8)
    plan.set_time(0.5)
    assert plan.launch(out) is out
    np.testing.assert_array_equal(out.numpy()[:, 2:], image.numpy()[:, :-2])
    mu.mul_(2.0)  # the plan aliases the tensor: a new μ, no new plan
    plan.render(0.5, out)
    np.testing.assert_array_equal(out.numpy()[:, 4:], image.numpy()[:, :-4])
    assert wp.to_torch(plan.output).data_ptr() == plan.output.ptr  # and Warp's output as a tensor


# ------------------------------------------------------------------ bad input


def test_bad_input(rng):
    image = texture(rng, (10, 12))
    mu = np.ones((10, 12), np.float32)
    M = np.eye(4)
    cases = [
        (dict(image_i=image[None]), "image_i: expected an \\(H, W\\) or \\(H, W, C\\) image"),
        (dict(image_i=image.astype(np.float64)), "image_i: expected uint8 or float32"),
        (dict(image_i=np.where(image > 0.5, np.nan, image)), "image_i: contains NaN"),
        (dict(mu_i=mu[:9]), "mu_i: expected shape"),
        (dict(mu_i=-mu), "mu_i: expected values finite and >= 0"),
        (dict(mu_i=mu * np.nan), "mu_i"),
        (dict(conf_i=mu * 2), "conf_i: expected values in"),
        (dict(image_j=image), "image_j, mu_j"),
        (dict(conf_j=mu), "conf_j"),
        (dict(image_j=image[..., :2], mu_j=mu), "image_j: expected 3 channel"),
        (dict(shape=(0, 5)), "shape"),
        (dict(shape="big"), "shape"),
        (dict(shape=(10**6, 10**6)), "shape: 1000000 × 1000000 × 3 channel\\(s\\) is more than 2,147,483,647 values"),
        (dict(model=np.eye(3)), "model"),
        (dict(model=np.where(M == 1, np.inf, M)), "model"),
        (dict(device="cuda:7"), "device"),
        (dict(threads=3), "threads"),
        (dict(z_tolerance=-0.1), "z_tolerance"),
        (dict(exposure=(0.0, 1.0)), "exposure: expected a finite gain > 0"),
        (dict(exposure=([1.0, 2.0], 0.0)), "exposure: expected \\(gain, offset\\), each a number or 3 numbers"),
        (dict(exposure=1.0), "exposure: expected \\(gain, offset\\)"),
        (dict(vignetting=(-2.0, 0.0)), "vignetting: expected finite \\(k1, k2\\)"),
        (dict(vignetting=0.1), "vignetting: expected \\(k1, k2\\), two numbers"),
        (dict(resample="bicubic"), "resample: expected one of \\('gather', 'splat'\\), got 'bicubic'"),
    ]
    for change, message in cases:
        args = dict(model=M, image_i=image, mu_i=mu) | change
        with pytest.raises(InvalidInput, match=message):
            RenderPlan(args.pop("model"), args.pop("image_i"), args.pop("mu_i"), **args)
    with pytest.raises(vsynth.NoPrincipalLogarithm):
        RenderPlan(np.diag([-1.0, -1.0, 1.0, 1.0]), image, mu)
    plan = RenderPlan(M, image, mu, device="cpu")
    with pytest.raises(InvalidInput, match="t: expected one value"):
        plan.set_time([0.1, 0.2])
    with pytest.raises(InvalidInput, match=r"^t: M\^t or M\^\(t−1\) overflows at t = 1e\+300"):
        RenderPlan(np.diag([2.0, 2.0, 2.0, 1.0]), image, mu, device="cpu").set_time(1e300)  # 2^1e300
    assert check_frame_times(M, [0.0, 1e300]).tolist() == [0.0, 1e300]  # M = I: every power is I
    with pytest.raises(InvalidInput, match=r"^-t: M\^t or M\^\(t−1\) overflows at t = 1e\+300"):
        check_frame_times(np.diag([2.0, 2.0, 2.0, 1.0]), [0.5, 1e300, 2.0], "-t")
    with pytest.raises(InvalidInput, match="t"):
        render_view(M, image, mu, [])
    with pytest.raises(InvalidInput, match="out: expected"):
        plan.launch(np.zeros((10, 12, 3), np.uint8))
    with pytest.raises(InvalidInput, match=r"out: expected \(10, 12, 3\) float32, got \(10, 12, 1\)"):
        plan.launch(np.zeros((10, 12, 1), np.float32))  # a third of the bytes the kernels write
    grey_plan = RenderPlan(M, texture(rng, (10, 12), 1), mu, device="cpu")
    out = np.zeros((10, 12, 1), np.float32)
    assert grey_plan.launch(out) is out  # a grey output may have its one channel axis


def test_views_of_different_sizes(rng):
    big = texture(rng, (26, 36))
    image_i, mu = big[:20, :30].copy(), np.ones((20, 30), np.float32)
    # t = 1: view j (26 × 36) lands on itself; the output keeps view i's size
    out = render_view(np.eye(4), image_i, mu, 1.0, image_j=big, mu_j=np.ones((26, 36), np.float32))
    np.testing.assert_array_equal(out, big[:20, :30])
    out = render_view(np.eye(4), image_i, mu, 1.0, image_j=big, mu_j=np.ones((26, 36), np.float32), shape=(26, 36))
    np.testing.assert_array_equal(out, big)


def test_a_plan_keeps_aliased_inputs_alive(rng):
    torch = pytest.importorskip("torch")
    import gc

    image = torch.from_numpy(texture(rng, (12, 14)))
    plan = RenderPlan(np.eye(4), image, torch.ones(12, 14))
    expected = image.numpy().copy()
    del image
    gc.collect()
    np.testing.assert_array_equal(plan.render(0.0).numpy(), expected)
