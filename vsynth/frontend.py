"""Two photographs in, a :class:`~vsynth.ViewSynthesis` and every cue it rests on out.

:func:`from_images` runs, on the two images alone:

1. SIFT matches with the ratio test and a mutual check (:mod:`vsynth.features`);
2. F by MSAC and its maximum-likelihood refinement (:mod:`vsynth.robust`,
   :mod:`vsynth.refine`) — with ``guided``, the keypoints matched again along its epipolar
   lines and F refined on those —, refused where one homography explains the matches as
   well (a rotation about the centre, or a single plane: F undetermined);
3. line segments (LSD) matched under F (:mod:`vsynth.segments`) and their vanishing-point
   pairs (:mod:`vsynth.directions`);
4. planes (homographies compatible with F whose hypotheses follow the scene's orientations,
   :func:`vsynth.planes.planes_from_images`) and the parallel-pair test on the vanishing
   points the segments give (:func:`vsynth.frontplanes.parallel_decisions`);
5. every source of A∞ the cues support — ``pln`` (two parallel pairs whose pencils meet, and
   the pairs consistent with them), ``plnvp`` (one candidate for each of the two strongest
   parallel pairs, with the vanishing points), ``vp3`` (three vanishing points) — each
   fitted in the refined mode and screened by :func:`vsynth.confidence.assess`
   (:mod:`vsynth.choice`); vanishing points every candidate fails on are left out and the
   candidates refitted (the segmentation is sampled afresh, up to 3 times, until one
   passes); every candidate that passes is assessed in full (again on twice the
   replicates when its predicted error lies near the limit), passing candidates that
   disagree are refused, and the one with the smallest predicted error among those left
   is kept;

and records, in :class:`Cues`, what it found and why each candidate was dropped (the planes
shown are those of the segmentation the kept candidate was built on).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from ._checks import check_flag, check_integer, check_positive, check_seed, describe
from .choice import (
    BORDERLINE_FACTOR,
    METHODS,
    SCREEN_REPLICATES,
    Candidate,
    borderline,
    candidates,
    cross_check,
    evaluate,
    rank,
    spurious_vanishing,
)
from .confidence import MAX_ERROR_PX, REPLICATES, UnreliableFit
from .errors import DegenerateConfiguration, InvalidInput, VSynthError
from .features import (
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
from .frontplanes import segment_planes
from .planes import labels_of
from .refine import refine_fundamental
from .robust import fundamental_matrix_msac
from .workers import check_workers

#: Fewest matches (inliers of F) to go on with.
MIN_MATCHES = 30
#: Most matches kept (a seeded random subset beyond): every fit of the bootstrap costs time
#: in proportion (0.5 s per refined fit of 3000 Merton matches), and 1500 well spread
#: matches fix F and a plane's 3 parameters far better than the cues fix A∞.
MAX_MATCHES = 1500
#: Plane inlier threshold in multiples of F's inlier threshold (as ``vsynth real --planes auto``),
#: and at least MIN_PLANE_THRESHOLD pixels (real planes are planar to a pixel or so, and lens
#: distortion bends them by 0.2-0.8 px in the corridor).
PLANE_THRESHOLD, MIN_PLANE_THRESHOLD = 1.6, 1.5
#: A homography explaining this fraction of F's inliers (at twice F's threshold, a transfer
#: distance in one image) means F is undetermined: a rotation about the camera centre or a
#: planar scene.
MAX_HOMOGRAPHY_FRACTION = 0.9
#: Fewest segments of a vanishing point when fewer than three directions have 8 or more.
WEAK_VANISHING = 5
#: Segmentations sampled until a candidate passes (random restarts).
SEGMENTATION_ATTEMPTS = 3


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


class _Clock:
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
        sigma = 1.4826 * float(np.median(d[inliers]))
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
              guided: bool = False, progress: bool = False) -> Cues:  # fmt: skip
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
        clock = _Clock(timings, bar)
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


def _segment_planes(cues: Cues, rng, attempt: int) -> None:
    """Step 4: planes and the parallel-pair decisions (on the inliers of F), into ``cues``
    (appended to ``cues.segmentations`` and shown as the current one)."""
    inl = np.flatnonzero(cues.inliers)
    x_i, x_j = cues.matches.x_i[inl], cues.matches.x_j[inl]
    sm = cues.segment_matches
    threshold = max(PLANE_THRESHOLD * cues.threshold, MIN_PLANE_THRESHOLD)
    found, decisions = segment_planes(x_i, x_j, cues.F, sm.seg_i, sm.seg_j, cues.vanishing, rng,
                                      threshold=threshold)  # fmt: skip
    for p in found:
        p.members = inl[p.members]  # index the matches, not the inliers
    cues.segmentations.append(Segmentation(attempt, found, labels_of(found, len(cues.matches)), decisions))
    _show_segmentation(cues, attempt)


def _show_segmentation(cues: Cues, attempt: int) -> None:
    """Make segmentation ``attempt`` the one ``cues.planes``, ``labels`` and ``decisions`` hold."""
    s = cues.segmentations[attempt - 1]
    cues.segmentation, cues.planes, cues.labels, cues.decisions = s.attempt, s.planes, s.labels, s.decisions


def _candidates(cues: Cues, methods, attempt: int) -> list[Candidate]:
    found = candidates(cues, methods)
    for c in found:
        c.attempt = attempt
    return found


def from_images(image_i, image_j, *, seed: int = 0, max_error: float = MAX_ERROR_PX, replicates: int = REPLICATES,
                methods=METHODS, refuse: bool = True, progress: bool = False, ratio: float = RATIO,
                max_features: int = MAX_FEATURES, guided: bool = False, workers: int | None = None):  # fmt: skip
    """View synthesis from two photographs alone → ``(ViewSynthesis, Cues)``.

    Parameters
    ----------
    image_i, image_j : paths (any format OpenCV or imageio reads) or arrays (H, W) grey,
        (H, W, 3) RGB or (H, W, 4) RGBA, or :class:`~vsynth.features.Image`; one size.
    seed : of every random sampling (results are reproducible).
    max_error : largest predicted model RMSE of x(0.5) in pixels (default
        :data:`~vsynth.confidence.MAX_ERROR_PX`, see there why).
    replicates : bootstrap size of the kept fit's assessment.
    methods : the A∞ sources to try, a list or tuple, a subset of ``("pln", "plnvp", "vp3")``.
    refuse : raise :class:`~vsynth.confidence.UnreliableFit` when no candidate passes
        (default); with False, return the best refused one — one refused for its predicted
        error before one unstable or failing a test (``cues.choice.assessment``
        says why it failed).
    progress : show progress bars (stderr).
    ratio, max_features : of the SIFT matching (:func:`vsynth.features.match_points`).
    guided : match the keypoints again along the epipolar lines of the first F
        (:func:`vsynth.features.guided_matches`) and fit everything but the segments to those
        (the segments' parallax is bounded by the first matches). Off by default: on the VGG
        pairs over 8 seeds it accepts more pairs within their tolerance but, unlike the
        default, accepts a fit far outside it (model house 002-004 at one seed), and the
        noise-free room's error triples (measured in ``docs/guided-matching.md``).
    workers : processes the bootstrap replicates are fitted in (default: every available
        core); the result is the same for any number.

    Raises
    ------
    InvalidInput : a bad option (checked before any work, the message names it), unreadable
        or missing image, two sizes.
    DegenerateConfiguration : too few matches, F undetermined (rotation, one plane), no
        source of A∞ applies (e.g. fewer than two planes and three vanishing points). Raised
        after step 3, it carries the :class:`Cues` found so far as ``exc.cues``.
    UnreliableFit : (a DegenerateConfiguration) every candidate is refused by its tests or
        its predicted error; the message gives the reason of the best.
    """

    seed, max_error, replicates, methods, refuse, progress, ratio, max_features, guided = _check_options(
        seed, max_error, replicates, methods, refuse, progress, ratio, max_features, guided
    )
    workers = check_workers(workers)
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1, user_api="blas"):  # small matrices: BLAS threads only cost (as the CLI)
        cues = _find_cues(image_i, image_j, seed, ratio, max_features, guided, progress)
        try:
            return _fit_cues(cues, seed, max_error, replicates, methods, refuse, progress, workers)
        except VSynthError as exc:
            exc.cues = cues  # what was found, for a report of why not
            raise


def _check_options(seed, max_error, replicates, methods, refuse, progress, ratio, max_features, guided) -> tuple:
    """The options of :func:`from_images`, checked before any work; InvalidInput names the first bad one."""
    if isinstance(methods, str) or not isinstance(methods, (list, tuple)):
        raise InvalidInput(f"methods: expected a non-empty list or tuple of {METHODS}, got {describe(methods)}")
    methods = tuple(methods)
    if not methods or any(not isinstance(m, str) or m not in METHODS for m in methods):
        raise InvalidInput(f"methods: expected a non-empty subset of {METHODS}, got {methods!r}")
    return (check_seed(seed), check_positive(max_error, "max_error", "pixels"),
            check_integer(replicates, "replicates", low=4), methods, check_flag(refuse, "refuse"),
            check_flag(progress, "progress"), *check_matching(ratio, max_features), check_flag(guided, "guided"))  # fmt: skip


def _fit_cues(cues: Cues, seed, max_error, replicates, methods, refuse, progress, workers: int):
    """Steps 4-5 of :func:`from_images` on the cues of steps 1-3."""
    from tqdm import tqdm

    clock = _Clock(cues.timings, None)
    x_i, x_j = cues.matches.x_i, cues.matches.x_j
    rng = np.random.default_rng([seed, 1])
    all_candidates = []
    for attempt in range(1, SEGMENTATION_ATTEMPTS + 1):
        cues.attempts = attempt
        cues.notes.append(f"segmentation {attempt}:")
        _segment_planes(cues, rng, attempt)
        clock("planes")
        found = _candidates(cues, methods, attempt)
        if len(cues.planes) < 2 and len(cues.vanishing) < 3:
            cues.notes.append(f"{len(cues.planes)} plane(s) and {len(cues.vanishing)} vanishing point(s)")
        for _ in range(2):  # a second round without the vanishing points that every fit disagrees with
            with tqdm(found, desc=f"fits (segmentation {attempt})", unit="fit", disable=not progress,
                      leave=False) as bar:  # fmt: skip
                for c in bar:
                    evaluate(c, x_i, x_j, seed, max_error, SCREEN_REPLICATES, workers=workers)
                    c.description += f" [segmentation {attempt}]"
            spurious = spurious_vanishing(found)
            if not spurious:
                break
            for name in spurious:
                k = int(name.rsplit(" ", 1)[1])
                cues.excluded_vanishing[k] = f"every source of A∞ fails its test ({name})"
                cues.notes.append(f"{name} left out: every candidate fails its test (a wrong cue, not a wrong fit)")
            all_candidates += found  # kept for the report, superseded
            found = _candidates(cues, methods, attempt)
        clock("fits (screening)")
        all_candidates += found
        if any(c.passed for c in found):
            break
    cues.candidates = all_candidates
    if not all_candidates:
        why = list(dict.fromkeys(n for n in cues.notes if n.split(":")[0] in METHODS))  # distinct, in order
        raise DegenerateConfiguration(
            f"planes: no source of A∞ applies ({len(cues.planes)} plane(s), {sum(d.accepted for d in cues.decisions)} "
            f"parallel pair(s), {len(cues.vanishing)} vanishing point(s) after {cues.attempts} segmentations): "
            + "; ".join(why)
        )

    # every candidate that passes the screen gets the full bootstrap; the cross-check and the
    # choice then rest on the full assessments (the screen's 8 replicates misranked corridor
    # 000-006 and merton1 001-002 at some seeds: docs/photos-only.md, "Other seeds")
    def bootstrap(c, n: int) -> None:  # the further replicates up to n (the first are the screen's draws)
        done = c.assessment.replicates
        with tqdm(total=n - done, desc=f"bootstrap ({c.method})", unit="fit", disable=not progress,
                  leave=False) as bar:  # fmt: skip
            evaluate(c, x_i, x_j, seed, max_error, n, progress=lambda _: bar.update(1), extend=True, workers=workers)

    for c in [c for c in all_candidates if c.passed]:
        bootstrap(c, replicates)
        c.description += f" [{replicates} replicates]"
        if borderline(c.assessment, max_error):  # the verdict hangs on the predicted error alone, near its limit
            bootstrap(c, BORDERLINE_FACTOR * replicates)
            c.description += f" [borderline: {BORDERLINE_FACTOR * replicates} replicates]"
        if not c.passed:
            cues.notes.append(f"refused in full: {c.description}: {c.reason}")
    cross_check(all_candidates, cues.matches.x_i, cues.matches.x_j, cues.notes)

    ranked = sorted((k for k, c in enumerate(all_candidates) if c.assessment is not None),
                    key=lambda k: rank(all_candidates[k]))  # fmt: skip
    if not ranked:
        raise DegenerateConfiguration(
            "fit: every candidate failed: " + "; ".join(c.reason for c in all_candidates)[:400]
        )
    cues.chosen = ranked[0]
    clock("full bootstraps (those that pass the screen)")
    c = cues.choice
    _show_segmentation(cues, c.attempt)  # the planes the kept candidate was built on (an earlier attempt's, maybe)
    cues.notes.append(f"kept: {c.description}: {c.assessment.summary() if c.assessment else c.reason}")
    if refuse and not c.passed:
        raise UnreliableFit(f"no candidate passes; the best, {c.method}: {c.reason}", c.assessment)
    return c.fit, cues


__all__ = ["METHODS", "Candidate", "Cues", "Segmentation", "find_cues", "from_images"]
