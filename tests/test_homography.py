import numpy as np
import pytest
from conftest import SCENES

from vsynth import DegenerateConfiguration, InvalidInput
from vsynth.conventions import apply_homography
from vsynth.fundamental import epipoles_from_fundamental, fundamental_matrix_from_correspondences
from vsynth.homography import homography_from_correspondences, homography_from_fundamental


def same_up_to_scale(A, B):
    A, B = A / np.linalg.norm(A), B / np.linalg.norm(B)
    return min(np.abs(A - B).max(), np.abs(A + B).max())


@pytest.mark.parametrize("name,scene", SCENES)
def test_both_estimators_are_exact_and_agree(name, scene):
    obs = scene.observe(0.0)
    F = fundamental_matrix_from_correspondences(obs.x_i, obs.x_j)
    e_ij, e_ji = epipoles_from_fundamental(F)
    for label in range(4):
        on = obs.plane == label
        A = homography_from_correspondences(obs.x_i[on], obs.x_j[on])
        B = homography_from_fundamental(F, e_ji, obs.x_i[on], obs.x_j[on])
        assert np.abs(apply_homography(A, obs.x_i[on]) - obs.x_j[on]).max() < 1e-7
        assert np.abs(apply_homography(B, obs.x_i[on]) - obs.x_j[on]).max() < 1e-7
        assert same_up_to_scale(A, B) < 1e-8
        assert np.linalg.norm(np.cross(B @ e_ij, e_ji)) < 1e-12  # compatible: A e_ij ≅ e_ji


def test_noisy_compatible_homography_maps_the_epipole_exactly(paper, rng):
    obs = paper.observe(1.0, rng)
    F = fundamental_matrix_from_correspondences(obs.x_i, obs.x_j)
    e_ij, e_ji = epipoles_from_fundamental(F)
    on = obs.plane == 2
    B = homography_from_fundamental(F, e_ji, obs.x_i[on], obs.x_j[on])
    Be = B @ e_ij
    assert np.linalg.norm(np.cross(Be / np.linalg.norm(Be), e_ji)) < 1e-10
    # and it still fits the plane to the noise level (σ = 1 px per coordinate)
    assert np.sqrt(np.mean((apply_homography(B, obs.x_i[on]) - obs.x_j[on]) ** 2)) < 3.0


def test_four_points_and_degenerate_sets(rng):
    x = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]) * 300 + 100
    H = np.array([[1.1, 0.05, 20.0], [-0.03, 0.95, 5.0], [1e-4, 2e-4, 1.0]])
    A = homography_from_correspondences(x, apply_homography(H, x))
    assert same_up_to_scale(A, H) < 1e-12
    with pytest.raises(InvalidInput, match="at least 4"):
        homography_from_correspondences(x[:3], x[:3])
    u = rng.uniform(0, 1000, 10)
    line = np.column_stack([u, 2 * u + 1])
    with pytest.raises(DegenerateConfiguration, match="collinear"):
        homography_from_correspondences(line, line + 5)
    three_on_a_line = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [0.0, 5.0]])
    with pytest.raises(DegenerateConfiguration):
        homography_from_correspondences(three_on_a_line, three_on_a_line)
