"""The exposure of two views: exact on a ray-cast pair whose view j is re-exposed, the
vignetting of a lens put on both views recovered, left equal (or out) where it cannot be
fitted, and bad input."""

from types import SimpleNamespace

import numpy as np
import pytest

from vsynth import InvalidInput
from vsynth.exposure import check_vignetting, estimate_exposure, vignetting
from vsynth.groundtruth import corridor_pair
from vsynth.splat import RenderPlan


@pytest.fixture(scope="module")
def pair():
    p = corridor_pair(3.7, size=(128, 96))
    exact = p.view_synthesis()
    return exact.fit, p.view_i.image, p.view_j.image, exact.mu_i, exact.mu_j


def test_a_re_exposed_view_is_recovered_per_channel(pair):
    model, image_i, image_j, mu_i, _ = pair
    gain, offset = np.array([0.8, 0.95, 1.1]), np.array([0.05, -0.02, 0.01])
    dark = np.clip(image_j * gain + offset, 0, 1).astype(np.float32)
    seen = np.isfinite(mu_i)
    ex = estimate_exposure(model, image_i, dark, mu_i, seen)
    # exact μ, but view j's colour at a transferred point is bilinear between its pixels
    np.testing.assert_allclose(ex.gain, gain, atol=0.02)
    np.testing.assert_allclose(ex.offset, offset, atol=0.01)
    assert ex.samples > 1000 and "exposure: view j ≈" in ex.note
    same = estimate_exposure(model, image_i, image_j, mu_i, seen)
    np.testing.assert_allclose(same.gain, 1, atol=0.02)
    np.testing.assert_allclose(same.offset, 0, atol=0.01)
    # t = 1 from view i alone at view j's exposure is nearer view j than without
    plan = RenderPlan(model, image_i, mu_i.astype(np.float32), exposure=ex.pair())
    plain = RenderPlan(model, image_i, mu_i.astype(np.float32))
    err = [float(np.mean((p.render(1.0).numpy() - dark) ** 2)) for p in (plan, plain)]
    assert err[0] < 0.5 * err[1]


def test_alpha_is_left_alone(pair):
    model, image_i, image_j, mu_i, _ = pair
    opaque = lambda im: np.concatenate([im, np.ones((*im.shape[:2], 1), np.float32)], axis=2)  # noqa: E731
    ex = estimate_exposure(model, opaque(image_i), opaque(np.clip(image_j * 0.9, 0, 1)), mu_i, np.isfinite(mu_i))
    np.testing.assert_allclose(ex.gain[:3], 0.9, atol=0.02)
    assert ex.gain[3] == 1 and ex.offset[3] == 0 and ex.samples > 1000


def test_too_few_pixels_or_a_wild_gain_leave_it_equal(pair):
    model, image_i, image_j, mu_i, _ = pair
    none = np.zeros(mu_i.shape, bool)
    ex = estimate_exposure(model, image_i, image_j, mu_i, none)
    assert (ex.gain == 1).all() and (ex.offset == 0).all() and "left equal" in ex.note and ex.residual is None
    flat = np.full_like(image_j, 0.5)
    wild = estimate_exposure(model, image_i, flat, mu_i, np.isfinite(mu_i))  # no relation: gain ~0
    assert (wild.gain == 1).all() and "outside" in wild.note


def test_bad_input(pair):
    model, image_i, image_j, mu_i, _ = pair
    with pytest.raises(InvalidInput, match="image_i: expected"):
        estimate_exposure(model, image_i[:10], image_j, mu_i, np.isfinite(mu_i))
    with pytest.raises(InvalidInput, match="mu_i, matched_i: expected two"):
        estimate_exposure(model, image_i, image_j, mu_i, np.isfinite(mu_i)[:5])
    for kwargs, message in ((dict(max_samples=-1), "max_samples"), (dict(max_samples=2.5), "max_samples"),
                            (dict(seed=-1), "seed"), (dict(seed=1.5), "seed")):  # fmt: skip
        with pytest.raises(InvalidInput, match=message):
            estimate_exposure(model, image_i, image_j, mu_i, np.isfinite(mu_i), **kwargs)
    with pytest.raises(InvalidInput, match="image_j: 1 channel"):
        estimate_exposure(model, image_i, image_j[..., 0], mu_i, np.isfinite(mu_i))


def _vignetted(image, k):
    rows, cols = np.mgrid[0 : image.shape[0], 0 : image.shape[1]]
    return (image * vignetting(k, image.shape, cols, rows)[..., None]).astype(np.float32)


def test_the_vignetting_of_both_views_is_recovered(pair):
    """Both views through one lens (V = 0.67 at ρ = 1): k recovered, the exposure still equal,
    and t = 1 from view i alone nearer view j with it than without; no lens: V ≈ 1."""
    model, image_i, image_j, mu_i, _ = pair
    seen = np.isfinite(mu_i)
    k = (-0.25, -0.08)
    ex = estimate_exposure(model, _vignetted(image_i, k), _vignetted(image_j, k), mu_i, seen)
    assert abs(1 + sum(ex.vignetting) - (1 + sum(k))) < 0.03, ex.note
    np.testing.assert_allclose(ex.gain, 1, atol=0.02)
    np.testing.assert_allclose(ex.offset, 0, atol=0.01)
    assert "vignetting V = 0.6" in ex.note
    plain = estimate_exposure(model, image_i, image_j, mu_i, seen)
    assert abs(sum(plain.vignetting)) < 0.03, plain.note  # bilinear samples of a 128 × 96 view: 0.98
    target = _vignetted(image_j, k)
    plans = [RenderPlan(model, _vignetted(image_i, k), mu_i.astype(np.float32), exposure=ex.pair(), vignetting=v)
             for v in (ex.vignetting, None)]  # fmt: skip
    err = [float(np.mean((p.render(1.0).numpy() - target) ** 2)) for p in plans]
    assert err[0] < 0.8 * err[1], err


def test_vignetting_left_out_without_radial_motion_or_when_wild(pair):
    model, image_i, image_j, mu_i, _ = pair
    still = SimpleNamespace(A_inf=np.eye(3), epipole=np.array([1.0, 0.0, 0.0]))  # μ = 0: x_j = x_i
    zero = np.zeros(mu_i.shape)
    ex = estimate_exposure(still, image_i, image_i * 0.9, zero, np.ones(mu_i.shape, bool))
    assert ex.vignetting == (0.0, 0.0) and "vignetting left out: ρ² changes by 0.000" in ex.note
    np.testing.assert_allclose(ex.gain, 0.9, atol=1e-3)
    wild = estimate_exposure(model, _vignetted(image_i, (-1.2, 0.5)), image_j, mu_i, np.isfinite(mu_i))
    assert wild.vignetting == (0.0, 0.0) and "vignetting left out: fitted V" in wild.note
    assert estimate_exposure(model, image_i, image_j, mu_i, np.isfinite(mu_i), fit_vignetting=False).vignetting == (
        0.0,
        0.0,
    )


def test_check_vignetting():
    assert check_vignetting([-0.2, 0.05]) == (-0.2, 0.05)
    for bad in ((np.nan, 0.0), (-2.0, 0.0), (0.0, -1.5), "ab", (1.0,)):
        with pytest.raises(InvalidInput, match="vignetting: expected"):
            check_vignetting(bad)
