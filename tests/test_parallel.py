"""The parallel-pair test: the homology of two plane homographies on the synthetic cube."""

import numpy as np
import pytest
from conftest import cube_planes, grid_segments

from vsynth import InvalidInput
from vsynth.conventions import normalizing_similarity
from vsynth.homography import MIN_HOMOLOGY_STRENGTH, homology_strength
from vsynth.parallel import fixed_point_sine, parallel_pairs, segments_on_plane
from vsynth.planes import Plane


def test_homology_of_parallel_faces_fixes_their_vanishing_points(paper):
    obs, F, H = cube_planes(paper)
    T = normalizing_similarity(obs.x_i)
    x, y, z = obs.vp_i  # box axes; faces 0, 1 are x = ±1 (directions y, z), faces 2, 3 z = ±1 (x, y)
    assert fixed_point_sine(y, H[0], H[1], T) < 1e-9 and fixed_point_sine(z, H[0], H[1], T) < 1e-9
    assert fixed_point_sine(x, H[0], H[1], T) > 1e-3  # the normal direction is not fixed
    assert fixed_point_sine(x, H[0], H[2], T) > 1e-3  # faces 0 and 2 meet along y only
    assert fixed_point_sine(y, H[0], H[2], T) < 1e-9
    strength = homology_strength(H[0], H[1])
    assert strength > 0.05


def _faces(obs, H):
    return [Plane(k, np.flatnonzero(obs.plane == k), H[k]) for k in range(4)]


def test_pairs_of_opposite_faces_are_parallel_and_the_rules_say_why(paper, rng):
    obs, F, H = cube_planes(paper)
    seg_i, seg_j = grid_segments(obs.x_i, obs.plane), grid_segments(obs.x_j, obs.plane)
    decisions = parallel_pairs(_faces(obs, H), obs.x_i, seg_i, seg_j, rng)
    assert len(decisions) == 6
    accepted = {(d.a, d.b) for d in decisions if d.accepted}
    assert accepted == {(0, 1), (2, 3)}, [(d.a, d.b, d.reason) for d in decisions]
    for d in decisions:
        assert d.reason.startswith("parallel:") == d.accepted and d.strength > MIN_HOMOLOGY_STRENGTH
        assert d.accepted or "homology axis" in d.reason  # perpendicular faces: their shared direction is off it
    # each face's own grid lines lie on it
    on = segments_on_plane(_faces(obs, H)[0], seg_i, seg_j)
    assert set(on) == set(range(20))


def test_parallel_pairs_check_their_inputs(paper, rng):
    obs, F, H = cube_planes(paper)
    seg_i, seg_j = grid_segments(obs.x_i, obs.plane), grid_segments(obs.x_j, obs.plane)
    faces = _faces(obs, H)
    cases = [
        (lambda: parallel_pairs([H[0]], obs.x_i, seg_i, seg_j, rng), r"planes\[0\]: expected a Plane"),
        (lambda: parallel_pairs(faces, obs.x_i, seg_i, seg_j[:-1], rng), "seg_j: expected 80 segments"),
        (lambda: parallel_pairs(faces, obs.x_i, seg_i[:, :1], seg_j, rng), r"seg_i: expected finite"),
        (lambda: parallel_pairs(faces, obs.x_i, seg_i, seg_j, rng, epipole_j=[1, 2]), r"epipole_j: expected shape"),
        (lambda: segments_on_plane(faces[0], seg_i, seg_j * np.nan), "seg_j: contains NaN"),
        (lambda: fixed_point_sine(obs.vp_i[0], H[0], H[1], np.zeros((3, 3))), "frame: matrix is singular"),
        (lambda: homology_strength(H[0], H[1][:2]), r"A_omega: expected shape"),
    ]
    for call, message in cases:
        with pytest.raises(InvalidInput, match=message):
            call()


def test_pln_pairs_survive_a_degenerate_infinite_homography(paper, monkeypatch):
    """Both front ends' pln choice on the cube's two true pairs; when the A∞ of the two is
    degenerate it gives no pairs and a note (it used to raise out of from_images and vsynth
    real, before plnvp and vp3 were tried)."""
    import vsynth.parallel as parallel
    from vsynth.errors import DegenerateConfiguration
    from vsynth.frontplanes import choose_pairs
    from vsynth.fundamental import epipoles_from_fundamental
    from vsynth.parallel import PairDecision
    from vsynth.real import _choose_pairs

    obs, F, H = cube_planes(paper)
    planes = [Plane(k, np.flatnonzero(obs.plane == k), H[k]) for k in range(4)]
    decisions = [PairDecision(0, 1, True, 0.5), PairDecision(2, 3, True, 0.5), PairDecision(0, 2, False, 0.5)]
    _, e_ji = epipoles_from_fundamental(F)
    ref = int(np.flatnonzero(obs.plane == -1)[0])
    pairs, notes = choose_pairs(planes, decisions, obs.x_i, obs.x_j, obs.plane, F)
    assert pairs == [(0, 1), (2, 3)] and notes[0].startswith("pln: pairs (0, 1) and (2, 3) meet best")
    assert _choose_pairs(planes, decisions, e_ji, obs.x_i, obs.x_j, ref)[0] == [(0, 1), (2, 3)]

    def degenerate(*args, **kwargs):
        raise DegenerateConfiguration("A_inf: a point at the epipole")

    monkeypatch.setattr(parallel, "infinite_homography_from_parallel_planes", degenerate)
    pairs, notes = choose_pairs(planes, decisions, obs.x_i, obs.x_j, obs.plane, F)
    assert pairs == [] and notes == [
        "pln: the best two parallel pairs [(0, 1), (2, 3)] give no A∞: A_inf: a point at the epipole"
    ]
    pairs, residual, notes = _choose_pairs(planes, decisions, e_ji, obs.x_i, obs.x_j, ref)
    assert pairs == [] and residual < 1e-6 and notes == ["pairs 0-1 and 2-3 give no A∞: A_inf: a point at the epipole"]


def _weak_homology(obs, F, frac, strength):
    """A homology of image i with the epipole as vertex and an axis through the cube's
    vanishing point y and the point ``frac`` of the way from the epipole to its vanishing
    point z, of |μ − 1| = ``strength``; and that point."""
    from vsynth.fundamental import epipoles_from_fundamental

    e, _ = epipoles_from_fundamental(F)
    z = obs.vp_i[2] / obs.vp_i[2][2]
    q = e / e[2] + frac * (z - e / e[2])
    a = np.cross(obs.vp_i[1], q)
    return np.eye(3) + strength * np.outer(e, a) / (a @ e), q


def test_the_axis_sine_scales_with_the_homology_strength(paper):
    """The sine by which a homology moves a point off its axis is |μ − 1| times a factor of
    where the point lies (frontplanes.MAX_AXIS_RATIO's premise): the same factor at every
    strength, to first order."""
    obs, F, _ = cube_planes(paper)
    T = normalizing_similarity(obs.x_i)
    ratios = []
    for strength in (0.002, 0.01, 0.03):
        H, _ = _weak_homology(obs, F, 0.5, strength)
        assert homology_strength(H, np.eye(3)) == pytest.approx(strength, rel=1e-9)
        assert fixed_point_sine(obs.vp_i[1], H, np.eye(3), T) < 1e-12  # on the axis
        ratios.append(fixed_point_sine(obs.vp_i[2], H, np.eye(3), T) / strength)
    assert max(ratios) / min(ratios) < 1.05 and min(ratios) > 1.0  # measured 1.25, 1.23, 1.20


def test_a_weak_homology_does_not_pass_a_vanishing_point_off_its_axis(paper):
    """|μ − 1| = 0.012 moves the vanishing point z, which lies off the axis, by a sine of 0.015:
    under MAX_AXIS_SINE (0.02), but 1.2 times the strength; refused. The same homology with a
    point of its axis in z's place is accepted."""
    from vsynth.frontplanes import MAX_AXIS_RATIO, parallel_decisions
    from vsynth.parallel import MAX_AXIS_SINE
    from vsynth.vanishing import VanishingPair

    obs, F, _ = cube_planes(paper)
    H, q = _weak_homology(obs, F, 0.5, 0.012)
    none = np.zeros((0, 2, 2))

    def decide(z):
        vps = [VanishingPair(v, v, np.arange(2)) for v in (obs.vp_i[0], obs.vp_i[1], z)]
        planes = [
            Plane(0, np.arange(10), H, orientation=(1, 2)),
            Plane(1, np.arange(10, 20), np.eye(3), orientation=(1, 2)),
        ]
        return parallel_decisions(planes, obs.x_i, F, none, none, vps)[0]

    d = decide(obs.vp_i[2])
    assert max(d.axis_sines) < MAX_AXIS_SINE and max(d.axis_sines) > MAX_AXIS_RATIO * d.strength
    assert not d.accepted and "the homology's strength" in d.reason, d.reason
    d = decide(q / np.linalg.norm(q))
    assert d.accepted and max(d.axis_sines) < 1e-12, d.reason
