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


def write_vgg_set(folder, scene, prefix="s."):
    """A VGG Oxford multi-view set of two views of a synthetic scene (noise-free), written in
    ``folder``: 3D/<p>00{0,1}.P, <p>p3d, <p>l3d (the face grids' rows and columns), 2D/<p>00k.corners,
    <p>00k.lines, <p>nview-corners, <p>nview-lines; no images. Returns the folder (str)."""
    import os

    for sub in ("2D", "3D"):
        os.makedirs(os.path.join(folder, sub), exist_ok=True)
    on = scene.plane >= 0
    grids = [scene.points[scene.plane == k].reshape(10, 10, 3) for k in range(4)]
    lines3d = np.array(
        [g[i, [0, -1]] for g in grids for i in range(10)] + [g[[0, -1], j] for g in grids for j in range(10)]
    )
    n, m = len(scene.points), len(lines3d)
    np.savetxt(os.path.join(folder, "3D", f"{prefix}p3d"), scene.points)
    np.savetxt(os.path.join(folder, "3D", f"{prefix}l3d"), lines3d.reshape(m, 6))
    for k, P in enumerate((scene.P_i, scene.P_j)):
        np.savetxt(os.path.join(folder, "3D", f"{prefix}00{k}.P"), P)
        np.savetxt(os.path.join(folder, "2D", f"{prefix}00{k}.corners"), scene.project(scene.points, P))
        ends = scene.project(lines3d.reshape(-1, 3), P).reshape(m, 4)
        np.savetxt(os.path.join(folder, "2D", f"{prefix}00{k}.lines"), ends)
    for name, count in (("nview-corners", n), ("nview-lines", m)):
        with open(os.path.join(folder, "2D", f"{prefix}{name}"), "w") as f:
            f.writelines(f"{r} {r}\n" for r in range(count))
    assert on.any()
    return str(folder)


def scene_arrays(obs, drop=(), **changes) -> dict:
    """The SCENE.npz arrays of an observation (every cue but the segments), changed and dropped."""
    arrays = dict(x_i=obs.x_i, x_j=obs.x_j, plane=obs.plane, parallel=obs.parallel, vp_i=obs.vp_i, vp_j=obs.vp_j,
                  reference=np.int64(obs.reference), P_i=obs.P_i, P_j=obs.P_j)  # fmt: skip
    arrays.update(changes)
    for key in drop:
        del arrays[key]
    return arrays


def write_scene(path, obs, drop=(), **changes):
    """SCENE.npz of an observation (see :func:`scene_arrays`) at ``path`` → str(path)."""
    np.savez(path, **scene_arrays(obs, drop, **changes))
    return str(path)


def npy_member(array) -> bytes:
    """The .npy bytes of ``array`` (a member of an .npz)."""
    import io

    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asanyarray(array), allow_pickle=False)
    return buf.getvalue()


def write_members(path, **members) -> str:
    """An .npz whose members ``<key>.npy`` hold the given raw bytes → str(path)."""
    import zipfile

    with zipfile.ZipFile(path, "w") as z:
        for key, data in members.items():
            z.writestr(f"{key}.npy", data)
    return str(path)


def leftovers(folder) -> list:
    """vsynth temporaries left in ``folder``."""
    import os

    return sorted(p for p in os.listdir(folder) if p.startswith(".vsynth-"))
