"""``vsynth render``: a round trip on a small ray-cast scene, a VGG set, and the bad inputs
(one line on stderr, exit status 2, nothing written)."""

import os
import re

import imageio.v3 as iio
import numpy as np
import pytest

from vsynth import InvalidInput
from vsynth.cli import main
from vsynth.groundtruth import corridor_pair
from vsynth.render_cmd import blank_border, set_image

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "oxford_corridor")
SIZE = (96, 72)  # (W, H)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """SCENE.npz (exact correspondences and the cameras), the two views as PNGs and the exact
    flow i → j (.npy) of the ray-cast corridor at 96 × 72."""
    folder = tmp_path_factory.mktemp("render")
    pair = corridor_pair(3.7, SIZE, supersample=1)
    fit = pair.view_synthesis(n=100).fit
    paths = dict(scene=folder / "scene.npz", i=folder / "i.png", j=folder / "j.png", flow=folder / "flow.npy")
    np.savez(paths["scene"], x_i=fit.x_i, x_j=fit.x_j, P_i=pair.P_i, P_j=pair.P_j)
    iio.imwrite(paths["i"], pair.view_i.uint8())
    iio.imwrite(paths["j"], pair.view_j.uint8())
    np.save(paths["flow"], pair.flow_i2j.astype(np.float32))
    return pair, {k: str(v) for k, v in paths.items()}


def _render(scene, out, *extra, times=("-t", "0", "0.5", "1")):
    _, p = scene
    return main(["render", p["scene"], "--images", p["i"], p["j"], *times, "-o", str(out), *extra])


def test_round_trip_frames_of_a_scene_file(scene, tmp_path):
    pair, p = scene
    out = tmp_path / "frames"
    video = tmp_path / "sweep.gif"
    assert _render(scene, out, "--video", str(video)) == 0  # the sweep matcher
    names = sorted(os.listdir(out))
    assert names == ["frame_0000.png", "frame_0001.png", "frame_0002.png"]
    frames = [iio.imread(out / n) for n in names]
    W, H = SIZE
    assert all(f.shape == (H, W, 3) and f.dtype == np.uint8 for f in frames)
    # t = 0: every pixel of view i lands on itself with weight 1 (view j's weight is 0)
    np.testing.assert_array_equal(frames[0], pair.view_i.uint8())
    assert np.mean(np.abs(frames[2].astype(int) - pair.view_j.uint8()) <= 8) > 0.9  # t = 1: view j where seen
    assert len(iio.imread(video, index=None)) == 3
    assert not [n for n in os.listdir(tmp_path) if n.startswith(".vsynth-")]


def test_frames_evenly_spaced_into_an_existing_folder(scene, tmp_path, capsys):
    out = tmp_path / "frames"
    out.mkdir()
    (out / "notes.txt").write_text("kept")
    _, p = scene
    assert _render(scene, out, "--dense", "flow", "--flow", p["flow"], "--no-exposure", "--resample", "splat",
                   times=("--frames", "4")) == 0  # fmt: skip
    assert "exposure" not in capsys.readouterr().err  # left equal, unsaid
    assert sorted(os.listdir(out)) == ["frame_0000.png", "frame_0001.png", "frame_0002.png", "frame_0003.png",
                                       "notes.txt"]  # fmt: skip
    assert not [n for n in os.listdir(tmp_path) if n.startswith(".vsynth-")]


def test_out_dir_problems_are_found_before_any_frame_is_written(scene, tmp_path, capsys):
    out = tmp_path / "frames"
    out.mkdir()
    (out / "frame_0000.png").write_bytes(b"an earlier run's")
    (out / "frame_0001.png").mkdir()  # found before the fit, not after frame_0000.png was replaced
    assert _render(scene, out) == 2
    assert re.search(r"error: -o: .*frame_0001.png exists and is not a regular file", capsys.readouterr().err)
    assert (out / "frame_0000.png").read_bytes() == b"an earlier run's"
    (out / "frame_0001.png").rmdir()
    (out / "frame_0003.png").write_bytes(b"an earlier run's")  # three frames now: a mix of two runs
    assert _render(scene, out) == 2
    err = capsys.readouterr().err
    assert re.search(r"error: -o: .* holds 1 frame\(s\) this run would not write \(frame_0003.png", err), err
    assert sorted(os.listdir(out)) == ["frame_0000.png", "frame_0003.png"]
    assert not [n for n in os.listdir(tmp_path) if n.startswith(".vsynth-")]


def test_the_video_is_published_after_the_frames(scene, tmp_path, monkeypatch):
    import vsynth._io

    publish = vsynth._io._publish

    def failing(tmp, path):
        if path.endswith("frame_0000.png"):
            raise OSError(28, "No space left on device")
        publish(tmp, path)

    monkeypatch.setattr(vsynth._io, "_publish", failing)
    video = tmp_path / "v.gif"
    flow = ("--dense", "flow", "--flow", scene[1]["flow"])
    assert _render(scene, tmp_path / "frames", "--video", str(video), *flow) == 2  # an OSError: one line, status 2
    assert not video.exists() and not os.listdir(tmp_path / "frames")
    assert not [n for n in os.listdir(tmp_path) if n.startswith(".vsynth-")]


def test_a_huge_t_is_refused_before_the_matching(scene, tmp_path, capsys, monkeypatch):
    import vsynth.fields

    def no_matching(*args, **kwargs):
        raise AssertionError("the dense matching ran")

    monkeypatch.setattr(vsynth.fields, "dense_structure", no_matching)
    assert _render(scene, tmp_path / "frames", times=("-t", "0", "1e300")) == 2
    err = capsys.readouterr().err
    assert re.search(r"error: -t: M\^t or M\^\(t−1\) overflows at t = 1e\+300", err), err
    assert not os.path.exists(tmp_path / "frames")


def test_a_set_whose_path_has_glob_characters(paper, tmp_path):
    from conftest import write_vgg_set

    from vsynth.datasets import VGGSet

    folder = write_vgg_set(tmp_path / "set [1] *?", paper)
    os.makedirs(os.path.join(folder, "images"))
    image = np.arange(120, dtype=np.uint8).reshape(10, 12)
    iio.imwrite(os.path.join(folder, "images", "s.001.png"), image)
    data = VGGSet(folder)
    assert data.image_path("001") == os.path.join(folder, "images", "s.001.png")
    np.testing.assert_array_equal(set_image(data, "001"), image)  # (the glob was not escaped: "no image")
    np.testing.assert_array_equal(data.image("001"), image)
    assert data.image_path("000") is None and data.image("000") is None
    with pytest.raises(InvalidInput, match=r"--views: the set has no image of view '000' in .*set \[1\] \*\?"):
        set_image(data, "000")


def test_blank_border_rows_and_columns():
    a = np.full((6, 5, 3), 7, np.uint8)
    a[-2:] = 0  # two blank rows at the bottom (VGG Corridor's frame grabber)
    a[:, 0] = 0  # and a blank column
    a[2, 2] = 0  # a black pixel inside is image
    expected = np.zeros((6, 5), bool)
    expected[-2:] = expected[:, 0] = True
    np.testing.assert_array_equal(blank_border(a), expected)
    assert blank_border(np.zeros((3, 4), np.uint8)).all() and not blank_border(np.ones((3, 4))).any()


def test_blank_border_takes_broken_lines_too_but_not_image(rng):
    """A border line unlike its neighbours carries no image (VGG Corridor: its first column is
    noise beside the image, its last at half brightness); image lines, noise alike, stay."""
    ramp = np.add.outer(np.arange(40.0), np.arange(50.0)) * 2 + rng.normal(0, 1, (40, 50))
    a = np.clip(ramp, 0, 255).astype(np.uint8)
    assert not blank_border(a).any() and not blank_border(rng.integers(0, 256, (40, 50), dtype=np.uint8)).any()
    a[:, 0] = rng.integers(0, 256, 40)  # a broken first column
    a[:, -1] //= 2  # a last one at half the brightness
    a[-2:] = 0  # and two blank rows, then a broken row above them
    a[-3] = 255 - a[-4]
    expected = np.zeros(a.shape, bool)
    expected[:, 0] = expected[:, -1] = expected[-3:] = True
    np.testing.assert_array_equal(blank_border(a), expected)
    b = np.repeat(a[..., None], 3, axis=2)  # colour: the same lines
    np.testing.assert_array_equal(blank_border(b), expected)


def _bad_cases(scene, tmp_path):
    pair, p = scene
    text = tmp_path / "not_an_image.png"
    text.write_text("hello")
    grey = tmp_path / "grey.png"
    iio.imwrite(grey, (np.clip(pair.view_j.grey(), 0, 1) * 255 + 0.5).astype(np.uint8))
    small_i, small_j = tmp_path / "small_i.png", tmp_path / "small_j.png"
    iio.imwrite(small_i, pair.view_i.uint8()[:40, :50])
    iio.imwrite(small_j, pair.view_j.uint8()[:40, :50])
    big_j = tmp_path / "big_j.png"  # view j in a larger frame: the correspondences still lie inside it
    iio.imwrite(big_j, np.pad(pair.view_j.uint8(), ((0, 8), (0, 4), (0, 0))))
    wrong_flow = tmp_path / "flow.npy"
    np.save(wrong_flow, np.zeros((10, 10, 2), np.float32))
    nan_flow, bool_flow = tmp_path / "nan_flow.npy", tmp_path / "bool_flow.npy"
    np.save(nan_flow, np.where(np.arange(72 * 96 * 2).reshape(72, 96, 2) == 7, np.nan, 0.0))
    np.save(bool_flow, np.zeros((72, 96, 2), bool))
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    s = p["scene"]
    return [
        (["--images", str(text), p["j"]], "IMAGE_I: not a readable image"),
        (["--images", p["i"], str(tmp_path / "missing.png")], "IMAGE_J: no such file"),
        (["--images", p["i"], str(grey)], "IMAGE_J: 1 channel"),
        (["--images", str(small_i), str(small_j)], "x_i: .* correspondences lie outside IMAGE_I .* disagree"),
        (["--images", p["i"], str(big_j), "--dense", "dis"], "IMAGE_J: 100×80 pixels, IMAGE_I 96×72: --dense dis"),
        (
            ["--images", p["i"], p["j"], "--dense", "flow", "--flow", str(wrong_flow)],
            r"--flow: expected a flow of shape \(72, 96, 2\)",
        ),
        (["--images", p["i"], p["j"], "--dense", "flow"], "--dense flow: needs --flow"),
        (
            ["--images", p["i"], p["j"], "--dense", "flow", "--flow", str(nan_flow)],
            r"--flow: expected finite displacements, got nan at index \(0, 3, 1\)",
        ),
        (
            ["--images", p["i"], p["j"], "--dense", "flow", "--flow", str(bool_flow)],
            "--flow: expected real displacements \\(float or integer\\), got dtype bool",
        ),
        (["--images", p["i"], p["j"], "--flow", str(wrong_flow)], "--flow: given with --dense sweep"),
        (["--images", p["i"], p["j"], "--views", "0", "1"], "a scene file takes --images"),
        ([str(tmp_path / "no-such-set"), "--views", "000", "004"], "no-such-set: no such file or folder"),
        (["--images", p["i"], p["j"], "--video", str(tmp_path / "v.avi")], "--video: expected a .mp4 or .gif"),
        (["--images", p["i"], p["j"], "--frames", "0"], "argument --frames: expected a whole number from 1"),
        (["--images", p["i"], p["j"], "-t", "0", "--frames", "3"], "argument --frames: not allowed with argument -t"),
        (["--images", p["i"], p["j"], "-t", "nan"], "argument -t: expected a finite number"),
        (["--images", p["i"], p["j"], "-o", str(a_file)], "argument -o/--out: .* exists and is not a directory"),
        (["--images", p["i"], p["j"], "-o", str(a_file / "out")], "argument -o/--out: .* cannot be created"),
        (["--images", p["i"], p["j"], "--video", str(tmp_path)], "argument --video: .* is a directory"),
        (["--images", p["i"], p["j"], "--method", "vp3"], "vp3|vanishing"),
        (["--images", p["i"], p["j"], "--resample", "bicubic"], "argument --resample: invalid choice: 'bicubic'"),
        ([str(tmp_path), "--views", "000", "004"], "not a VGG multi-view set folder"),
    ], s


def test_bad_inputs_fail_cleanly(scene, tmp_path, capsys):
    cases, scene_path = _bad_cases(scene, tmp_path)
    before = set(os.listdir(tmp_path))
    for args, message in cases:
        out = tmp_path / "out"
        if "-o" in args:
            k = args.index("-o")
            out, args = args[k + 1], args[:k] + args[k + 2 :]
        target = [scene_path] if args[0].startswith("--") else []
        times = [] if "--frames" in args or "-t" in args else ["-t", "0.5"]
        assert main(["render", *target, *args, *times, "-o", str(out)]) == 2, message
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and err.startswith("vsynth: error: "), err
        assert re.search(message, err), (message, err)
        assert set(os.listdir(tmp_path)) == before, (message, set(os.listdir(tmp_path)) - before)


@pytest.mark.skipif(not os.path.isdir(DATA), reason="the VGG Corridor set is not at ../shared/data/oxford_corridor")
def test_a_vgg_set_with_its_model_and_exposure_on_one_line_each(tmp_path, capsys):
    out = tmp_path / "frames"
    assert main(["render", DATA, "--views", "000", "004", "-t", "1", "0", "--dense", "dis", "-o", str(out)]) == 0
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("vsynth:")]
    assert len(err) == 2 and re.match(r"vsynth: model: A∞ from .*\((pln|plnvp|ppm), refined\)", err[0]), err
    assert re.match(r"vsynth: exposure: view j ≈ 0\.9[0-9]+ × view i -[0-9.]+ grey levels", err[1]), err  # 004: darker
    frames = [iio.imread(out / n) for n in sorted(os.listdir(out))]
    assert len(frames) == 2 and all(f.shape == (512, 512) and f.dtype == np.uint8 for f in frames)
    image_000 = iio.imread(os.path.join(DATA, "images", "bt.000.pgm"))
    image = ~blank_border(image_000)  # its last two rows are blank, its first and last columns broken:
    assert image.sum() == 510 * 510  # they take no part, push–pull fills them
    np.testing.assert_array_equal(frames[1][image], image_000[image])  # the order given: t = 1, then t = 0
