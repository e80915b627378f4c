"""The cues of two photographs, steps 1-3 of :func:`vsynth.from_images`: SIFT matches, F,
line segments matched under F and their vanishing points (:func:`find_cues`), in
:class:`Cues` — which the later steps (:mod:`vsynth.frontend`: planes, the sources of A∞
and the choice) fill in with what they found and why each candidate was dropped.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ._checks import check_flag, check_seed
from .errors import DegenerateConfiguration
from .features import (
    GUIDED,
    GUIDED_BAND,
    MAX_FEATURES,
    RATIO,
    PointMatches,
    _features,
    _guided_matches,
    _match_features,
    check_matching,
    load_pair,
)
from .refine import refine_fundamental
from .robust import MAD_SIGMA, fundamental_matrix_msac

if TYPE_CHECKING:
    from .choice import Candidate

#: Fewest matches (inliers of F) to go on with.
MIN_MATCHES = 30
#: Most matches kept (a seeded random subset beyond): every fit of the bootstrap costs time
#: in proportion (0.5 s per refined fit of 3000 Merton matches), and 1500 well spread
#: matches fix F and a plane's 3 parameters far better than the cues fix A∞.
MAX_MATCHES = 1500
#: A homography explaining this fraction of F's inliers (at twice F's threshold, a transfer
#: distance in one image) means F is undetermined: a rotation about the camera centre or a
#: planar scene.
MAX_HOMOGRAPHY_FRACTION = 0.9
#: Fewest segments of a vanishing point when fewer than three directions have 8 or more.
WEAK_VANISHING = 5


@dataclass
class Segmentation:
    """One sampling of the planes (step 4): ``planes``, ``labels`` (N,) and the parallel-pair
    ``decisions`` of segmentation ``attempt`` (1, 2, …)."""

    attempt: int
    planes: list
    labels: np.ndarray
    decisions: list


@dataclass
class Cues:
    """Everything :func:`from_images` found, with the reasons for what it rejected.

    Pixels throughout. ``matches`` (:class:`~vsynth.features.PointMatches`, N) with
    ``inliers`` (N,) of the front end's F (``F``, noise ``sigma`` and inlier ``threshold``,
    px); ``segments_i`` / ``segments_j`` every detected segment (L, 2, 2);
    ``segment_matches`` (:class:`~vsynth.segments.SegmentMatches`); ``vanishing``
    (:class:`~vsynth.vanishing.VanishingPair`, indices into the matched segments); ``planes``
    (:class:`~vsynth.planes.Plane`, members index the matches) and ``labels`` (N,);
    ``decisions`` (:class:`~vsynth.parallel.PairDecision` per pair of planes) — those of
    segmentation number ``segmentation``: the one the kept candidate was built on (else the
    last), every one of the ``attempts`` in ``segmentations`` (:class:`Segmentation`);
    ``candidates`` (:class:`Candidate`, each with the ``attempt`` it was built on) and
    ``chosen`` (index or None); ``notes`` (the choices made, in order); ``timings`` (stage →
    seconds)."""

    image_size: tuple
    matches: PointMatches
    inliers: np.ndarray
    F: np.ndarray
    sigma: float
    threshold: float
    homography_fraction: float
    segments_i: np.ndarray
    segments_j: np.ndarray
    segment_matches: object
    vanishing: list
    planes: list = field(default_factory=list)
    labels: np.ndarray | None = None
    decisions: list = field(default_factory=list)
    candidates: list = field(default_factory=list)
    chosen: int | None = None
    attempts: int = 0
    segmentation: int = 0  # the segmentation planes, labels and decisions are of
    segmentations: list = field(default_factory=list)
    excluded_vanishing: dict = field(default_factory=dict)  # index → why it is not used
    notes: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)

    @property
    def choice(self) -> Candidate | None:
        return None if self.chosen is None else self.candidates[self.chosen]

    def vanishing_segments(self) -> tuple[list, list]:
        """The matched segments of each vanishing point, image i and image j."""
        sm = self.segment_matches
        return [sm.seg_i[v.segments] for v in self.vanishing], [sm.seg_j[v.segments] for v in self.vanishing]


class StageClock:
    """Adds the seconds since its last call to ``timings[stage]`` (and steps a progress ``bar``)."""

    def __init__(self, timings: dict, bar):
        self.timings, self.bar, self.t = timings, bar, time.perf_counter()

    def __call__(self, stage: str) -> None:
        now = time.perf_counter()
        self.timings[stage] = self.timings.get(stage, 0.0) + now - self.t
        self.t = now
        if self.bar is not None:
            self.bar.set_postfix_str(stage)
            self.bar.update(1)


def _epipolar(x_i, x_j, rng) -> tuple[np.ndarray, np.ndarray, float, float]:
    """F (refined), inliers, σ̂ and the inlier threshold (pixels) of matches (N, 2).

    MSAC's own threshold comes from the residuals of its first, generous pass, inflated
    where that pass's F is poor (5.3 px for σ̂ = 0.38 px on corridor 000-004); here σ̂ is
    re-measured on the refined F (:func:`_refit`)."""
    robust = fundamental_matrix_msac(x_i, x_j, rng)
    return _refit(robust.model, robust.inliers, x_i, x_j)


def _refit(F, inliers, x_i, x_j) -> tuple[np.ndarray, np.ndarray, float, float]:
    """F refined on ``inliers`` of matches (N, 2), twice: σ̂ = 1.4826 · median Sampson
    distance of the inliers to the refined F, the inliers re-selected at 3σ̂, F refined
    again → F, inliers, σ̂, threshold."""
    from .robust import sampson_distances

    p, q = np.column_stack([x_i, np.ones(len(x_i))]), np.column_stack([x_j, np.ones(len(x_j))])
    for _ in range(2):
        F = refine_fundamental(F, x_i[inliers], x_j[inliers])
        d = sampson_distances(F[None], p, q)[0]
        sigma = MAD_SIGMA * float(np.median(d[inliers]))
        threshold = max(3.0 * sigma, 0.3)  # 0.3 px: no sharper than the detector's quantisation
        inliers = d < threshold
    return F, inliers, sigma, threshold


def _subset(matches: PointMatches, rng) -> PointMatches:
    """At most MAX_MATCHES of the matches, a seeded random subset."""
    if len(matches) <= MAX_MATCHES:
        return matches
    keep = np.sort(rng.choice(len(matches), MAX_MATCHES, replace=False))
    return dataclasses.replace(matches, x_i=matches.x_i[keep], x_j=matches.x_j[keep], scale_i=matches.scale_i[keep],
                               scale_j=matches.scale_j[keep], ratio=matches.ratio[keep])  # fmt: skip


def _homography_fraction(x_i, x_j, threshold: float) -> float:
    """Fraction of the matches one homography explains within ``2 threshold`` px (RANSAC)."""
    import cv2

    H, mask = cv2.findHomography(x_i, x_j, cv2.RANSAC, ransacReprojThreshold=2.0 * threshold, maxIters=2000)
    return 0.0 if H is None else float(mask.ravel().astype(bool).mean())


def find_cues(image_i, image_j, *, seed: int = 0, ratio: float = RATIO, max_features: int = MAX_FEATURES,
              guided: bool = GUIDED, progress: bool = False) -> Cues:  # fmt: skip
    """Matches, F, segments, vanishing points of two images (no planes yet): steps 1-3 (the
    options as :func:`from_images`'s)."""
    seed, progress, guided = check_seed(seed), check_flag(progress, "progress"), check_flag(guided, "guided")
    ratio, max_features = check_matching(ratio, max_features)
    return _find_cues(image_i, image_j, seed, ratio, max_features, guided, progress)


def _find_cues(image_i, image_j, seed: int, ratio: float, max_features: int, guided: bool, progress: bool) -> Cues:
    """Worker of :func:`find_cues` (options checked; the images are checked as they load)."""
    from tqdm import tqdm

    from .directions import vanishing_point_pairs
    from .segments import MAX_SEGMENTS, MIN_MARGIN, MIN_SCORE, NEIGHBOURS, _detect_segments, _match_segments

    timings: dict = {}
    with tqdm(total=5, desc="cues", unit="step", disable=not progress, leave=False) as bar:  # closed on errors too
        clock = StageClock(timings, bar)
        img_i, img_j = load_pair(image_i, image_j)
        clock("load")
        features = _features(img_i.grey, "image_i", max_features), _features(img_j.grey, "image_j", max_features)
        matches = _match_features(*features, ratio)
        clock("SIFT matches")
        if len(matches) < MIN_MATCHES:
            raise DegenerateConfiguration(
                f"matches: only {len(matches)} SIFT matches pass the ratio test and mutual check; at least "
                f"{MIN_MATCHES} are needed (different scenes, or too little texture?)"
            )
        rng = np.random.default_rng(seed)
        matches = _subset(matches, rng)
        F, inliers, sigma, threshold = _epipolar(matches.x_i, matches.x_j, rng)
        near = matches.x_i[inliers], matches.x_j[inliers]  # the segments' parallax bounds, guided or not
        if guided and inliers.sum() >= MIN_MATCHES:  # matched again along F's epipolar lines, F refined on those
            again = _subset(_guided_matches(*features, F, threshold, ratio, GUIDED_BAND, len(matches)), rng)
            if len(again) > inliers.sum():
                matches = again
                F, inliers, sigma, threshold = _refit(F, np.ones(len(again), bool), again.x_i, again.x_j)
        if inliers.sum() < MIN_MATCHES:
            raise DegenerateConfiguration(
                f"matches: only {int(inliers.sum())} of {len(matches)} matches fit one epipolar geometry; at least "
                f"{MIN_MATCHES} are needed"
            )
        x_i, x_j = matches.x_i[inliers], matches.x_j[inliers]
        fraction = _homography_fraction(x_i, x_j, threshold)
        if fraction >= MAX_HOMOGRAPHY_FRACTION:
            raise DegenerateConfiguration(
                f"motion: one homography explains {100 * fraction:.0f} % of the {len(x_i)} matches (a rotation about "
                "the camera centre, or a single plane): F, and with it the synthesis, is undetermined"
            )
        clock("F")
        seg_i, seg_j = (_detect_segments(img.grey, None, MAX_SEGMENTS) for img in (img_i, img_j))
        sm = _match_segments(img_i.grey, img_j.grey, seg_i, seg_j, F, *near, MIN_SCORE, MIN_MARGIN, NEIGHBOURS)
        clock("segments")
        vanishing = vanishing_point_pairs(sm.seg_i, sm.seg_j, F, rng)
        if len(vanishing) < 3:  # fewer than three directions: accept weaker ones (checked by every fit later)
            vanishing = vanishing_point_pairs(
                sm.seg_i, sm.seg_j, F, np.random.default_rng([seed, 2]), min_segments=WEAK_VANISHING
            )
        clock("vanishing points")
    return Cues(img_i.size, matches, inliers, F, float(sigma), float(threshold), fraction, seg_i, seg_j, sm,
                vanishing, timings=timings)  # fmt: skip


__all__ = ["MAX_HOMOGRAPHY_FRACTION", "MAX_MATCHES", "MIN_MATCHES", "WEAK_VANISHING", "Cues", "Segmentation",
           "StageClock", "find_cues"]  # fmt: skip
