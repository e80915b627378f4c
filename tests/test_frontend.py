"""Two images in, a fit and its cues out (vsynth.from_images), on the rendered room where
every cue is known, on bad input, and on the VGG corridor (skipped without the data)."""

import os

import numpy as np
import pytest

import vsynth
from vsynth import DegenerateConfiguration, InvalidInput
from vsynth.confidence import Assessment, UnreliableFit
from vsynth.texscene import POSES, render_room

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data")
CORRIDOR = os.path.join(DATA, "oxford_corridor")
needs_data = pytest.mark.skipif(not os.path.isdir(CORRIDOR), reason=f"VGG data not found at {os.path.abspath(DATA)}")


@pytest.fixture(scope="module")
def room():
    """The room fitted to the first matches alone (``guided=False``): the cue detection and
    the fit on noise-free images, step by step."""
    r = render_room()
    fit, cues = vsynth.from_images(r.image_i, r.image_j, guided=False)
    return r, fit, cues


def _surface(r, x_i):
    q = np.clip(np.round(x_i).astype(int), 0, (r.labels_i.shape[1] - 1, r.labels_i.shape[0] - 1))
    return r.labels_i[q[:, 1], q[:, 0]]


def test_room_cues_are_the_scene(room):
    r, fit, cues = room
    assert len(cues.matches) > 300 and cues.inliers.mean() > 0.7 and cues.sigma < 0.15  # noise-free: 0.08 px
    # vanishing points: the room's three axes (3D direction of K⁻¹ v; measured 0.008-0.45°)
    K = r.scene.K
    R = np.linalg.solve(K, r.scene.P_i[:, :3])
    axes = []
    for v in cues.vanishing[:3]:
        d = np.linalg.solve(K, v.vp_i)
        cos = np.abs(R.T @ (d / np.linalg.norm(d)))  # against the room's axes x, y, z
        axes.append(int(np.argmax(cos)))
        assert np.degrees(np.arccos(min(1.0, cos.max()))) < 1.5
    assert sorted(axes) == [0, 1, 2]
    # planes: each one surface of the room (measured: ≥ 98 % of each plane's points), found
    # with that surface's orientation (the two room axes it holds)
    surface = _surface(r, cues.matches.x_i)
    holds = {0: {0, 2}, 1: {0, 2}, 2: {1, 2}, 3: {1, 2}, 4: {0, 1}}  # floating squares (100 + k) face z: {0, 1}
    main = {}
    for p in cues.planes:
        labels, counts = np.unique(surface[p.members], return_counts=True)
        assert counts.max() / counts.sum() > 0.9, (p.label, dict(zip(labels, counts)))
        main[p.label] = int(labels[np.argmax(counts)])
        assert {axes[k] for k in p.orientation} == holds.get(main[p.label], {0, 1}), (p, main[p.label])
    assert len(cues.planes) >= 4 and {0, 3, 4} <= set(main.values())  # floor, a wall, the far wall
    # every accepted pair is truly parallel (one orientation), and there is one
    accepted = [d for d in cues.decisions if d.accepted]
    assert accepted
    for d in accepted:
        assert holds.get(main[d.a], {0, 1}) == holds.get(main[d.b], {0, 1}), d
    assert any(c.method == "plnvp" for c in cues.candidates) and cues.choice.passed
    assert set(cues.timings) >= {"SIFT matches", "F", "segments", "planes"}


def test_room_fit_is_within_a_tight_tolerance(room):
    """Noise-free images: the fit transfers the scene's exact correspondences (points on the
    faces and the squares' centres, seen by both) to t = 0.5 within 0.1 px RMS of Eq. 22
    (measured 0.043 px, 2026-12-24; SIFT's own localisation under perspective is
    what is left), and its predicted error is of that size (measured 0.078 px model, 0.13 px
    with the noise term)."""
    r, fit, cues = room
    sc = r.scene
    x_t = fit.transfer([0.5], sc.project(sc.points, sc.P_i), sc.project(sc.points, sc.P_j), dtype=np.float64)[0]
    err = np.linalg.norm(x_t - sc.ground_truth([0.5])[0], axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.1 and err.max() < 0.5
    a = cues.choice.assessment
    assert a.accepted and a.model_rmse < 0.3 and a.replicates == 24
    assert 0.3 < a.model_rmse / np.sqrt(np.mean(err**2)) < 10  # the prediction bounds it, no more than 10× over


def test_room_fit_by_default_is_within_its_prediction(room):
    """The default (guided matching): the room's fit within 0.2 px RMS of Eq. 22 (measured
    0.148 px: the keypoints matched again make another segmentation, whose far-wall plane
    takes 18 points of three floating squares in front of it, and the parallel pair kept is
    two facing walls, one of 22 points, where the first matches' fit keeps the far wall and a
    square: 0.043 px), predicted at its size (0.165 px model)."""
    r, _, _ = room
    sc = r.scene
    fit, cues = vsynth.from_images(r.image_i, r.image_j)
    x_t = fit.transfer([0.5], sc.project(sc.points, sc.P_i), sc.project(sc.points, sc.P_j), dtype=np.float64)[0]
    rmse = np.sqrt(np.mean(np.linalg.norm(x_t - sc.ground_truth([0.5])[0], axis=1) ** 2))
    a = cues.choice.assessment
    assert cues.matches.n_unguided is not None and a.accepted and rmse < 0.2
    assert 0.5 < a.model_rmse / rmse < 10


def test_bad_inputs_fail_with_one_reason(tmp_path):
    r = render_room()
    with pytest.raises(InvalidInput, match="image_j: 320×240 pixels, image_i 640×480"):
        vsynth.from_images(r.image_i, r.image_j[::2, ::2])
    with pytest.raises(InvalidInput, match="image_i: .*no such file"):
        vsynth.from_images(tmp_path / "none.png", r.image_j)
    with pytest.raises(DegenerateConfiguration, match="only 0 SIFT keypoints"):
        vsynth.from_images(np.full((240, 320), 90, np.uint8), np.full((240, 320), 90, np.uint8))
    from scipy.ndimage import gaussian_filter

    blobs = gaussian_filter(np.random.default_rng(0).random((480, 640)), 3)
    blobs = (255 * (blobs - blobs.min()) / (blobs.max() - blobs.min())).astype(np.uint8)  # texture of another scene
    with pytest.raises(DegenerateConfiguration, match=r"only \d+ SIFT matches pass the ratio test"):
        vsynth.from_images(r.image_i, blobs)
    with pytest.raises(InvalidInput, match="methods"):
        vsynth.from_images(r.image_i, r.image_j, methods=("ppm",))


def test_render_room_refuses_bad_arguments():
    inside = ((0.0, 0.0, 5.0), (0.0, 0.0, 8.0))  # the floor, walls and ceiling run behind this camera
    for kwargs, message in [
        (dict(objects=0), "objects: expected an integer >= 1, got 0"),
        (dict(objects=2.5), "objects: expected an integer"),
        (dict(poses=((0.0, 0.0, 0.0),)), r"poses: expected shape \(2, 2, 3\)"),
        (dict(poses=(POSES[0], ((0.0, 0.0, 1.0), (0.0, 5.0, 1.0)))), "poses: camera j looks along the up axis"),
        (dict(poses=(POSES[0], inside)), "poses: the .* crosses the plane of camera j; keep the cameras inside"),
    ]:
        with pytest.raises(InvalidInput, match=message):
            render_room(size=(64, 48), focal=42.0, tile_px=8, **kwargs)


@pytest.mark.parametrize(
    "option, value, message",
    [
        ("seed", -1, "seed: expected an integer seed 0 to"),
        ("seed", 1.5, "seed: expected an integer seed, got 1.5"),
        ("max_error", float("nan"), "max_error: expected a positive number of pixels, got nan"),
        ("max_error", 0, "max_error: expected a positive number"),
        ("replicates", 3, "replicates: expected an integer >= 4, got 3"),
        ("replicates", 8.0, "replicates: expected an integer, got 8.0"),
        ("methods", "pln", "methods: expected a non-empty list or tuple"),
        ("methods", (), "methods: expected a non-empty subset"),
        ("refuse", "no", "refuse: expected True or False, got 'no'"),
        ("progress", 1, "progress: expected True or False, got 1"),
        ("ratio", "0.8", r"ratio: expected a number in \(0, 1\], got '0.8'"),
        ("ratio", 1.5, r"ratio: expected a number in \(0, 1\], got 1.5"),
        ("max_features", 4, "max_features: expected an integer >= 8, got 4"),
        ("max_features", 100.0, "max_features: expected an integer, got 100.0"),
    ],
)
def test_bad_options_are_refused_before_any_work(monkeypatch, option, value, message):
    import vsynth.frontend as frontend

    def no_work(*args, **kwargs):
        raise AssertionError("the images were read before the options were checked")

    monkeypatch.setattr(frontend, "_find_cues", no_work)
    image = np.zeros((64, 64), np.uint8)
    with pytest.raises(InvalidInput, match=message):
        vsynth.from_images(image, image, **{option: value})


def test_a_rotation_about_the_centre_has_no_epipolar_geometry():
    r = render_room(poses=(((0.0, 0.0, 0.8), (0.3, 0.0, 8.0)), ((0.0, 0.0, 0.8), (-0.4, 0.1, 8.0))))
    with pytest.raises(DegenerateConfiguration, match="motion: one homography explains 9[0-9] %") as info:
        vsynth.from_images(r.image_i, r.image_j)
    assert "F, and with it the synthesis, is undetermined" in str(info.value)


def test_no_source_of_the_infinite_homography():
    """Squares turned at random, no room: planes, but no true parallel pair and no three
    directions. Refused — "no source" or, where weak cues do make a candidate, by its tests
    (measured: a chance "vanishing point" of a few square edges, which A∞ maps 3° off). The
    error carries the cues for a report of why."""
    r = render_room(room=False, objects=30)
    with pytest.raises(DegenerateConfiguration, match="planes: no source of A∞ applies|no candidate passes") as info:
        vsynth.from_images(r.image_i, r.image_j)
    cues = info.value.cues
    assert len(cues.matches) > 30 and not any(c.passed for c in cues.candidates)


def test_refusal_is_raised_or_flagged(room):
    r, _, _ = room
    with pytest.raises(UnreliableFit, match="no candidate passes") as info:
        vsynth.from_images(r.image_i, r.image_j, max_error=0.01, methods=("vp3",), replicates=4)
    assert info.value.cues.choice is not None and not info.value.cues.choice.passed
    fit, cues = vsynth.from_images(r.image_i, r.image_j, max_error=0.01, methods=("vp3",), refuse=False, replicates=4)
    assert fit is cues.choice.fit and "predicted error too large" in cues.choice.reason
    # no candidate passes in any of the 3 segmentations; the kept one (the first of equal errors)
    # is from segmentation 1, and the planes, labels and decisions shown are that one's
    assert cues.attempts == len(cues.segmentations) == 3 and cues.choice.attempt == 1
    assert cues.segmentation == 1 and cues.labels is cues.choice.arguments["plane"]
    assert cues.planes is cues.segmentations[0].planes and cues.decisions is cues.segmentations[0].decisions


@needs_data
def test_corridor_000_004_from_its_two_images():
    """The issue's target: corridor 000-004 from its two images alone, t = 0.5, VGG's own
    correspondences transferred and scored against Eq. 22 from the given cameras.
    Measured: 0.424 px (A∞ from the cameras: 0.394 px), predicted 0.49 px for those points."""
    from vsynth.datasets import VGGSet
    from vsynth.real import ground_truth

    data = VGGSet(CORRIDOR)
    images = [os.path.join(CORRIDOR, "images", f"bt.{v}.pgm") for v in ("000", "004")]
    fit, cues = vsynth.from_images(*images)
    corr = data.correspondences("000", "004")
    truth = ground_truth(data.metric_cameras[0], data.metric_cameras[4], data.metric_points[corr.ids], [0.5])[0]
    x_t = fit.transfer([0.5], corr.x_a, corr.x_b, dtype=np.float64)[0]
    rmse = np.sqrt(np.mean(np.sum((x_t - truth) ** 2, axis=1)))
    assert rmse <= 0.5 and cues.choice.passed
    _, predicted = cues.choice.assessment.predict(fit, corr.x_a, corr.x_b)
    assert 0.5 < np.sqrt(np.mean(predicted**2)) / rmse < 2.0


def test_progress_bars_are_closed_when_a_stage_fails(monkeypatch):
    """A DegenerateConfiguration mid-way (no SIFT keypoints) closes the progress bar it
    interrupts (a bar left open stays on the terminal)."""
    import tqdm

    opened, closed = [], []

    class Recorded(tqdm.tqdm):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            opened.append(self)

        def close(self):
            closed.append(self)
            super().close()

    monkeypatch.setattr(tqdm, "tqdm", Recorded)
    blank = np.full((240, 320), 90, np.uint8)
    with pytest.raises(DegenerateConfiguration, match="only 0 SIFT keypoints"):
        vsynth.from_images(blank, blank, progress=True)
    assert len(opened) == 1 and opened[0].n == 1 and closed[:1] == opened  # after "load", before SIFT ended


def test_of_the_refused_one_refused_for_its_error_ranks_before_an_unstable_one():
    from types import SimpleNamespace

    from vsynth.choice import rank
    from vsynth.confidence import Assessment

    def candidate(model_rmse, failed=0, tests=(), disagreement=0.0):
        none = np.zeros(0)
        a = Assessment(True, "", 0.5, model_rmse, model_rmse, 0.0, none, none, 0.2, list(tests), 24, failed).decide()
        return SimpleNamespace(passed=a.accepted, assessment=a, disagreement=disagreement)

    failing = SimpleNamespace(passed=False, name="rotation", chi2=30.0, limit=20.0, detail="")
    accepted, too_large = candidate(0.3), candidate(0.6)
    unstable, biased = candidate(0.2, failed=6), candidate(0.1, tests=[failing])
    order = sorted([unstable, biased, too_large, accepted], key=rank)
    assert order[:2] == [accepted, too_large] and not too_large.passed and not unstable.passed
    # of three or more passing, the one that agrees best with the others first, whatever its error
    apart, central = candidate(0.12, disagreement=2.4), candidate(0.19, disagreement=1.4)
    near = candidate(0.22, disagreement=1.7)
    assert sorted([apart, near, central], key=rank) == [central, near, apart]


def test_the_candidate_apart_from_two_that_agree_is_not_kept():
    """cross_check's disagreement: the median of a passing candidate's x(0.5) distances from
    the others' over their combined predicted errors, set where three or more pass; the one
    apart ranks last, though within the cross-check's allowance."""
    from types import SimpleNamespace

    from vsynth.choice import cross_check, rank

    rng = np.random.default_rng(5)
    x_i = rng.uniform(0, 500, (200, 2))

    class Fit:  # what cross_check reads of a fit: its transfer, and what structure_inliers reads
        def __init__(self, x_t):
            self.x_t, self.x_i, self.mu, self.inliers = x_t, x_i, np.ones(len(x_i)), np.ones(len(x_i), bool)

        def transfer(self, t, x_i, x_j, dtype):
            return self.x_t[None]

    base = x_i + 3.0
    shifts = [rng.normal(0, 0.03, base.shape), rng.normal(0, 0.03, base.shape), np.full(base.shape, 0.35)]
    out = []
    for k, d in enumerate(shifts):
        a = Assessment(True, "", 0.5, 0.2, 0.2, 0.0, np.zeros(0), np.zeros(0), 0.2, [], 24, 0).decide()
        out.append(SimpleNamespace(passed=True, fit=Fit(base + d), assessment=a, reason="", description=f"fit {k}",
                                   method="pln", disagreement=0.0))  # fmt: skip
    cross_check(out, x_i, x_i, [])
    assert all(c.passed for c in out) and max(out[0].disagreement, out[1].disagreement) < out[2].disagreement
    assert sorted(out, key=rank)[-1] is out[2]
    cross_check(out[:2], x_i, x_i, [])  # two: no disagreement to rank by
    assert out[0].disagreement == out[1].disagreement == 0.0


def test_a_verdict_near_the_error_limit_is_made_again_on_more_replicates():
    """Only an assessment whose replicates and tests pass, with its predicted model error
    in the band around max_error (wide below it: the bootstrap under-predicts), is borderline."""
    from types import SimpleNamespace

    from vsynth.choice import BORDERLINE_ABOVE, BORDERLINE_BELOW, borderline
    from vsynth.confidence import Assessment

    def assessment(model_rmse, failed=0, tests=()):
        none = np.zeros(0)
        return Assessment(True, "", 0.5, model_rmse, model_rmse, 0.0, none, none, 0.2, list(tests), 24, failed)

    limit = 0.5
    assert borderline(assessment(0.3), limit) and borderline(assessment(0.55), limit)
    assert not borderline(assessment(limit / BORDERLINE_BELOW * 0.99), limit)
    assert not borderline(assessment(limit * BORDERLINE_ABOVE * 1.01), limit)
    assert not borderline(assessment(0.5, failed=6), limit)  # unstable: refused whatever the error
    failing, passing = SimpleNamespace(passed=False, name="rotation"), SimpleNamespace(passed=True, name="rotation")
    assert not borderline(assessment(0.5, tests=[failing]), limit)  # a test fails
    assert borderline(assessment(0.5, tests=[passing]), limit)
    assert not borderline(None, limit)


def test_guided_matching_is_an_option_checked_first():
    """``guided`` is a flag, checked before any work; with it the room's cues rest on more
    matches (measured: 442 of the unguided pass, 485 guided; the fit itself is measured
    over the VGG pairs in docs/guided-matching.md)."""
    r = render_room()
    with pytest.raises(InvalidInput, match="guided"):
        vsynth.from_images(r.image_i, r.image_j, guided="yes")
    from vsynth.imagecues import find_cues

    plain, guided = find_cues(r.image_i, r.image_j, guided=False), find_cues(r.image_i, r.image_j)
    assert plain.matches.n_unguided is None and guided.matches.n_unguided == len(plain.matches)
    assert guided.inliers.sum() > plain.inliers.sum() and guided.sigma < 0.15
