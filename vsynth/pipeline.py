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
the Sampson correction before μ, plane homographies by MSAC, and A∞ refined from all of
its method's plane and vanishing-point constraints jointly (:mod:`vsynth.refine`).

The route of the data: :meth:`ViewSynthesis.fit_many` validates everything once (the
correspondences here, the cues in :func:`vsynth.cues.check_cues`), moves it into one
normalising frame (:class:`vsynth.frame.Frame`), estimates what all configurations share
(:mod:`vsynth.estimates`), then builds each configuration from its source of A∞
(:mod:`vsynth.sources`) with the unchecked workers of :mod:`vsynth.motion`. The fit runs on
the host (NumPy twins of the kernels); :meth:`~ViewSynthesis.structure`,
:meth:`~ViewSynthesis.correct` and :meth:`~ViewSynthesis.transfer` run the Warp kernels.
Every matrix exposed here is in pixel coordinates.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass

import numpy as np

from . import dense
from ._checks import (
    check_choice,
    check_correspondences,
    check_flag,
    check_index,
    check_positive,
    check_seed,
    describe,
)
from ._guards import require_off_epipole
from .cues import check_cues
from .errors import InvalidInput, NotParallel, VSynthError
from .estimates import (
    CORRECTION_ITERATIONS,
    HOMOGRAPHIES,
    EpipolarFit,
    Estimates,
    PlaneHomographies,
    epipolar_fit,
)
from .frame import Frame
from .motion import (
    calibrated_motion,
    calibration_matrix,
    closed_form_motion,
    matrix_power,
    motion_dlt,
    projective_points,
    require_principal_logarithm,
    scaled_epipole,
)
from .sources import METHODS, Source, refined_infinite_homography, source_for
from .twins import relative_affine_structure

#: Ways of obtaining D.
MOTIONS = ("closed", "correspondences")

__all__ = ["CORRECTION_ITERATIONS", "HOMOGRAPHIES", "METHODS", "MOTIONS", "ViewSynthesis", "fit_dropping_misfits"]


@dataclass(frozen=True, eq=False, repr=False, kw_only=True)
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

    F: np.ndarray
    e_ij: np.ndarray
    e_ji: np.ndarray
    A_inf: np.ndarray
    epipole: np.ndarray
    beta: float
    D: np.ndarray
    V: np.ndarray
    M: np.ndarray
    x_i: np.ndarray
    x_j: np.ndarray
    mu: np.ndarray
    reference: int
    method: str
    motion: str
    refine: bool
    frame: np.ndarray
    inliers: np.ndarray
    plane_inliers: dict
    vanishing_points_used: np.ndarray | None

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
        epipolar : an :class:`~vsynth.estimates.EpipolarFit` of these correspondences
            (:func:`vsynth.estimates.estimate_epipolar`, with the same ``refine``), used
            instead of estimating F again.
        """
        unknown = sorted(set(cues) - _FIT_OPTIONS)
        if unknown:
            raise InvalidInput(f"fit: unknown argument(s) {unknown}; expected some of {sorted(_FIT_OPTIONS)}")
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
        epipolar: EpipolarFit | None = None,
    ) -> list:
        """Fit several ``(method, motion, reference)`` configurations to one observation,
        sharing F, the corrections and the plane homographies. Returns, per configuration,
        a :class:`ViewSynthesis` or the :class:`~vsynth.errors.VSynthError` it raised (input
        errors common to all configurations are raised)."""
        configurations = _check_configurations(configurations)
        x_i, x_j = check_correspondences(x_i, x_j, min_n=8)
        homography = check_choice(homography, "homography", HOMOGRAPHIES)
        refine, seed = check_flag(refine, "refine"), check_seed(seed)
        if threshold is not None:
            threshold = check_positive(threshold, "threshold", "pixels")
        frame = Frame.of(x_i, x_j)
        cues = check_cues(len(x_i), frame, plane, parallel, vp_i, vp_j, vp_segments_i, vp_segments_j, P_i, P_j)
        if epipolar is None:
            rng = np.random.default_rng(seed)
            epipolar = epipolar_fit(frame, frame.points(x_i), frame.points(x_j), refine, threshold, rng)
        else:
            _check_epipolar(epipolar, frame, len(x_i), refine, threshold)
        est = Estimates(frame, cues, epipolar, PlaneHomographies(epipolar, cues.plane, homography, seed))
        infinite: dict = {}  # A∞ per (method, reference) algebraic, per method refined
        results = []
        for method, motion, reference in configurations:
            try:
                results.append(_build(est, x_i, x_j, method, motion, reference, infinite))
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


#: The keyword arguments of :meth:`ViewSynthesis.fit` beyond method, motion and reference.
_FIT_OPTIONS = frozenset(inspect.signature(ViewSynthesis.fit_many).parameters) - {"x_i", "x_j", "configurations"}


def fit_dropping_misfits(x_i, x_j, parallel, **fit_args) -> tuple[ViewSynthesis, list, list]:
    """``ViewSynthesis.fit`` with the parallel pairs ``parallel`` (the first two fix A∞, as
    ``pln`` takes them); when the refined fit finds a plane that does not fit its partners
    (:class:`~vsynth.errors.NotParallel`), the pairs beyond the first two that hold it are
    dropped and the fit repeated → (fit, pairs kept, [(pairs dropped, the NotParallel)…]).

    Raises the NotParallel when none of the pairs beyond the first two holds the plane, and
    any other VSynthError of the fit."""
    pairs = [(int(a), int(b)) for a, b in np.atleast_2d(np.asarray(parallel))]
    dropped = []
    while True:
        try:
            return ViewSynthesis.fit(x_i, x_j, parallel=np.array(pairs), **fit_args), pairs, dropped
        except NotParallel as exc:
            extra = [p for p in pairs[2:] if exc.label in p]
            if not extra:
                raise
            pairs = [p for p in pairs if p not in extra]
            dropped.append((extra, exc))


def _check_configurations(configurations) -> list:
    """A non-empty sequence of ``(method, motion, reference)`` triples (each value checked
    when its configuration is built)."""
    expected = (
        f"configurations: expected a sequence of (method, motion, reference) triples, got {describe(configurations)}"
    )
    if isinstance(configurations, (str, bytes, dict)):
        raise InvalidInput(expected)
    try:
        items = list(configurations)
    except TypeError:  # not iterable (a number, a 0-d array…)
        raise InvalidInput(expected) from None
    if not items:
        raise InvalidInput("configurations: expected at least one (method, motion, reference) triple, got none")
    for k, c in enumerate(items):
        if not isinstance(c, (tuple, list)) or len(c) != 3:
            raise InvalidInput(f"configurations[{k}]: expected a (method, motion, reference) triple, got {describe(c)}")
    return [tuple(c) for c in items]


def _check_epipolar(epipolar, frame: Frame, n: int, refine: bool, threshold) -> None:
    if not isinstance(epipolar, EpipolarFit):
        raise InvalidInput(f"epipolar: expected an EpipolarFit (vsynth.estimates), got {type(epipolar).__name__}")
    if len(epipolar.inliers) != n or not np.allclose(epipolar.frame.T, frame.T, rtol=1e-12, atol=0):
        raise InvalidInput("epipolar: estimated from other correspondences than x_i, x_j")
    if epipolar.refined != refine:
        raise InvalidInput(f"epipolar: a {'refined' if epipolar.refined else 'algebraic'} fit, but refine={refine}")
    if threshold is not None:
        raise InvalidInput("threshold: applies to the estimate of F, which epipolar already gives")


def _infinite_homography(est: Estimates, source: Source, ref: int, cache: dict):
    """A∞ of the source (refined in refine mode) and the vanishing points used.

    The algebraic solutions depend on the reference correspondence (Eq. 33); the refined
    one does not: it is computed once per method, started from the algebraic solution
    with the first reference asked for."""
    key = source.name if est.refined else (source.name, ref)
    if key not in cache:
        A, used = source.solve(est, ref)
        cache[key] = (refined_infinite_homography(source, est, A) if est.refined else A, used)
    return cache[key]


def _build(est: Estimates, x_i, x_j, method, motion, reference, cache: dict) -> ViewSynthesis:
    motion = check_choice(motion, "motion", MOTIONS)
    epi, f = est.epipolar, est.frame
    source = source_for(method, est.cues)
    ref = _reference(reference, len(x_i), est.cues.plane, source.planes(est.cues), epi.x_j, epi.e_ji, epi.inliers)
    A_n, vps_used = _infinite_homography(est, source, ref, cache)
    q_i, q_j = epi.x_i, epi.x_j
    e_n, beta = scaled_epipole(A_n, epi.e_ji, q_i[ref], q_j[ref])  # Eqs. 26-27
    with np.errstate(divide="ignore", invalid="ignore"):  # Eq. 11, μ does not depend on the frame
        mu = require_off_epipole(relative_affine_structure(A_n, e_n, q_i, q_j), "x_j", "e_ji")
    if motion == "closed":
        D_n = closed_form_motion(A_n, e_n, beta)  # Eq. 24 with Eq. 27
    else:
        A_inv = np.linalg.inv(A_n)
        e_ij_s, _ = scaled_epipole(A_inv, epi.e_ij, q_j[ref], q_i[ref])  # roles of the views swapped
        with np.errstate(divide="ignore", invalid="ignore"):
            mu_j = require_off_epipole(relative_affine_structure(A_inv, e_ij_s, q_j, q_i), "x_i", "e_ij")
        use = epi.inliers
        D_n = motion_dlt(projective_points(q_i[use], mu[use]), projective_points(q_j[use], mu_j[use]))
    M_n = calibrated_motion(D_n)  # Eq. 28
    require_principal_logarithm(M_n)  # fail now, not at transfer time, if M^t does not exist
    return ViewSynthesis(
        x_i=f.pixels(q_i) if epi.refined else x_i,
        x_j=f.pixels(q_j) if epi.refined else x_j,
        method=source.name,
        motion=motion,
        refine=epi.refined,
        reference=ref,
        frame=f.T,
        F=epi.F_pixels,
        e_ij=epi.e_ij_pixels,
        e_ji=epi.e_ji_pixels,
        A_inf=f.homography_to_pixels(A_n),
        epipole=f.T_inv @ e_n,
        beta=beta,
        D=f.motion_to_pixels(D_n),
        V=calibration_matrix(D_n),
        M=f.motion_to_pixels(M_n),
        mu=mu,
        inliers=epi.inliers.copy(),
        plane_inliers=est.planes.inlier_masks(),
        vanishing_points_used=vps_used,
    )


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
