"""Plane segmentation and the parallel-pair test on the synthetic cube (exact answers known)."""

import numpy as np

from vsynth.conventions import normalizing_similarity
from vsynth.fundamental import epipoles_from_fundamental, fundamental_matrix_from_correspondences
from vsynth.homography import homography_from_fundamental
from vsynth.planes import (
    VanishingPair,
    fixed_point_sine,
    homology_strength,
    parallel_pairs,
    planes_from_images,
    planes_from_points3d,
    vanishing_points,
)


def cube_planes(scene):
    obs = scene.observe(0.0)
    F = fundamental_matrix_from_correspondences(obs.x_i, obs.x_j)
    _, e = epipoles_from_fundamental(F)
    H = [homography_from_fundamental(F, e, obs.x_i[obs.plane == k], obs.x_j[obs.plane == k]) for k in range(4)]
    return obs, F, H


def grid_segments(x, plane):
    """Each face's 10 × 10 grid (ordered vertical-major) → its rows and columns as segments."""
    segs = []
    for k in range(4):
        g = x[plane == k].reshape(10, 10, 2)
        segs += [g[i, [0, -1]] for i in range(10)] + [g[[0, -1], j] for j in range(10)]
    return np.array(segs)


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
