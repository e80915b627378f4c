"""Line segments, their matches under F, and vanishing-point pairs (vsynth.segments,
vsynth.directions), on the rendered room where every line is known."""

import numpy as np
import pytest

from vsynth.directions import vanishing_point_pairs
from vsynth.features import load_image
from vsynth.segments import detect_segments, match_segments
from vsynth.texscene import _faces, render_room


@pytest.fixture(scope="module")
def room():
    r = render_room()
    grey_i, grey_j = load_image(r.image_i).grey, load_image(r.image_j).grey
    sc = r.scene
    # the exact F of the two cameras: F = [e_ji]× P_j P_i⁺
    C = np.append(-np.linalg.solve(sc.P_i[:, :3], sc.P_i[:, 3]), 1.0)
    e = sc.P_j @ C
    ex = np.array([[0, -e[2], e[1]], [e[2], 0, -e[0]], [-e[1], e[0], 0]])
    F = ex @ sc.P_j @ np.linalg.pinv(sc.P_i)
    seg_i, seg_j = detect_segments(grey_i), detect_segments(grey_j)
    return r, grey_i, grey_j, F / np.linalg.norm(F), seg_i, seg_j


def test_segments_are_oriented_brighter_on_the_left():
    img = np.zeros((120, 160), np.uint8)
    img[30:90, 40:120] = 200  # a bright rectangle
    seg = detect_segments(img)
    assert len(seg) >= 4
    for s in seg:
        d = (s[1] - s[0]) / np.linalg.norm(s[1] - s[0])
        left = s.mean(axis=0) + 3 * np.array([d[1], -d[0]])  # v points down: (d_v, −d_u) is the left
        right = s.mean(axis=0) - 3 * np.array([d[1], -d[0]])
        assert img[int(left[1]), int(left[0])] > img[int(right[1]), int(right[0])]
    lengths = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    assert np.all(np.diff(lengths) <= 0)  # longest first


def _face_homography(sc, label):
    for lab, origin, u, v, _, _ in _faces():
        if lab == label:
            basis = np.column_stack([np.r_[u, 0.0], np.r_[v, 0.0], np.r_[origin, 1.0]])
            return (sc.P_j @ basis) @ np.linalg.inv(sc.P_i @ basis)
    raise KeyError(label)


def _line_errors(r, sm, which):
    """Distance (px) of the true transfer of each matched segment of image i (on a face) to
    its match's line in image j."""
    mid = np.round(sm.seg_i.mean(axis=1)).astype(int)
    face = r.labels_i[mid[:, 1], mid[:, 0]]
    dist = []
    for k in which:
        if face[k] >= 100:
            continue
        H = _face_homography(r.scene, face[k])
        ends = np.column_stack([sm.seg_i[k], np.ones(2)]) @ H.T
        ends = ends[:, :2] / ends[:, 2:]
        a, b = sm.seg_j[k]
        n = np.array([b[1] - a[1], a[0] - b[0]]) / np.linalg.norm(b - a)
        dist.append(np.abs((ends - a) @ n).max())
    return np.array(dist)


def test_segment_matches_are_the_same_lines(room):
    """The room's grout lines are a periodic grid, the hardest case for matching lines: a
    grout line whose partner went undetected finds a look-alike one tile over, with no rival
    to make it ambiguous. Measured, with the parallax gate of the exact correspondences (the
    front end gates by its SIFT matches): 65 % of the matches on the faces within 1.5 px of
    the true line; such wrong matches join parallel lines, which share the vanishing point
    (the next test). On the VGG corridor and Merton images, 93-97 % of the matches that VGG's
    own matched lines cover agree with them (docs/photos-only.md)."""
    r, grey_i, grey_j, F, seg_i, seg_j = room
    sc = r.scene
    x_i, x_j = sc.project(sc.points, sc.P_i), sc.project(sc.points, sc.P_j)
    sm = match_segments(grey_i, grey_j, seg_i, seg_j, F, x_i, x_j)
    assert len(sm) >= 40 and sm.n_candidates > len(sm) and np.all(sm.score >= 0.7)
    assert sum(sm.rejected.values()) + len(sm) >= len(seg_i) * 0.9  # every unmatched segment has a reason
    assert np.mean(_line_errors(r, sm, range(len(sm))) < 1.5) > 0.55


def test_vanishing_point_pairs_are_the_room_axes(room):
    r, grey_i, grey_j, F, seg_i, seg_j = room
    sc = r.scene
    x_i, x_j = sc.project(sc.points, sc.P_i), sc.project(sc.points, sc.P_j)
    sm = match_segments(grey_i, grey_j, seg_i, seg_j, F, x_i, x_j)
    found = vanishing_point_pairs(sm.seg_i, sm.seg_j, F, np.random.default_rng(0))
    assert len(found) >= 3
    K = sc.K
    truth = {}
    for _view, P, vps in (("i", sc.P_i, [v.vp_i for v in found]), ("j", sc.P_j, [v.vp_j for v in found])):
        R = np.linalg.solve(K, P[:, :3])
        for k, v in enumerate(vps[:3]):
            d = np.linalg.solve(K, v)
            d /= np.linalg.norm(d)
            cos = np.abs(R @ np.eye(3)).T @ np.abs(d)  # against each room axis, in the camera frame
            truth.setdefault(k, []).append((int(np.argmax(cos)), np.degrees(np.arccos(min(1.0, cos.max())))))
    axes = [truth[k][0][0] for k in range(3)]
    assert sorted(axes) == [0, 1, 2]  # the three axes, each once
    for k in range(3):
        (axis_i, angle_i), (axis_j, angle_j) = truth[k]
        assert axis_i == axis_j  # one direction in both images
        # measured: 0.06-0.92° (3D direction of K⁻¹ v against the axis)
        assert angle_i < 1.5 and angle_j < 1.5
    for v in found:  # a vanishing point is a point of the scene: on its epipolar line
        line = F @ v.vp_i
        assert abs(line @ v.vp_j) / (np.linalg.norm(line) * np.linalg.norm(v.vp_j)) < 1e-6


def test_segment_functions_refuse_images_that_are_not_grey_uint8(room):
    """A float image is refused naming the argument (it used to reach cv2.error)."""
    from vsynth import InvalidInput

    _, grey, _, _, seg, _ = room
    with pytest.raises(InvalidInput, match=r"grey: expected a grey uint8 image \(H, W\).*float64"):
        detect_segments(grey.astype(np.float64))
    with pytest.raises(InvalidInput, match=r"grey_j: expected a grey uint8 image \(H, W\).*float32"):
        match_segments(grey, grey.astype(np.float32), seg, seg, np.eye(3))
    with pytest.raises(InvalidInput, match=r"seg_j: expected finite \(L >= 0, 2, 2\)"):
        match_segments(grey, grey, seg, seg[:, 0], np.eye(3))
    with pytest.raises(InvalidInput, match=r"F: expected shape \(3, 3\)"):
        match_segments(grey, grey, seg, seg, np.eye(4))
