"""Float64 NumPy twins of the Warp kernels in ``vsynth.kernels``, one per kernel, same name.

They define what the kernels compute — the tests compare the two on random inputs — and
serve as the float64 path of the host estimation code.
"""

from __future__ import annotations

import numpy as np

from .conventions import homogeneous


def relative_affine_structure(A, e, x_i, x_j) -> np.ndarray:
    """Relative affine structure μ with ``x_j ≅ A x_i + μ e`` (Eq. 11) → ``(N,)``.

    Eq. 11, ``μ = −([x_j]× e)ᵀ([x_j]× A x_i) / ‖[x_j]× e‖²``, evaluated on the first two
    rows of the cross products (see :mod:`vsynth.conventions`). With ``y = A x_i``:
    ``μ = aᵀb / aᵀa``, ``a = e₃ x_j − e₁₂``, ``b = y₁₂ − y₃ x_j``.

    A : (3, 3), e : (3,), x_i, x_j : (N, 2) pixels.
    """
    e = np.asarray(e, dtype=np.float64)
    x_j = np.asarray(x_j, dtype=np.float64)
    y = homogeneous(x_i) @ np.asarray(A, dtype=np.float64).T  # (N,3) A x_i
    a = e[2] * x_j - e[:2]  # (N,2)
    b = y[:, :2] - y[:, 2:] * x_j  # (N,2)
    return np.einsum("nk,nk->n", a, b) / np.einsum("nk,nk->n", a, a)


def transfer_points(mats, x_i, mu) -> np.ndarray:
    """``x(t) = dehom(A_t x_i + μ b_t)`` (Eq. 29) for K matrices ``[A_t | b_t]`` → ``(K, N, 2)``.

    mats : (K, 3, 4), x_i : (N, 2) pixels, mu : (N,).
    """
    X = np.column_stack([homogeneous(x_i), np.asarray(mu, dtype=np.float64)])  # (N,4)
    y = np.einsum("kab,nb->kna", np.asarray(mats, dtype=np.float64), X)  # (K,N,3)
    return y[..., :2] / y[..., 2:]


def sampson_correction(F, x_i, x_j, iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Iterated Sampson correction of correspondences onto ``x_jᵀ F x_i = 0`` → (ŷ_i, ŷ_j).

    Each iteration: ``ẑ ← z − Jᵀ (c(ẑ) + J (z − ẑ)) / (J Jᵀ)`` with ``c = x_jᵀ F x_i`` and
    ``J = ∂c/∂(u_i, v_i, u_j, v_j)`` at ẑ; the first is Sampson's correction.

    F : (3, 3), x_i, x_j : (N, 2), in the wrapper's order.
    """
    F = np.asarray(F, dtype=np.float64)
    z_i, z_j = np.asarray(x_i, dtype=np.float64), np.asarray(x_j, dtype=np.float64)
    c_i, c_j = z_i.copy(), z_j.copy()
    for _ in range(iterations):
        p, q = homogeneous(c_i), homogeneous(c_j)
        Fp = p @ F.T  # (N,3)
        Ftq = q @ F  # (N,3)
        c = np.einsum("nk,nk->n", q, Fp)
        lin = c + np.einsum("nk,nk->n", Ftq[:, :2], z_i - c_i) + np.einsum("nk,nk->n", Fp[:, :2], z_j - c_j)
        k = lin / (np.einsum("nk,nk->n", Ftq[:, :2], Ftq[:, :2]) + np.einsum("nk,nk->n", Fp[:, :2], Fp[:, :2]))
        c_i = z_i - k[:, None] * Ftq[:, :2]
        c_j = z_j - k[:, None] * Fp[:, :2]
    return c_i, c_j


def transfer_view(m, x_i, mu) -> np.ndarray:
    """One view of :func:`transfer_points`: ``dehom(A_t x_i + μ b_t)`` for one ``[A_t | b_t]``
    (3, 4) → ``(N, 2)``."""
    return transfer_points(np.asarray(m)[None], x_i, mu)[0]
