import numpy as np
import pytest

from vsynth import DegenerateConfiguration, InvalidInput
from vsynth.conventions import dehomogenize
from vsynth.vanishing import line_through, vanishing_point_from_lines, vanishing_point_from_segments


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
