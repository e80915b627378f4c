"""What one observation estimates once and every configuration of the pipeline shares.

* :class:`EpipolarFit` — F, its epipoles, the inliers and the correspondences μ is computed
  from (corrected onto F in the refined mode), in the normalising frame. Public: a caller
  that needs F before the fit (``vsynth real`` segments planes with it) makes it with
  :func:`estimate_epipolar` and passes it to :meth:`vsynth.ViewSynthesis.fit`, so F is
  estimated once per pair of views.
* :class:`PlaneFit` — one plane's homography (and, refined, its inliers and RMS error),
  :class:`PlaneHomographies` — the planes of an observation, each estimated on first use.
* :class:`Estimates` — the lot, handed to the sources of A∞ (:mod:`vsynth.sources`).

Everything here runs on the host: the Sampson correction of the refined mode is the float64
twin of the kernel (N = 411: 1.8× faster than a launch, agreeing to 2e-13).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import check_correspondences, check_flag, check_positive, check_seed
from .conventions import apply_homography
from .cues import Cues
from .errors import DegenerateConfiguration, InvalidInput
from .frame import Frame
from .fundamental import eight_point, epipoles
from .homography import compatible_homography, normalized_dlt
from .refine import ml_fundamental
from .robust import msac_fundamental, msac_homography
from .twins import sampson_correction

#: Sampson-correction iterations in the refined mode (2 already reach the optimum to rounding).
CORRECTION_ITERATIONS = 3
#: Refined mode: the generous inlier threshold (pixels) of the first robust pass, from which
#: the noise scale, and the final threshold 3σ̂, are estimated.
INITIAL_THRESHOLD = 30.0
#: Plane homography estimators (algebraic mode).
HOMOGRAPHIES = ("compatible", "dlt")


@dataclass(frozen=True, eq=False)
class EpipolarFit:
    """The epipolar geometry of N correspondences, in the normalising frame ``frame``.

    F : (3, 3) unit norm, ``x_jᵀ F x_i = 0``; e_ij, e_ji : (3,) unit epipoles;
    inliers : (N,) bool (all True unless refined); x_i, x_j : (N, 2) the correspondences
    in the frame, corrected onto F when ``refined``; threshold : the inlier threshold on the
    Sampson distance in frame units (refined), else None.
    """

    frame: Frame
    F: np.ndarray
    e_ij: np.ndarray
    e_ji: np.ndarray
    inliers: np.ndarray
    x_i: np.ndarray
    x_j: np.ndarray
    refined: bool
    threshold: float | None = None

    @property
    def F_pixels(self) -> np.ndarray:
        """F in pixels, unit Frobenius norm."""
        return _unit(self.frame.fundamental_to_pixels(self.F))

    @property
    def e_ij_pixels(self) -> np.ndarray:
        return _unit(self.frame.T_inv @ self.e_ij)

    @property
    def e_ji_pixels(self) -> np.ndarray:
        return _unit(self.frame.T_inv @ self.e_ji)

    @property
    def threshold_pixels(self) -> float | None:
        return None if self.threshold is None else self.threshold / self.frame.scale


def estimate_epipolar(x_i, x_j, *, refine: bool = False, threshold: float | None = None, seed: int = 0,
                      rng: np.random.Generator | None = None) -> EpipolarFit:  # fmt: skip
    """The epipolar geometry of N >= 8 pixel correspondences, as :meth:`vsynth.ViewSynthesis.fit`
    estimates it: the 8-point algorithm, or (``refine``) MSAC + the maximum-likelihood F and
    every correspondence corrected onto it.

    threshold : refined, inlier threshold in pixels; default: estimated from the data.
    seed, rng : refined, the random sampling (``rng`` default ``default_rng(seed)``; a given
        generator is advanced, as by any robust fit).
    """
    x_i, x_j = check_correspondences(x_i, x_j, min_n=8)
    refine, seed = check_flag(refine, "refine"), check_seed(seed)
    if threshold is not None:
        threshold = check_positive(threshold, "threshold", "pixels")
    if rng is not None and not isinstance(rng, np.random.Generator):
        raise InvalidInput(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
    frame = Frame.of(x_i, x_j)
    rng = np.random.default_rng(seed) if rng is None else rng
    return epipolar_fit(frame, frame.points(x_i), frame.points(x_j), refine, threshold, rng)


def epipolar_fit(frame: Frame, p_i, p_j, refine: bool, threshold: float | None, rng) -> EpipolarFit:
    """Worker of :func:`estimate_epipolar`: p_i, p_j (N, 2) in ``frame``; threshold in pixels."""
    if not refine:
        F = eight_point(p_i, p_j)
        return EpipolarFit(frame, F, *epipoles(F), np.ones(len(p_i), bool), p_i, p_j, False)
    px = frame.scale  # frame units per pixel
    robust = msac_fundamental(p_i, p_j, rng, threshold=None if threshold is None else threshold * px,
                              initial_threshold=INITIAL_THRESHOLD * px)  # fmt: skip
    F = ml_fundamental(robust.model, p_i[robust.inliers], p_j[robust.inliers])
    q_i, q_j = sampson_correction(F, p_i, p_j, CORRECTION_ITERATIONS)
    bad = ~(np.isfinite(q_i).all(axis=1) & np.isfinite(q_j).all(axis=1))
    if bad.any():
        raise DegenerateConfiguration(
            f"x_i[{int(np.argmax(bad))}]: the correspondence sits at both epipoles, it cannot be corrected"
        )
    return EpipolarFit(frame, F, *epipoles(F), robust.inliers, q_i, q_j, True, robust.threshold)


@dataclass(frozen=True, eq=False)
class PlaneFit:
    """One plane's homography ``x_j ≅ A x_i`` in the frame, compatible with F (or a plain DLT
    in the algebraic ``dlt`` mode). Refined: ``inliers`` (N,) bool among all correspondences
    and ``rms``, the RMS transfer error of the inliers (frame units); else None."""

    label: int
    homography: np.ndarray
    inliers: np.ndarray | None = None
    rms: float | None = None


class PlaneHomographies:
    """The plane homographies of one observation, each estimated on first use and kept.

    Algebraic: from all the plane's correspondences (``kind``: ``compatible`` with F or
    ``dlt``); refined: MSAC over F-compatible homographies of the corrected
    correspondences, seeded by ``(seed, label)``."""

    def __init__(self, epipolar: EpipolarFit, labels: np.ndarray | None, kind: str, seed: int):
        self.epipolar, self.labels, self.kind, self.seed = epipolar, labels, kind, int(seed)
        self._fits: dict[int, PlaneFit] = {}

    def __getitem__(self, label: int) -> PlaneFit:
        label = int(label)
        if label not in self._fits:
            self._fits[label] = self._estimate(label)
        return self._fits[label]

    def homography(self, label: int) -> np.ndarray:
        return self[label].homography

    def inlier_masks(self) -> dict[int, np.ndarray]:
        """label → (N,) bool inliers of every plane estimated so far (refined)."""
        return {k: fit.inliers for k, fit in self._fits.items() if fit.inliers is not None}

    def _estimate(self, label: int) -> PlaneFit:
        epi = self.epipolar
        on = self.labels == label
        x_i, x_j = epi.x_i[on], epi.x_j[on]
        if epi.refined:
            rng = np.random.default_rng([self.seed, label])
            initial = INITIAL_THRESHOLD * epi.frame.scale
            fit = msac_homography(epi.F, epi.e_ji, x_i, x_j, rng, dof=1, initial_threshold=initial)
            mask = np.zeros(len(on), bool)
            mask[np.flatnonzero(on)[fit.inliers]] = True
            error = apply_homography(fit.model, epi.x_i[mask]) - epi.x_j[mask]
            return PlaneFit(label, fit.model, mask, float(np.sqrt(np.mean(np.sum(error**2, axis=1)))))
        if self.kind == "compatible":
            return PlaneFit(label, compatible_homography(epi.F, epi.e_ji, x_i, x_j))
        return PlaneFit(label, normalized_dlt(x_i, x_j))


@dataclass(frozen=True, eq=False)
class Estimates:
    """One observation's shared estimates: the frame, its cues, F, the plane homographies."""

    frame: Frame
    cues: Cues
    epipolar: EpipolarFit
    planes: PlaneHomographies

    @property
    def refined(self) -> bool:
        return self.epipolar.refined


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)
