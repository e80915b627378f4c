"""Float64 NumPy twins of the Warp kernels in ``vsynth.kernels``, one per computation, named
after its kernel (the row and column, one- and two-view variants of a kernel share it).

They define what the kernels compute — the tests compare the two on random inputs — and
serve as the float64 path of the host estimation code and of the public functions at small
N. Each is written as its kernel's ``@wp.func`` is: the same operations in the same order,
on one column per coordinate (a few NumPy operations per term: 20-30 µs at N = 10³).
"""

from __future__ import annotations

import numpy as np


def _columns(x) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=np.float64)
    return x[:, 0], x[:, 1]


def relative_affine_structure(A, e, x_i, x_j) -> np.ndarray:
    """Relative affine structure μ with ``x_j ≅ A x_i + μ e`` (Eq. 11) → ``(N,)``.

    Eq. 11, ``μ = −([x_j]× e)ᵀ([x_j]× A x_i) / ‖[x_j]× e‖²``, evaluated on the first two
    rows of the cross products (see :mod:`vsynth.conventions`). With ``y = A x_i``:
    ``μ = aᵀb / aᵀa``, ``a = e₃ x_j − e₁₂``, ``b = y₁₂ − y₃ x_j``.

    A : (3, 3), e : (3,), x_i, x_j : (N, 2) pixels.
    """
    A, e = np.asarray(A, dtype=np.float64), np.asarray(e, dtype=np.float64)
    (ui, vi), (uj, vj) = _columns(x_i), _columns(x_j)
    y0, y1, y2 = (A[r, 0] * ui + A[r, 1] * vi + A[r, 2] for r in range(3))  # A x_i
    ax, ay = e[2] * uj - e[0], e[2] * vj - e[1]
    bx, by = y0 - y2 * uj, y1 - y2 * vj
    return (ax * bx + ay * by) / (ax * ax + ay * ay)  # Eq. 11


def transfer_points(mats, x_i, mu) -> np.ndarray:
    """``x(t) = dehom(A_t x_i + μ b_t)`` (Eq. 29) for K matrices ``[A_t | b_t]`` → ``(K, N, 2)``.

    mats : (K, 3, 4), x_i : (N, 2) pixels, mu : (N,).
    """
    m = np.asarray(mats, dtype=np.float64)[:, :, :, None]  # (K, 3, 4, 1)
    u, v = _columns(x_i)
    y = m[:, :, 0] * u + m[:, :, 1] * v + m[:, :, 2] + m[:, :, 3] * np.asarray(mu, dtype=np.float64)  # (K, 3, N)
    w = 1.0 / y[:, 2]
    return np.stack([y[:, 0] * w, y[:, 1] * w], axis=-1)


def sampson_correction(F, x_i, x_j, iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Iterated Sampson correction of correspondences onto ``x_jᵀ F x_i = 0`` → (ŷ_i, ŷ_j).

    Each iteration: ``ẑ ← z − Jᵀ (c(ẑ) + J (z − ẑ)) / (J Jᵀ)`` with ``c = x_jᵀ F x_i`` and
    ``J = ∂c/∂(u_i, v_i, u_j, v_j)`` at ẑ; the first is Sampson's correction.

    F : (3, 3), x_i, x_j : (N, 2), in the wrapper's order.
    """
    F = np.asarray(F, dtype=np.float64)
    (ui, vi), (uj, vj) = _columns(x_i), _columns(x_j)
    ci, di, cj, dj = ui, vi, uj, vj
    for _ in range(iterations):
        p0, p1, p2 = (F[r, 0] * ci + F[r, 1] * di + F[r, 2] for r in range(3))  # F p: ∂c/∂x_j
        q0, q1 = (F[0, c] * cj + F[1, c] * dj + F[2, c] for c in range(2))  # Fᵀ q: ∂c/∂x_i
        lin = cj * p0 + dj * p1 + p2 + q0 * (ui - ci) + q1 * (vi - di) + p0 * (uj - cj) + p1 * (vj - dj)
        k = lin / (q0 * q0 + q1 * q1 + p0 * p0 + p1 * p1)
        ci, di, cj, dj = ui - k * q0, vi - k * q1, uj - k * p0, vj - k * p1
    return np.stack([ci, di], axis=1), np.stack([cj, dj], axis=1)
