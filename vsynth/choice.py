"""The sources of A∞ the cues support, and the choice among them (steps 5 of
:func:`vsynth.from_images`).

* :func:`candidates` — every source the cues of a :class:`~vsynth.imagecues.Cues` support:
  ``pln`` (two parallel pairs whose pencils meet, and the pairs consistent with them),
  ``plnvp`` (each of the two strongest pairs, with the vanishing points), ``vp3`` (the three
  best-supported vanishing points), as :class:`Candidate` fit arguments;
* :func:`evaluate` — a candidate fitted in the refined mode (a plane that does not fit its
  family dropped with the pairs beyond the first two that hold it) and assessed by
  :func:`vsynth.confidence.assess`;
* :func:`spurious_vanishing` — the vanishing points every candidate fails on: a wrong cue,
  left out;
* :func:`cross_check` — two passing candidates that disagree beyond their predicted errors
  are both refused (at least one is biased); of three or more, how far each lies from the
  others;
* :func:`borderline` — a verdict near the limit, made again on more replicates; :func:`rank`
  — the order in which the assessed candidates are kept.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .confidence import Assessment, assess
from .errors import VSynthError
from .frontplanes import choose_pairs

if TYPE_CHECKING:
    from .imagecues import Cues

METHODS = ("pln", "plnvp", "vp3")

#: Replicates of the screening bootstrap of each candidate (each that passes is then extended to ``replicates``:
#: replicate b is the same draw in both).
SCREEN_REPLICATES = 8
#: A full assessment whose predicted model error lies between ``max_error / BORDERLINE_BELOW``
#: and ``max_error × BORDERLINE_ABOVE`` is extended to BORDERLINE_FACTOR times the replicates.
#: The replicates' distances from the fit are heavy-tailed (corridor 000-006, plnvp on planes
#: 1 and 2, 192 replicates: the farthest 5 % carry 45 % of the squared spread), so 24 of them
#: often miss the tail and under-predict: over 12 resampling seeds that fit's predicted model
#: RMSE ranged 0.29-0.77 px, against 0.69 px from 192 (docs/photos-only.md, "How many
#: replicates"); hence the wide band below the limit. Its simulation of this rule and the
#: former (within 1.25× either side, on 48) on those 192 distances: a fit whose converged error
#: is 0.7 px at a 0.5 px limit was accepted 17 % of the time before, 3 % now.
BORDERLINE_BELOW, BORDERLINE_ABOVE, BORDERLINE_FACTOR = 2.0, 1.25, 4


@dataclass
class Candidate:
    """One way of fitting A∞ from the cues: what it used, and what became of it."""

    method: str
    description: str
    arguments: dict  # keywords of ViewSynthesis.fit beyond x_i, x_j
    check_vanishing: list = field(default_factory=list, repr=False)  # (label, seg_i, seg_j) tested, not fitted
    vanishing_labels: list | None = None  # labels of the fitted vanishing points (their index in cues.vanishing)
    fit: object = None
    assessment: Assessment | None = None
    reason: str = ""  # why it was refused or failed; "" when it passed
    attempt: int = 0  # the segmentation of the front end it was built on (1, 2, …)
    # with three or more passing: the median, over the others, of x(0.5)'s RMS distance from
    # theirs over the two predicted model errors (:func:`cross_check`); 0 otherwise
    disagreement: float = 0.0

    @property
    def passed(self) -> bool:
        return self.fit is not None and self.assessment is not None and self.assessment.accepted


def candidates(cues: Cues, methods=METHODS) -> list[Candidate]:
    """Every A∞ source the cues support, as fit arguments (reasons for the others in
    ``cues.notes``). Vanishing points in ``cues.excluded_vanishing`` are left out."""
    seg_i, seg_j = cues.vanishing_segments()
    keep = [k for k in range(len(seg_i)) if k not in cues.excluded_vanishing]
    vp_i, vp_j = [seg_i[k] for k in keep], [seg_j[k] for k in keep]
    vp_all = [(k, seg_i[k], seg_j[k]) for k in keep]  # labelled by their index in cues.vanishing
    base = dict(plane=cues.labels, refine=True)
    out = []
    accepted = sorted((d for d in cues.decisions if d.accepted), key=lambda d: -d.strength)
    if "pln" in methods:
        m = cues.matches
        pairs, notes = choose_pairs(cues.planes, cues.decisions, m.x_i, m.x_j, cues.labels, cues.F)
        cues.notes += notes
        if pairs:
            out.append(Candidate("pln", f"pln, parallel pairs {pairs}", dict(base, parallel=np.array(pairs)),
                                 check_vanishing=vp_all))  # fmt: skip
    if "plnvp" in methods:
        if not accepted:
            cues.notes.append("plnvp: no accepted parallel pair")
        elif not vp_all:
            cues.notes.append("plnvp: no vanishing point")
        for d in accepted[:2] if vp_all else []:
            args = dict(base, parallel=np.array([[d.a, d.b]]), vp_segments_i=vp_i, vp_segments_j=vp_j)
            out.append(Candidate("plnvp", f"plnvp, parallel pair ({d.a}, {d.b}) and vanishing points {keep}", args,
                                 vanishing_labels=keep))  # fmt: skip
    if "vp3" in methods:
        if len(vp_all) < 3:
            cues.notes.append(f"vp3: {len(vp_all)} vanishing point(s), three are needed")
        else:
            args = dict(base, vp_segments_i=vp_i[:3], vp_segments_j=vp_j[:3])
            out.append(Candidate("vp3", f"vp3, vanishing points {keep[:3]}", args, check_vanishing=vp_all[3:],
                                 vanishing_labels=keep[:3]))  # fmt: skip
    return out


def spurious_vanishing(found: list) -> list[str]:
    """Names of the vanishing-point tests every candidate that ran them failed: the cue, not
    all the fits, is then wrong (a cluster mixing two directions, say)."""
    names: dict = {}
    for c in found:
        for t in c.assessment.tests if c.assessment else []:
            if t.name.startswith("vanishing point"):
                names.setdefault(t.name, []).append(t.passed)
    return [n for n, passed in names.items() if len(passed) >= 2 and not any(passed)]


#: Two sources of A∞ that pass disagree when their x(0.5) differ (RMS over the points both
#: trust) by more than this many times their combined predicted model error, plus
#: AGREEMENT_SLACK_PX: then at least one is biased, and neither is trusted.
AGREEMENT_FACTOR, AGREEMENT_SLACK_PX = 3.0, 0.1


def cross_check(found: list, x_i, x_j, notes: list) -> None:
    """Refuse the passing candidates that disagree with another passing candidate (a
    necessary condition too: the cues describe one scene), and set each one's
    :attr:`Candidate.disagreement` (where three or more pass; :func:`rank` reads it)."""
    from .confidence import structure_inliers

    ok = [c for c in found if c.passed]
    x_t = {id(c): c.fit.transfer([0.5], x_i, x_j, dtype=np.float64)[0] for c in ok}
    worst: dict = {}
    ratios: dict = {id(c): [] for c in ok}
    for a, b in itertools.combinations(ok, 2):
        valid = structure_inliers(a.fit) & structure_inliers(b.fit)
        d = float(np.sqrt(np.mean(np.sum((x_t[id(a)] - x_t[id(b)])[valid] ** 2, axis=1))))
        spread = float(np.hypot(a.assessment.model_rmse, b.assessment.model_rmse))
        for c in (a, b):
            ratios[id(c)].append(d / spread if spread > 0 else np.inf)
        allowed = AGREEMENT_FACTOR * spread + AGREEMENT_SLACK_PX
        if d > allowed:
            for c, other in ((a, b), (b, a)):
                if d > worst.get(id(c), (0.0,))[0]:
                    worst[id(c)] = (d, allowed, other)
    for c in ok:
        c.disagreement = float(np.median(ratios[id(c)])) if len(ok) >= 3 else 0.0
        if id(c) in worst:
            d, allowed, other = worst[id(c)]
            c.reason = (f"disagrees with {other.method} ({other.description.split(' [')[0]}): x(0.5) {d:.2f} px RMS "
                        f"apart, more than {allowed:.2f} px from their predicted errors")  # fmt: skip
            c.assessment.accepted = False
            c.assessment.reason = c.reason
            notes.append(f"{c.description}: {c.reason}")


def evaluate(c: Candidate, x_i, x_j, seed, max_error, replicates, progress=None, extend: bool = False,
             workers: int | None = None, bound: bool = True) -> None:  # fmt: skip
    """Fit the candidate and assess it on ``replicates`` (in ``workers`` processes, default
    every core); ``extend``: keep its fit and the replicates of its assessment (the same
    draws), and draw only the further ones; ``bound``: as :func:`~vsynth.confidence.assess`'s
    (False for the screen)."""
    from .pipeline import ViewSynthesis, fit_dropping_misfits

    if not extend:
        args = dict(c.arguments, seed=seed)
        try:
            if args.get("parallel") is None:
                c.fit = ViewSynthesis.fit(x_i, x_j, method=c.method, **args)
            else:  # refined pln: a plane that does not fit its family takes the extra pairs that hold it
                c.fit, pairs, dropped = fit_dropping_misfits(x_i, x_j, method=c.method, **args)
                args["parallel"] = np.array(pairs)
                c.description += "".join(f"; pairs {extra} dropped ({exc})" for extra, exc in dropped)
        except VSynthError as exc:
            c.reason = f"fit failed: {exc}"
            return
        c.arguments = args
    c.assessment = assess(c.fit, x_i, x_j, max_error=max_error, replicates=replicates, resample_seed=seed,
                          check_vanishing=c.check_vanishing, vanishing_labels=c.vanishing_labels, progress=progress,
                          extend=c.assessment if extend else None, workers=workers, bound=bound,
                          **c.arguments)  # fmt: skip
    c.reason = "" if c.assessment.accepted else c.assessment.reason


def borderline(a, max_error: float) -> bool:
    """Whether an assessment's verdict rests on its predicted model error alone (its
    replicates and tests pass) and that error lies in the band of :data:`BORDERLINE_BELOW` and
    :data:`BORDERLINE_ABOVE` around the limit."""
    if a is None or a.unstable() or a.failed_tests():
        return False
    return max_error / BORDERLINE_BELOW < a.model_rmse < max_error * BORDERLINE_ABOVE


def rank(c) -> tuple:
    """Sort key of the assessed candidates: passing first — where three or more pass, the one
    that agrees best with the others first (its :attr:`Candidate.disagreement`: a source biased
    by a wrong cue lies apart from two that agree, merton1 001-002 at seed 0: a plnvp fit 2.1 and
    2.7 of their predicted spreads from the two others, 0.7 apart; measured 0.60 px against 0.14
    and 0.15), then by predicted model error; of the refused, those refused for their predicted
    error alone (or by the cross-check) before those unstable or failing a test, whose
    predicted error means less."""
    a = c.assessment
    return not c.passed, a.unstable() or bool(a.failed_tests()), c.disagreement, a.model_rmse


__all__ = ["BORDERLINE_ABOVE", "BORDERLINE_BELOW", "BORDERLINE_FACTOR", "METHODS", "SCREEN_REPLICATES", "Candidate",
           "borderline", "candidates", "cross_check", "evaluate", "rank", "spurious_vanishing"]  # fmt: skip
