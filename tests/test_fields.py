"""dense_structure: the one entry point (sweep, DIS flow, user flow); the flow kernels against
their NumPy twins; μ from a flow is Eq. 11 of (x, x + flow)."""

import numpy as np
import pytest
import warp as wp
from vsynth.kernels import flow as kf

from vsynth import InvalidInput, dense_structure
from vsynth import fill_twins as tw
from vsynth.conventions import dehomogenize, homogeneous
from vsynth.flowstructure import dis_flow
from vsynth.planar_scene import planar_pair
from vsynth.twins import relative_affine_structure

DEV = "cpu"


@pytest.fixture(scope="module")
def scene():
    return planar_pair((80, 112), seed=7)


def _exact_flow(points, P_other):
    """x_other − x of every pixel from its 3D point → (H, W, 2)."""
    H, W = points.shape[:2]
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    return dehomogenize(homogeneous(points.reshape(-1, 3)) @ P_other.T).reshape(H, W, 2) - np.stack([u, v], -1)


def _pixels(shape):
    v, u = np.mgrid[0 : shape[0], 0 : shape[1]]
    return np.column_stack([u.ravel(), v.ravel()]).astype(np.float64)


def test_flow_kernels_match_twins():
    rng = np.random.default_rng(0)
    H, W, Hb, Wb = 6, 9, 7, 8
    du, dv = (rng.normal(0, 3, H * W).astype(np.float32) for _ in range(2))
    bu, bv = (rng.normal(0, 3, Hb * Wb).astype(np.float32) for _ in range(2))
    F = rng.normal(0, 1, (3, 3))
    d = lambda a: wp.array(np.ascontiguousarray(a, np.float32), device=DEV)  # noqa: E731
    outs = [wp.empty(H * W, dtype=wp.float32, device=DEV) for _ in range(2)]
    for has_back in (0, 1):
        inputs = [d(du), d(dv), W, d(bu), d(bv), Wb, Hb, has_back, wp.mat33d(*F.ravel()), 1.5, 3.0]
        wp.launch(kf.flow_confidence, dim=H * W, inputs=inputs, outputs=outs, device=DEV)
        conf, err = tw.flow_confidence(du, dv, W, bu, bv, Wb, Hb, has_back, F, 1.5, 3.0)
        np.testing.assert_allclose(outs[1].numpy(), err, atol=1e-5)
        np.testing.assert_array_equal(outs[0].numpy(), conf)
    A = np.eye(3) + rng.normal(0, 0.01, (3, 3))
    e = np.array([1.0, 0.2, 0.01])
    mu = rng.uniform(0.5, 1.5, H * W).astype(np.float32)
    conf = rng.random(H * W).astype(np.float32)
    geo = [W, wp.mat33d(*A.ravel()), wp.vec3d(*e), Wb, Hb]
    mu_b = wp.full(Hb * Wb, -np.inf, dtype=wp.float32, device=DEV)
    wp.launch(kf.splat_nearest, dim=H * W, inputs=[d(mu), d(du), d(dv), *geo], outputs=[mu_b], device=DEV)
    want = tw.splat_nearest(mu, du, dv, W, A, e, Wb, Hb)
    np.testing.assert_allclose(mu_b.numpy(), want, rtol=1e-6)
    conf_b = wp.zeros(Hb * Wb, dtype=wp.float32, device=DEV)
    wp.launch(kf.splat_confidence, dim=H * W, inputs=[d(mu), d(conf), d(du), d(dv), *geo, mu_b], outputs=[conf_b],
              device=DEV)  # fmt: skip
    np.testing.assert_allclose(conf_b.numpy(), tw.splat_confidence(mu, conf, du, dv, W, A, e, Wb, Hb, mu_b.numpy()))


def test_a_user_flow_gives_the_exact_mu_and_the_backward_flow_finds_the_occlusions(scene):
    forward = _exact_flow(scene.points_i, scene.P_j).astype(np.float32)
    backward = _exact_flow(scene.points_j, scene.P_i).astype(np.float32)
    out = dense_structure(scene.model, scene.image_i, scene.image_j, method="flow", flow=(forward, backward),
                          complete=False, device=DEV)  # fmt: skip
    assert out.mu_i.dtype == np.float32 and out.mu_i.shape == scene.image_i.shape
    np.testing.assert_allclose(out.mu_i, scene.mu_i, rtol=1e-4)  # float32 storage of x_i + flow
    np.testing.assert_allclose(out.mu_j, scene.mu_j, rtol=1e-4)
    occluded = ~scene.visible_i
    assert occluded.sum() > 100
    assert np.mean(out.conf_i[occluded] == 0) > 0.95  # forward–backward fails behind the near cards: 99.6 %
    H, W = scene.image_i.shape
    v, u = np.mgrid[0:H, 0:W]
    x_j = np.stack([u, v], -1) + forward
    inside = (x_j[..., 0] >= 0) & (x_j[..., 0] <= W - 1) & (x_j[..., 1] >= 0) & (x_j[..., 1] <= H - 1)
    assert np.mean(out.conf_i[scene.visible_i & inside] == 1) > 0.97  # measured 0.992 (the rest: bilinear
    # reads of the backward flow across depth edges)


def test_a_forward_flow_alone_splats_mu_j(scene, tmp_path):
    forward = _exact_flow(scene.points_i, scene.P_j).astype(np.float32)
    path = tmp_path / "flow.npy"
    np.save(path, forward)
    out = dense_structure(scene.model, scene.image_i, scene.image_j, method="flow", flow=str(path), complete=False,
                          device=DEV)  # fmt: skip
    landed = np.isfinite(out.mu_j) & np.isfinite(scene.mu_j)
    assert landed.mean() > 0.8  # measured 0.87: the rest is occluded in view i or outside it
    # each pixel takes the nearest splat (within 0.5 px), μ_j of a point up to 0.7 px away: measured
    # |Δμ_j| < 2e-3 on 99.97 % (median 2e-4); the worst, 0.48, where a depth edge crosses the pixel
    d = np.abs(out.mu_j[landed] - scene.mu_j[landed])
    assert np.mean(d < 2e-3) > 0.99 and np.median(d) < 1e-3
    completed = dense_structure(scene.model, scene.image_i, scene.image_j, method="flow", flow=forward, device=DEV)
    assert np.isfinite(completed.mu_j).all() and (completed.conf_j >= 0).all() and (completed.conf_j <= 1).all()
    # a wrong flow (zero: no motion; as integers, whole pixels) is completed too, not a crash of the plane refinement
    wrong = dense_structure(scene.model, scene.image_i, scene.image_j, method="flow",
                            flow=np.zeros(forward.shape, np.int16), device=DEV)  # fmt: skip
    assert np.isfinite(wrong.mu_i).all() and np.isfinite(wrong.mu_j).all()


def test_dis_mu_is_eq11_of_the_dis_flow(scene):
    out = dense_structure(scene.model, scene.image_i, scene.image_j, method="dis", complete=False, device=DEV)
    flow = dis_flow(scene.image_i, scene.image_j)
    x = _pixels(scene.image_i.shape)
    mu = relative_affine_structure(
        scene.model.A_inf, scene.model.epipole, x, x + flow.reshape(-1, 2).astype(np.float64)
    )
    np.testing.assert_allclose(out.mu_i.ravel(), mu, rtol=1e-4, atol=1e-6)  # the float32 kernel of Eq. 11
    assert 0 < out.conf_i.mean() < 1 and set(np.unique(out.conf_i)) <= {0.0, 1.0}


def test_the_sweep_entry_point_completes_both_views(scene):
    out = dense_structure(scene.model, scene.image_i, scene.image_j, device=DEV)
    for mu, conf, source, image in ((out.mu_i, out.conf_i, out.source_i, scene.image_i),
                                    (out.mu_j, out.conf_j, out.source_j, scene.image_j)):  # fmt: skip
        assert mu.shape == conf.shape == source.shape == image.shape
        assert mu.dtype == conf.dtype == np.float32
        assert np.isfinite(mu).all() and (conf >= 0).all() and (conf <= 1).all()
        assert (conf[source > 0] <= 0.2).all()  # filled pixels: low confidence
    assert np.mean(out.matched_i) > 0.6 and "times" in out.info


def test_colour_uint8_images_match_like_their_grey(scene):
    rgb = [np.repeat((np.clip(im, 0, 1) * 255 + 0.5).astype(np.uint8)[..., None], 3, axis=2)
           for im in (scene.image_i, scene.image_j)]  # fmt: skip
    grey = [im[..., 0].astype(np.float32) / 255 for im in rgb]
    a = dense_structure(scene.model, *rgb, device=DEV)
    b = dense_structure(scene.model, *grey, device=DEV)
    # luma of equal channels is the channel up to float32 rounding, which moves a quantised cost by one
    # unit at a few pixels: measured 11 of 8960 pixels differ, by at most 4e-4
    d = np.abs(a.mu_i - b.mu_i)
    assert np.mean(d < 1e-5) > 0.99 and d.max() < 1e-2
    assert a.mu_i.shape == scene.image_i.shape


def test_bad_inputs_name_the_argument(scene):
    with pytest.raises(InvalidInput, match="method"):
        dense_structure(scene.model, scene.image_i, scene.image_j, method="magic")
    with pytest.raises(InvalidInput, match="model: expected a fitted ViewSynthesis"):
        dense_structure(None, scene.image_i, scene.image_j)
    for kwargs in (dict(tolerance=np.nan), dict(tolerance=-1), dict(max_epipolar=0), dict(threads=0)):
        with pytest.raises(InvalidInput, match=next(iter(kwargs))):
            dense_structure(scene.model, scene.image_i, scene.image_j, method="dis", **kwargs)
    with pytest.raises(InvalidInput, match="flow"):
        dense_structure(scene.model, scene.image_i, scene.image_j, method="flow")
    with pytest.raises(InvalidInput, match=r"flow: expected a flow of shape \(80, 112, 2\)"):
        dense_structure(scene.model, scene.image_i, scene.image_j, method="flow", flow=np.zeros((80, 111, 2)))
    with pytest.raises(InvalidInput, match="cannot read"):
        dense_structure(scene.model, scene.image_i, scene.image_j, method="flow", flow="/nonexistent/flow.npy")
    with pytest.raises(InvalidInput, match="image_i"):
        dense_structure(scene.model, scene.image_i[..., None].repeat(2, axis=2), scene.image_j)
