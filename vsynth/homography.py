"""Plane homographies ``x_j ≅ A x_i``: normalised DLT, and the homography compatible with F.

Public (validate, then call the worker) → worker (trusts its inputs):
:func:`homography_from_correspondences` → :func:`normalized_dlt`,
:func:`homography_from_fundamental` → :func:`compatible_homography`,
:func:`dlt_homography` → :func:`homogeneous_dlt`, :func:`homology_strength` →
:func:`homology_ratio` (two plane homographies: the planar homology between them).
"""

from __future__ import annotations

import numpy as np

from ._checks import check_correspondences, check_homogeneous, check_matrix
from ._guards import require_off_epipole
from .conventions import homogeneous, normalizing_similarity, skew
from .errors import DegenerateConfiguration
from .twins import relative_affine_structure

_RANK_TOL = 1e-10


def _require_not_collinear(x: np.ndarray, name: str) -> None:
    centred = x - x.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    if s[1] <= _RANK_TOL * max(s[0], 1e-300):
        raise DegenerateConfiguration(f"{name}: the points are collinear, they determine no homography")


def dlt_homography(X_i, X_j) -> np.ndarray:
    """Homography from ``(N, 3)`` homogeneous correspondences, N >= 4, by the DLT.

    Each vector is scaled to unit norm, so points at infinity (vanishing points) are as
    welcome as finite ones; condition the coordinates before calling (see
    :func:`vsynth.conventions.normalizing_similarity`).
    """
    X_i = check_homogeneous(X_i, "X_i", min_n=4)
    return homogeneous_dlt(X_i, check_homogeneous(X_j, "X_j", n=len(X_i)))


def homogeneous_dlt(X_i: np.ndarray, X_j: np.ndarray) -> np.ndarray:
    """Worker of :func:`dlt_homography`: X_i, X_j (N, 3) float64, non-zero rows, N >= 4."""
    p = X_i / np.linalg.norm(X_i, axis=1, keepdims=True)
    q = X_j / np.linalg.norm(X_j, axis=1, keepdims=True)
    # [q]× A p = ([q]× ⊗ pᵀ) vec(A): three rows (rank 2) per correspondence.
    rows = np.einsum("nab,nc->nabc", skew(q), p).reshape(-1, 9)  # (3N,9)
    _, s, vt = np.linalg.svd(rows, full_matrices=False)  # 3N >= 12 rows
    if s[7] <= _RANK_TOL * s[0]:
        raise DegenerateConfiguration(
            "the correspondences do not determine a homography (three or more collinear points among four)"
        )
    return vt[-1].reshape(3, 3)


def homography_from_correspondences(x_i, x_j) -> np.ndarray:
    """Plane homography ``x_j ≅ A x_i`` from N >= 4 correspondences (normalised DLT).

    Parameters
    ----------
    x_i, x_j : (N, 2) float64 pixel points on one scene plane.

    Returns
    -------
    A : (3, 3) float64, unit Frobenius norm.
    """
    x_i, x_j = check_correspondences(x_i, x_j, min_n=4)
    return normalized_dlt(x_i, x_j)


def normalized_dlt(x_i: np.ndarray, x_j: np.ndarray) -> np.ndarray:
    """Worker of :func:`homography_from_correspondences`: x_i, x_j (N, 2) float64, N >= 4."""
    _require_not_collinear(x_i, "x_i")
    _require_not_collinear(x_j, "x_j")
    T_i, T_j = normalizing_similarity(x_i), normalizing_similarity(x_j)
    A = homogeneous_dlt(homogeneous(x_i) @ T_i.T, homogeneous(x_j) @ T_j.T)
    A = np.linalg.solve(T_j, A @ T_i)
    return A / np.linalg.norm(A)


def homography_from_fundamental(F, e_ji, x_i, x_j) -> np.ndarray:
    """The plane homography compatible with F, ``A = [e_ji]× F + e_ji vᵀ`` (HZ Result 13.6).

    With ``A₀ = [e_ji]× F`` every correspondence satisfies ``x_j ≅ A₀ x_i + μ₀ e_ji``; on
    the plane ``μ₀ = vᵀ x_i``, so v is the least-squares solution of ``x_iᵀ v = μ₀(x_i)``
    over the N >= 3 (not collinear) points of the plane.

    Parameters
    ----------
    F : (3, 3) fundamental matrix.
    e_ji : (3,) epipole in image j.
    x_i, x_j : (N, 2) pixel points on the plane.

    Returns
    -------
    A : (3, 3) float64, unit Frobenius norm; ``A e_ij ≅ e_ji`` holds exactly.
    """
    F = check_matrix(F, "F", (3, 3))
    e = check_matrix(e_ji, "e_ji", (3,))
    x_i, x_j = check_correspondences(x_i, x_j, min_n=3)
    return compatible_homography(F, e, x_i, x_j)


def compatible_homography(F: np.ndarray, e: np.ndarray, x_i: np.ndarray, x_j: np.ndarray) -> np.ndarray:
    """Worker of :func:`homography_from_fundamental`: F (3, 3), e (3,), x_i, x_j (N, 2), N >= 3."""
    _require_not_collinear(x_i, "x_i")
    A0 = skew(e) @ F
    with np.errstate(divide="ignore", invalid="ignore"):
        mu0 = require_off_epipole(relative_affine_structure(A0, e, x_i, x_j), "x_j", "e_ji")  # Eq. 11 with A₀
    T = normalizing_similarity(x_i)
    v_n, *_ = np.linalg.lstsq(homogeneous(x_i) @ T.T, mu0, rcond=None)  # conditioned: vᵀx = v_nᵀ(T x)
    A = A0 + np.outer(e, T.T @ v_n)
    return A / np.linalg.norm(A)


#: Smallest |μ − 1| of the homology of two planes for a usable parallel pair (below it the
#: planes are too close, or the motion parallel to them: one plane found twice, or degenerate).
MIN_HOMOLOGY_STRENGTH = 0.01


def homology_strength(A_pi, A_omega) -> float:
    """|μ − 1| of the planar homology ``A(ω)⁻¹ A(π)`` of two plane homographies (3, 3).

    The homology has a double eigenvalue (its axis: fixed points) and a single one (its
    vertex, the epipole); μ is their ratio.
    """
    A_pi, A_omega = check_matrix(A_pi, "A_pi", (3, 3)), check_matrix(A_omega, "A_omega", (3, 3))
    return homology_ratio(A_pi, A_omega)


def homology_ratio(A_pi: np.ndarray, A_omega: np.ndarray) -> float:
    """Worker of :func:`homology_strength`."""
    H = np.linalg.solve(A_omega, A_pi)
    w = np.linalg.eigvals(H / np.cbrt(np.linalg.det(H)))
    # the single eigenvalue is the one farthest from the other two
    spread = [abs(w[k] - w[(k + 1) % 3]) + abs(w[k] - w[(k + 2) % 3]) for k in range(3)]
    single = int(np.argmax(spread))
    lam = np.delete(w, single).mean()
    return float(abs(w[single] / lam - 1))
