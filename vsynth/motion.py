"""Relative motion in the projective frame: D, the scene calibration matrix V, M = V·D, M^t.

``D = [[A∞, e], [0ᵀ, β]]`` (Eq. 24 with Eq. 27) maps ``X_i^P = [x_i; μ_i]`` to
``X_j^P = [x_j; μ_j]`` up to scale; ``V = diag(1, 1, 1, 1/β)`` makes ``M = V·D`` similar to
the Euclidean motion ``T_ij`` (Eq. 28 — the paper's display of V ends in "= β", a typo),
so ``x(t) ≅ [I|0] M^t X_i^P`` (Eq. 29) is the view of a camera moving along the SE(3)
geodesic between the two real ones.

Public (validate, then call the worker) → worker (trusts its inputs): :func:`scale_epipole`
→ :func:`scaled_epipole`, :func:`relative_motion` → :func:`closed_form_motion`,
:func:`relative_motion_from_correspondences` → :func:`motion_dlt`,
:func:`scene_calibration_matrix` → :func:`calibration_matrix`, :func:`motion_matrix` →
:func:`calibrated_motion`, :func:`matrix_power` → :func:`powers`, :func:`transfer_matrices`
→ :func:`transfer_rows`. :func:`principal_logarithm` and :func:`require_principal_logarithm`
take any real square matrix.
"""

from __future__ import annotations

import functools
import warnings

import numpy as np
import scipy.linalg
from threadpoolctl import ThreadpoolController

from ._checks import as_float_array, check_matrix, check_times, require_finite
from ._guards import nonsingular_determinant
from .conventions import homogeneous, lift_similarity, normalizing_similarity
from .errors import DegenerateConfiguration, InvalidInput, NoPrincipalLogarithm

# |Im λ| / |λ| below which an eigenvalue with Re λ <= 0 counts as on the negative real axis.
_NEGATIVE_AXIS_TOL = 1e-9
# SciPy's logm and expm of 4×4 matrices run under one BLAS thread: OpenBLAS threads only cost
# there (busy 2-core machine: logm 1.5 vs 84 ms, expm 0.011 vs 16 ms); the limit costs 13 µs.
_BLAS = ThreadpoolController()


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
    return scaled_epipole(
        check_matrix(A_inf, "A_inf", (3, 3)),
        check_matrix(e_ji, "e_ji", (3,)),
        check_matrix(x0_i, "x0_i", (2,)),
        check_matrix(x0_j, "x0_j", (2,)),
    )


def scaled_epipole(A: np.ndarray, e: np.ndarray, x0_i: np.ndarray, x0_j: np.ndarray) -> tuple[np.ndarray, float]:
    """Worker of :func:`scale_epipole`."""
    p = np.append(x0_i, 1.0)
    q = np.append(x0_j, 1.0)
    B = np.column_stack([q, -e])  # (3,2)
    unit = B / np.linalg.norm(B, axis=0)
    if np.linalg.svd(unit, compute_uv=False)[-1] < 1e-9:
        raise DegenerateConfiguration("x0_j: the reference point coincides with the epipole e_ji; choose another")
    (beta, s), *_ = np.linalg.lstsq(B, A @ p, rcond=None)  # Eq. 26
    if s == 0 or beta == 0:
        raise DegenerateConfiguration(
            "x0_i, x0_j: the reference correspondence gives a zero scale (point at infinity?)"
        )
    return s * e, float(beta)  # Eq. 27


def relative_motion(A_inf, e, beta) -> np.ndarray:
    """``D = [[A∞, e], [0ᵀ, β]]`` (Eq. 24 with Eq. 27), e the scaled epipole."""
    return closed_form_motion(check_matrix(A_inf, "A_inf", (3, 3)), check_matrix(e, "e", (3,)), float(beta))


def closed_form_motion(A: np.ndarray, e: np.ndarray, beta: float) -> np.ndarray:
    """Worker of :func:`relative_motion`."""
    D = np.zeros((4, 4))
    D[:3, :3] = A
    D[:3, 3] = e
    D[3, 3] = float(beta)  # Eq. 24
    return D


def relative_motion_from_correspondences(X_i, X_j) -> np.ndarray:
    """D from N >= 5 correspondences ``X_j^P ≅ D X_i^P`` by a normalised 4×4 DLT.

    Scaled so that the top-left 3×3 block has determinant 1 (``det A∞ = 1``).

    Parameters
    ----------
    X_i, X_j : (N, 4) projective points ``[x; μ]`` in views i and j.
    """
    X_i = as_float_array(X_i, "X_i")
    X_j = as_float_array(X_j, "X_j")
    if X_i.ndim != 2 or X_i.shape[1] != 4 or X_j.shape != X_i.shape:
        raise InvalidInput(f"X_i, X_j: expected two (N, 4) arrays of the same N, got {X_i.shape} and {X_j.shape}")
    if X_i.shape[0] < 5:
        raise InvalidInput(f"X_i: at least 5 correspondences are needed for the 4×4 DLT, got {X_i.shape[0]}")
    require_finite(X_i, "X_i")
    require_finite(X_j, "X_j")
    return motion_dlt(X_i, X_j)


def motion_dlt(X_i: np.ndarray, X_j: np.ndarray) -> np.ndarray:
    """Worker of :func:`relative_motion_from_correspondences`: (N, 4) finite float64, N >= 5."""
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
    det = nonsingular_determinant(D[:3, :3], "X_i, X_j: the estimated D has a singular A∞ block")
    return D / np.cbrt(det)


def _conditioning(X: np.ndarray) -> np.ndarray:
    """``diag(T, s)`` for projective points ``[x; μ]``: Hartley's similarity of the image
    points and a scale bringing μ to unit RMS."""
    S = lift_similarity(normalizing_similarity(X[:, :2] / X[:, 2:3]))
    S[3, 3] = 1.0 / max(np.sqrt(np.mean((X[:, 3] / X[:, 2]) ** 2)), 1e-300)
    return S


def scene_calibration_matrix(D) -> np.ndarray:
    """``V = diag(1, 1, 1, 1/β)`` with ``β = D[3, 3]`` — so ``V·D`` ends in 1 (Eq. 28)."""
    return calibration_matrix(check_matrix(D, "D", (4, 4)))


def calibration_matrix(D: np.ndarray) -> np.ndarray:
    """Worker of :func:`scene_calibration_matrix`."""
    if D[3, 3] == 0:
        raise DegenerateConfiguration("D: D[3, 3] = β is zero, the scene calibration matrix does not exist")
    return np.diag([1.0, 1.0, 1.0, 1.0 / D[3, 3]])


def motion_matrix(D) -> np.ndarray:
    """``M = V·D`` (Eq. 28), the matrix whose powers move the virtual camera."""
    return calibrated_motion(check_matrix(D, "D", (4, 4)))


def calibrated_motion(D: np.ndarray) -> np.ndarray:
    """Worker of :func:`motion_matrix`."""
    return calibration_matrix(D) @ D  # Eq. 28


def require_principal_logarithm(M: np.ndarray) -> None:
    """Raise :class:`NoPrincipalLogarithm` if an eigenvalue of the real square M lies on the
    closed negative real axis (including 0): then ``M^t`` has no principal branch.

    The test alone (no logarithm): what the fit needs to fail early."""
    w = np.linalg.eigvals(M)
    scale = np.abs(w).max()
    bad = (np.abs(w) <= 1e-12 * scale) | ((w.real <= 0) & (np.abs(w.imag) <= _NEGATIVE_AXIS_TOL * np.abs(w)))
    if scale == 0 or bad.any():
        raise NoPrincipalLogarithm(
            f"M: eigenvalue {w[np.argmax(bad)]:.6g} lies on the closed negative real axis, so M^t has no "
            "principal branch (a rotation of 180° between the views, or a mirrored camera)"
        )


def principal_logarithm(M) -> np.ndarray:
    """The real principal logarithm of a real square matrix (read-only; memoised).

    Raises
    ------
    NoPrincipalLogarithm
        if an eigenvalue lies on the closed negative real axis (including 0).
    """
    M = np.ascontiguousarray(M, dtype=np.float64)
    return _principal_logarithm(M.tobytes(), M.shape[0])


# SciPy's inverse scaling and squaring (Al-Mohy & Higham). A hand-written Denman-Beavers +
# series version was replaced: on this project's matrices SciPy 1.17 was faster on the
# paper's M (1.67 vs 2.97 ms) and more accurate everywhere (‖expm(L) − M‖/‖M‖ worst over 50
# random scenes 2.2e-15 vs 7.9e-15); the hand-written one won only near the identity, where
# no square root is needed (0.22 vs 0.87 ms at a 1° motion) — a once-per-M cost behind this
# cache and no longer paid by the fit (which runs only the eigenvalue test), so not kept.
@functools.lru_cache(maxsize=64)  # render loops reuse one M
def _principal_logarithm(data: bytes, n: int) -> np.ndarray:
    M = np.frombuffer(data, dtype=np.float64).reshape(n, n)
    require_principal_logarithm(M)
    with _BLAS.limit(limits=1, user_api="blas"), warnings.catch_warnings():
        # its error estimate warns above 1000 ε (seen: 2.7e-13 on a 40 %-outlier fit); the
        # residual ‖expm(L) − M‖/‖M‖ on this project's matrices stays below 3e-15
        warnings.filterwarnings("ignore", "logm result may be inaccurate", RuntimeWarning)
        L = scipy.linalg.logm(M)
    if np.iscomplexobj(L):  # older SciPy: no eigenvalue on the negative axis, so the log is real
        L = L.real
    L = np.array(L, dtype=np.float64)
    L.flags.writeable = False
    return L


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
    M = as_float_array(M, "M")
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise InvalidInput(f"M: expected a square matrix, got shape {M.shape}")
    require_finite(M, "M")
    return powers(M, check_times(t))


def powers(M: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Worker of :func:`matrix_power`: M (n, n) finite float64, t (K,) finite float64."""
    return powers_of_logarithm(*balanced_logarithm(M), t)


def balanced_logarithm(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(L, d)``: the principal logarithm of the balanced ``D⁻¹MD`` and the diagonal ``d`` of D.

    Balancing first: a diagonal similarity commutes with powers, (D⁻¹MD)^t = D⁻¹M^tD, and
    evens out pixel-scale entries (10³) against projective ones (10⁻⁴). Raises
    NoPrincipalLogarithm."""
    B, (d, _) = scipy.linalg.matrix_balance(M, permute=False, separate=True)
    return principal_logarithm(B), d


def powers_of_logarithm(L: np.ndarray, d: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``M^t = D expm(t L) D⁻¹`` for every t → (K, n, n), from :func:`balanced_logarithm`.

    Raises InvalidInput naming t when |t| is so large that M^t overflows float64."""
    with _BLAS.limit(limits=1, user_api="blas"), np.errstate(over="ignore", invalid="ignore"):
        P = d[:, None] * scipy.linalg.expm(t[:, None, None] * L) / d
    bad = ~np.isfinite(P).all(axis=(1, 2))
    if bad.any():  # |t| so large that M^t overflows float64
        raise InvalidInput(f"t: M^t overflows at t = {t[np.argmax(bad)]:g} (too far beyond the two views)")
    return P


def transfer_matrices(M, t) -> np.ndarray:
    """The top three rows ``[A_t | b_t]`` of ``M^t`` for every t → ``(K, 3, 4)``."""
    return transfer_rows(check_matrix(M, "M", (4, 4)), check_times(t))


def transfer_rows(M: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Worker of :func:`transfer_matrices` (read-only; memoised: loops over point sets ask
    for the same M and t again, and SciPy's expm of nine 4×4 matrices takes ~0.2 ms)."""
    M, t = np.ascontiguousarray(M, dtype=np.float64), np.ascontiguousarray(t, dtype=np.float64)
    return _transfer_rows(M.tobytes(), t.tobytes())


@functools.lru_cache(maxsize=64)
def _transfer_rows(M: bytes, t: bytes) -> np.ndarray:
    rows = np.ascontiguousarray(powers(np.frombuffer(M).reshape(4, 4), np.frombuffer(t))[:, :3, :])
    rows.flags.writeable = False
    return rows


def projective_points(x, mu) -> np.ndarray:
    """``X^P = [x; μ]`` rows (Eq. 12) → ``(N, 4)``."""
    return np.column_stack([homogeneous(x), mu])
