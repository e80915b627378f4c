import numpy as np
import pytest
from conftest import SCENES, tilted_scene

from vsynth import DegenerateConfiguration, InvalidInput
from vsynth.conventions import normalizing_similarity
from vsynth.fundamental import epipoles_from_fundamental, fundamental_matrix_from_correspondences
from vsynth.homography import homography_from_fundamental
from vsynth.infinite import (
    infinite_homography_from_cameras,
    infinite_homography_from_parallel_planes,
    infinite_homography_from_plane_pair_and_vanishing_point,
    infinite_homography_from_vanishing_points,
    vanishing_point_sines,
)


class Setup:
    """Everything the four sources need, estimated from noise-free observations (pixels)."""

    def __init__(self, scene):
        self.scene = scene
        obs = self.obs = scene.observe(0.0)
        self.F = fundamental_matrix_from_correspondences(obs.x_i, obs.x_j)
        self.e_ij, self.e_ji = epipoles_from_fundamental(self.F)
        self.H = [
            homography_from_fundamental(self.F, self.e_ji, obs.x_i[obs.plane == k], obs.x_j[obs.plane == k])
            for k in range(4)
        ]
        r = obs.reference
        self.x0 = obs.x_i[r], obs.x_j[r]
        self.frame = normalizing_similarity(obs.x_i, obs.x_j)

    def estimate(self, source):
        o = self.obs
        if source == "ppm":
            return infinite_homography_from_cameras(self.scene.P_i * -3.0, self.scene.P_j * 0.5)  # any scale and sign
        if source == "vp3":
            T = self.frame  # condition (the VPs are far from the image)
            A = infinite_homography_from_vanishing_points(o.vp_i @ T.T, o.vp_j @ T.T, T @ self.e_ij, T @ self.e_ji)
            return np.linalg.solve(T, A @ T)
        if source == "plnvp":
            return infinite_homography_from_plane_pair_and_vanishing_point(
                self.H[0], self.H[1], self.e_ji, *self.x0, o.vp_i[:1], o.vp_j[:1], frame=self.frame
            )
        return infinite_homography_from_parallel_planes(
            [(self.H[0], self.H[1]), (self.H[2], self.H[3])], self.e_ji, *self.x0, frame=self.frame
        )


@pytest.fixture(scope="module", params=SCENES, ids=[name for name, _ in SCENES])
def setup(request):
    return Setup(request.param[1])


@pytest.mark.parametrize("source", ["ppm", "vp3", "plnvp", "pln"])
def test_every_source_recovers_the_true_infinite_homography(setup, source):
    A = setup.estimate(source)
    true_A = setup.scene.motion()[:3, :3]  # T_ij's top-left block is K R_ij K⁻¹ (Sec. 5)
    assert abs(np.linalg.det(A) - 1.0) < 1e-12
    assert np.abs(A - true_A).max() < 1e-7 * np.abs(true_A).max()


def test_vanishing_point_on_the_planes_is_degenerate(setup):
    o = setup.obs
    # the box's y axis lies in both planes x = ±1 (labels 0 and 1)
    with pytest.raises(DegenerateConfiguration, match=r"vp_i\[0\].*on the planes"):
        infinite_homography_from_plane_pair_and_vanishing_point(
            setup.H[0], setup.H[1], setup.e_ji, *setup.x0, o.vp_i[1:2], o.vp_j[1:2], frame=setup.frame
        )
    T = setup.frame
    A0, A1 = (T @ H @ np.linalg.inv(T) for H in setup.H[:2])
    x0 = [(T @ np.append(x, 1))[:2] for x in setup.x0]
    sines = vanishing_point_sines(A0, A1, T @ setup.e_ji, *x0, o.vp_i @ T.T)
    assert sines[0] > 0.05 and sines[1] < 1e-8 and sines[2] < 1e-8


def test_coincident_planes_and_pairs_parallel_to_each_other(setup):
    with pytest.raises(DegenerateConfiguration, match="coincide"):
        infinite_homography_from_parallel_planes(
            [(setup.H[0], setup.H[0]), (setup.H[2], setup.H[3])], setup.e_ji, *setup.x0, frame=setup.frame
        )
    with pytest.raises(DegenerateConfiguration, match="same vanishing line"):
        infinite_homography_from_parallel_planes(
            [(setup.H[0], setup.H[1]), (setup.H[1], setup.H[0])], setup.e_ji, *setup.x0, frame=setup.frame
        )
    with pytest.raises(InvalidInput, match="two"):
        infinite_homography_from_parallel_planes([(setup.H[0], setup.H[1])], setup.e_ji, *setup.x0)


def test_pairs_that_are_not_parallel_do_not_meet(paper):
    setup = Setup(tilted_scene(paper))
    with pytest.raises(DegenerateConfiguration, match="do not meet"):
        setup.estimate("pln")


def test_pencil_residual_tolerates_noise(paper, rng):
    """At σ = 2 px the true parallel pairs of the paper scene pass the test in 200 of 200 trials."""
    for _ in range(200):
        obs = paper.observe(2.0, rng)
        F = fundamental_matrix_from_correspondences(obs.x_i, obs.x_j)
        _, e_ji = epipoles_from_fundamental(F)
        H = [homography_from_fundamental(F, e_ji, obs.x_i[obs.plane == k], obs.x_j[obs.plane == k]) for k in range(4)]
        r = obs.reference
        infinite_homography_from_parallel_planes(
            [(H[0], H[1]), (H[2], H[3])], e_ji, obs.x_i[r], obs.x_j[r], frame=normalizing_similarity(obs.x_i, obs.x_j)
        )


def test_cameras_bad_input(paper):
    with pytest.raises(InvalidInput, match=r"P_j.*\(3, 4\)"):
        infinite_homography_from_cameras(paper.P_i, paper.P_j[:, :3])
    singular = paper.P_i.copy()
    singular[:, 2] = singular[:, 0]
    with pytest.raises(InvalidInput, match="singular"):
        infinite_homography_from_cameras(singular, paper.P_j)
