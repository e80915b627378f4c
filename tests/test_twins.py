"""Properties of the float64 definitions the kernels are held to."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vsynth.conventions import homogeneous, skew
from vsynth.twins import relative_affine_structure


def eq11_three_rows(A, e, x_i, x_j):
    """Eq. 11 exactly as printed: μ = −([x_j]× e)ᵀ([x_j]× A x_i) / ‖[x_j]× e‖²."""
    q = homogeneous(x_j)
    w = np.einsum("nab,b->na", skew(q), e)
    h = np.einsum("nab,nb->na", skew(q), homogeneous(x_i) @ A.T)
    return -np.einsum("na,na->n", w, h) / np.einsum("na,na->n", w, w)


def consistent_data(rng, n=200):
    A = np.eye(3) + rng.normal(0, 0.05, (3, 3)) * [[1, 1, 300], [1, 1, 300], [1e-4, 1e-4, 1]]
    e = np.array([*rng.uniform(-3000, 3000, 2), rng.uniform(0.2, 1.0)])
    x_i = rng.uniform((0, 0), (1600, 1200), (n, 2))
    mu = rng.uniform(0.5, 1.5, n)
    y = homogeneous(x_i) @ A.T + mu[:, None] * e
    return A, e, x_i, y[:, :2] / y[:, 2:], mu


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31))
def test_two_rows_equal_eq11_on_consistent_data(seed):
    A, e, x_i, x_j, mu = consistent_data(np.random.default_rng(seed))
    np.testing.assert_allclose(relative_affine_structure(A, e, x_i, x_j), mu, rtol=1e-9)
    np.testing.assert_allclose(eq11_three_rows(A, e, x_i, x_j), mu, rtol=1e-6)


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    angle=st.floats(-3.1, 3.1),
    scale=st.floats(0.01, 100),
    shift=st.tuples(st.floats(-5e3, 5e3), st.floats(-5e3, 5e3)),
)
def test_invariant_to_image_similarities_on_noisy_data(seed, angle, scale, shift):
    rng = np.random.default_rng(seed)
    A, e, x_i, x_j, _ = consistent_data(rng)
    x_j = x_j + rng.normal(0, 2.0, x_j.shape)  # off the epipolar lines
    c, s = np.cos(angle), np.sin(angle)
    T = np.array([[scale * c, -scale * s, shift[0]], [scale * s, scale * c, shift[1]], [0, 0, 1]])
    move = lambda x: (homogeneous(x) @ T.T)[:, :2]  # noqa: E731
    mu = relative_affine_structure(A, e, x_i, x_j)
    mu_moved = relative_affine_structure(T @ A @ np.linalg.inv(T), T @ e, move(x_i), move(x_j))
    np.testing.assert_allclose(mu_moved, mu, rtol=1e-7, atol=1e-9)
