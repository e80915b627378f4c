"""``ViewSynthesis``: the paper's algorithm (Sec. 5.3) from correspondences and scene cues.

1. F and the epipoles from the correspondences (Eq. 10);
2. A∞ from one source (camera matrices, two parallel pairs, one parallel pair plus a
   vanishing point, three vanishing points), det 1;
3. the epipole scaled with a reference correspondence so that μ(x⁰) = 1 (Eqs. 26-27), and
   μ of every correspondence (Eq. 11);
4. D in closed form (Eq. 24) or from the correspondences ``(X_i^P, X_j^P)`` by a 4×4 DLT;
   ``M = V·D`` (Eq. 28);
5. ``x(t) ≅ [I|0] M^t X_i^P`` (Eq. 29), on a Warp device.

``refine=True`` is the mode for real data: F by MSAC (Sampson distance) and a
maximum-likelihood refinement, every correspondence moved onto that epipolar geometry by
the Sampson-correction kernel before μ, plane homographies by MSAC, and A∞ refined from
all of its method's plane and vanishing-point constraints jointly (:mod:`vsynth.refine`).

All estimation runs in one normalised frame shared by both views (see
:mod:`vsynth.conventions`); every matrix exposed here is in pixel coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import dense
from ._checks import _as_float_array, check_correspondences, check_homogeneous, check_index, check_matrix
from .conventions import apply_homography, lift_similarity, normalizing_similarity
from .errors import DegenerateConfiguration, InvalidInput, NotParallel, VSynthError
from .fundamental import epipoles_from_fundamental, fundamental_matrix_from_correspondences
from .homography import homography_from_correspondences, homography_from_fundamental
from .infinite import (
    MAX_PENCIL_RESIDUAL,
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
from .refine import VanishingConstraint, refine_fundamental, refine_infinite_homography
from .robust import fundamental_matrix_msac, homography_msac
from .twins import relative_affine_structure
from .vanishing import vanishing_point_from_segments

#: Sources of A∞, strongest first: the order in which ``method=None`` picks one.
METHODS = ("ppm", "pln", "plnvp", "vp3")
#: Ways of obtaining D.
MOTIONS = ("closed", "correspondences")
#: Plane homography estimators (algebraic mode).
HOMOGRAPHIES = ("compatible", "dlt")
#: Sampson-correction iterations in refine mode (2 already reach the optimum to rounding).
CORRECTION_ITERATIONS = 3
#: Refine mode, pln: a plane whose RMS transfer error with its parallel partners (one A∞,
#: one vanishing line) exceeds this multiple of its error alone is not parallel to them (a
#: parallel plane's error grows by ~1 % with 100 points; corridor: 1.0-1.3 parallel, 1.7 not).
#: Not applied to plnvp, where the vanishing points, not the planes, settle the rest of A∞.
MAX_PLANE_RMS_RATIO = 1.5
#: Refine mode: the generous inlier threshold (pixels) of the first robust pass, from which
#: the noise scale, and the final threshold 3σ̂, are estimated.
INITIAL_THRESHOLD = 30.0

_NEEDS = {
    "ppm": "'P_i' and 'P_j'",
    "pln": "'plane' labels and two pairs in 'parallel'",
    "plnvp": "'plane' labels, one pair in 'parallel' and 'vp_i'/'vp_j'",
    "vp3": "three vanishing-point pairs 'vp_i'/'vp_j'",
}


class ViewSynthesis:
    """View synthesis between two uncalibrated views with equal intrinsics.

    Build it with :meth:`fit` (or :meth:`fit_many`). Attributes (pixels, float64):

    ``F`` (3, 3); ``e_ij`` / ``e_ji`` (3,) unit epipoles in image i / j; ``A_inf`` (3, 3),
    det 1; ``epipole`` (3,) the scaled epipole e of Eq. 27; ``beta`` = z_j⁰/z_i⁰; ``D``,
    ``V``, ``M`` (4, 4); ``x_i``, ``x_j`` (N, 2) the correspondences μ was computed from
    (corrected onto F in refine mode); ``mu`` (N,); ``reference`` (index); ``method``;
    ``motion``; ``refine``; ``frame`` (3, 3) the normalising similarity;
    ``inliers`` (N,) bool, inliers of F (all True without refine); ``plane_inliers``:
    label → (N,) bool inliers of each plane used (refine); ``vanishing_points_used``
    (indices, plnvp).
    """

    def __init__(self, **attributes):
        self.__dict__.update(attributes)

    def __repr__(self) -> str:
        n = len(self.x_i)
        return (
            f"ViewSynthesis(method={self.method!r}, motion={self.motion!r}, refine={self.refine}, N={n}, "
            f"reference={self.reference})"
        )

    @classmethod
    def fit(
        cls, x_i, x_j, *, method: str | None = None, motion: str = "closed", reference=None, **cues
    ) -> ViewSynthesis:
        """Estimate everything from N >= 8 correspondences and the cues of one A∞ source.

        Parameters
        ----------
        x_i, x_j : (N, 2) pixel correspondences.
        plane : (N,) int plane label per correspondence, -1 for none.
        parallel : (P, 2) int pairs of labels of parallel planes (P >= 1). ``pln`` solves
            from the first two (Sec. 5.2.2); refine mode then fits A∞ to all P pairs jointly
            (pairs sharing a plane form one family of mutually parallel planes).
        vp_i, vp_j : (V, 3) homogeneous vanishing points (pairs).
        vp_segments_i, vp_segments_j : V arrays (L, 2, 2) of image segments meeting in each
            vanishing point (optional; they give vp_i/vp_j when those are absent, and the
            refined mode fits the segments themselves).
        reference : index of the reference correspondence, off the planes; default: the
            correspondence off the planes whose x_j lies farthest from the epipole.
        P_i, P_j : (3, 4) camera matrices (method ``ppm``).
        method : ``ppm`` | ``pln`` | ``plnvp`` | ``vp3``; default: the first the cues support.
        motion : ``closed`` (Eq. 24) or ``correspondences`` (4×4 DLT).
        homography : plane homographies ``compatible`` with F (default) or plain ``dlt``
            (algebraic mode).
        refine : the robust, maximum-likelihood mode (see the module docstring).
        threshold : refine mode, inlier threshold in pixels; default: estimated from the data.
        seed : refine mode, seed of the random sampling (results are reproducible).
        device : Warp device for the correction kernel (refine mode).
        """
        (result,) = cls.fit_many(x_i, x_j, [(method, motion, reference)], **cues)
        if isinstance(result, VSynthError):
            raise result
        return result

    @classmethod
    def fit_many(
        cls,
        x_i,
        x_j,
        configurations,
        *,
        plane=None,
        parallel=None,
        vp_i=None,
        vp_j=None,
        vp_segments_i=None,
        vp_segments_j=None,
        P_i=None,
        P_j=None,
        homography: str = "compatible",
        refine: bool = False,
        threshold: float | None = None,
        seed: int = 0,
        device=None,
    ) -> list:
        """Fit several ``(method, motion, reference)`` configurations to one observation,
        sharing F, the corrections and the plane homographies. Returns, per configuration,
        a :class:`ViewSynthesis` or the :class:`~vsynth.errors.VSynthError` it raised (input
        errors common to all configurations are raised)."""
        shared = _Shared(
            x_i, x_j, plane, parallel, vp_i, vp_j, vp_segments_i, vp_segments_j, P_i, P_j,
            homography, refine, threshold, seed, device,
        )  # fmt: skip
        results = []
        for method, motion, reference in configurations:
            try:
                results.append(shared.build(method, motion, reference))
            except VSynthError as exc:
                results.append(exc)
        return results

    def matrix_power(self, t) -> np.ndarray:
        """``M^t`` for each t → (K, 4, 4), pixel coordinates."""
        return matrix_power(self.M, t)

    def structure(self, x_i=None, x_j=None, device=None, *, dtype=np.float32):
        """μ of correspondences (default: the fitted ones) by the Warp kernel → (N,).

        In refine mode, give corrected correspondences (see :meth:`correct`)."""
        x_i, x_j = self._pair(x_i, x_j)
        return dense.relative_affine_structure(self.A_inf, self.epipole, x_i, x_j, device, dtype=dtype)

    def correct(self, x_i, x_j, device=None, *, dtype=np.float32):
        """Correspondences moved onto this F by the Sampson-correction kernel."""
        return dense.sampson_correction(self.F, x_i, x_j, CORRECTION_ITERATIONS, device, dtype=dtype)

    def transfer(self, t, x_i=None, x_j=None, device=None, *, dtype=np.float32):
        """Points of the virtual views at every t → (K, N, 2), on a Warp device.

        ``x_i``, ``x_j``: correspondences to transfer (NumPy or Warp arrays), default the
        fitted ones. In refine mode new correspondences are first corrected onto F (kernel);
        then μ comes from the structure kernel and x(t) from the transfer kernel.
        """
        fitted = x_i is None and x_j is None
        x_i, x_j = self._pair(x_i, x_j)
        if self.refine and not fitted:
            x_i, x_j = self.correct(x_i, x_j, device, dtype=dtype)
        mu = self.structure(x_i, x_j, device, dtype=dtype)
        return dense.transfer_points(self.M, x_i, mu, t, device, dtype=dtype)

    def _pair(self, x_i, x_j):
        if x_i is None and x_j is None:
            return self.x_i, self.x_j
        if x_i is None or x_j is None:
            raise InvalidInput("x_i, x_j: give both correspondence sets, or neither")
        return x_i, x_j


@dataclass(frozen=True)
class _Cues:
    """Validated scene cues, in the normalised frame."""

    plane: np.ndarray | None
    parallel: np.ndarray | None
    vp_i: np.ndarray | None
    vp_j: np.ndarray | None
    segments_i: list | None
    segments_j: list | None
    P_i: np.ndarray | None
    P_j: np.ndarray | None

    def available(self) -> list[str]:
        n_pairs = 0 if self.parallel is None else len(self.parallel)
        n_vp = 0 if self.vp_i is None else len(self.vp_i)
        ok = {"ppm": self.P_i is not None, "pln": n_pairs >= 2, "plnvp": n_pairs >= 1 and n_vp >= 1, "vp3": n_vp >= 3}
        return [m for m in METHODS if ok[m]]


class _Shared:
    """The work one observation shares between configurations (normalised frame)."""

    def __init__(
        self, x_i, x_j, plane, parallel, vp_i, vp_j, seg_i, seg_j, P_i, P_j, homography, refine, threshold, seed, device
    ):
        x_i, x_j = check_correspondences(x_i, x_j, min_n=8)
        if homography not in HOMOGRAPHIES:
            raise InvalidInput(f"homography: expected one of {HOMOGRAPHIES}, got {homography!r}")
        if threshold is not None and not (np.isfinite(threshold) and threshold > 0):
            raise InvalidInput(f"threshold: expected a positive number of pixels, got {threshold!r}")
        self.x_i, self.x_j, self.n = x_i, x_j, len(x_i)
        self.homography_kind, self.refine, self.seed, self.device = homography, bool(refine), int(seed), device
        T = self.T = normalizing_similarity(x_i, x_j)
        self.p_i, self.p_j = x_i @ T[:2, :2].T + T[:2, 2], x_j @ T[:2, :2].T + T[:2, 2]
        self.cues = _check_cues(self.n, T, plane, parallel, vp_i, vp_j, seg_i, seg_j, P_i, P_j)
        if self.refine:
            px = T[0, 0]  # normalised units per pixel
            threshold_n = None if threshold is None else threshold * px
            self.initial_threshold = INITIAL_THRESHOLD * px
            robust = fundamental_matrix_msac(
                self.p_i, self.p_j, np.random.default_rng(self.seed), threshold=threshold_n,
                initial_threshold=self.initial_threshold,
            )  # fmt: skip
            self.threshold_n = robust.threshold
            self.inliers = robust.inliers
            self.F = refine_fundamental(robust.model, self.p_i[robust.inliers], self.p_j[robust.inliers])
            self.q_i, self.q_j = dense.sampson_correction(
                self.F, self.p_i, self.p_j, CORRECTION_ITERATIONS, device, dtype=np.float64
            )
        else:
            self.inliers = np.ones(self.n, bool)
            self.F = fundamental_matrix_from_correspondences(self.p_i, self.p_j)
            self.q_i, self.q_j = self.p_i, self.p_j
        self.e_ij, self.e_ji = epipoles_from_fundamental(self.F)
        self.plane_inliers, self.plane_rms = {}, {}
        self._homographies, self._infinite = {}, {}

    def homography(self, label: int) -> np.ndarray:
        if label not in self._homographies:
            self._homographies[label] = self._estimate_homography(label)
        return self._homographies[label]

    def _estimate_homography(self, label: int) -> np.ndarray:
        on = self.cues.plane == label
        if self.refine:
            rng = np.random.default_rng([self.seed, label])
            fit = homography_msac(
                self.F, self.e_ji, self.q_i[on], self.q_j[on], rng, dof=1, initial_threshold=self.initial_threshold
            )
            mask = np.zeros(self.n, bool)
            mask[np.flatnonzero(on)[fit.inliers]] = True
            self.plane_inliers[label] = mask
            error = apply_homography(fit.model, self.q_i[mask]) - self.q_j[mask]
            self.plane_rms[label] = float(np.sqrt(np.mean(np.sum(error**2, axis=1))))
            return fit.model
        if self.homography_kind == "compatible":
            return homography_from_fundamental(self.F, self.e_ji, self.p_i[on], self.p_j[on])
        return homography_from_correspondences(self.p_i[on], self.p_j[on])

    def method(self, method):
        available = self.cues.available()
        if method is None:
            if not available:
                raise InvalidInput(
                    "method: no source of A∞ is given (need P_i/P_j, two parallel pairs, one pair and a "
                    "vanishing point, or three vanishing points)"
                )
            return available[0]
        if method not in METHODS:
            raise InvalidInput(f"method: expected one of {METHODS}, got {method!r}")
        if method not in available:
            raise InvalidInput(f"method: {method!r} needs cues that were not given ({_NEEDS[method]})")
        return method

    def infinite_homography(self, method: str, ref: int):
        """A∞ of the method (refined in refine mode) and the vanishing points used.

        The algebraic solutions depend on the reference correspondence (Eq. 33); the refined
        one does not: it is computed once per method, started from the algebraic solution
        with the first reference asked for."""
        key = method if self.refine else (method, ref)
        if key not in self._infinite:
            A, used = self.algebraic(method, ref)
            self._infinite[key] = (self.refined(method, A) if self.refine else A, used)
        return self._infinite[key]

    def algebraic(self, method: str, ref: int):
        """A∞ by the paper's algebraic solution of the method; and the vanishing points used."""
        c = self.cues
        x0_i, x0_j = self.q_i[ref], self.q_j[ref]
        if method == "ppm":
            return infinite_homography_from_cameras(c.P_i, c.P_j), None
        if method == "vp3":
            return infinite_homography_from_vanishing_points(c.vp_i, c.vp_j, self.e_ij, self.e_ji), None
        if method == "plnvp":
            A_pi, A_omega = (self.homography(k) for k in c.parallel[0])
            sines = vanishing_point_sines(A_pi, A_omega, self.e_ji, x0_i, x0_j, c.vp_i)
            used = np.flatnonzero(sines >= MIN_VANISHING_POINT_SINE)
            if used.size == 0:
                raise DegenerateConfiguration(
                    f"vp_i: every vanishing point lies on the planes {tuple(c.parallel[0])} of the parallel pair "
                    f"(sines {np.array2string(sines, precision=2)}); Sec. 5.2.1 needs one off them"
                )
            A = infinite_homography_from_plane_pair_and_vanishing_point(
                A_pi, A_omega, self.e_ji, x0_i, x0_j, c.vp_i[used], c.vp_j[used]
            )
            return A, used
        pairs = [tuple(self.homography(k) for k in pair) for pair in c.parallel[:2]]
        return infinite_homography_from_parallel_planes(
            pairs, self.e_ji, x0_i, x0_j, max_residual=np.inf if self.refine else MAX_PENCIL_RESIDUAL
        ), None

    def refined(self, method: str, A0: np.ndarray) -> np.ndarray:
        """A∞ from all of the method's constraints jointly, starting from A0."""
        c = self.cues
        if method == "ppm":
            return A0
        pairs = {"vp3": [], "plnvp": c.parallel[:1], "pln": c.parallel}[method]
        pairs = [tuple(int(k) for k in p) for p in pairs]
        planes = {}
        for pair in pairs:
            for k in pair:
                self.homography(k)  # fills plane_inliers
                on = self.plane_inliers[k]
                planes[k] = (self.q_i[on], self.q_j[on])
        vanishing = []
        if method != "pln":
            for v in range(len(c.vp_i)):
                if c.segments_i is not None:
                    vanishing.append(VanishingConstraint(segments_i=c.segments_i[v], segments_j=c.segments_j[v]))
                else:
                    vanishing.append(VanishingConstraint(vp_i=c.vp_i[v], vp_j=c.vp_j[v]))
        refined = refine_infinite_homography(self.F, self.e_ji, A0, planes, pairs, vanishing)
        px = 1.0 / self.T[0, 0]  # pixels per normalised unit
        for k, joint in (refined.plane_rms if method == "pln" else {}).items():  # parallelism, pln refined
            alone = self.plane_rms[k]
            if joint > MAX_PLANE_RMS_RATIO * alone + 1e-9:
                partners = sorted({int(x) for p in pairs if k in p for x in p} - {k})
                raise NotParallel(
                    f"parallel: plane {k} does not fit as parallel to plane(s) {partners}: RMS transfer error "
                    f"{joint * px:.2f} px under their common A∞ against {alone * px:.2f} px alone "
                    f"(more than {MAX_PLANE_RMS_RATIO}×)",
                    k,
                )
        return refined.A_inf

    def build(self, method, motion, reference) -> ViewSynthesis:
        if motion not in MOTIONS:
            raise InvalidInput(f"motion: expected one of {MOTIONS}, got {motion!r}")
        method = self.method(method)
        ref = _reference(
            reference, self.n, self.cues.plane, _planes_used(method, self.cues), self.q_j, self.e_ji, self.inliers
        )
        A_n, vps_used = self.infinite_homography(method, ref)
        q_i, q_j = self.q_i, self.q_j
        e_n, beta = scale_epipole(A_n, self.e_ji, q_i[ref], q_j[ref])  # Eqs. 26-27
        mu = relative_affine_structure(A_n, e_n, q_i, q_j)  # Eq. 11, μ does not depend on the frame
        _require_finite_structure(mu, "x_j", "e_ji")
        if motion == "closed":
            D_n = relative_motion(A_n, e_n, beta)  # Eq. 24 with Eq. 27
        else:
            A_inv = np.linalg.inv(A_n)
            e_ij_s, _ = scale_epipole(A_inv, self.e_ij, q_j[ref], q_i[ref])  # roles of the views swapped
            mu_j = relative_affine_structure(A_inv, e_ij_s, q_j, q_i)
            _require_finite_structure(mu_j, "x_i", "e_ij")
            use = self.inliers
            D_n = relative_motion_from_correspondences(
                projective_points(q_i[use], mu[use]), projective_points(q_j[use], mu_j[use])
            )
        M_n = motion_matrix(D_n)  # Eq. 28
        principal_logarithm(M_n)  # fail now, not at transfer time, if M^t does not exist
        T, S = self.T, lift_similarity(self.T)
        T_inv, S_inv = np.linalg.inv(T), np.linalg.inv(S)
        return ViewSynthesis(
            x_i=self.x_i if not self.refine else (q_i - T[:2, 2]) / T[0, 0],
            x_j=self.x_j if not self.refine else (q_j - T[:2, 2]) / T[0, 0],
            method=method,
            motion=motion,
            refine=self.refine,
            reference=ref,
            frame=T,
            F=_unit(T.T @ self.F @ T),
            e_ij=_unit(T_inv @ self.e_ij),
            e_ji=_unit(T_inv @ self.e_ji),
            A_inf=T_inv @ A_n @ T,
            epipole=T_inv @ e_n,
            beta=beta,
            D=S_inv @ D_n @ S,
            V=scene_calibration_matrix(D_n),
            M=S_inv @ M_n @ S,
            mu=mu,
            inliers=self.inliers.copy(),
            plane_inliers=dict(self.plane_inliers),
            vanishing_points_used=vps_used,
        )


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _require_finite_structure(mu: np.ndarray, points: str, epipole: str) -> None:
    bad = ~np.isfinite(mu)
    if bad.any():
        raise DegenerateConfiguration(
            f"{points}[{int(np.argmax(bad))}]: the point coincides with the epipole {epipole}"
        )


def _check_segments(segments, name: str, T: np.ndarray) -> list:
    if isinstance(segments, np.ndarray) and segments.ndim == 4:
        segments = list(segments)
    out = []
    for k, s in enumerate(segments):
        a = _as_float_array(s, f"{name}[{k}]")
        if a.ndim != 3 or a.shape[1:] != (2, 2) or a.shape[0] < 2 or not np.isfinite(a).all():
            raise InvalidInput(f"{name}[{k}]: expected finite (L >= 2, 2, 2) segment endpoints, got shape {a.shape}")
        out.append(a @ T[:2, :2].T + T[:2, 2])
    return out


def _check_cues(n, T, plane, parallel, vp_i, vp_j, seg_i, seg_j, P_i, P_j) -> _Cues:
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
    if (seg_i is None) != (seg_j is None):
        raise InvalidInput("vp_segments_i, vp_segments_j: give the segments of both views, or neither")
    if seg_i is not None:
        seg_i = _check_segments(seg_i, "vp_segments_i", T)
        seg_j = _check_segments(seg_j, "vp_segments_j", T)
        if len(seg_j) != len(seg_i):
            raise InvalidInput(
                f"vp_segments_j: expected {len(seg_i)} sets of segments to match vp_segments_i, got {len(seg_j)}"
            )
        if vp_i is None and vp_j is None:
            vp_i = np.array([vanishing_point_from_segments(s) for s in seg_i])
            vp_j = np.array([vanishing_point_from_segments(s) for s in seg_j])
            vp_i, vp_j = vp_i @ np.linalg.inv(T).T, vp_j @ np.linalg.inv(T).T  # pixels, like given VPs
    if (vp_i is None) != (vp_j is None):
        raise InvalidInput("vp_i, vp_j: give the vanishing points of both views, or neither")
    if vp_i is not None:
        vp_i = check_homogeneous(vp_i, "vp_i") @ T.T
        vp_j = check_homogeneous(vp_j, "vp_j", n=len(vp_i)) @ T.T
        if seg_i is not None and len(seg_i) != len(vp_i):
            raise InvalidInput(
                f"vp_segments_i: expected {len(vp_i)} sets of segments, one per vanishing point, got {len(seg_i)}"
            )
    if (P_i is None) != (P_j is None):
        raise InvalidInput("P_i, P_j: give both camera matrices, or neither")
    if P_i is not None:
        P_i = T @ check_matrix(P_i, "P_i", (3, 4))
        P_j = T @ check_matrix(P_j, "P_j", (3, 4))
    return _Cues(labels, pairs, vp_i, vp_j, seg_i, seg_j, P_i, P_j)


def _planes_used(method: str, cues: _Cues) -> set[int]:
    if method == "pln":
        return set(cues.parallel.ravel().tolist())
    if method == "plnvp":
        return set(cues.parallel[0].tolist())
    return set()


def _reference(reference, n, labels, used_planes, q_j, e_ji, inliers) -> int:
    on_used = np.zeros(n, bool) if labels is None else np.isin(labels, list(used_planes))
    if reference is not None:
        ref = check_index(reference, "reference", n)
        if on_used[ref]:
            raise InvalidInput(
                f"reference: correspondence {ref} lies on plane {int(labels[ref])}, a reference plane of the "
                "method; the reference point must be off the planes"
            )
        return ref  # an outlier is fine once corrected onto F: the reference fixes only a gauge
    off_planes = (np.zeros(n, bool) if labels is None else labels == -1) & inliers
    candidates = np.flatnonzero(off_planes if off_planes.any() else ~on_used & inliers)
    if candidates.size == 0:
        raise InvalidInput("reference: every correspondence lies on a plane; pass a reference index off the planes")
    q = np.column_stack([q_j[candidates], np.ones(candidates.size)])
    sine = np.linalg.norm(np.cross(q, e_ji), axis=1) / np.linalg.norm(q, axis=1)  # angle to the epipole
    return int(candidates[np.argmax(sine)])
