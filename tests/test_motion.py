import numpy as np
import pytest
from conftest import SCENES
from hypothesis import given, settings
from hypothesis import strategies as st

from vsynth import DegenerateConfiguration, InvalidInput, NoPrincipalLogarithm
from vsynth.conventions import homogeneous
from vsynth.infinite import infinite_homography_from_cameras
from vsynth.motion import (
    matrix_power,
    motion_matrix,
    principal_logarithm,
    projective_points,
    relative_motion,
    relative_motion_from_correspondences,
    scale_epipole,
    scene_calibration_matrix,
)
from vsynth.synthetic import camera_matrix, look_at
from vsynth.twins import relative_affine_structure


def depths(P, X):
    return (homogeneous(X) @ P.T)[:, 2]


@pytest.mark.parametrize("name,scene", SCENES)
def test_closed_form_motion_is_the_conjugated_euclidean_one(name, scene):
    """With the true A∞ and epipole: e = ē/z_i⁰, β = z_j⁰/z_i⁰ (Eq. 27), and
    M = V·D = H_i T_ij H_i⁻¹ with H_i = diag(1, 1, 1, z_i⁰) (Sec. 5.1)."""
    obs = scene.observe(0.0)
    r = obs.reference
    A = infinite_homography_from_cameras(scene.P_i, scene.P_j)
    e_bar = scene.motion()[:3, 3]  # ē_ji = P_j C_i at the scale of T_ij
    e, beta = scale_epipole(A, e_bar * -7.0, obs.x_i[r], obs.x_j[r])  # any scale in, the same e out
    z_i, z_j = depths(scene.P_i, scene.points[r : r + 1])[0], depths(scene.P_j, scene.points[r : r + 1])[0]
    assert np.allclose(e, e_bar / z_i, rtol=1e-10, atol=0) and abs(beta - z_j / z_i) < 1e-10
    mu = relative_affine_structure(A, e, obs.x_i, obs.x_j)
    assert abs(mu[r] - 1.0) < 1e-12  # μ(x⁰) = 1
    assert np.allclose(mu, z_i / depths(scene.P_i, scene.points), rtol=1e-9)  # μ = z_i⁰ / z_i
    D = relative_motion(A, e, beta)
    V = scene_calibration_matrix(D)
    assert np.allclose(V, np.diag([1, 1, 1, 1 / beta]))  # the typo: not β
    M = motion_matrix(D)
    assert np.allclose(M[3], [0, 0, 0, 1], atol=1e-15)
    H_i = np.diag([1.0, 1.0, 1.0, z_i])
    assert np.allclose(M, H_i @ scene.motion() @ np.linalg.inv(H_i), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name,scene", SCENES)
def test_motion_from_correspondences_equals_the_closed_form(name, scene):
    obs = scene.observe(0.0)
    r = obs.reference
    A = infinite_homography_from_cameras(scene.P_i, scene.P_j)
    e, beta = scale_epipole(A, scene.motion()[:3, 3], obs.x_i[r], obs.x_j[r])
    A_inv = np.linalg.inv(A)
    C_j = np.linalg.svd(scene.P_j)[2][-1]  # centre of camera j
    e_ij, _ = scale_epipole(A_inv, scene.P_i @ C_j, obs.x_j[r], obs.x_i[r])  # roles swapped
    X_i = projective_points(obs.x_i, relative_affine_structure(A, e, obs.x_i, obs.x_j))
    X_j = projective_points(obs.x_j, relative_affine_structure(A_inv, e_ij, obs.x_j, obs.x_i))
    D = relative_motion_from_correspondences(X_i, X_j)
    assert abs(np.linalg.det(D[:3, :3]) - 1) < 1e-12
    assert np.allclose(D, relative_motion(A, e, beta), rtol=1e-7, atol=1e-9 * np.abs(D).max())


def random_motion(rng, f=1000.0):
    """A motion matrix similar to an SE(3) element, like the ones the pipeline builds."""
    K = np.array([[f, 0, 800], [0, f, 600], [0, 0, 1.0]])
    P_i = camera_matrix(K, *look_at(rng.normal(0, 3, 3) + (0, 0, -8), rng.normal(0, 0.5, 3)))
    P_j = camera_matrix(K, *look_at(rng.normal(0, 3, 3) + (0, 0, -8), rng.normal(0, 0.5, 3)))
    T_i, T_j = (np.vstack([P, [0, 0, 0, 1.0]]) for P in (P_i, P_j))
    return (
        np.diag([1, 1, 1, rng.uniform(2, 10)]) @ T_j @ np.linalg.inv(T_i) @ np.diag([1, 1, 1, 1 / rng.uniform(2, 10)])
    )


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), s=st.floats(-2, 2), t=st.floats(-2, 2))
def test_powers_compose(seed, s, t):
    M = random_motion(np.random.default_rng(seed))
    Ms, Mt, Mst = matrix_power(M, [s, t, s + t])
    scale = np.abs(M).max()
    assert np.abs(Ms @ Mt - Mst).max() < 1e-9 * scale


def test_powers_at_zero_one_and_minus_one(rng):
    for _ in range(10):
        M = random_motion(rng)
        P0, P1, Pm = matrix_power(M, [0.0, 1.0, -1.0])
        assert np.abs(P0 - np.eye(4)).max() < 1e-12
        assert np.abs(P1 - M).max() < 1e-10 * np.abs(M).max()
        assert np.abs(Pm - np.linalg.inv(M)).max() < 1e-10 * np.abs(np.linalg.inv(M)).max()


def test_pure_translation_is_defective_but_has_a_logarithm():
    M = np.eye(4)
    M[:3, 3] = [300.0, -20.0, 0.1]  # A∞ = I: a single Jordan block of eigenvalue 1
    assert np.allclose(matrix_power(M, 0.5)[0][:3, 3], M[:3, 3] / 2)


def test_no_principal_logarithm():
    K = np.array([[900.0, 0, 800], [0, 900, 600], [0, 0, 1]])
    R = np.diag([-1.0, 1.0, -1.0])  # half a turn about the vertical axis
    M = np.eye(4)
    M[:3, :3] = K @ R @ np.linalg.inv(K)
    with pytest.raises(NoPrincipalLogarithm, match="negative real axis"):
        matrix_power(M, 0.5)
    with pytest.raises(NoPrincipalLogarithm):
        principal_logarithm(np.diag([1.0, 1.0, 0.0, 1.0]))
    assert issubclass(NoPrincipalLogarithm, DegenerateConfiguration)


def test_bad_input():
    with pytest.raises(InvalidInput, match="t"):
        matrix_power(np.eye(4), [])
    with pytest.raises(InvalidInput, match="NaN"):
        matrix_power(np.eye(4), [0.5, np.nan])
    with pytest.raises(InvalidInput, match="at least 5"):
        relative_motion_from_correspondences(np.ones((4, 4)), np.ones((4, 4)))
    with pytest.raises(DegenerateConfiguration, match="epipole"):
        scale_epipole(np.eye(3), np.array([100.0, 50.0, 1.0]), np.array([10.0, 10.0]), np.array([100.0, 50.0]))


def test_logarithm_matches_scipy(rng):
    import scipy.linalg

    for _ in range(20):
        M = random_motion(rng)
        B, _ = scipy.linalg.matrix_balance(M, permute=False, separate=True)
        L = principal_logarithm(B)
        expected = scipy.linalg.logm(B).real
        assert np.abs(L - expected).max() < 1e-12 * max(np.abs(expected).max(), 1.0)
        assert np.abs(scipy.linalg.expm(L) - B).max() < 1e-12 * np.abs(B).max()
