import numpy as np
import pytest
import warp as wp
from conftest import DEVICES
from test_fundamental import true_fundamental

import vsynth
from vsynth import InvalidInput, twins
from vsynth.conventions import homogeneous
from vsynth.experiments import triangulation_floor


def epipolar_residual(F, x_i, x_j):
    return np.einsum("ni,ij,nj->n", homogeneous(x_j), F, homogeneous(x_i))


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_kernel_matches_twin(rng, device, dtype):
    F = rng.normal(size=(3, 3)) * [[1e-6, 1e-6, 1e-3], [1e-6, 1e-6, 1e-3], [1e-3, 1e-3, 1]]
    x_i = rng.uniform((0, 0), (1600, 1200), (4000, 2))
    x_j = x_i + rng.normal(0, 30, x_i.shape)
    y_i, y_j = vsynth.sampson_correction(F, x_i, x_j, 3, device=device, dtype=dtype)
    t_i, t_j = twins.sampson_correction(
        F, np.asarray(x_i, dtype).astype(float), np.asarray(x_j, dtype).astype(float), 3
    )
    rtol = 2.0**-23 if dtype == np.float32 else 1e-12  # one ulp of float32; a few of float64
    np.testing.assert_allclose(y_i, t_i, rtol=rtol, atol=1e-9 if dtype == np.float64 else 0)
    np.testing.assert_allclose(y_j, t_j, rtol=rtol, atol=1e-9 if dtype == np.float64 else 0)


def test_correction_reaches_the_epipolar_geometry_and_the_floor(paper, rng):
    F = true_fundamental(paper)
    F /= np.linalg.norm(F)
    clean = paper.observe(0.0)
    squared = []
    for _ in range(50):
        obs = paper.observe(1.0, rng)
        y_i, y_j = twins.sampson_correction(F, obs.x_i, obs.x_j, 3)
        assert np.abs(epipolar_residual(F, y_i, y_j)).max() < 1e-12  # exactly on it after 3 iterations
        # the corrected points move only by the noise (never away from the measurements)
        assert np.abs(y_j - obs.x_j).max() < 6.0
        obj = paper.object_index
        squared.append(((y_j[obj] - clean.x_j[obj]) ** 2).sum(1))
    rmse = np.sqrt(np.mean(squared))
    _, floor = triangulation_floor(paper)
    # optimal triangulation with the true F attains the first-order bound; 550 samples of
    # a χ²: ±6 % at 2σ
    assert abs(rmse / floor - 1) < 0.06, (rmse, floor)


def test_warp_arrays_and_bad_input(rng):
    F = np.array([[0, -1e-3, 0.1], [1e-3, 0, -0.5], [-0.1, 0.5, 1e-3]])
    x = rng.uniform(0, 1000, (50, 2))
    wi, wj = wp.array(x, dtype=wp.vec2d), wp.array(x + 3, dtype=wp.vec2d)
    y_i, y_j = vsynth.sampson_correction(F, wi, wj, 2)
    assert isinstance(y_i, wp.array) and y_j.shape == (2, 50)  # columns (structure of arrays)
    with pytest.raises(InvalidInput, match="iterations"):
        vsynth.sampson_correction(F, x, x, 0)
    with pytest.raises(InvalidInput, match=r"F: expected shape \(3, 3\)"):
        vsynth.sampson_correction(F[:2], x, x)
