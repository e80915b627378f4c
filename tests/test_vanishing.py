import numpy as np
import pytest

from vsynth import DegenerateConfiguration, InvalidInput
from vsynth.conventions import dehomogenize
from vsynth.vanishing import (
    line_through,
    vanishing_point_from_lines,
    vanishing_point_from_segments,
    vanishing_point_pairs,
    vanishing_points,
)


def test_segments_meet_in_the_projected_direction(paper):
    P = paper.P_i
    direction = np.array([1.0, 0.0, 0.0, 0.0])  # the box's x axis, a point at infinity
    expected = P @ direction
    vertices = paper.project(paper.vertices, P)
    segments = np.stack([vertices[[0, 4]], vertices[[1, 5]], vertices[[2, 6]], vertices[[3, 7]]])
    v = vanishing_point_from_segments(segments)
    assert np.linalg.norm(np.cross(v, expected / np.linalg.norm(expected))) < 1e-10


def test_point_at_infinity_and_finite_point():
    # two parallel image lines meet at infinity
    v = vanishing_point_from_segments(np.array([[[0, 0], [10, 5]], [[0, 3], [20, 13]]], dtype=float))
    assert abs(v[2]) < 1e-12 and abs(v[1] / v[0] - 0.5) < 1e-12
    lines = line_through(np.array([[0.0, 0.0], [4.0, 0.0]]), np.array([[2.0, 2.0], [2.0, 2.0]]))
    assert np.allclose(dehomogenize(vanishing_point_from_lines(lines)), [2.0, 2.0])


def test_bad_input():
    with pytest.raises(InvalidInput, match="segments"):
        vanishing_point_from_segments(np.zeros((1, 2, 2)))
    with pytest.raises(InvalidInput, match="zero length"):
        vanishing_point_from_segments(np.array([[[0, 0], [0, 0]], [[0, 3], [20, 13]]], dtype=float))
    with pytest.raises(DegenerateConfiguration, match="coincide"):
        vanishing_point_from_segments(np.array([[[0, 0], [10, 5]], [[20, 10], [30, 15]]], dtype=float))
    with pytest.raises(InvalidInput, match="NaN"):
        vanishing_point_from_lines(np.array([[1.0, 0.0, np.nan], [0.0, 1.0, 0.0]]))


def test_vanishing_points_cluster_segments_by_direction(rng):
    # segments towards two vanishing points, plus clutter
    vps = [np.array([3000.0, 400.0]), np.array([500.0, -5000.0])]
    segs = []
    for v in vps:
        for _ in range(6):
            a = rng.uniform(0, 1000, 2)
            segs.append([a, a + 0.1 * (v - a)])
    found = vanishing_points(np.array(segs), rng, max_points=2)
    got = sorted((v[:2] / v[2] for v, _ in found), key=tuple)
    assert len(found) == 2
    for g, v in zip(got, sorted(vps, key=tuple)):
        assert np.linalg.norm(g - v) < 1e-6 * np.linalg.norm(v)


def test_vanishing_point_pairs_follow_the_segments_into_the_other_view(paper, rng):
    """The box edges of both views: the four vertical ones meet in the projected y axis in
    each view (two edges per other axis meet anywhere, so only the first cluster is tested)."""
    obs = paper.observe(0.0)
    seg_i, seg_j = np.concatenate(obs.segments_i), np.concatenate(obs.segments_j)
    (vp,) = vanishing_point_pairs(seg_i, seg_j, rng, max_points=1)
    assert sorted(vp.segments) == [2, 3, 4, 5]  # the vertical edges
    for got, want in ((vp.vp_i, obs.vp_i[1]), (vp.vp_j, obs.vp_j[1])):
        assert np.linalg.norm(np.cross(got, want / np.linalg.norm(want))) < 1e-9
    with pytest.raises(InvalidInput, match="seg_j: expected 8 segments"):
        vanishing_point_pairs(seg_i, seg_j[:-1], rng)
    with pytest.raises(InvalidInput, match="rng"):
        vanishing_points(seg_i, 3)
