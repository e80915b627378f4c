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
