"""Shared fixtures and helpers of the test suite (tests import them from here, never from
each other)."""

import dataclasses
import zlib

import numpy as np
import pytest
import warp as wp

from vsynth.conventions import skew
from vsynth.fundamental import epipoles_from_fundamental, fundamental_matrix_from_correspondences
from vsynth.homography import homography_from_fundamental
from vsynth.synthetic import paper_scene, random_scene

wp.config.log_level = wp.LOG_WARNING

# Transfer tolerance against the ground truth, per kernel storage precision (issue 2 /
# DESIGN.md quality bar). Worst seen: float64 1.2e-9 px, float32 3.0e-4 px (41 scenes ×
# 4 sources × 2 D modes × t up to 1.5; the float32 floor is the rounding of the inputs).
TRANSFER_TOL = {np.float64: 1e-6, np.float32: 1e-3}
TIMES = (0.0, 0.25, 0.5, 0.75, 1.0, 1.5)
CUDA = wp.is_cuda_available()
DEVICES = ["cpu"] + (["cuda"] if CUDA else [])


@pytest.fixture(scope="session")
def paper():
    return paper_scene()


def _scenes():
    return [("paper", paper_scene())] + [
        (f"random{seed}", random_scene(np.random.default_rng(seed))) for seed in range(6)
    ]


SCENES = _scenes()


@pytest.fixture
def rng(request):
    # a fresh stream per test, reproducible across runs (str hashes are salted per process)
    return np.random.default_rng(zlib.crc32(request.node.nodeid.encode()))


def true_fundamental(scene):
    """F from the cameras: F = [e_ji]× P_j P_i⁺ (HZ Eq. 9.1)."""
    C = np.linalg.svd(scene.P_i)[2][-1]  # centre of camera i
    e_ji = scene.P_j @ C
    return skew(e_ji) @ scene.P_j @ np.linalg.pinv(scene.P_i)


def tilted_scene(scene, slope=0.4):
    """Plane 3 (z = −1) tilted about the x axis: z = −1 + slope·y, no longer parallel to plane 2."""
    points = scene.points.copy()
    on = scene.plane == 3
    points[on, 2] = -1.0 + slope * points[on, 1]
    return dataclasses.replace(scene, points=points)


def cube_planes(scene):
    """Noise-free observation of a box scene, its F and the F-compatible homography of each face."""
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
