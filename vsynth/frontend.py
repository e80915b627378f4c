"""Two photographs in, a :class:`~vsynth.ViewSynthesis` and every cue it rests on out.

:func:`from_images` runs, on the two images alone (steps 1-3 in :mod:`vsynth.imagecues`,
4-5 here):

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
from .features import GUIDED, MAX_FEATURES, RATIO, check_matching
from .frontplanes import segment_planes
from .imagecues import Cues, Segmentation, StageClock, _find_cues, find_cues
from .planes import labels_of
from .workers import check_workers

#: Plane inlier threshold in multiples of F's inlier threshold (as ``vsynth real --planes auto``),
#: and at least MIN_PLANE_THRESHOLD pixels (real planes are planar to a pixel or so, and lens
#: distortion bends them by 0.2-0.8 px in the corridor).
PLANE_THRESHOLD, MIN_PLANE_THRESHOLD = 1.6, 1.5
#: Segmentations sampled until a candidate passes (random restarts).
SEGMENTATION_ATTEMPTS = 3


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
                max_features: int = MAX_FEATURES, guided: bool = GUIDED, workers: int | None = None):  # fmt: skip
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
        (the segments' parallax is bounded by the first matches). Default
        :data:`vsynth.features.GUIDED` (on): over the VGG pairs and 8 seeds it accepts more
        pairs within their tolerance than the unguided pass; on the noise-free room its error
        is larger (both measured in ``docs/guided-matching.md``).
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

    clock = StageClock(cues.timings, None)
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
                    evaluate(c, x_i, x_j, seed, max_error, SCREEN_REPLICATES, workers=workers, bound=False)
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
