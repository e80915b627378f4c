"""Plane segmentation on the synthetic cube (exact answers known), and the parallel pairs
found from it."""

import numpy as np
import pytest
from conftest import cube_planes, grid_segments

from vsynth import InvalidInput
from vsynth.parallel import parallel_pairs
from vsynth.planes import dominant_directions, labels_of, planes_from_images, planes_from_points3d
from vsynth.vanishing import VanishingPair


def test_images_alone_find_the_four_faces_and_their_parallel_pairs(paper, rng):
    obs, F, _ = cube_planes(paper)
    found = planes_from_images(obs.x_i, obs.x_j, F, rng, threshold=0.5)
    faces = sorted(np.bincount(obs.plane[p.members][obs.plane[p.members] >= 0]).argmax() for p in found[:4])
    assert faces == [0, 1, 2, 3]
    for p in found[:4]:  # each found plane is one face (its 100 points), nothing else
        labels = obs.plane[p.members]
        assert len(p.members) >= 100 and (labels == labels[0]).all()
    # segments on the faces: the rows and columns of their grids, in both views
    seg_i, seg_j = grid_segments(obs.x_i, obs.plane), grid_segments(obs.x_j, obs.plane)
    decisions = parallel_pairs(found[:4], obs.x_i, seg_i, seg_j, rng)
    face = {p.label: int(np.bincount(obs.plane[p.members]).argmax()) for p in found[:4]}
    accepted = {frozenset((face[d.a], face[d.b])) for d in decisions if d.accepted}
    assert accepted <= {frozenset((0, 1)), frozenset((2, 3))}, [(d.a, d.b, d.reason) for d in decisions]


def test_points3d_find_the_faces_with_their_normals(paper, rng):
    obs, F, _ = cube_planes(paper)
    found = planes_from_points3d(
        paper.points, obs.x_i, obs.x_j, F, rng, threshold=0.02, normals=[np.eye(3)[0], np.eye(3)[2]]
    )
    assert len(found) >= 4
    for p in found[:4]:
        assert abs(abs(p.normal[0]) + abs(p.normal[2]) - 1) < 1e-9  # x- or z-normal faces
    decisions = parallel_pairs(found[:4], obs.x_i, np.zeros((0, 2, 2)), np.zeros((0, 2, 2)), rng)
    assert sum(d.accepted for d in decisions) == 2  # (x = 1, x = −1) and (z = 1, z = −1)


def test_images_with_vanishing_points_find_oriented_faces(paper, rng):
    """With the box's vanishing points, hypotheses are planes of its orientations: each face
    is found with the two vanishing points of its directions, and only faces of one
    orientation are tested as parallel."""
    obs, F, _ = cube_planes(paper)
    vanishing = [
        VanishingPair(p / np.linalg.norm(p), q / np.linalg.norm(q), np.arange(0)) for p, q in zip(obs.vp_i, obs.vp_j)
    ]
    found = planes_from_images(obs.x_i, obs.x_j, F, rng, vanishing=vanishing, threshold=0.5)
    face = {p.label: int(np.bincount(obs.plane[p.members][obs.plane[p.members] >= 0]).argmax()) for p in found}
    assert sorted(face.values())[:4] == [0, 1, 2, 3]
    for p in found[:4]:
        labels = obs.plane[p.members]
        assert len(p.members) >= 100 and (labels == labels[0]).all()
    orientation = {face[p.label]: p.orientation for p in found[:4]}
    assert orientation[0] == orientation[1] != orientation[2] == orientation[3]
    seg_i, seg_j = grid_segments(obs.x_i, obs.plane), grid_segments(obs.x_j, obs.plane)
    decisions = parallel_pairs(found[:4], obs.x_i, seg_i, seg_j, rng)
    accepted = {frozenset((face[d.a], face[d.b])) for d in decisions if d.accepted}
    assert accepted == {frozenset((0, 1)), frozenset((2, 3))}, [(d.a, d.b, d.reason) for d in decisions]
    assert all("orientations" in d.reason for d in decisions if face[d.a] // 2 != face[d.b] // 2)


def test_segmentations_check_their_inputs(paper, rng):
    obs, F, _ = cube_planes(paper)
    cases = [
        (lambda: planes_from_images(obs.x_i, obs.x_j[:-1], F, rng), "x_j: expected 411 points"),
        (lambda: planes_from_images(obs.x_i, obs.x_j, F[:2], rng), r"F: expected shape \(3, 3\)"),
        (lambda: planes_from_images(obs.x_i, obs.x_j, F, 0), "rng: expected a numpy.random.Generator"),
        (lambda: planes_from_images(obs.x_i, obs.x_j, F, rng, threshold=0), "threshold: expected a positive"),
        (lambda: planes_from_images(obs.x_i, obs.x_j, F, rng, vanishing=[obs.vp_i]), "vanishing.0.: expected a Van"),
        (lambda: planes_from_points3d(paper.points[:-1], obs.x_i, obs.x_j, F, rng, threshold=0.02), "X: expected 411"),
        (lambda: planes_from_points3d(paper.points, obs.x_i, obs.x_j, F, rng, threshold=-1), "threshold"),
        (lambda: dominant_directions(np.zeros((3, 5))), r"segments3d: expected shape"),
    ]
    for call, message in cases:
        with pytest.raises(InvalidInput, match=message):
            call()


def test_labels_of_planes(paper, rng):
    obs, F, _ = cube_planes(paper)
    found = planes_from_images(obs.x_i, obs.x_j, F, rng, threshold=0.5)
    labels = labels_of(found, len(obs.x_i))
    assert labels.shape == (411,) and set(np.unique(labels)) <= {-1, *range(len(found))}
    for p in found:
        assert (labels[p.members] == p.label).all()
