"""Fundamental matrix and epipoles from point correspondences (paper Eq. 10).

Public (validate, then call the worker): :func:`fundamental_matrix_from_correspondences`,
:func:`epipoles_from_fundamental`. Workers (trust their inputs: float64 arrays of the
right shapes; the pipeline, MSAC and the refits call them): :func:`eight_point`,
:func:`epipoles`.
"""

from __future__ import annotations

import numpy as np

from ._checks import check_correspondences, check_matrix
from .conventions import homogeneous, normalizing_similarity
from .errors import DegenerateConfiguration

# Relative size of the 8th singular value of the design matrix below which F is not
# determined (exactly coincident, collinear or coplanar-critical correspondences).
_RANK_TOL = 1e-10


def fundamental_matrix_from_correspondences(x_i, x_j) -> np.ndarray:
    """F with ``x_jᵀ F x_i = 0`` by Hartley's normalised 8-point algorithm, rank 2 enforced.

    Parameters
    ----------
    x_i, x_j : (N, 2) float64
        Corresponding pixel points, N >= 8 distinct.

    Returns
    -------
    F : (3, 3) float64, unit Frobenius norm.
    """
    x_i, x_j = check_correspondences(x_i, x_j, min_n=8)
    return eight_point(x_i, x_j)


def eight_point(x_i: np.ndarray, x_j: np.ndarray) -> np.ndarray:
    """Worker of :func:`fundamental_matrix_from_correspondences`: x_i, x_j (N, 2) float64, N >= 8."""
    T_i, T_j = normalizing_similarity(x_i), normalizing_similarity(x_j)
    p = homogeneous(x_i) @ T_i.T  # (N,3)
    q = homogeneous(x_j) @ T_j.T  # (N,3)
    # Design-matrix row: vec(q pᵀ) = (q_u p_u, q_u p_v, q_u, q_v p_u, …, p_u, p_v, 1)
    design = (q[:, :, None] * p[:, None, :]).reshape(-1, 9)  # (N,9)
    if len(design) < 9:  # keep the null vector in the economy SVD
        design = np.vstack([design, np.zeros((9 - len(design), 9))])
    _, s, vt = np.linalg.svd(design, full_matrices=False)
    if s[7] <= _RANK_TOL * s[0]:
        raise DegenerateConfiguration(
            "x_i, x_j: the correspondences do not determine F (coincident, collinear or all on one "
            f"plane: 8th singular value {s[7] / s[0]:.2e} of the largest)"
        )
    F = vt[-1].reshape(3, 3)
    U, S, Vt = np.linalg.svd(F)
    F = U @ np.diag([S[0], S[1], 0.0]) @ Vt  # rank 2
    F = T_j.T @ F @ T_i
    return F / np.linalg.norm(F)


def epipoles_from_fundamental(F) -> tuple[np.ndarray, np.ndarray]:
    """The two epipoles of F as unit homogeneous 3-vectors.

    Returns ``(e_ij, e_ji)``: ``e_ij`` in image i (``F e_ij = 0``), ``e_ji`` in image j
    (``Fᵀ e_ji = 0``).
    """
    return epipoles(check_matrix(F, "F", (3, 3)))


def epipoles(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Worker of :func:`epipoles_from_fundamental`: F (3, 3) float64."""
    U, s, Vt = np.linalg.svd(F)
    if s[1] <= _RANK_TOL * s[0]:
        raise DegenerateConfiguration(f"F: rank below 2 (singular values {s}), the epipoles are not determined")
    return Vt[-1], U[:, -1]
