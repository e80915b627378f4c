import numpy as np
import pytest
from conftest import SCENES, TIMES

from vsynth.conventions import skew
from vsynth.synthetic import paper_scene


def se3_power(R, t, s):
    """(R, t)^s along the SE(3) geodesic by Rodrigues' formula — independent of vsynth's logm."""
    theta = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / (2 * np.sin(theta))
    W = skew(w)

    def exp_so3(a):
        return np.eye(3) + np.sin(a) * W + (1 - np.cos(a)) * W @ W

    def V(a):  # exp of the twist a·(w, v) has translation V(a) v
        if a == 0:
            return np.zeros((3, 3))
        return a * np.eye(3) + (1 - np.cos(a)) * W + (a - np.sin(a)) * W @ W

    v = np.linalg.solve(V(theta), t)
    return exp_so3(s * theta), V(s * theta) @ v


@pytest.mark.parametrize("name,scene", SCENES)
def test_ground_truth_is_the_se3_geodesic(name, scene):
    K = scene.K
    Rt_i, Rt_j = (np.linalg.solve(K, P) for P in (scene.P_i, scene.P_j))
    R = Rt_j[:, :3] @ Rt_i[:, :3].T
    t = Rt_j[:, 3] - R @ Rt_i[:, 3]
    X_cam = scene.points @ Rt_i[:, :3].T + Rt_i[:, 3]  # scene in camera i's frame
    truth = scene.ground_truth(TIMES)
    for k, s in enumerate(TIMES):
        R_s, t_s = se3_power(R, t, s)
        x = (X_cam @ R_s.T + t_s) @ K.T
        assert np.abs(x[:, :2] / x[:, 2:] - truth[k]).max() < 1e-8


@pytest.mark.parametrize("name,scene", SCENES)
def test_endpoints_are_the_two_views(name, scene):
    x0, x1 = scene.ground_truth([0.0, 1.0])
    assert np.abs(x0 - scene.project(scene.points, scene.P_i)).max() < 1e-9
    assert np.abs(x1 - scene.project(scene.points, scene.P_j)).max() < 1e-9


def test_paper_scene_layout():
    s = paper_scene()
    assert (s.plane >= 0).sum() == 400 and len(s.object_index) == 11 and len(s.points) == 411
    assert [int((s.plane == k).sum()) for k in range(4)] == [100] * 4
    assert s.reference in s.object_index
    assert np.allclose(s.K, s.K[[0, 1, 2]]) and s.image_size == (1600, 1200)
    for P in (s.P_i, s.P_j):
        x = s.project(np.vstack([s.points, s.vertices]), P)
        assert x.min() > 0 and (x < (1600, 1200)).all()
    obs = s.observe(0.0)
    assert obs.vp_i.shape == (3, 3) and obs.parallel.tolist() == [[0, 1], [2, 3]]


def test_noise_is_seeded_and_has_the_requested_sigma():
    s = paper_scene()
    a = s.observe(2.0, np.random.default_rng(5))
    b = s.observe(2.0, np.random.default_rng(5))
    assert np.array_equal(a.x_i, b.x_i) and np.array_equal(a.vp_j, b.vp_j)
    clean = s.observe(0.0)
    residual = np.concatenate([a.x_i - clean.x_i, a.x_j - clean.x_j]).ravel()
    assert abs(residual.std() - 2.0) < 0.1
