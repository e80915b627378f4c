"""Relative motion in the projective frame: D, the scene calibration matrix V, M = V·D, M^t.

``D = [[A∞, e], [0ᵀ, β]]`` (Eq. 24 with Eq. 27) maps ``X_i^P = [x_i; μ_i]`` to
``X_j^P = [x_j; μ_j]`` up to scale; ``V = diag(1, 1, 1, 1/β)`` makes ``M = V·D`` similar to
the Euclidean motion ``T_ij`` (Eq. 28 — the paper's display of V ends in "= β", a typo),
so ``x(t) ≅ [I|0] M^t X_i^P`` (Eq. 29) is the view of a camera moving along the SE(3)
geodesic between the two real ones.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.linalg

from ._checks import check_matrix, check_times
from .conventions import homogeneous, lift_similarity, normalizing_similarity
from .errors import DegenerateConfiguration, InvalidInput, NoPrincipalLogarithm

# |Im λ| / |λ| below which an eigenvalue with Re λ <= 0 counts as on the negative real axis.
_NEGATIVE_AXIS_TOL = 1e-9


def scale_epipole(A_inf, e_ji, x0_i, x0_j) -> tuple[np.ndarray, float]:
    """Scale the epipole so that the reference point has μ = 1 (Eqs. 26-27).

    Solves ``β x_j⁰ = A∞ x_i⁰ + s e_ji`` in the least-squares sense for (β, s).

    Parameters
    ----------
    A_inf : (3, 3) infinite homography, det 1.
    e_ji : (3,) epipole in image j, any scale.
    x0_i, x0_j : (2,) reference correspondence (pixels).

    Returns
    -------
    e : (3,) the scaled epipole ``s e_ji`` (Eq. 27: ``ē_ji / z_i⁰``).
    beta : float, ``z_j⁰ / z_i⁰``.
    """
    A = check_matrix(A_inf, "A_inf", (3, 3))
    e = check_matrix(e_ji, "e_ji", (3,))
    p = np.append(check_matrix(x0_i, "x0_i", (2,)), 1.0)
    q = np.append(check_matrix(x0_j, "x0_j", (2,)), 1.0)
    B = np.column_stack([q, -e])  # (3,2)
    unit = B / np.linalg.norm(B, axis=0)
    if np.linalg.svd(unit, compute_uv=False)[-1] < 1e-9:
        raise DegenerateConfiguration("x0_j: the reference point coincides with the epipole e_ji; choose another")
    (beta, s), *_ = np.linalg.lstsq(B, A @ p, rcond=None)
    if s == 0 or beta == 0:
        raise DegenerateConfiguration(
            "x0_i, x0_j: the reference correspondence gives a zero scale (point at infinity?)"
        )
    return s * e, float(beta)


def relative_motion(A_inf, e, beta) -> np.ndarray:
    """``D = [[A∞, e], [0ᵀ, β]]`` (Eq. 24 with Eq. 27), e the scaled epipole."""
    D = np.zeros((4, 4))
    D[:3, :3] = check_matrix(A_inf, "A_inf", (3, 3))
    D[:3, 3] = check_matrix(e, "e", (3,))
    D[3, 3] = float(beta)
    return D


def relative_motion_from_correspondences(X_i, X_j) -> np.ndarray:
    """D from N >= 5 correspondences ``X_j^P ≅ D X_i^P`` by a normalised 4×4 DLT.

    Scaled so that the top-left 3×3 block has determinant 1 (``det A∞ = 1``).

    Parameters
    ----------
    X_i, X_j : (N, 4) projective points ``[x; μ]`` in views i and j.
    """
    X_i = np.asarray(X_i, dtype=np.float64)
    X_j = np.asarray(X_j, dtype=np.float64)
    if X_i.ndim != 2 or X_i.shape[1] != 4 or X_j.shape != X_i.shape:
        raise InvalidInput(f"X_i, X_j: expected two (N, 4) arrays of the same N, got {X_i.shape} and {X_j.shape}")
    if X_i.shape[0] < 5:
        raise InvalidInput(f"X_i: at least 5 correspondences are needed for the 4×4 DLT, got {X_i.shape[0]}")
    if not (np.isfinite(X_i).all() and np.isfinite(X_j).all()):
        raise InvalidInput("X_i, X_j: contain NaN or inf")
    # Condition each side with S = diag(T, s): T Hartley's similarity of the image points,
    # s scaling μ to unit RMS.
    S_i, S_j = (_conditioning(X) for X in (X_i, X_j))
    a = X_i @ S_i.T
    b = X_j @ S_j.T
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    # b ∥ D a: b_m (D a)_n − b_n (D a)_m = 0 for the six pairs m < n (rank 3 per point).
    m_idx, n_idx = np.triu_indices(4, k=1)
    E = np.eye(4)
    rows = (
        b[:, m_idx, None, None] * E[n_idx][None, :, :, None] - b[:, n_idx, None, None] * E[m_idx][None, :, :, None]
    ) * a[:, None, None, :]  # (N,6,4,4): coefficient of D[r, c]
    rows = rows.reshape(-1, 16)
    # Null vector through the 16×16 normal matrix: the rows are conditioned, so squaring
    # the condition number costs little, and it is far cheaper than the (6N × 16) SVD.
    w, V = np.linalg.eigh(rows.T @ rows)
    if w[1] <= 1e-20 * w[-1]:
        raise DegenerateConfiguration("X_i, X_j: the correspondences do not determine D (coplanar in P³)")
    D = np.linalg.solve(S_j, V[:, 0].reshape(4, 4) @ S_i)
    det = np.linalg.det(D[:3, :3])
    if abs(det) <= 1e-12 * np.linalg.norm(D[:3, :3]) ** 3:
        raise DegenerateConfiguration("X_i, X_j: the estimated D has a singular A∞ block")
    return D / np.cbrt(det)


def _conditioning(X: np.ndarray) -> np.ndarray:
    """``diag(T, s)`` for projective points ``[x; μ]``: Hartley's similarity of the image
    points and a scale bringing μ to unit RMS."""
    S = lift_similarity(normalizing_similarity(X[:, :2] / X[:, 2:3]))
    S[3, 3] = 1.0 / max(np.sqrt(np.mean((X[:, 3] / X[:, 2]) ** 2)), 1e-300)
    return S


def scene_calibration_matrix(D) -> np.ndarray:
    """``V = diag(1, 1, 1, 1/β)`` with ``β = D[3, 3]`` — so ``V·D`` ends in 1 (Eq. 28)."""
    D = check_matrix(D, "D", (4, 4))
    if D[3, 3] == 0:
        raise DegenerateConfiguration("D: D[3, 3] = β is zero, the scene calibration matrix does not exist")
    return np.diag([1.0, 1.0, 1.0, 1.0 / D[3, 3]])


def motion_matrix(D) -> np.ndarray:
    """``M = V·D`` (Eq. 28), the matrix whose powers move the virtual camera."""
    return scene_calibration_matrix(D) @ check_matrix(D, "D", (4, 4))


def principal_logarithm(M) -> np.ndarray:
    """The real principal logarithm of a real square matrix (read-only; memoised).

    Raises
    ------
    NoPrincipalLogarithm
        if an eigenvalue lies on the closed negative real axis (including 0).
    """
    M = np.ascontiguousarray(M, dtype=np.float64)
    return _principal_logarithm(M.tobytes(), M.shape[0])


@functools.lru_cache(maxsize=64)  # scipy's logm takes ~1.4 ms; render loops reuse one M
def _principal_logarithm(data: bytes, n: int) -> np.ndarray:
    M = np.frombuffer(data, dtype=np.float64).reshape(n, n)
    w = np.linalg.eigvals(M)
    scale = np.abs(w).max()
    bad = (np.abs(w) <= 1e-12 * scale) | ((w.real <= 0) & (np.abs(w.imag) <= _NEGATIVE_AXIS_TOL * np.abs(w)))
    if scale == 0 or bad.any():
        raise NoPrincipalLogarithm(
            f"M: eigenvalue {w[np.argmax(bad)]:.6g} lies on the closed negative real axis, so M^t has no "
            "principal branch (a rotation of 180° between the views, or a mirrored camera)"
        )
    L = _inverse_scaling_and_squaring(M)
    L.flags.writeable = False
    return L


def _inverse_scaling_and_squaring(M: np.ndarray) -> np.ndarray:
    """Real principal logarithm: square roots (Denman-Beavers) until ``‖A − I‖₁ <= 1/4``,
    then the series of ``log(I + X)`` to 28 terms (truncation below 1e-18), times 2^k.

    ~0.3 ms for 4×4 against ~5 ms for ``scipy.linalg.logm`` (it estimates norms with
    randomised 1-norm estimators, which pays off only for large matrices); the tests
    compare the two. Caller guarantees no eigenvalue on the closed negative real axis, so
    every square root is the principal one.
    """
    n = M.shape[0]
    identity = np.eye(n)
    A, k = M.copy(), 0
    while np.abs(A - identity).sum(axis=0).max() > 0.25:
        if k == 64:
            raise NoPrincipalLogarithm("M: repeated square roots do not approach the identity")
        Y, Z = A, identity
        for _ in range(100):  # coupled Denman-Beavers iteration: Y → A^½, Z → A^-½
            Y, Z = 0.5 * (Y + np.linalg.inv(Z)), 0.5 * (Z + np.linalg.inv(Y))
            if np.abs(Y @ Y - A).max() <= 4e-16 * np.abs(A).max():
                break
        A, k = Y, k + 1
    X = A - identity
    L, P = np.zeros_like(X), identity
    for j in range(1, 29):
        P = P @ X
        L += P / j if j % 2 else -P / j
    return L * 2.0**k


def matrix_power(M, t) -> np.ndarray:
    """``M^t = expm(t · logm M)`` for every t, principal logarithm.

    Parameters
    ----------
    M : (n, n) real matrix with no eigenvalue on the closed negative real axis.
    t : scalar or (K,) exponents.

    Returns
    -------
    (K, n, n) float64.
    """
    t = check_times(t)
    # Balance first: a diagonal similarity commutes with powers, (D⁻¹MD)^t = D⁻¹M^tD, and
    # evens out pixel-scale entries (10³) against projective ones (10⁻⁴).
    B, (d, _) = scipy.linalg.matrix_balance(M, permute=False, separate=True)
    L = principal_logarithm(B)
    return d[:, None] * scipy.linalg.expm(t[:, None, None] * L) / d


def transfer_matrices(M, t) -> np.ndarray:
    """The top three rows ``[A_t | b_t]`` of ``M^t`` for every t → ``(K, 3, 4)``."""
    return matrix_power(check_matrix(M, "M", (4, 4)), t)[:, :3, :]


def projective_points(x, mu) -> np.ndarray:
    """``X^P = [x; μ]`` rows (Eq. 12) → ``(N, 4)``."""
    return np.column_stack([homogeneous(x), mu])
