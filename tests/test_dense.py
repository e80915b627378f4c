"""The Warp kernels against their float64 NumPy twins, on fresh random inputs."""

import numpy as np
import pytest
import warp as wp
from conftest import CUDA, DEVICES

import vsynth
from vsynth import DegenerateConfiguration, InvalidInput, twins
from vsynth.motion import transfer_matrices


def random_problem(rng, n):
    x_i = rng.uniform((0, 0), (1600, 1200), (n, 2))
    x_j = x_i + rng.normal(0, 40, (n, 2))
    A = np.eye(3) + rng.normal(0, 0.05, (3, 3)) * [[1, 1, 300], [1, 1, 300], [1e-4, 1e-4, 1]]
    e = np.array([rng.uniform(-3000, 3000), rng.uniform(-3000, 3000), rng.uniform(0.2, 1)])
    M = np.eye(4)
    M[:3, :3] = A
    M[:3, 3] = e
    return x_i, x_j, A, e, M


def as_stored(x, dtype):
    return np.asarray(x, dtype=dtype).astype(np.float64)  # what the kernel actually reads


def assert_matches(actual, twin, dtype):
    """float32 results are the float64 result of the rounded inputs, rounded once: within
    one ulp (2⁻²³ relative). float64 results differ from the twin by the operation order:
    a few ulps of the terms, which cancel where μ is small (worst seen 6e-17 absolute)."""
    if dtype == np.float32:
        np.testing.assert_allclose(actual, twin, rtol=2.0**-23, atol=0)
    else:
        np.testing.assert_allclose(actual, twin, rtol=1e-12, atol=1e-14 * np.abs(twin).max())


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_structure_kernel_matches_twin(rng, device, dtype):
    x_i, x_j, A, e, _ = random_problem(rng, 5000)
    mu = vsynth.relative_affine_structure(A, e, x_i, x_j, device=device, dtype=dtype)
    assert mu.dtype == dtype and mu.shape == (5000,)
    twin = twins.relative_affine_structure(A, e, as_stored(x_i, dtype), as_stored(x_j, dtype))
    assert_matches(mu, twin, dtype)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_transfer_kernel_matches_twin(rng, device, dtype):
    x_i, _, _, _, M = random_problem(rng, 3000)
    mu = rng.uniform(0.5, 1.5, 3000)
    t = np.array([0.0, 0.3, 1.0, 1.7])
    x_t = vsynth.transfer_points(M, x_i, mu, t, device=device, dtype=dtype)
    assert x_t.dtype == dtype and x_t.shape == (4, 3000, 2)
    twin = twins.transfer_points(transfer_matrices(M, t), as_stored(x_i, dtype), as_stored(mu, dtype))
    assert_matches(x_t, twin, dtype)
    assert np.array_equal(x_t[0], np.asarray(x_i, dtype))  # t = 0 is the identity, exactly


@pytest.mark.parametrize("device", DEVICES)
def test_warp_arrays_in_warp_arrays_out(rng, device):
    x_i, x_j, A, e, M = random_problem(rng, 1000)
    wi = wp.array(x_i.astype(np.float32), dtype=wp.vec2f, device=device)
    wj = wp.array(x_j.astype(np.float32), dtype=wp.vec2f, device=device)
    mu = wp.empty(1000, dtype=wp.float32, device=device)
    same = vsynth.relative_affine_structure(A, e, wi, wj, out=mu)
    assert same is mu and mu.device == wp.get_device(device)
    out = wp.empty((2, 1000), dtype=wp.vec2f, device=device)
    assert vsynth.transfer_points(M, wi, mu, [0.2, 0.9], out=out) is out
    expected = vsynth.transfer_points(M, x_i, mu.numpy(), [0.2, 0.9], device=device)
    assert np.array_equal(out.numpy(), expected)
    fresh = vsynth.transfer_points(M, wi, mu, 0.5)
    assert isinstance(fresh, wp.array) and fresh.shape == (1, 2, 1000)  # views as columns (K, 2, N)
    assert np.array_equal(fresh.numpy()[0].T, vsynth.transfer_points(M, x_i, mu.numpy(), 0.5, device=device)[0])
    columns = wp.array(np.ascontiguousarray(x_i.T, dtype=np.float32), device=device)  # (2, N) in
    assert np.array_equal(vsynth.relative_affine_structure(A, e, columns, wj).numpy(), mu.numpy())


def test_bad_input(rng):
    x_i, x_j, A, e, M = random_problem(rng, 10)
    with pytest.raises(InvalidInput, match=r"x_j.*10 points"):
        vsynth.relative_affine_structure(A, e, x_i, x_j[:9])
    with pytest.raises(InvalidInput, match=r"A_inf.*\(3, 3\)"):
        vsynth.relative_affine_structure(A[:2], e, x_i, x_j)
    with pytest.raises(InvalidInput, match="dtype"):
        vsynth.relative_affine_structure(A, e, x_i, x_j, dtype=np.int32)
    with pytest.raises(InvalidInput, match="mu"):
        vsynth.transfer_points(M, x_i, np.ones(9), 0.5)
    bad = x_i.copy()
    bad[3] = np.inf
    with pytest.raises(InvalidInput, match=r"x_i.*NaN or inf"):
        vsynth.transfer_points(M, bad, np.ones(10), 0.5)
    wi = wp.array(x_i.astype(np.float32), dtype=wp.vec2f)
    wj64 = wp.array(x_j, dtype=wp.vec2d)
    with pytest.raises(InvalidInput, match="x_j: expected 10 points of float32"):
        vsynth.relative_affine_structure(A, e, wi, wj64)
    with pytest.raises(InvalidInput, match="x_j: expected 10 points of float32 like x_i, got 10 of float64"):
        vsynth.relative_affine_structure(A, e, wi, x_j)
    with pytest.raises(InvalidInput, match=r"x_t: expected \(>= 2, 2, 10\)"):
        vsynth.transfer_points(M, wi, wp.ones(10, dtype=wp.float32), [0.1, 0.2], out=wp.empty((1, 10), dtype=wp.vec2f))
    if not CUDA:
        with pytest.raises(InvalidInput, match="device"):
            vsynth.relative_affine_structure(A, e, x_i, x_j, device="cuda")


def test_point_at_the_epipole_raises(rng):
    x_i, x_j, A, e, _ = random_problem(rng, 10)
    e[2] = 0.5  # so that e₃ x_j − e₁₂ vanishes exactly
    x_j[4] = e[:2] / e[2]  # in float64 storage (float32 rounding moves it off)
    with pytest.raises(DegenerateConfiguration, match=r"x_j\[4\].*epipole"):
        vsynth.relative_affine_structure(A, e, x_i, x_j, dtype=np.float64)
