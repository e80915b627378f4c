"""Planes of the image front end: the segmentation, a parallel-pair test for forward motion,
and the choice of the two pairs for ``pln``.

The segmentation is :func:`vsynth.planes.planes_from_images` (hypotheses along the scene's
orientations, given by pairs of vanishing points). The parallel-pair test here differs from
:func:`vsynth.parallel.parallel_pairs` in which vanishing points it asks to be fixed by the
homology ``A(b)⁻¹ A(a)`` (on its axis, the planes' vanishing line):

* planes found with one orientation are tested on *its two* vanishing points — not on every
  vanishing point with two segments "on" the planes: under forward motion a segment that
  runs towards the epipole moves along itself, so :func:`~vsynth.parallel.segments_on_plane`
  puts it on any plane, and the corridor's own direction then fails the far end's pairs;
* a vanishing point at the epipole (within :data:`MIN_EPIPOLE_SINE`) is fixed by every
  homology compatible with F and says nothing; a pair of one orientation whose other
  vanishing point is informative is tested on that one alone (the corridor's floor and
  ceiling: the corridor's direction is at the epipole, the horizontal one decides — it is
  on the axis for floor ∥ ceiling and off it for floor and wall, whose axis, their corner,
  runs to the corridor's vanishing point);
* planes of no known orientation are tested on the vanishing points of their segments, as
  there, two informative ones being needed;
* a vanishing point is on the axis when the homology moves it by a sine within
  :data:`~vsynth.parallel.MAX_AXIS_SINE` *and* within :data:`MAX_AXIS_RATIO` times the
  homology's strength |μ − 1| (a weak homology moves every point little).
"""

from __future__ import annotations

import itertools

import numpy as np

from .conventions import normalizing_similarity
from .fundamental import epipoles_from_fundamental
from .homography import MIN_HOMOLOGY_STRENGTH, homology_strength
from .infinite import MAX_PENCIL_RESIDUAL
from .parallel import (
    MAX_AXIS_SINE,
    MAX_VANISHING_LINE_SINE,
    PairDecision,
    fixed_point_sine,
    pairs_for_pln,
    segments_on_plane,
)
from .planes import planes_from_images

#: A vanishing point within this sine (normalised frame) of the epipole is fixed by every
#: compatible homography: it tests nothing (the threshold of the segmentation's own rows).
MIN_EPIPOLE_SINE = 0.05
#: Largest ratio of the sine by which a pair's homology moves a vanishing point
#: (:func:`~vsynth.parallel.fixed_point_sine`) to the homology's strength |μ − 1|. A homology
#: ``H = I + (μ − 1) v aᵀ / aᵀv`` moves a point p (unit rays) by the sine
#: |μ − 1| · (aᵀp / aᵀv) · sin∠(p, v): the sine over the strength is how far p lies off the
#: axis, in units of the vertex's distance from it, whatever the strength. Under a weak
#: homology every point moves little, so MAX_AXIS_SINE alone accepts a vanishing point that
#: lies far off the axis (model house 002-004, guided, seed 3: two planes with |μ − 1| = 0.016,
#: nearly one plane — their normals 3.6° apart by the set's cameras — and a sine of 0.014,
#: ratio 0.88, accepted as parallel; the plnvp fit on them erred 2.50 px, tolerance 1.51).
#: 0.5 is a choice made before the reports were run with it, not a value fitted to them. It
#: does not separate orientations by itself (the cube's perpendicular faces 0 and 2, their
#: homology weakened to |μ − 1| = 0.016-0.2, give 0.23-0.27 for their off-axis vanishing
#: point): it refuses pairs too weak for the test.
MAX_AXIS_RATIO = 0.5


def _sine(p, q) -> float:
    return float(np.linalg.norm(np.cross(p, q)) / (np.linalg.norm(p) * np.linalg.norm(q)))


def segment_planes(x_i, x_j, F, seg_i, seg_j, vanishing, rng, *, threshold: float):
    """Planes of the correspondences (N, 2) and the decision for every pair of them.

    seg_i, seg_j : (M, 2, 2) matched segments; vanishing : their vanishing pairs.
    threshold : plane inlier threshold, pixels. Returns (planes, decisions)."""
    planes = planes_from_images(x_i, x_j, F, rng, vanishing=vanishing, threshold=threshold)
    return planes, parallel_decisions(planes, x_i, F, seg_i, seg_j, vanishing)


def parallel_decisions(planes, x_i, F, seg_i, seg_j, vanishing, *, max_axis_sine: float = MAX_AXIS_SINE,
                       max_axis_ratio: float = MAX_AXIS_RATIO,
                       min_strength: float = MIN_HOMOLOGY_STRENGTH) -> list[PairDecision]:  # fmt: skip
    """Whether every two planes are a usable parallel pair, and why (module docstring)."""
    e_ij, e_ji = epipoles_from_fundamental(F)
    frame = normalizing_similarity(x_i)
    informative = [_sine(frame @ v.vp_i, frame @ e_ij) >= MIN_EPIPOLE_SINE for v in vanishing]
    on_plane = {p.label: segments_on_plane(p, seg_i, seg_j, epipole_j=e_ji) for p in planes}
    out = []
    for a, b in itertools.combinations(planes, 2):
        d = PairDecision(a.label, b.label, False, homology_strength(a.homography, b.homography))
        if a.orientation is not None and b.orientation is not None:
            if a.orientation != b.orientation:
                d.reason = f"different orientations (vanishing points {a.orientation} and {b.orientation})"
                out.append(d)
                continue
            tested = [k for k in a.orientation if informative[k]]
            need = 1 if len(tested) < 2 else 2  # one of the two at the epipole: the other decides
            source = f"their orientation's vanishing points {list(a.orientation)}"
        else:
            segs = np.union1d(on_plane[a.label], on_plane[b.label])
            tested = [k for k, v in enumerate(vanishing) if informative[k] and np.isin(v.segments, segs).sum() >= 2]
            need, source = 2, "the vanishing points of their segments"
        d.axis_sines = [fixed_point_sine(vanishing[k].vp_i, a.homography, b.homography, frame) for k in tested]
        if d.strength < min_strength:
            d.reason = f"homology nearly the identity (|μ−1| = {d.strength:.3f} < {min_strength}): degenerate"
        elif len(tested) < need:
            d.reason = f"{len(tested)} informative vanishing point(s) off the epipole from {source}; {need} needed"
        elif max(d.axis_sines) > max_axis_sine:
            d.reason = f"{source}: one is off the homology axis (sine {max(d.axis_sines):.3f} > {max_axis_sine})"
        elif max(d.axis_sines) > max_axis_ratio * d.strength:
            d.reason = (f"{source}: one is off the homology axis (sine {max(d.axis_sines):.4f} > {max_axis_ratio} × "
                        f"the homology's strength {d.strength:.4f})")  # fmt: skip
        else:
            d.accepted = True
            d.reason = f"parallel: {source} are on the homology axis (sines ≤ {max(d.axis_sines):.3f})"
        out.append(d)
    return out


def choose_pairs(planes, decisions, x_i, x_j, labels, F) -> tuple[list, list]:
    """``pln``: the two accepted pairs, on four planes of two orientations, whose pencils of
    homographies meet best (Sec. 5.2.2 residual); then every other accepted pair whose planes
    have one vanishing line under the A∞ of those two → (pairs, notes).

    x_i, x_j : (N, 2) the correspondences the planes index; labels : (N,) their plane labels."""
    accepted = [(d.a, d.b) for d in decisions if d.accepted]
    H = {p.label: p.homography for p in planes}
    orientation = {p.label: p.orientation for p in planes}
    _, e_ji = epipoles_from_fundamental(F)
    T = normalizing_similarity(x_i, x_j)
    off = np.flatnonzero(labels == -1)
    ref = int(off[len(off) // 2]) if len(off) else 0
    apart = lambda p, q: orientation[p[0]] is None or orientation[p[0]] != orientation[q[0]]
    two, residual, chosen, others, failure = pairs_for_pln(accepted, H, e_ji, x_i[ref], x_j[ref], T, apart=apart,
                                                           max_residual=MAX_PENCIL_RESIDUAL)  # fmt: skip
    if two is None:
        return [], ["pln: fewer than two accepted parallel pairs on four planes of two orientations"]
    if residual > MAX_PENCIL_RESIDUAL:
        return [], [f"pln: the best two parallel pairs {two} do not meet in one A∞ (pencil residual "
                    f"{residual:.3f} > {MAX_PENCIL_RESIDUAL})"]  # fmt: skip
    if failure:
        return [], [f"pln: the best two parallel pairs {two} give no A∞: {failure}"]
    notes = [f"pln: pairs {two[0]} and {two[1]} meet best (pencil residual {residual:.3f})"]
    notes += [f"pln: pair {p} {'added' if p in chosen else 'left out'}: vanishing lines {sine:.3f} apart (sine) "
              f"under their A∞, at most {MAX_VANISHING_LINE_SINE}" for p, sine in others]  # fmt: skip
    return chosen, notes


__all__ = ["MIN_EPIPOLE_SINE", "choose_pairs", "parallel_decisions", "segment_planes"]
