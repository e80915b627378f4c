"""The benchmark runs end to end (tiny sizes; nothing here asserts on time)."""

import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_bench_writes_json(tmp_path):
    sys.path.insert(0, ROOT)
    try:
        from bench.__main__ import main
    finally:
        sys.path.remove(ROOT)
    out = tmp_path / "r.json"
    main(["--device", "cpu", "--sizes", "2000", "--ks", "1", "3", "--budget", "0.01", "--out", str(out)])
    result = json.loads(out.read_text())
    rows = result["rows"]
    assert {r["op"] for r in rows} == {"mu", "transfer", "correction"} and {r["K"] for r in rows} == {0, 1, 3}
    impls = {r["impl"] for r in rows}
    assert {"vsynth-warp", "vsynth-warp-columns", "numpy-float32", "numpy-float64", "copy"} <= impls
    for r in rows:
        assert r["seconds"] > 0 and r["GBps"] > 0 and r["bytes_per_point"] in (20, 36, 32)
    assert result["device"] == "cpu" and "warp" in result["versions"]


def test_api_bench_writes_json(tmp_path):
    sys.path.insert(0, ROOT)
    try:
        from bench.__main__ import main
    finally:
        sys.path.remove(ROOT)
    out = tmp_path / "a.json"
    main(["--api", "--sizes", "3000", "--ks", "1", "3", "--budget", "0.01", "--out", str(out)])
    rows = json.loads(out.read_text())["rows"]
    assert [(r["op"], r["K"]) for r in rows] == [("mu", 0), ("transfer", 1), ("transfer", 3), ("correction", 0)]
    for r in rows:
        assert {"vsynth", "kernel", "numpy-float32"} <= set(r["seconds"]) and r["extra_bytes"] < 1 << 20


def test_render_images_bench_runs(tmp_path):
    sys.path.insert(0, ROOT)
    try:
        from bench.render_images import main
    finally:
        sys.path.remove(ROOT)
    out = tmp_path / "r.json"
    main(["--device", "cpu", "--sizes", "32x24", "--frames", "3", "--json", str(out)])
    rows = json.loads(out.read_text())["rows"]
    assert {(r["channels"], r["views"], r["threads"]) for r in rows} == {
        (c, v, k) for c in (1, 3) for v in (1, 2) for k in (1, 2)
    }
    assert all(r["fps"] > 0 and r["bytes"] > 0 and r["copy_ms"] > 0 for r in rows)


def test_splat_quality_bench_runs(capsys):
    sys.path.insert(0, ROOT)
    try:
        from bench.splat_quality import main
    finally:
        sys.path.remove(ROOT)
    main(["--size", "64", "48", "--setups", "corridor_3.7", "--tolerances", "0.02"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("corridor_3.7 64×48") and len(lines) == 7  # gathered, splatted: 2 rows each
    assert all(len(line.split("/")) == 4 for line in lines[2:])  # three times, whole / seen
