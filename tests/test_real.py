"""The VGG Oxford sets: loader, plane segmentation, the real-data evaluation.

They read ../shared/data (third-party data, never in the repository) and skip without it."""

import os

import numpy as np
import pytest

from vsynth import InvalidInput
from vsynth.conventions import homogeneous

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data")
CORRIDOR = os.path.join(DATA, "oxford_corridor")
needs_data = pytest.mark.skipif(not os.path.isdir(CORRIDOR), reason=f"VGG data not found at {os.path.abspath(DATA)}")


@needs_data
def test_loader_reads_every_set_and_the_cameras_reproject():
    from vsynth.datasets import VGGSet

    for name in sorted(os.listdir(DATA)):
        if not name.startswith("oxford_"):
            continue
        s = VGGSet(os.path.join(DATA, name))
        k = 0
        seen = s.corner_table[:, k] >= 0
        x = homogeneous(s.metric_points[seen]) @ s.metric_cameras[k].T
        assert (x[:, 2] > 0).all(), name  # the mirrored frames are fixed: points in front
        err = np.linalg.norm(x[:, :2] / x[:, 2:] - s.corners(s.views[k])[s.corner_table[seen, k]], axis=1)
        assert err.mean() < 0.5, name  # SOURCE.md: 0.14-0.42 px mean per view
        c = s.correspondences(s.views[0], s.views[1])
        assert c.x_a.shape == c.x_b.shape and len(c.ids) > 100
        la, lb, ids = s.line_matches(s.views[0], s.views[1])
        assert la.shape == lb.shape == (len(ids), 2, 2)


@needs_data
def test_corridor_facts_from_source_md():
    from vsynth.datasets import VGGSet

    s = VGGSet(CORRIDOR)
    assert s.mirrored and s.prefix == "bt." and len(s.views) == 11
    assert len(s.correspondences("000", "004").ids) == 269
    baseline = np.linalg.norm(s.centre("000") - s.centre("004"))
    assert abs(baseline - 3.717) < 0.01
    assert s.image("000").shape == (512, 512)
    with pytest.raises(InvalidInput, match="views"):
        s.index("042")


@needs_data
def test_corridor_target_two_automatic_parallel_pairs():
    """Issue 5's target: corridor 000-004, planes from the images alone, refined, t = 0.5:
    RMSE < 0.5 px, median < 0.3, 95th percentile < 1.0, from two pairs of two families.

    The segmentation is random (seeded): over seeds 0-9, measured 7 of 10 meet it (RMSE
    0.382-0.392 px; seed 1 0.828, seeds 7 and 9 no two pairs that meet; A∞ from the cameras:
    0.392). The RANSAC loops before robust.msac (issue 11) met it on 5 of 10."""
    from vsynth.real import evaluate_pair

    met = []
    for seed in range(10):
        ev = evaluate_pair(CORRIDOR, "000", "004", planes="auto", method="pln", seed=seed)[0]
        if ev.rmse is None:
            continue
        orientation = {label: o for label, _, o in ev.planes}
        two_families = orientation[ev.pairs[0][0]] != orientation[ev.pairs[1][0]]
        met.append(two_families and ev.rmse < 0.5 and ev.median < 0.3 and ev.p95 < 1.0)
        assert ev.floor["rmse"] < 0.5
    assert sum(met) >= 6, met


@needs_data
def test_heldout_frames_against_their_floor():
    from vsynth.real import evaluate_pair

    ev, _ = evaluate_pair(CORRIDOR, "000", "004", planes="3d", method="ppm", heldout=["001", "002"])
    assert [h["view"] for h in ev.heldout] == ["001", "002"]
    assert 0 < ev.heldout[0]["t"] < ev.heldout[1]["t"] < 1  # where the camera centres lie along the path
    for h in ev.heldout:  # A∞ from the cameras sits at the floor of the ideal camera on the path
        assert abs(h["ppm"][0] - h["ideal"][0]) < 0.05 * h["ideal"][0]


@needs_data
def test_pairs_of_one_orientation_are_not_two_pairs():
    """000-002: floor ∥ ceiling is degenerate there (|μ−1| < 0.01) and the walls are not
    found, so every accepted pair is of one orientation: the tool says pln does not apply."""
    from vsynth.real import evaluate_pair

    ev, _ = evaluate_pair(CORRIDOR, "000", "002", planes="3d", method="pln")
    assert ev.rmse is None and "does not apply" in ev.note


@needs_data
def test_a_set_without_usable_parallel_pairs_says_so():
    from vsynth.real import evaluate_pair

    ev, _ = evaluate_pair(os.path.join(DATA, "oxford_merton2"), "001", "002", planes="3d", method="pln")
    assert ev.rmse is None and "does not apply" in ev.note


def test_missing_folder_is_a_clear_error(tmp_path):
    from vsynth.datasets import VGGSet

    with pytest.raises(InvalidInput, match="not a VGG multi-view set"):
        VGGSet(str(tmp_path))
