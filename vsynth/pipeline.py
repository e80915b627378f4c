"""``ViewSynthesis``: the paper's algorithm (Sec. 5.3) from correspondences and scene cues.

1. F and the epipoles from the correspondences (Eq. 10);
2. A∞ from one source (camera matrices, three vanishing points, one parallel pair plus a
   vanishing point, two parallel pairs), det 1;
3. the epipole scaled with a reference correspondence so that μ(x⁰) = 1 (Eqs. 26-27), and
   μ of every correspondence (Eq. 11);
4. D in closed form (Eq. 24) or from the correspondences ``(X_i^P, X_j^P)`` by a 4×4 DLT;
   ``M = V·D`` (Eq. 28);
5. ``x(t) ≅ [I|0] M^t X_i^P`` (Eq. 29), on a Warp device.

All estimation runs in one normalised frame shared by both views (see
:mod:`vsynth.conventions`); every matrix exposed here is in pixel coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import dense
from ._checks import check_correspondences, check_homogeneous, check_index, check_matrix
from .conventions import lift_similarity, normalizing_similarity
from .errors import DegenerateConfiguration, InvalidInput
from .fundamental import epipoles_from_fundamental, fundamental_matrix_from_correspondences
from .homography import homography_from_correspondences, homography_from_fundamental
from .infinite import (
    MIN_VANISHING_POINT_SINE,
    infinite_homography_from_cameras,
    infinite_homography_from_parallel_planes,
    infinite_homography_from_plane_pair_and_vanishing_point,
    infinite_homography_from_vanishing_points,
    vanishing_point_sines,
)
from .motion import (
    matrix_power,
    motion_matrix,
    principal_logarithm,
    projective_points,
    relative_motion,
    relative_motion_from_correspondences,
    scale_epipole,
    scene_calibration_matrix,
)
from .reference import relative_affine_structure

#: Sources of A∞, strongest first: the order in which ``method=None`` picks one.
METHODS = ("ppm", "pln", "plnvp", "vp3")
#: Ways of obtaining D.
MOTIONS = ("closed", "correspondences")
#: Plane homography estimators.
HOMOGRAPHIES = ("compatible", "dlt")


@dataclass(frozen=True)
class _Cues:
    """Validated scene cues, in the normalised frame."""

    plane: np.ndarray | None
    parallel: np.ndarray | None
    vp_i: np.ndarray | None
    vp_j: np.ndarray | None
    P_i: np.ndarray | None
    P_j: np.ndarray | None

    def available(self) -> list[str]:
        n_pairs = 0 if self.parallel is None else len(self.parallel)
        n_vp = 0 if self.vp_i is None else len(self.vp_i)
        ok = {"ppm": self.P_i is not None, "pln": n_pairs >= 2, "plnvp": n_pairs >= 1 and n_vp >= 1, "vp3": n_vp >= 3}
        return [m for m in METHODS if ok[m]]


class ViewSynthesis:
    """View synthesis between two uncalibrated views with equal intrinsics.

    Build it with :meth:`fit`. Attributes (pixel coordinates, float64):

    ``F`` (3, 3), ``e_ij`` / ``e_ji`` (3,) unit epipoles in image i / j, ``A_inf`` (3, 3)
    with det 1, ``epipole`` (3,) the scaled epipole e of Eq. 27, ``beta`` = z_j⁰/z_i⁰,
    ``D``, ``V``, ``M`` (4, 4), ``mu`` (N,) relative affine structure of the fitted
    correspondences, ``x_i``, ``x_j`` (N, 2), ``reference`` (index), ``method``, ``motion``,
    ``frame`` (3, 3) the normalising similarity, ``vanishing_points_used`` (indices, plnvp).
    """

    def __init__(self, **attributes):
        self.__dict__.update(attributes)

    def __repr__(self) -> str:
        n = len(self.x_i)
        return f"ViewSynthesis(method={self.method!r}, motion={self.motion!r}, N={n}, reference={self.reference})"

    @classmethod
    def fit(
        cls,
        x_i,
        x_j,
        *,
        plane=None,
        parallel=None,
        vp_i=None,
        vp_j=None,
        reference=None,
        P_i=None,
        P_j=None,
        method: str | None = None,
        motion: str = "closed",
        homography: str = "compatible",
    ) -> ViewSynthesis:
        """Estimate everything from N >= 8 correspondences and the cues of one A∞ source.

        Parameters
        ----------
        x_i, x_j : (N, 2) pixel correspondences.
        plane : (N,) int plane label per correspondence, -1 for none.
        parallel : (P, 2) int pairs of labels of parallel planes (P >= 1).
        vp_i, vp_j : (V, 3) homogeneous vanishing points (pairs).
        reference : index of the reference correspondence, off the planes; default: the
            correspondence off the planes whose x_j lies farthest from the epipole.
        P_i, P_j : (3, 4) camera matrices (method ``ppm``).
        method : ``ppm`` | ``pln`` | ``plnvp`` | ``vp3``; default: the first the cues support.
        motion : ``closed`` (Eq. 24) or ``correspondences`` (4×4 DLT).
        homography : plane homographies ``compatible`` with F (default) or plain ``dlt``.
        """
        x_i, x_j = check_correspondences(x_i, x_j, min_n=8)
        n = len(x_i)
        if motion not in MOTIONS:
            raise InvalidInput(f"motion: expected one of {MOTIONS}, got {motion!r}")
        if homography not in HOMOGRAPHIES:
            raise InvalidInput(f"homography: expected one of {HOMOGRAPHIES}, got {homography!r}")
        T = normalizing_similarity(x_i, x_j)
        T_inv = np.linalg.inv(T)
        S = lift_similarity(T)
        p_i, p_j = x_i @ T[:2, :2].T + T[:2, 2], x_j @ T[:2, :2].T + T[:2, 2]
        cues = _check_cues(n, T, plane, parallel, vp_i, vp_j, P_i, P_j)
        available = cues.available()
        if method is None:
            if not available:
                raise InvalidInput(
                    "method: no source of A∞ is given (need P_i/P_j, two parallel pairs, one pair and a "
                    "vanishing point, or three vanishing points)"
                )
            method = available[0]
        elif method not in METHODS:
            raise InvalidInput(f"method: expected one of {METHODS}, got {method!r}")
        elif method not in available:
            raise InvalidInput(f"method: {method!r} needs cues that were not given ({_NEEDS[method]})")

        F_n = fundamental_matrix_from_correspondences(p_i, p_j)
        e_ij_n, e_ji_n = epipoles_from_fundamental(F_n)
        used_planes = _planes_used(method, cues)
        ref = _reference(reference, n, cues.plane, used_planes, p_j, e_ji_n)
        x0_i, x0_j = p_i[ref], p_j[ref]

        def plane_homography(label: int) -> np.ndarray:
            on = cues.plane == label
            if homography == "compatible":
                return homography_from_fundamental(F_n, e_ji_n, p_i[on], p_j[on])
            return homography_from_correspondences(p_i[on], p_j[on])

        vps_used = None
        if method == "ppm":
            A_n = infinite_homography_from_cameras(cues.P_i, cues.P_j)
        elif method == "vp3":
            A_n = infinite_homography_from_vanishing_points(cues.vp_i, cues.vp_j, e_ij_n, e_ji_n)
        elif method == "plnvp":
            A_pi, A_omega = (plane_homography(k) for k in cues.parallel[0])
            sines = vanishing_point_sines(A_pi, A_omega, e_ji_n, x0_i, x0_j, cues.vp_i)
            vps_used = np.flatnonzero(sines >= MIN_VANISHING_POINT_SINE)
            if vps_used.size == 0:
                raise DegenerateConfiguration(
                    f"vp_i: every vanishing point lies on the planes {tuple(cues.parallel[0])} of the parallel pair "
                    f"(sines {np.array2string(sines, precision=2)}); Sec. 5.2.1 needs one off them"
                )
            A_n = infinite_homography_from_plane_pair_and_vanishing_point(
                A_pi, A_omega, e_ji_n, x0_i, x0_j, cues.vp_i[vps_used], cues.vp_j[vps_used]
            )
        else:  # pln
            pairs = [tuple(plane_homography(k) for k in pair) for pair in cues.parallel[:2]]
            A_n = infinite_homography_from_parallel_planes(pairs, e_ji_n, x0_i, x0_j)

        e_n, beta = scale_epipole(A_n, e_ji_n, x0_i, x0_j)  # Eqs. 26-27
        mu = relative_affine_structure(A_n, e_n, p_i, p_j)  # Eq. 11, μ does not depend on the frame
        _require_finite_structure(mu, "x_j", "e_ji")
        if motion == "closed":
            D_n = relative_motion(A_n, e_n, beta)  # Eq. 24 with Eq. 27
        else:
            A_inv = np.linalg.inv(A_n)
            e_ij_s, _ = scale_epipole(A_inv, e_ij_n, x0_j, x0_i)  # roles of the views swapped
            mu_j = relative_affine_structure(A_inv, e_ij_s, p_j, p_i)
            _require_finite_structure(mu_j, "x_i", "e_ij")
            D_n = relative_motion_from_correspondences(projective_points(p_i, mu), projective_points(p_j, mu_j))
        M_n = motion_matrix(D_n)  # Eq. 28
        principal_logarithm(M_n)  # fail now, not at transfer time, if M^t does not exist

        S_inv = np.linalg.inv(S)
        return cls(
            x_i=x_i,
            x_j=x_j,
            method=method,
            motion=motion,
            reference=ref,
            frame=T,
            F=_unit(T.T @ F_n @ T),
            e_ij=_unit(T_inv @ e_ij_n),
            e_ji=_unit(T_inv @ e_ji_n),
            A_inf=T_inv @ A_n @ T,
            epipole=T_inv @ e_n,
            beta=beta,
            D=S_inv @ D_n @ S,
            V=scene_calibration_matrix(D_n),
            M=S_inv @ M_n @ S,
            mu=mu,
            vanishing_points_used=vps_used,
        )

    def matrix_power(self, t) -> np.ndarray:
        """``M^t`` for each t → (K, 4, 4), pixel coordinates."""
        return matrix_power(self.M, t)

    def structure(self, x_i=None, x_j=None, device=None, *, dtype=np.float32):
        """μ of correspondences (default: the fitted ones) by the Warp kernel → (N,)."""
        x_i, x_j = (self.x_i, self.x_j) if x_i is None and x_j is None else (x_i, x_j)
        return dense.relative_affine_structure(self.A_inf, self.epipole, x_i, x_j, device, dtype=dtype)

    def transfer(self, t, x_i=None, x_j=None, device=None, *, dtype=np.float32):
        """Points of the virtual views at every t → (K, N, 2), on a Warp device.

        ``x_i``, ``x_j``: correspondences to transfer (NumPy or Warp arrays), default the
        fitted ones; μ comes from the structure kernel, x(t) from the transfer kernel.
        """
        x_i, x_j = (self.x_i, self.x_j) if x_i is None and x_j is None else (x_i, x_j)
        if x_i is None or x_j is None:
            raise InvalidInput("x_i, x_j: give both correspondence sets, or neither")
        mu = self.structure(x_i, x_j, device, dtype=dtype)
        return dense.transfer_points(self.M, x_i, mu, t, device, dtype=dtype)


_NEEDS = {
    "ppm": "'P_i' and 'P_j'",
    "pln": "'plane' labels and two pairs in 'parallel'",
    "plnvp": "'plane' labels, one pair in 'parallel' and 'vp_i'/'vp_j'",
    "vp3": "three vanishing-point pairs 'vp_i'/'vp_j'",
}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _require_finite_structure(mu: np.ndarray, points: str, epipole: str) -> None:
    bad = ~np.isfinite(mu)
    if bad.any():
        raise DegenerateConfiguration(
            f"{points}[{int(np.argmax(bad))}]: the point coincides with the epipole {epipole}"
        )


def _check_cues(n, T, plane, parallel, vp_i, vp_j, P_i, P_j) -> _Cues:
    labels = None
    if plane is not None:
        labels = np.asarray(plane)
        if labels.shape != (n,):
            raise InvalidInput(f"plane: expected shape ({n},) to match x_i, got {labels.shape}")
        if labels.dtype.kind not in "iu":
            if labels.dtype.kind != "f" or not np.all(np.isfinite(labels)) or np.any(labels != np.round(labels)):
                raise InvalidInput(f"plane: expected integer labels, got dtype {labels.dtype}")
        labels = labels.astype(np.int64)
        if np.any(labels < -1):
            raise InvalidInput(f"plane: labels are >= 0, or -1 for none; got {int(labels.min())}")
    pairs = None
    if parallel is not None:
        pairs = np.asarray(parallel)
        if pairs.ndim == 1 and pairs.size == 2:
            pairs = pairs[None, :]
        if pairs.ndim != 2 or pairs.shape[1] != 2 or pairs.shape[0] == 0 or pairs.dtype.kind not in "iu":
            raise InvalidInput(
                f"parallel: expected (P, 2) integer plane labels, got shape {pairs.shape} dtype {pairs.dtype}"
            )
        if labels is None:
            raise InvalidInput("parallel: given without plane labels (plane)")
        present = sorted(set(labels[labels >= 0].tolist()))
        for (row, col), label in np.ndenumerate(pairs):
            count = int(np.sum(labels == label))
            if count == 0:
                raise InvalidInput(
                    f"parallel[{row}, {col}]: label {int(label)} names no plane (labels present: {present})"
                )
            if count < 4:
                raise InvalidInput(
                    f"parallel[{row}, {col}]: plane {int(label)} has {count} correspondences, at least 4 are needed"
                )
        for row, (a, b) in enumerate(pairs):
            if a == b:
                raise InvalidInput(f"parallel[{row}]: a plane cannot be parallel to itself (label {int(a)} twice)")
        if len(pairs) >= 2 and len(set(pairs[:2].ravel().tolist())) < 4:
            raise InvalidInput(f"parallel: the two pairs must name four different planes, got {pairs[:2].tolist()}")
    if (vp_i is None) != (vp_j is None):
        raise InvalidInput("vp_i, vp_j: give the vanishing points of both views, or neither")
    if vp_i is not None:
        vp_i = check_homogeneous(vp_i, "vp_i") @ T.T
        vp_j = check_homogeneous(vp_j, "vp_j", n=len(vp_i)) @ T.T
    if (P_i is None) != (P_j is None):
        raise InvalidInput("P_i, P_j: give both camera matrices, or neither")
    if P_i is not None:
        P_i = T @ check_matrix(P_i, "P_i", (3, 4))
        P_j = T @ check_matrix(P_j, "P_j", (3, 4))
    return _Cues(labels, pairs, vp_i, vp_j, P_i, P_j)


def _planes_used(method: str, cues: _Cues) -> set[int]:
    if method == "pln":
        return set(cues.parallel[:2].ravel().tolist())
    if method == "plnvp":
        return set(cues.parallel[0].tolist())
    return set()


def _reference(reference, n, labels, used_planes, p_j, e_ji) -> int:
    on_used = np.zeros(n, bool) if labels is None else np.isin(labels, list(used_planes))
    if reference is not None:
        ref = check_index(reference, "reference", n)
        if on_used[ref]:
            raise InvalidInput(
                f"reference: correspondence {ref} lies on plane {int(labels[ref])}, a reference plane of the "
                "method; the reference point must be off the planes"
            )
        return ref
    off_planes = np.zeros(n, bool) if labels is None else labels == -1
    candidates = np.flatnonzero(off_planes if off_planes.any() else ~on_used)
    if candidates.size == 0:
        raise InvalidInput("reference: every correspondence lies on a plane; pass a reference index off the planes")
    q = np.column_stack([p_j[candidates], np.ones(candidates.size)])
    sine = np.linalg.norm(np.cross(q, e_ji), axis=1) / np.linalg.norm(q, axis=1)  # angle to the epipole
    return int(candidates[np.argmax(sine)])
