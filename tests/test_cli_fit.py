"""``vsynth fit`` and ``vsynth synth --points``: two photographs to SCENE.npz and back."""

import os

import imageio.v3 as iio
import numpy as np
import pytest

from vsynth import InvalidInput
from vsynth.cli import main
from vsynth.render_cmd import fit_scene
from vsynth.texscene import render_room


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    folder = tmp_path_factory.mktemp("photos")
    r = render_room()
    paths = [str(folder / "i.png"), str(folder / "j.jpg")]
    iio.imwrite(paths[0], r.image_i)
    iio.imwrite(paths[1], r.image_j, quality=97)  # another format, slightly lossy
    return r, paths


def test_fit_without_guided_matching_fits_the_first_matches(photos, tmp_path):
    _, (img_i, img_j) = photos
    scene, report = tmp_path / "scene.npz", tmp_path / "report"
    assert main(["fit", img_i, img_j, "-o", str(scene), "--report", str(report), "--quiet", "--no-guided"]) == 0
    text = (report / "report.md").read_text()
    assert "matches after the ratio test and the mutual check" in text and "(guided)" not in text


def _leftovers(folder):
    return [p for p in os.listdir(folder) if p.startswith(".vsynth-")]


def test_fit_then_synth_reproduces_the_fit(photos, tmp_path, capsys):
    r, (img_i, img_j) = photos
    scene, report = tmp_path / "scene.npz", tmp_path / "report"
    assert main(["fit", img_i, img_j, "-o", str(scene), "--report", str(report), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "predicted RMSE of x(0.5)" in printed
    assert (report / "cues.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = (report / "report.md").read_text()
    assert "## Sources of A∞ tried" in text and "**kept**" in text and "## Where the time went" in text
    assert "along the epipolar lines of their F (guided)" in text and "upper 95 % bound" in text
    assert f"Command: `vsynth fit {img_i} {img_j} -o {scene} --report {report} --quiet`" in text  # main's argv
    with np.load(scene) as s:
        assert str(s["method"]) in ("pln", "plnvp", "vp3") and bool(s["refine"]) and bool(s["cue_accepted"])
        assert s["x_i"].shape == s["x_j"].shape and s["plane"].shape == (len(s["x_i"]),)
        A_fit, M_fit = s["cue_A_inf"], s["cue_M"]
        n = len(s["x_i"])
    out = tmp_path / "out.npz"
    assert main(["synth", str(scene), "-t", "0.5", "-o", str(out), "--dtype", "float64"]) == 0
    with np.load(out) as o:
        assert np.array_equal(o["A_inf"], A_fit) and np.array_equal(o["M"], M_fit)  # the same fit, bit for bit
        assert o["x_t"].shape == (1, n, 2) and o["F"].shape == (3, 3) and o["mu"].shape == (n,)
    # vsynth render on the scene file reproduces it too (its method, refine and seed keys)
    shape = r.image_i.shape[:2]
    assert np.array_equal(fit_scene(str(scene), shape, shape).A_inf, A_fit)
    frames = tmp_path / "frames"
    argv = ["render", str(scene), "--images", img_i, img_j, "--frames", "2", "-o", str(frames), "--dense", "dis"]
    assert main(argv) == 0
    assert sorted(os.listdir(frames)) == ["frame_0000.png", "frame_0001.png"]
    # --points: the scene's exact correspondences, their own μ, against Eq. 22
    sc = r.scene
    pts = tmp_path / "pts.npz"
    np.savez(pts, x_i=sc.project(sc.points, sc.P_i), x_j=sc.project(sc.points, sc.P_j))
    out = tmp_path / "out_points.npz"
    assert main(["synth", str(scene), "-t", "0.5", "-o", str(out), "--points", str(pts), "--dtype", "float64"]) == 0
    with np.load(out) as o:
        assert o["x_t"].shape == (1, len(sc.points), 2) and o["mu"].shape == (len(sc.points),)
        err = np.linalg.norm(o["x_t"][0] - sc.ground_truth([0.5])[0], axis=1)
        assert np.sqrt(np.mean(err**2)) < 0.1  # measured 0.045 px (a JPEG image j: 0.05)
        assert np.all(o["mu"] > 0)  # every point in front of both cameras
    assert not _leftovers(tmp_path)


@pytest.mark.parametrize("stage", ["plot_cues", "report_text"])
def test_report_failure_leaves_nothing(photos, tmp_path, monkeypatch, capsys, stage):
    """An interrupt while the report is written, after the fit: neither SCENE.npz nor the
    report folder appears, and no temporary is left. The largest seed: its bootstrap fits (it
    was "unstable") and SCENE.npz's seed is made (an int64 overflowed) before the report fails."""
    import vsynth.fitreport as fitreport

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(fitreport, "_save_cues_figure" if stage == "plot_cues" else "report_text", interrupted)
    _, (img_i, img_j) = photos
    scene, report = tmp_path / "scene.npz", tmp_path / "report"
    argv = ["fit", img_i, img_j, "-o", str(scene), "--report", str(report), "--quiet", "--seed", str(2**64 - 1)]
    assert main(argv) == 130
    assert capsys.readouterr().err.strip().count("\n") == 0
    assert not scene.exists() and not report.exists() and not _leftovers(tmp_path)


def test_bad_points_file(photos, tmp_path, capsys):
    _, (img_i, img_j) = photos
    scene = tmp_path / "scene.npz"
    x = np.zeros((5, 2))
    np.savez(tmp_path / "one.npz", x_i=x)
    np.savez(
        scene, x_i=np.random.default_rng(0).random((20, 2)) * 100, x_j=np.random.default_rng(1).random((20, 2)) * 100
    )
    for points, message in ((tmp_path / "none.npz", "no such file"), (tmp_path / "one.npz", "missing key 'x_j'")):
        out = tmp_path / "out.npz"
        assert main(["synth", str(scene), "-t", "0.5", "-o", str(out), "--points", str(points)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("vsynth: error: --points") and message in err and "\n" not in err
        assert not out.exists()


def test_bad_photographs_fail_cleanly(photos, tmp_path, capsys):
    r, (img_i, img_j) = photos
    (tmp_path / "junk.png").write_bytes(b"no image here")
    half = tmp_path / "half.png"
    iio.imwrite(half, r.image_j[::2, ::2])
    blank = tmp_path / "blank.png"
    iio.imwrite(blank, np.full((480, 640), 90, np.uint8))
    turned = render_room(poses=(((0.0, 0.0, 0.8), (0.3, 0.0, 8.0)), ((0.0, 0.0, 0.8), (-0.4, 0.1, 8.0))))
    rot_i, rot_j = tmp_path / "rot_i.png", tmp_path / "rot_j.png"
    iio.imwrite(rot_i, turned.image_i)
    iio.imwrite(rot_j, turned.image_j)
    cases = [
        ([str(tmp_path / "none.png"), img_j], "image_i: .*no such file"),
        ([img_i, str(tmp_path / "junk.png")], "image_j: .*not a readable image"),
        ([img_i, str(half)], "image_j: 320×240 pixels, image_i 640×480"),
        ([str(blank), str(blank)], "only 0 SIFT keypoints"),
        ([str(rot_i), str(rot_j)], "motion: one homography explains"),
    ]
    for k, (images, message) in enumerate(cases):
        scene, report = tmp_path / f"scene{k}.npz", tmp_path / f"report{k}"
        assert main(["fit", *images, "-o", str(scene), "--report", str(report), "--quiet"]) == 2, message
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and err.startswith("vsynth: error: "), err
        assert __import__("re").search(message, err), (message, err)
        assert not scene.exists() and not report.exists() and not _leftovers(tmp_path)


def test_an_output_that_is_an_input_is_refused(photos, tmp_path, capsys):
    """fit -o onto an image, synth -o onto its scene or --points file, render --video onto an
    image: refused (exit 2, one line), the input left as it was."""
    _, (img_i, img_j) = photos
    x = np.random.default_rng(0).random((30, 2)) * 100
    scene, video = tmp_path / "scene.npz", tmp_path / "clip.gif"
    np.savez(scene, x_i=x, x_j=x + 1)
    points = tmp_path / "pts.npz"
    np.savez(points, x_i=x, x_j=x + 1)
    video.write_bytes(b"GIF89a")  # an input that happens to be a .gif
    before = {p: open(p, "rb").read() for p in (img_i, scene, points, video)}
    frames = str(tmp_path / "f")
    cases = [
        (["fit", img_i, img_j, "-o", img_i, "--quiet"], "-o"),
        (["synth", str(scene), "-t", "0.5", "-o", str(tmp_path / ".." / tmp_path.name / "scene.npz")], "-o"),
        (["synth", str(scene), "-t", "0.5", "-o", str(points), "--points", str(points)], "-o"),
        (["render", str(scene), "--images", str(video), img_j, "-t", "0.5", "-o", frames, "--video", str(video)],
         "--video"),
    ]  # fmt: skip
    for argv, name in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"vsynth: error: {name}: ") and "is also an input" in err and "\n" not in err, err
    assert all(open(p, "rb").read() == b for p, b in before.items())
    assert not os.path.exists(frames)


def test_scene_seed_beyond_int64_round_trips(tmp_path):
    """vsynth fit writes the seed as uint64 (seeds up to 2⁶⁴ − 1; int64 overflowed at 2⁶³) and
    synth's reader takes it back."""
    from vsynth.scenefile import load_scene

    x = np.random.default_rng(0).random((20, 2)) * 100
    np.savez(tmp_path / "s.npz", x_i=x, x_j=x + 1, seed=np.uint64(2**64 - 1), refine=np.bool_(True))
    assert load_scene(str(tmp_path / "s.npz"))["seed"] == 2**64 - 1
    np.savez(tmp_path / "n.npz", x_i=x, x_j=x + 1, seed=np.int64(-3))  # refused even where unused (no refine)
    with pytest.raises(InvalidInput, match="seed: expected"):
        load_scene(str(tmp_path / "n.npz"))
