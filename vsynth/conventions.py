"""Conventions of vsynth — the one place they are written down.

Points and views
    Points are pixel coordinates in arrays of shape ``(N, 2)``, one row per point. In the
    maths homogeneous vectors are columns, ``x = (u, v, 1)``. View *i* is the first
    (reference) image, view *j* the second. Host arrays are float64; kernel buffers are
    float32 by default and float64 on request.

Images
    An image is a NumPy array ``(H, W)`` (grey) or ``(H, W, C)`` (colour), float32 in
    [0, 1] or uint8. Pixel (row r, column c) has its **centre** at the point
    ``(u, v) = (c, r)`` (OpenCV's convention), so the image covers
    ``[−0.5, W − 0.5] × [−0.5, H − 0.5]``.

Epipolar geometry
    ``x_jᵀ F x_i = 0``. ``e_ij`` is the epipole **in image i** (``F e_ij = 0``), ``e_ji``
    the epipole in image j (``Fᵀ e_ji = 0``).

Homographies
    A homography maps view i to view j, ``x_j ≅ A x_i``. The infinite homography ``A∞`` is
    scaled to ``det A∞ = 1`` (equal intrinsics), which fixes its scale and sign.

Relative affine structure (paper Eq. 11)
    ``μ = −([x_j]× e)ᵀ([x_j]× A x_i) / ‖[x_j]× e‖²`` so that ``x_j ≅ A x_i + μ e``,
    evaluated on the first two rows of the two cross products: ``μ = aᵀb / aᵀa`` with
    ``a = e₃ x_j − e₁₂``, ``b = y₁₂ − y₃ x_j``, ``y = A x_i``. On consistent data this is
    Eq. 11 exactly. The third row, ``u e₂ − v e₁``, multiplies pixel coordinates together:
    where the epipolar line of a point passes near the pixel origin it makes μ change by
    ~0.7 per pixel of offset *across* the line (measured), so float32 rounding alone moved
    x(t) by 2·10⁻² px. The two-row form is invariant to image similarities and, to first
    order, blind to offsets across the epipolar line: it projects along it.
    The epipole is scaled with a reference correspondence ``(x_i⁰, x_j⁰)`` so that
    ``μ(x⁰) = 1``: ``β x_j⁰ = A∞ x_i⁰ + s e`` and ``e ← s e`` (Eqs. 26-27).

Motion
    ``D = [[A∞, e], [0ᵀ, β]]`` (Eq. 24 with Eq. 27), ``V = diag(1, 1, 1, 1/β)`` — the paper's
    display of ``V_j`` ends in "= β", a typo: Eq. 28 needs ``V·D = [[A∞, e], [0ᵀ, 1]]`` —
    and ``M = V·D``. The virtual view is ``x(t) ≅ [I|0] M^t [x_i; μ]`` (Eq. 29) with
    ``M^t = expm(t·logm M)`` and the principal logarithm; only the top three rows of
    ``M^t``, ``[A_t | b_t]``, reach the kernels. t = 0 gives x_i, t = 1 the transfer to
    view j, t outside [0, 1] extrapolates.

Ground truth (Eq. 22)
    ``T_k = [[P_k], [0 0 0 1]]``, ``T_ij = T_j T_i⁻¹``,
    ``x_gt(t) = dehom([I|0] T_ij^t T_i X)``.

Numerical frame
    Estimation runs in a *normalised frame*: one similarity ``T`` shared by both views
    (centroid to the origin, mean distance √2). Sharing it keeps ``M^t`` meaningful:
    ``diag(T, 1) M diag(T, 1)⁻¹`` has the powers ``diag(T, 1) M^t diag(T, 1)⁻¹``, and
    ``det A∞`` and μ do not change.
"""

from __future__ import annotations

import numpy as np


def homogeneous(x: np.ndarray) -> np.ndarray:
    """``(N, 2)`` points → ``(N, 3)`` homogeneous rows ``(u, v, 1)``."""
    x = np.asarray(x, dtype=np.float64)
    return np.concatenate([x, np.ones(x.shape[:-1] + (1,))], axis=-1)


def dehomogenize(X: np.ndarray) -> np.ndarray:
    """``(..., k+1)`` homogeneous rows → ``(..., k)`` by dividing by the last coordinate."""
    X = np.asarray(X, dtype=np.float64)
    return X[..., :-1] / X[..., -1:]


def skew(v: np.ndarray) -> np.ndarray:
    """``[v]×``, the 3×3 matrix with ``[v]× w = v × w``; ``(..., 3)`` → ``(..., 3, 3)``."""
    v = np.asarray(v, dtype=np.float64)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def unit_determinant(A: np.ndarray) -> np.ndarray:
    """Scale a 3×3 matrix to determinant +1 (the real cube root fixes the sign too)."""
    return A / np.cbrt(np.linalg.det(A))


def normalizing_similarity(*point_sets: np.ndarray) -> np.ndarray:
    """Hartley's conditioning similarity for the union of ``(N, 2)`` point sets.

    Returns ``T`` (3×3) moving the centroid to the origin and scaling the mean distance to
    it to √2.
    """
    x = np.concatenate([np.asarray(p, dtype=np.float64) for p in point_sets], axis=0)
    centroid = x.mean(axis=0)
    mean_distance = np.linalg.norm(x - centroid, axis=1).mean()
    s = np.sqrt(2.0) / mean_distance if mean_distance > 0 else 1.0
    return np.array([[s, 0.0, -s * centroid[0]], [0.0, s, -s * centroid[1]], [0.0, 0.0, 1.0]])


def apply_homography(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``x ↦ dehom(A x)`` for ``(N, 2)`` points."""
    return dehomogenize(homogeneous(x) @ np.asarray(A).T)


def lift_similarity(T: np.ndarray) -> np.ndarray:
    """``diag(T, 1)``: a 3×3 image similarity acting on ``[x; μ]`` (μ unchanged)."""
    S = np.eye(4)
    S[:3, :3] = T
    return S
