"""The sources of A∞: one table, method name → what it needs, its planes, its solver.

Each :class:`Source` says which cues it needs, which parallel pairs it uses (the reference
point must be off their planes; the refined fit uses all of them), how the paper solves it
(:mod:`vsynth.infinite`, in the normalising frame) and what the refined fit adds
(:mod:`vsynth.refine`). :data:`SOURCES` is ordered strongest first: the order in which
``method=None`` picks one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ._checks import describe
from .cues import Cues
from .errors import DegenerateConfiguration, InvalidInput, NotParallel
from .estimates import Estimates
from .infinite import (
    MAX_PENCIL_RESIDUAL,
    MIN_VANISHING_POINT_SINE,
    sines_to_vanishing_line,
    solve_pln,
    solve_plnvp,
    solve_ppm,
    solve_vp3,
)
from .refine import VanishingConstraint, ml_infinite_homography

#: Refined pln: a plane whose RMS transfer error with its parallel partners (one A∞, one
#: vanishing line) exceeds this multiple of its error alone is not parallel to them (a
#: parallel plane's error grows by ~1 % with 100 points; corridor: 1.0-1.3 parallel, 1.7 not).
#: Not applied to plnvp, where the vanishing points, not the planes, settle the rest of A∞.
MAX_PLANE_RMS_RATIO = 1.5


@dataclass(frozen=True)
class Source:
    """One source of A∞.

    name : the method name; needs : its cues, in words (for error messages);
    available : whether the cues support it; pairs : the parallel pairs it uses;
    solve : the paper's algebraic solution, ``(estimates, reference) → (A∞, vanishing points
    used or None)`` in the frame, det 1; vanishing : whether the refined fit uses the
    vanishing points; parallel_test : whether the refined fit tests each plane against its
    family (:class:`~vsynth.errors.NotParallel`); refinable : False where the algebraic
    solution is final (the cameras).
    """

    name: str
    needs: str
    available: Callable[[Cues], bool]
    pairs: Callable[[Cues], list[tuple[int, int]]]
    solve: Callable[[Estimates, int], tuple[np.ndarray, np.ndarray | None]]
    vanishing: bool = False
    parallel_test: bool = False
    refinable: bool = True

    def planes(self, cues: Cues) -> list[int]:
        """Labels of the planes the source uses, in the order of its pairs (the reference point
        must be off them)."""
        return list(dict.fromkeys(k for pair in self.pairs(cues) for k in pair))


def _pairs(cues: Cues, count: int | None) -> list[tuple[int, int]]:
    rows = cues.parallel if count is None else cues.parallel[:count]
    return [(int(a), int(b)) for a, b in rows]


def _reference_point(est: Estimates, ref: int):
    return est.epipolar.x_i[ref], est.epipolar.x_j[ref]


def _solve_ppm(est: Estimates, ref: int):
    return solve_ppm(est.cues.P_i, est.cues.P_j), None


def _solve_vp3(est: Estimates, ref: int):
    epi = est.epipolar
    return solve_vp3(est.cues.vp_i, est.cues.vp_j, epi.e_ij, epi.e_ji), None


def _solve_plnvp(est: Estimates, ref: int):
    c, e = est.cues, est.epipolar.e_ji
    x0_i, x0_j = _reference_point(est, ref)
    (a, b), = _pairs(c, 1)  # fmt: skip
    A_pi, A_omega = est.planes.homography(a), est.planes.homography(b)
    sines = sines_to_vanishing_line(A_pi, A_omega, e, x0_i, x0_j, c.vp_i)
    used = np.flatnonzero(sines >= MIN_VANISHING_POINT_SINE)
    if used.size == 0:
        raise DegenerateConfiguration(
            f"vp_i: every vanishing point lies on the planes {(a, b)} of the parallel pair "
            f"(sines {np.array2string(sines, precision=2)}); Sec. 5.2.1 needs one off them"
        )
    return solve_plnvp(A_pi, A_omega, e, x0_i, x0_j, c.vp_i[used], c.vp_j[used]), used


def _solve_pln(est: Estimates, ref: int):
    x0_i, x0_j = _reference_point(est, ref)
    pairs = [tuple(est.planes.homography(k) for k in pair) for pair in _pairs(est.cues, 2)]
    max_residual = np.inf if est.refined else MAX_PENCIL_RESIDUAL  # refined: the fit of every plane decides
    return solve_pln(pairs, est.epipolar.e_ji, x0_i, x0_j, max_residual, name="parallel"), None


SOURCES: dict[str, Source] = {
    s.name: s
    for s in (
        Source("ppm", "'P_i' and 'P_j'", lambda c: c.P_i is not None, lambda c: [], _solve_ppm, refinable=False),
        Source("pln", "'plane' labels and two pairs in 'parallel'", lambda c: c.n_pairs >= 2,
               lambda c: _pairs(c, None), _solve_pln, parallel_test=True),
        Source("plnvp", "'plane' labels, one pair in 'parallel' and 'vp_i'/'vp_j'",
               lambda c: c.n_pairs >= 1 and c.n_vanishing >= 1, lambda c: _pairs(c, 1), _solve_plnvp, vanishing=True),
        Source("vp3", "three vanishing-point pairs 'vp_i'/'vp_j'", lambda c: c.n_vanishing >= 3, lambda c: [],
               _solve_vp3, vanishing=True),
    )
}  # fmt: skip
#: Sources of A∞, strongest first: the order in which ``method=None`` picks one.
METHODS = tuple(SOURCES)


def source_for(method: str | None, cues: Cues) -> Source:
    """The source named ``method``, or the strongest the cues support (``None``)."""
    if method is None:
        available = [s for s in SOURCES.values() if s.available(cues)]
        if not available:
            raise InvalidInput(
                "method: no source of A∞ is given (need P_i/P_j, two parallel pairs, one pair and a "
                "vanishing point, or three vanishing points)"
            )
        return available[0]
    if not isinstance(method, str) or method not in SOURCES:
        raise InvalidInput(f"method: expected one of {METHODS} or None, got {describe(method)}")
    source = SOURCES[method]
    if not source.available(cues):
        raise InvalidInput(f"method: {method!r} needs cues that were not given ({source.needs})")
    return source


def refined_infinite_homography(source: Source, est: Estimates, A0: np.ndarray) -> np.ndarray:
    """A∞ from all of the source's constraints jointly, starting from A0 (frame)."""
    if not source.refinable:
        return A0
    c, epi = est.cues, est.epipolar
    pairs = source.pairs(c)
    fits = {k: est.planes[k] for k in source.planes(c)}
    planes = {k: (epi.x_i[f.inliers], epi.x_j[f.inliers]) for k, f in fits.items()}
    vanishing = []
    if source.vanishing:
        for v in range(c.n_vanishing):
            if c.segments_i is not None:
                vanishing.append(VanishingConstraint(segments_i=c.segments_i[v], segments_j=c.segments_j[v]))
            else:
                vanishing.append(VanishingConstraint(vp_i=c.vp_i[v], vp_j=c.vp_j[v]))
    refined = ml_infinite_homography(epi.F, epi.e_ji, A0, planes, pairs, vanishing)
    if source.parallel_test:
        _require_parallel(refined.plane_rms, fits, pairs, 1.0 / est.frame.scale)
    return refined.A_inf


def _require_parallel(joint_rms: dict, fits: dict, pairs, px: float) -> None:
    """NotParallel for the first plane that fits its family far worse than alone."""
    for k, joint in joint_rms.items():
        alone = fits[k].rms
        if joint > MAX_PLANE_RMS_RATIO * alone + 1e-9:
            partners = sorted({int(x) for p in pairs if k in p for x in p} - {k})
            raise NotParallel(
                f"parallel: plane {k} does not fit as parallel to plane(s) {partners}: RMS transfer error "
                f"{joint * px:.2f} px under their common A∞ against {alone * px:.2f} px alone "
                f"(more than {MAX_PLANE_RMS_RATIO}×)",
                k,
            )
