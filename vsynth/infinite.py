"""The infinite homography A∞ from each source of constraint, always with ``det A∞ = 1``.

Sources (paper Sec. 5.2):

* two camera matrices, ``A∞ = Q_j Q_i⁻¹`` for ``P = [Q | q]`` — the paper's "gt", optimal;
* three vanishing-point pairs plus the epipoles (4-point DLT);
* one pair of parallel planes plus a vanishing point not on them (Sec. 5.2.1, Eqs. 35-39);
* two pairs of parallel planes (Sec. 5.2.2, Eqs. 40-42).

Geometry behind the plane methods. Normalised with the reference correspondence so that
``x_j⁰ = A*(π) x_i⁰ + e*`` (Eq. 33), every plane homography is ``A*(π) = κ (A∞ + ē aᵀ)``
with one κ for all planes (Eq. 34). For two parallel planes ``a_π ∥ a_ω`` (both are the
planes' vanishing line), so the pencil ``A*(π) + u·P (A*(π) − A*(ω))``, ``P = ē ēᵀ/‖ē‖²``,
contains ``κ A∞`` (Eq. 37); a vanishing point or a second pencil fixes u.

The plane methods solve small least-squares systems whose conditioning and degeneracy
tests assume coordinates of order one: pass conditioned coordinates (as
:class:`vsynth.ViewSynthesis` does), or pixel coordinates together with
``frame=normalizing_similarity(x_i, x_j)``.

Public (validate, map into ``frame``, call the worker, map back) → worker (trusts its
inputs, conditioned coordinates), one per source of the pipeline's method table
(:mod:`vsynth.sources`): :func:`infinite_homography_from_cameras` → :func:`solve_ppm`,
:func:`infinite_homography_from_vanishing_points` → :func:`solve_vp3`,
:func:`infinite_homography_from_plane_pair_and_vanishing_point` → :func:`solve_plnvp`,
:func:`infinite_homography_from_parallel_planes` → :func:`solve_pln`; and
:func:`pencil_residual` → :func:`pencils_meeting`, :func:`vanishing_point_sines` →
:func:`sines_to_vanishing_line`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ._checks import check_homogeneous, check_matrix, check_nonsingular
from ._guards import nonsingular_determinant
from .conventions import unit_determinant
from .errors import DegenerateConfiguration, InvalidInput
from .frame import Frame
from .homography import homogeneous_dlt

# A vanishing point whose (scale-free) sine to the planes' vanishing line is below this lies
# "on the planes" and leaves Eq. 39 without a solution.
MIN_VANISHING_POINT_SINE = 1e-2
# Sine of the angle between the Sec. 5.2.2 right-hand side and the span of the two pencil
# directions above which the two "parallel" pairs are declared not to meet in one A∞.
MAX_PENCIL_RESIDUAL = 5e-2


def infinite_homography_from_cameras(P_i, P_j) -> np.ndarray:
    """``A∞ = Q_j Q_i⁻¹`` for ``P = [Q | q]``, scaled to det 1.

    Parameters
    ----------
    P_i, P_j : (3, 4) camera matrices of views i and j (any scale).
    """
    P_i = check_matrix(P_i, "P_i", (3, 4))
    P_j = check_matrix(P_j, "P_j", (3, 4))
    check_nonsingular(P_i[:, :3], "P_i[:, :3]")
    check_nonsingular(P_j[:, :3], "P_j[:, :3]")
    return solve_ppm(P_i, P_j)


def solve_ppm(P_i: np.ndarray, P_j: np.ndarray) -> np.ndarray:
    """Worker of :func:`infinite_homography_from_cameras`: (3, 4) cameras, non-singular Q."""
    return unit_determinant(P_j[:, :3] @ np.linalg.inv(P_i[:, :3]))


def infinite_homography_from_vanishing_points(vp_i, vp_j, e_ij, e_ji) -> np.ndarray:
    """A∞ from V >= 3 vanishing-point pairs and the epipole pair (DLT), det 1.

    ``p_j ≅ A∞ p_i`` for each pair and ``e_ji ≅ A∞ e_ij`` (paper Sec. 5.2). Condition
    the coordinates first (vanishing points may be far away or at infinity).

    Parameters
    ----------
    vp_i, vp_j : (V, 3) homogeneous vanishing points, V >= 3, no three collinear with
        the epipole.
    e_ij, e_ji : (3,) epipoles in image i and image j.
    """
    vp_i = check_homogeneous(vp_i, "vp_i", min_n=3)
    vp_j = check_homogeneous(vp_j, "vp_j", n=vp_i.shape[0])
    return solve_vp3(vp_i, vp_j, check_matrix(e_ij, "e_ij", (3,)), check_matrix(e_ji, "e_ji", (3,)))


def solve_vp3(vp_i: np.ndarray, vp_j: np.ndarray, e_ij: np.ndarray, e_ji: np.ndarray) -> np.ndarray:
    """Worker of :func:`infinite_homography_from_vanishing_points`."""
    try:
        A = homogeneous_dlt(np.vstack([vp_i, e_ij]), np.vstack([vp_j, e_ji]))
    except DegenerateConfiguration:
        raise DegenerateConfiguration(
            "vp_i, vp_j: the vanishing points and the epipole do not determine A∞ "
            "(three of them are collinear, e.g. the three directions are coplanar)"
        ) from None
    return _unit_determinant_checked(A, "vp_i, vp_j")


def normalized_plane_homography(A_pi, e_ji, x0_i, x0_j) -> np.ndarray:
    """``A*(π) = λ A(π)`` with ``x_j⁰ = A*(π) x_i⁰ + s e_ji`` (Eq. 33), λ and s by least squares.

    The reference point's third coordinates are 1, which gives every plane homography the
    same scale relative to A∞ (Eq. 34). A worker: (3, 3), (3,), (2,), (2,) float64.
    """
    p = np.append(x0_i, 1.0)
    q = np.append(x0_j, 1.0)
    B = np.column_stack([A_pi @ p, e_ji])  # (3,2)
    _require_full_rank(B, "x0_j: the reference correspondence transfers onto the epipole under a plane homography")
    (lam, _), *_ = np.linalg.lstsq(B, q, rcond=None)
    return lam * A_pi


def infinite_homography_from_plane_pair_and_vanishing_point(
    A_pi, A_omega, e_ji, x0_i, x0_j, vp_i, vp_j, *, frame=None, min_sine=MIN_VANISHING_POINT_SINE
) -> np.ndarray:
    """A∞ from one pair of parallel planes and V >= 1 vanishing points off them (Sec. 5.2.1).

    Solves Eq. 39, ``p_j ≅ [X A*(π) + Y P (A*(π) − A*(ω))] p_i`` for (X, Y), stacked over
    the vanishing points, and scales the result to det 1.

    Parameters
    ----------
    A_pi, A_omega : (3, 3) homographies of the two parallel planes (any scale).
    e_ji : (3,) epipole in image j.
    x0_i, x0_j : (2,) reference correspondence, off the planes.
    vp_i, vp_j : (V, 3) homogeneous vanishing points of directions not parallel to the planes.
    frame : (3, 3) similarity, optional; coordinates are mapped by it before solving.

    Raises
    ------
    DegenerateConfiguration
        if a vanishing point lies on the planes (its sine to their vanishing line is below
        ``min_sine``) or the two planes coincide.
    """
    f, e, x0_i, x0_j, (A_pi, A_omega) = _plane_inputs(frame, e_ji, x0_i, x0_j, [("A_pi", A_pi), ("A_omega", A_omega)])
    vp_i = f.vectors(check_homogeneous(vp_i, "vp_i"))
    vp_j = f.vectors(check_homogeneous(vp_j, "vp_j", n=vp_i.shape[0]))
    return f.homography_to_pixels(solve_plnvp(A_pi, A_omega, e, x0_i, x0_j, vp_i, vp_j, min_sine))


def solve_plnvp(A_pi, A_omega, e, x0_i, x0_j, vp_i, vp_j, min_sine: float = MIN_VANISHING_POINT_SINE) -> np.ndarray:
    """Worker of :func:`infinite_homography_from_plane_pair_and_vanishing_point`
    (conditioned coordinates)."""
    A1 = normalized_plane_homography(A_pi, e, x0_i, x0_j)
    A2 = normalized_plane_homography(A_omega, e, x0_i, x0_j)
    G = _pencil_direction(A1, A2, e, "A_pi, A_omega")  # (3,3) P (A*(π) − A*(ω)), Eq. 37
    line = e @ (A1 - A2)  # vanishing line of the planes in image i
    for k, p in enumerate(vp_i):
        sine = _sine_to_line(p, line, x0_i)
        if sine < min_sine:
            raise DegenerateConfiguration(
                f"vp_i[{k}]: the vanishing point lies on the planes of the parallel pair "
                f"(sine {sine:.1e} < {min_sine:g}); Eq. 39 needs a direction not parallel to them"
            )
    # Eq. 39 as [p_j]× (X A1 p_i + Y G p_i) = 0, three rows (rank 2) per vanishing point.
    p = vp_i / np.linalg.norm(vp_i, axis=1, keepdims=True)  # (V,3)
    q = vp_j / np.linalg.norm(vp_j, axis=1, keepdims=True)  # (V,3)
    B = np.stack([np.cross(q, p @ A1.T), np.cross(q, p @ G.T)], axis=-1).reshape(-1, 2)  # (3V,2)
    scale = np.linalg.norm(B, axis=0)  # equal weight to the two unknowns
    _, _, vt = np.linalg.svd(B / scale)
    X, Y = vt[-1] / scale
    A = X * A1 + Y * G  # Eq. 37 up to the scale k of Eq. 38
    return _unit_determinant_checked(A, "vp_i, vp_j (with the parallel pair)")


def infinite_homography_from_parallel_planes(
    pairs: Sequence[tuple[np.ndarray, np.ndarray]], e_ji, x0_i, x0_j, *, frame=None, max_residual=MAX_PENCIL_RESIDUAL
) -> np.ndarray:
    """A∞ from two pairs of parallel planes (Sec. 5.2.2), det 1.

    The two pencils (Eqs. 37 and 40) ``A*(π) + u P Δ`` and ``A*(π') + u' P Δ'`` meet in
    ``κ A∞``. Their difference is a multiple of ``ē`` on the left, so projecting onto ``ē``
    leaves three equations in (u, u') — the system of Eqs. 41-42, solved in the least-squares
    sense; its residual tells whether the pencils meet at all.

    Parameters
    ----------
    pairs : two ``(A_π, A_ω)`` tuples of (3, 3) homographies, each of two parallel planes.
    e_ji : (3,) epipole in image j.
    x0_i, x0_j : (2,) reference correspondence, off the planes.
    frame : (3, 3) similarity, optional; coordinates are mapped by it before solving.

    Raises
    ------
    DegenerateConfiguration
        if the pencils do not meet in one A∞ (relative residual above ``max_residual``:
        a "parallel" pair is not parallel), or the two pairs are parallel to each other.
    """
    f, e, x0_i, x0_j, H = _plane_inputs(frame, e_ji, x0_i, x0_j, _pair_matrices(pairs))
    return f.homography_to_pixels(solve_pln(((H[0], H[1]), (H[2], H[3])), e, x0_i, x0_j, max_residual))


def solve_pln(pairs, e, x0_i, x0_j, max_residual: float = MAX_PENCIL_RESIDUAL, name: str = "pairs") -> np.ndarray:
    """Worker of :func:`infinite_homography_from_parallel_planes` (conditioned coordinates);
    ``name``: what the errors call the pairs (the pipeline's are the rows of ``parallel``)."""
    A, residual = pencils_meeting(pairs, e, x0_i, x0_j, name)
    if residual > max_residual:
        raise DegenerateConfiguration(
            f"{name}: the two pencils of plane homographies do not meet in one A∞ (relative residual "
            f"{residual:.2e} > {max_residual:g} of the Sec. 5.2.2 system): a pair labelled parallel is not parallel"
        )
    return _unit_determinant_checked(A, name)


def pencil_residual(pairs, e_ji, x0_i, x0_j, *, frame=None) -> float:
    """The relative residual of the Sec. 5.2.2 system for two parallel pairs: how far their
    pencils of plane homographies are from meeting in one A∞ (0 when they do)."""
    _, e, x0_i, x0_j, H = _plane_inputs(frame, e_ji, x0_i, x0_j, _pair_matrices(pairs))
    return pencils_meeting(((H[0], H[1]), (H[2], H[3])), e, x0_i, x0_j)[1]


def pencils_meeting(pairs, e, x0_i, x0_j, name: str = "pairs") -> tuple[np.ndarray, float]:
    """Worker: least-squares meeting point of the two pencils (Eqs. 37, 40-42), κ A∞, and the
    relative residual of the system (conditioned coordinates)."""
    (A_pi, A_omega), (A_pi2, A_omega2) = pairs
    A1, A2 = (normalized_plane_homography(A, e, x0_i, x0_j) for A in (A_pi, A_omega))
    B1, B2 = (normalized_plane_homography(A, e, x0_i, x0_j) for A in (A_pi2, A_omega2))
    G = _pencil_direction(A1, A2, e, f"{name}[0]")  # P Δ = ē dᵀ, Eq. 37
    _pencil_direction(B1, B2, e, f"{name}[1]")  # P Δ' = ē d'ᵀ, Eq. 40 (checked, used through d')
    ee = e @ e
    d, d2 = e @ (A1 - A2) / ee, e @ (B1 - B2) / ee
    rhs = e @ (A1 - B1) / ee  # A1 + u P Δ = B1 + u' P Δ'  ⇒  −u d + u' d' = eᵀ(A1 − B1)/‖ē‖²
    system = np.column_stack([-d, d2])  # (3,2)
    unit = system / np.linalg.norm(system, axis=0)
    s = np.linalg.svd(unit, compute_uv=False)
    if s[1] < 1e-6:
        raise DegenerateConfiguration(
            f"{name}: the two parallel pairs have the same vanishing line (all four planes parallel); they do not fix A∞"
        )
    (u, u2), *_ = np.linalg.lstsq(system, rhs, rcond=None)
    residual = np.linalg.norm(system @ [u, u2] - rhs) / max(np.linalg.norm(rhs), 1e-300)
    return A1 + u * G, float(residual)  # κ A∞ by Eq. 37 with the 1/α solved through Eq. 42


def vanishing_point_sines(A_pi, A_omega, e_ji, x0_i, x0_j, vp_i) -> np.ndarray:
    """For each vanishing point, its scale-free sine to the vanishing line of the parallel
    pair (π, ω) in image i; below :data:`MIN_VANISHING_POINT_SINE` it lies on the planes.

    Same coordinates as :func:`infinite_homography_from_plane_pair_and_vanishing_point`
    without ``frame`` (conditioned ones).
    """
    _, e, x0_i, x0_j, (A_pi, A_omega) = _plane_inputs(None, e_ji, x0_i, x0_j, [("A_pi", A_pi), ("A_omega", A_omega)])
    return sines_to_vanishing_line(A_pi, A_omega, e, x0_i, x0_j, check_homogeneous(vp_i, "vp_i"))


def sines_to_vanishing_line(A_pi, A_omega, e, x0_i, x0_j, vp_i) -> np.ndarray:
    """Worker of :func:`vanishing_point_sines` → (V,)."""
    A1 = normalized_plane_homography(A_pi, e, x0_i, x0_j)
    A2 = normalized_plane_homography(A_omega, e, x0_i, x0_j)
    line = e @ (A1 - A2)
    return np.array([_sine_to_line(p, line, x0_i) for p in vp_i])


def _pair_matrices(pairs) -> list:
    if len(pairs) != 2 or any(len(pair) != 2 for pair in pairs):
        raise InvalidInput(f"pairs: expected two (A_pi, A_omega) pairs, got {len(pairs)}")
    return [(f"pairs[{a}][{b}]", pairs[a][b]) for a in range(2) for b in range(2)]


def _plane_inputs(frame, e_ji, x0_i, x0_j, homographies):
    """Validated inputs of the plane methods, mapped into ``frame`` (default: identity)."""
    if frame is None:
        f = Frame.identity()
    else:
        f = Frame(check_nonsingular(check_matrix(frame, "frame", (3, 3)), "frame"))
    e = f.T @ check_matrix(e_ji, "e_ji", (3,))
    x0_i = f.points(check_matrix(x0_i, "x0_i", (2,)))
    x0_j = f.points(check_matrix(x0_j, "x0_j", (2,)))
    H = [f.homography(check_matrix(A, name, (3, 3))) for name, A in homographies]
    return f, e, x0_i, x0_j, H


def _pencil_direction(A1: np.ndarray, A2: np.ndarray, e: np.ndarray, name: str) -> np.ndarray:
    """``P (A*(π) − A*(ω))`` with ``P = ē ēᵀ/‖ē‖²`` (Eq. 37): rank one, column space ē."""
    if np.linalg.norm(A1 - A2) <= 1e-9 * np.linalg.norm(A1):
        raise DegenerateConfiguration(f"{name}: the two planes of the pair have the same homography (they coincide)")
    return np.outer(e, e @ (A1 - A2)) / (e @ e)


def _sine_to_line(p: np.ndarray, line: np.ndarray, x0: np.ndarray) -> float:
    """Scale-free distance of the homogeneous point p from a line, seen from the point x0.

    ``|l·p| / (‖l_ab‖ ‖p_ab − p₃ x0‖)``: for finite p the distance to the line over the
    distance to x0, for p at infinity the sine between its direction and the line.
    """
    denom = np.linalg.norm(line[:2]) * np.linalg.norm(p[:2] - p[2] * x0)
    return float(abs(line @ p) / denom) if denom > 0 else 0.0


def _require_full_rank(B: np.ndarray, message: str) -> None:
    unit = B / np.maximum(np.linalg.norm(B, axis=0), 1e-300)
    if np.linalg.svd(unit, compute_uv=False)[-1] < 1e-9:
        raise DegenerateConfiguration(message)


def _unit_determinant_checked(A: np.ndarray, source: str) -> np.ndarray:
    det = nonsingular_determinant(A, f"{source}: the estimated infinite homography is singular")
    return A / np.cbrt(det)
