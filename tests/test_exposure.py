"""The exposure of two views: exact on a ray-cast pair whose view j is re-exposed, left equal
where it cannot be fitted, and bad input."""

import numpy as np
import pytest

from vsynth import InvalidInput
from vsynth.exposure import estimate_exposure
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
    assert (ex.gain == 1).all() and (ex.offset == 0).all() and "left equal" in ex.note
    flat = np.full_like(image_j, 0.5)
    wild = estimate_exposure(model, image_i, flat, mu_i, np.isfinite(mu_i))  # no relation: gain ~0
    assert (wild.gain == 1).all() and "outside" in wild.note


def test_bad_input(pair):
    model, image_i, image_j, mu_i, _ = pair
    with pytest.raises(InvalidInput, match="image_i: expected"):
        estimate_exposure(model, image_i[:10], image_j, mu_i, np.isfinite(mu_i))
    with pytest.raises(InvalidInput, match="mu_i, matched_i: expected two"):
        estimate_exposure(model, image_i, image_j, mu_i, np.isfinite(mu_i)[:5])
    with pytest.raises(InvalidInput, match="image_j: 1 channel"):
        estimate_exposure(model, image_i, image_j[..., 0], mu_i, np.isfinite(mu_i))
