import zlib

import numpy as np
import pytest
import warp as wp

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
