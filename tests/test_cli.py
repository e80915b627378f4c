import csv
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import TIMES, write_scene

from vsynth.cli import main


@pytest.mark.parametrize("method", ["ppm", "vp3", "plnvp", "pln"])
def test_synth_writes_the_documented_keys(tmp_path, paper, method):
    scene = write_scene(tmp_path / "scene.npz", paper.observe(0.0))
    out = tmp_path / "out.npz"
    assert main(["synth", scene, "-t", *map(str, TIMES), "-o", str(out), "--method", method, "--dtype", "float64"]) == 0
    with np.load(out) as r:
        assert r["x_t"].shape == (len(TIMES), 411, 2) and r["t"].tolist() == list(TIMES)
        assert (
            r["mu"].shape == (411,) and r["A_inf"].shape == (3, 3) and r["M"].shape == (4, 4) and r["F"].shape == (3, 3)
        )
        assert str(r["method"]) == method
        assert np.abs(r["x_t"] - paper.ground_truth(TIMES)).max() < 1e-6


def test_synth_picks_the_strongest_source(tmp_path, paper):
    scene = write_scene(tmp_path / "scene.npz", paper.observe(0.0), drop=("P_i", "P_j"))
    out = tmp_path / "out.npz"
    assert main(["synth", scene, "-t", "0.5", "-o", str(out), "--motion", "correspondences"]) == 0
    with np.load(out) as r:
        assert str(r["method"]) == "pln" and str(r["motion"]) == "correspondences"
        assert r["x_t"].dtype == np.float32


@pytest.mark.parametrize("refine", [False, True])
def test_synth_points_writes_the_mu_that_made_x_t(tmp_path, paper, refine):
    """--points: x_t is Eq. 29 of the μ written (float32 storage), not of a μ recomputed in
    float32 from correspondences corrected again in float32."""
    from vsynth import ViewSynthesis
    from vsynth.dense import transfer_points
    from vsynth.scenefile import load_scene

    obs = paper.observe(0.5, np.random.default_rng(4))
    scene = write_scene(tmp_path / "scene.npz", obs, drop=("P_i", "P_j"), refine=np.bool_(refine))
    pts = tmp_path / "pts.npz"
    np.savez(pts, x_i=obs.x_i[:50] + 0.3, x_j=obs.x_j[:50] - 0.2)
    out = tmp_path / "out.npz"
    assert main(["synth", scene, "-t", "0.25", "0.5", "-o", str(out), "--points", str(pts)]) == 0
    args = load_scene(scene)
    vs = ViewSynthesis.fit(args.pop("x_i"), args.pop("x_j"), **({"seed": 0} if refine else {}), **args)
    with np.load(out) as r, np.load(pts) as p:
        p_i = vs.correct(p["x_i"], p["x_j"], dtype=np.float64)[0] if refine else p["x_i"]
        assert np.array_equal(r["M"], vs.M) and r["x_t"].dtype == np.float32
        assert np.array_equal(r["x_t"], transfer_points(r["M"], p_i, r["mu"], r["t"], dtype=np.float32))


def bad_scenes(obs):
    nan = obs.x_j.copy()
    nan[7, 0] = np.nan
    return [
        (dict(drop=("x_j",)), "missing key 'x_j'"),
        (dict(x_i=obs.x_i[:, :1]), r"x_i: expected shape \(N, 2\)"),
        (dict(x_j=nan), "x_j: contains NaN"),
        (dict(x_i=obs.x_i[:5], x_j=obs.x_j[:5], plane=obs.plane[:5]), "x_i: at least 8"),
        (dict(x_i=np.repeat(obs.x_i[:4], 3, 0), x_j=np.repeat(obs.x_j[:4], 3, 0), plane=obs.plane[:12]), "distinct"),
        (dict(parallel=np.array([[0, 1], [2, 9]])), "label 9 names no plane"),
        (dict(plane=obs.plane[:10]), "plane: expected shape"),
        (dict(reference=np.int64(0), drop=("P_i", "P_j")), "reference: correspondence 0 lies on plane 0"),
        (dict(reference=np.array([1.5])), "reference: expected one integer"),
        (dict(vp_i=obs.vp_i[1:], vp_j=obs.vp_j[1:], drop=("P_i", "P_j", "parallel")), "'plnvp' needs|no source"),
        (dict(foo=np.zeros(3)), "unknown key"),
    ]


def test_bad_scenes_fail_cleanly(tmp_path, paper, capsys):
    obs = paper.observe(0.0)
    for k, (spec, message) in enumerate(bad_scenes(obs)):
        spec = dict(spec)
        scene = write_scene(tmp_path / f"bad{k}.npz", obs, drop=spec.pop("drop", ()), **spec)
        out = tmp_path / f"out{k}.npz"
        method = ["--method", "plnvp"] if "plnvp" in message else []
        assert main(["synth", scene, "-t", "0.5", "-o", str(out), *method]) == 2, message
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and err.startswith("vsynth: error: "), err
        assert __import__("re").search(message, err), (message, err)
        assert not out.exists() and not [p for p in os.listdir(tmp_path) if p.startswith(".vsynth-")]


def test_degenerate_scene_and_unreadable_file(tmp_path, paper, capsys):
    obs = paper.observe(0.0)
    scene = write_scene(tmp_path / "vp.npz", obs, vp_i=obs.vp_i[1:], vp_j=obs.vp_j[1:])
    assert main(["synth", scene, "-t", "0.5", "-o", str(tmp_path / "o.npz"), "--method", "plnvp"]) == 2
    assert "lies on the planes" in capsys.readouterr().err
    (tmp_path / "junk.npz").write_text("not a zip")
    assert main(["synth", str(tmp_path / "junk.npz"), "-t", "0.5", "-o", str(tmp_path / "o.npz")]) == 2
    assert "not an .npz archive" in capsys.readouterr().err
    assert main(["synth", str(tmp_path / "missing.npz"), "-t", "0.5", "-o", str(tmp_path / "o.npz")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert not (tmp_path / "o.npz").exists()


def test_demo_writes_csv_and_png(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--trials", "3", "--device", "cpu"]) == 0
    printed = capsys.readouterr().out
    assert "ppm" in printed and "pln" in printed and "1.00" in printed
    with open(tmp_path / "demo_rmse.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4 * 11 and {r["method"] for r in rows} == {"ppm", "vp3", "plnvp", "pln"}
    assert all(float(r["rmse_px"]) > 0 for r in rows if int(r["trials_ok"]) > 0)
    assert (tmp_path / "demo_rmse.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_demo_where_every_trial_of_a_method_fails_writes_no_nan(tmp_path, capsys):
    """σ = 20 px, one trial: pln fails; its RMSE is "—" in the table and empty in the CSV."""
    assert main(["demo", "--out", str(tmp_path), "--trials", "1", "--sigma", "20", "--device", "cpu"]) == 0
    printed = capsys.readouterr().out
    text = (tmp_path / "demo_rmse.csv").read_text()
    assert "nan" not in printed.lower() and "nan" not in text.lower()
    failed = [r for r in csv.DictReader(text.splitlines()) if int(r["trials_ok"]) == 0]
    assert failed and all(r["rmse_px"] == "" and r["mean_px"] == "" for r in failed) and "—" in printed


def test_console_script_is_installed(tmp_path, paper):
    """The installed entry point (not just main()): exit status 2 and one line on stderr."""
    scene = write_scene(tmp_path / "scene.npz", paper.observe(0.0), drop=("x_i",))
    exe = os.path.join(os.path.dirname(sys.executable), "vsynth")
    r = subprocess.run(
        [exe, "synth", scene, "-t", "0.5", "-o", str(tmp_path / "o.npz")], capture_output=True, text=True
    )
    assert r.returncode == 2
    errors = [line for line in r.stderr.splitlines() if line.startswith("vsynth")]
    assert errors == ["vsynth: error: scene.npz: missing key 'x_i'"] and "Traceback" not in r.stderr
