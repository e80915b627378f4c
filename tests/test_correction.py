import numpy as np
import pytest
import warp as wp
from conftest import true_fundamental

import vsynth
from vsynth import InvalidInput, twins
from vsynth.conventions import homogeneous
from vsynth.experiments import triangulation_floor


def epipolar_residual(F, x_i, x_j):
    return np.einsum("ni,ij,nj->n", homogeneous(x_j), F, homogeneous(x_i))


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
    assert isinstance(y_i, wp.array) and y_j.shape == (50, 2)  # points as rows, as for NumPy
    with pytest.raises(InvalidInput, match="iterations"):
        vsynth.sampson_correction(F, x, x, 0)
    with pytest.raises(InvalidInput, match=r"F: expected shape \(3, 3\)"):
        vsynth.sampson_correction(F[:2], x, x)
