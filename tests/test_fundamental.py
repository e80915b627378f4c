import numpy as np
import pytest
from conftest import SCENES, true_fundamental  # test_correction.py imports it from here too

from vsynth import DegenerateConfiguration, InvalidInput
from vsynth.conventions import homogeneous
from vsynth.fundamental import epipoles_from_fundamental, fundamental_matrix_from_correspondences


@pytest.mark.parametrize("name,scene", SCENES)
def test_exact_on_noise_free_data(name, scene):
    obs = scene.observe(0.0)
    F = fundamental_matrix_from_correspondences(obs.x_i, obs.x_j)
    F_true = true_fundamental(scene)
    F_true /= np.linalg.norm(F_true)
    assert min(np.abs(F - F_true).max(), np.abs(F + F_true).max()) < 1e-9
    assert np.linalg.matrix_rank(F, tol=1e-12) == 2
    residual = np.einsum("ni,ij,nj->n", homogeneous(obs.x_j), F, homogeneous(obs.x_i))
    assert np.abs(residual).max() < 1e-9


@pytest.mark.parametrize("name,scene", SCENES[:3])
def test_epipoles_are_the_null_vectors_and_the_camera_centres(name, scene):
    obs = scene.observe(0.0)
    F = fundamental_matrix_from_correspondences(obs.x_i, obs.x_j)
    e_ij, e_ji = epipoles_from_fundamental(F)
    assert np.linalg.norm(F @ e_ij) < 1e-12 and np.linalg.norm(F.T @ e_ji) < 1e-12
    C_j = np.linalg.svd(scene.P_j)[2][-1]
    expected = scene.P_i @ C_j  # image of camera j's centre in image i
    assert np.linalg.norm(np.cross(e_ij, expected / np.linalg.norm(expected))) < 1e-8


def test_eight_points_suffice(paper):
    obs = paper.observe(0.0)
    pick = np.array([0, 57, 120, 199, 230, 333, 401, 410])
    F = fundamental_matrix_from_correspondences(obs.x_i[pick], obs.x_j[pick])
    residual = np.einsum("ni,ij,nj->n", homogeneous(obs.x_j), F, homogeneous(obs.x_i))
    assert np.abs(residual).max() < 1e-8


def test_bad_input(paper, rng):
    obs = paper.observe(0.0)
    with pytest.raises(InvalidInput, match="x_i.*at least 8"):
        fundamental_matrix_from_correspondences(obs.x_i[:7], obs.x_j[:7])
    with pytest.raises(InvalidInput, match=r"x_j.*\(N, 2\)"):
        fundamental_matrix_from_correspondences(obs.x_i, homogeneous(obs.x_j))
    with pytest.raises(InvalidInput, match="x_j.*match"):
        fundamental_matrix_from_correspondences(obs.x_i, obs.x_j[:-1])
    bad = obs.x_j.copy()
    bad[5, 1] = np.nan
    with pytest.raises(InvalidInput, match="x_j.*NaN"):
        fundamental_matrix_from_correspondences(obs.x_i, bad)
    with pytest.raises(InvalidInput, match="x_i.*distinct"):
        fundamental_matrix_from_correspondences(np.repeat(obs.x_i[:4], 3, axis=0), obs.x_j[:12])
    u = rng.uniform(0, 1600, 30)
    collinear = np.column_stack([u, 0.3 * u + 100])
    with pytest.raises(DegenerateConfiguration, match="do not determine F"):
        fundamental_matrix_from_correspondences(collinear, rng.uniform(0, 1000, (30, 2)))
    on_one_plane = obs.plane == 0  # a homography relates them: F is not determined
    with pytest.raises(DegenerateConfiguration):
        fundamental_matrix_from_correspondences(obs.x_i[on_one_plane], obs.x_j[on_one_plane])
