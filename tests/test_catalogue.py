"""Issue 13's catalogue: every class of bad input it lists, each case named, through the
in-process CLI entry point (``vsynth.cli.main``) and the Python API.

A CLI case ends with exit status 0 (legitimate input) or 2 with exactly one stderr line
``vsynth: error: …`` matching the case's pattern (which names the key or the option), and
nothing written: the folder holds the same files after a refused run as before it (no
output, no temporary). An API case raises ``InvalidInput`` whose message starts with the
argument's name — never a bare TypeError / ValueError / OverflowError.

Classes (the issue's bullets): ``crash`` a valid scene crashed; ``file`` files that are no
well-formed npz; ``output`` output paths that cannot be written; ``segments`` empty and 0-d
segment arrays; ``option`` option values; ``real`` the VGG folder of ``vsynth real``;
``dtype`` arrays that are not real numbers; ``sentinel`` -1 used as a plane; ``nonsense``
values that make no sense (σ, counts, devices, magnitudes); ``stderr`` more than one line
on stderr (argparse's usage, negative numbers as values, numeric warnings); ``absent``
empty optional arrays; ``api`` the Python API. Interrupts and Warp's native lines need
separate processes: tests/test_cliruntime.py.
"""

from __future__ import annotations

import os
import re
import tempfile
from dataclasses import dataclass

import numpy as np
import pytest
from conftest import npy_member, scene_arrays, write_members, write_vgg_set

from vsynth import ViewSynthesis
from vsynth.cli import main
from vsynth.errors import InvalidInput


def _unwritable_dir() -> str | None:
    """A folder this process cannot create files in (root writes anywhere but /sys, /proc)."""
    for d in ("/sys", "/proc", "/"):
        try:
            os.close(tempfile.mkstemp(dir=d)[0])
        except OSError:
            return d
    return None


UNWRITABLE = _unwritable_dir()


@dataclass(frozen=True)
class Case:
    name: str
    klass: str
    build: object  # (tmp folder, observation) -> argv
    status: int = 2
    pattern: str = ""  # the stderr line matches "vsynth: error: .*pattern"


def _scene(tmp, obs, name="scene.npz", drop=(), **changes) -> str:
    path = os.path.join(tmp, name)
    np.savez(path, **scene_arrays(obs, drop, **changes))
    return path


def _synth(scene_path, *options, out="out.npz"):
    return ["synth", scene_path, "-t", "0.5", "-o", os.path.join(os.path.dirname(scene_path), out), *options]


def synth_case(name, klass, status=2, pattern="", options=(), drop=(), **changes):
    return Case(name, klass, lambda tmp, obs: _synth(_scene(tmp, obs, drop=drop, **changes), *options), status, pattern)


def _fit(tmp, *options):
    """``vsynth fit`` of two images (which a refused option never reads); ``@name`` in the
    options is the path of ``name`` in the case's folder (``@scene.npz``: an existing file)."""
    paths = [os.path.join(tmp, name) for name in ("i.png", "j.png", "scene.npz")]
    for path in paths:
        open(path, "wb").close()
    options = [os.path.join(tmp, o[1:]) if o.startswith("@") else o for o in options]
    out = [] if "-o" in options else ["-o", os.path.join(tmp, "fit.npz")]
    return ["fit", paths[0], paths[1], *out, *options]


def fit_case(name, pattern, *options):
    return Case(name, "option", lambda tmp, obs: _fit(tmp, *options), pattern=pattern)


def members_case(name, pattern, **members):
    return Case(name, "file", lambda tmp, obs: _synth(write_members(os.path.join(tmp, "m.npz"), **members)),
                pattern=pattern)  # fmt: skip


def _raw(tmp, name, data: bytes) -> str:
    path = os.path.join(tmp, name)
    with open(path, "wb") as f:
        f.write(data)
    return path


def _valid_npz_bytes(obs) -> bytes:
    import io

    buf = io.BytesIO()
    np.savez(buf, **scene_arrays(obs))
    return buf.getvalue()


HEADER = npy_member(np.arange(20.0).reshape(10, 2))  # a valid .npy member, (10, 2) float64

FILE_CASES = [
    Case("npy_given_for_npz", "file", lambda tmp, obs: _synth(_npy(tmp, obs)), pattern=r"a \.npy array, not an \.npz"),
    members_case("corrupt_member_header", r"x_i: not a valid \.npy member", x_i=HEADER[:12] + b"(((((" + HEADER[17:]),
    members_case("truncated_member_header", r"x_i: not a valid \.npy member", x_i=HEADER[:40]),
    members_case("member_without_magic", r"x_i: not a valid \.npy member", x_i=b"garbage" * 10),
    members_case("empty_member", r"x_i: not a valid \.npy member", x_i=b""),
    members_case(
        "shape_beyond_the_file",
        r"x_i: declares shape \(999999999999, 2\)",
        x_i=HEADER.replace(b"(10, 2)", b"(999999999999, 2)"),
    ),  # fmt: skip
    members_case(
        "shape_beyond_the_member",
        r"x_i: declares shape \(50, 2\) .* but holds",
        x_i=HEADER.replace(b"(10, 2)", b"(50, 2)"),
    ),  # fmt: skip
    members_case("negative_shape", r"x_i: not a valid \.npy member", x_i=HEADER.replace(b"(10, 2)", b"(-10, 2)")),
    Case("not_a_zip", "file", lambda tmp, obs: _synth(_raw(tmp, "j.npz", b"not a zip at all")), pattern="not an .npz"),
    Case("empty_file", "file", lambda tmp, obs: _synth(_raw(tmp, "e.npz", b"")), pattern="not an .npz"),
    Case(
        "truncated_zip",
        "file",
        lambda tmp, obs: _synth(_raw(tmp, "t.npz", _valid_npz_bytes(obs)[:3000])),
        pattern=r"t\.npz",
    ),  # fmt: skip
    Case("scene_is_a_directory", "file", lambda tmp, obs: _synth(_mkdir(tmp, "d.npz")), pattern="is a directory"),
    Case("missing_scene", "file", lambda tmp, obs: _synth(os.path.join(tmp, "missing.npz")), pattern="no such file"),
    synth_case("unknown_key", "file", pattern="unknown key", foo=np.zeros(3)),
    synth_case("missing_key", "file", pattern="missing key 'x_j'", drop=("x_j",)),
]


def _npy(tmp, obs) -> str:
    path = os.path.join(tmp, "scene.npy")
    np.save(path, obs.x_i)
    return path


def _mkdir(tmp, name) -> str:
    path = os.path.join(tmp, name)
    os.makedirs(path)
    return path


def _file(tmp, name) -> str:
    return _raw(tmp, name, b"a file")


OUT = "argument -o/--out: "
OUTPUT_CASES = [
    Case(
        "out_missing_folder",
        "output",
        lambda tmp, obs: _synth(_scene(tmp, obs), out="no/such/dir/o.npz"),
        pattern=OUT + "the folder .* does not exist",
    ),  # fmt: skip
    Case(
        "out_is_a_directory",
        "output",
        lambda tmp, obs: _synth(_scene(tmp, obs), out=os.path.basename(_mkdir(tmp, "o"))),
        pattern=OUT + ".* is a directory",
    ),  # fmt: skip
    Case(
        "out_trailing_separator",
        "output",
        lambda tmp, obs: _synth(_scene(tmp, obs), out="o.npz/"),
        pattern=OUT + ".* is a directory",
    ),  # fmt: skip
    Case(
        "out_empty_string",
        "output",
        lambda tmp, obs: ["synth", _scene(tmp, obs), "-t", "0.5", "-o", ""],
        pattern=OUT + "expected a path, got an empty one",
    ),  # fmt: skip
    Case(
        "out_special_file",
        "output",
        lambda tmp, obs: ["synth", _scene(tmp, obs), "-t", "0.5", "-o", os.devnull],
        pattern=OUT + ".* is not a regular file",
    ),  # fmt: skip
    Case(
        "out_unwritable",
        "output",
        lambda tmp, obs: ["synth", _scene(tmp, obs), "-t", "0.5", "-o", f"{UNWRITABLE}/vsynth-o.npz"],
        pattern=OUT + "cannot write in",
    ),  # fmt: skip
    Case(
        "demo_out_is_a_file",
        "output",
        lambda tmp, obs: ["demo", "--trials", "1", "--out", _file(tmp, "f")],
        pattern="argument --out: .* exists and is not a directory",
    ),  # fmt: skip
    Case(
        "demo_out_unwritable",
        "output",
        lambda tmp, obs: ["demo", "--trials", "1", "--out", f"{UNWRITABLE}/d"],
        pattern="argument --out: cannot write in",
    ),  # fmt: skip
    Case(
        "demo_out_under_a_file",
        "output",
        lambda tmp, obs: ["demo", "--trials", "1", "--out", os.path.join(_file(tmp, "f"), "d")],
        pattern="argument --out: .* is not a directory",
    ),  # fmt: skip
    Case(
        "demo_out_csv_is_a_directory",
        "output",
        lambda tmp, obs: ["demo", "--trials", "1", "--out", os.path.dirname(_mkdir(tmp, "d/demo_rmse.csv"))],
        pattern="argument --out: .*demo_rmse.csv exists and is not a regular file",
    ),  # fmt: skip
    Case(
        "experiment_out_is_a_file",
        "output",
        lambda tmp, obs: ["experiment", "fig6", "--trials", "1", "--out", _file(tmp, "f")],
        pattern="argument --out: .* exists and is not a directory",
    ),  # fmt: skip
    Case(
        "experiment_out_md_is_a_directory",
        "output",
        lambda tmp, obs: ["experiment", "fig7a", "--trials", "1", "--out", os.path.dirname(_mkdir(tmp, "e/fig7a.md"))],
        pattern="out: .*fig7a.md exists and is not a regular file",
    ),  # fmt: skip
    Case(
        "real_out_unwritable",
        "output",
        lambda tmp, obs: _real(tmp, "--out", f"{UNWRITABLE}/r"),
        pattern="argument --out: cannot write in",
    ),  # fmt: skip
    Case(
        "real_out_is_a_file",
        "output",
        lambda tmp, obs: _real(tmp, "--out", _file(tmp, "f")),
        pattern="argument --out: .* exists and is not a directory",
    ),  # fmt: skip
]

SEGMENT_CASES = [
    synth_case(
        "empty_segments_are_absent",
        "segments",
        0,
        options=("--method", "vp3"),
        vp_segments_i=np.zeros((0, 2, 2, 2)),
        vp_segments_j=np.zeros((0, 2, 2, 2)),
    ),  # fmt: skip
    synth_case(
        "zero_d_segments",
        "segments",
        pattern="vp_segments_i: expected V sets",
        vp_segments_i=np.array(1.0),
        vp_segments_j=np.array(1.0),
    ),  # fmt: skip
    synth_case(
        "three_d_segments",
        "segments",
        pattern="vp_segments_i: expected V sets",
        vp_segments_i=np.ones((3, 2, 2)),
        vp_segments_j=np.ones((3, 2, 2)),
    ),  # fmt: skip
    synth_case(
        "segments_of_one_view",
        "segments",
        pattern="vp_segments_i, vp_segments_j: give the segments of both",
        vp_segments_i=np.ones((3, 2, 2, 2)),
    ),  # fmt: skip
    synth_case(
        "segments_of_zero_length",
        "segments",
        pattern=r"vp_segments_i\[0\]: segment 0 has zero length",
        vp_segments_i=np.ones((3, 2, 2, 2)),
        vp_segments_j=np.ones((3, 2, 2, 2)),
    ),  # fmt: skip
    synth_case(
        "segments_nan",
        "segments",
        pattern=r"vp_segments_j\[0\]: contains NaN",
        vp_segments_i=np.arange(24.0).reshape(3, 2, 2, 2),
        vp_segments_j=np.full((3, 2, 2, 2), np.nan),
    ),  # fmt: skip
]

OPTION_CASES = [
    synth_case("seed_negative", "option", pattern="argument --seed: expected a non-negative", options=("--seed", "-1")),
    synth_case("seed_float", "option", pattern="argument --seed", options=("--seed", "1.5")),
    synth_case("seed_beyond_64_bits", "option", pattern="argument --seed", options=("--seed", str(2**64))),
    synth_case("seed_word", "option", pattern="argument --seed", options=("--seed", "zero")),
    synth_case(
        "threshold_negative", "option", pattern="argument --threshold", options=("--refine", "--threshold", "-2")
    ),
    synth_case("threshold_nan", "option", pattern="argument --threshold", options=("--threshold", "nan")),
    synth_case("dtype_unknown", "option", pattern="argument --dtype: invalid choice", options=("--dtype", "float16")),
    Case(
        "workers_negative",
        "option",
        lambda tmp, obs: ["experiment", "fig6", "--workers", "-1"],
        pattern="argument --workers: expected a whole number from 1",
    ),  # fmt: skip
    Case(
        "workers_zero",
        "option",
        lambda tmp, obs: ["experiment", "fig6", "--workers", "0"],
        pattern="argument --workers",
    ),
    Case(
        "workers_too_many",
        "option",
        lambda tmp, obs: ["experiment", "fig6", "--workers", "100000"],
        pattern="argument --workers",
    ),  # fmt: skip
    Case(
        "experiment_unknown", "option", lambda tmp, obs: ["experiment", "fig8"], pattern="argument name: invalid choice"
    ),
    Case(
        "experiment_trials_zero",
        "option",
        lambda tmp, obs: ["experiment", "fig6", "--trials", "0"],
        pattern="argument --trials",
    ),  # fmt: skip
    *[fit_case(name, pattern, *options) for name, pattern, *options in (
        ("fit_max_error_zero", "argument --max-error: expected a positive", "--max-error", "0"),
        ("fit_max_error_nan", "argument --max-error", "--max-error", "nan"),
        ("fit_methods_unknown", "argument --methods: invalid choice: 'bogus'", "--methods", "bogus"),
        ("fit_methods_ppm", "argument --methods: invalid choice: 'ppm'", "--methods", "pln", "ppm"),
        ("fit_report_is_a_file", "argument --report: .*exists and is not a directory", "--report", "@scene.npz"),
        ("fit_out_is_a_folder", "argument -o/--out: .*is a directory", "-o", "@"),
        ("fit_seed_negative", "argument --seed: expected a non-negative", "--seed", "-1"),
        ("fit_workers_zero", "argument --workers: expected a whole number from 1", "--workers", "0"),
        ("fit_workers_fraction", "argument --workers", "--workers", "1.5"),
    )],
]  # fmt: skip


def _real(tmp, *options, views=("0", "1"), mutate=None):
    folder = write_vgg_set(os.path.join(tmp, "set"), _paper())
    if mutate is not None:
        mutate(folder)
    return ["real", folder, "--views", *views, "--method", "ppm", *options]


_PAPER = []


def _paper():
    if not _PAPER:
        from vsynth.synthetic import paper_scene

        _PAPER.append(paper_scene())
    return _PAPER[0]


def _rm(*parts):
    return lambda folder: os.remove(os.path.join(folder, *parts))


def _write(rel, text=None, transform=None):
    def mutate(folder):
        path = os.path.join(folder, rel)
        if transform is not None:
            with open(path) as f:
                text_ = transform(f.read())
        else:
            text_ = text
        with open(path, "w") as f:
            f.write(text_)

    return mutate


def _write_bytes(rel, data: bytes):
    def mutate(folder):
        with open(os.path.join(folder, rel), "wb") as f:
            f.write(data)

    return mutate


def _rmtree(rel):
    import shutil

    return lambda folder: shutil.rmtree(os.path.join(folder, rel))


def real_case(name, pattern, mutate=None, views=("0", "1"), status=2):
    return Case(name, "real", lambda tmp, obs: _real(tmp, views=views, mutate=mutate), status, pattern)


REAL_CASES = [
    real_case("real_valid_synthetic_set", "", status=0),
    Case(
        "real_missing_folder",
        "real",
        lambda tmp, obs: ["real", os.path.join(tmp, "nope"), "--views", "0", "1"],
        pattern="nope: not a folder",
    ),  # fmt: skip
    Case(
        "real_not_a_set",
        "real",
        lambda tmp, obs: ["real", _mkdir(tmp, "empty"), "--views", "0", "1"],
        pattern="no 3D/<prefix>NNN.P camera files",
    ),  # fmt: skip
    real_case("real_without_2D", r"2D/s\.nview-corners: missing", _rmtree("2D")),
    real_case("real_without_p3d", r"3D/s\.p3d: missing", _rm("3D", "s.p3d")),
    real_case("real_without_corners_of_a_view", r"2D/s\.001\.corners: missing", _rm("2D", "s.001.corners")),
    real_case("real_without_line_table", r"2D/s\.nview-lines: missing", _rm("2D", "s.nview-lines")),
    real_case("real_without_l3d", r"3D/s\.l3d: missing", _rm("3D", "s.l3d")),
    real_case(
        "real_truncated_nview_table",
        r"nview-corners: line 411 has 1 entries",
        _write("2D/s.nview-corners", transform=lambda t: t[: t.rindex(" ")]),
    ),  # fmt: skip
    real_case(
        "real_nview_table_short",
        r"nview-corners: 400 rows, but 3D/s.p3d has 411",
        _write("2D/s.nview-corners", transform=lambda t: "".join(t.splitlines(True)[:400])),
    ),  # fmt: skip
    real_case(
        "real_nview_table_garbage",
        r"nview-corners: line 1: 'x' is neither an id nor",
        _write("2D/s.nview-corners", transform=lambda t: "x 0\n" + t.split("\n", 1)[1]),
    ),  # fmt: skip
    real_case(
        "real_nview_id_beyond_corners",
        r"nview-corners: view 001 refers to corner 9999",
        _write("2D/s.nview-corners", transform=lambda t: "0 9999\n" + t.split("\n", 1)[1]),
    ),  # fmt: skip
    real_case(
        "real_garbage_camera", r"3D/s\.000\.P: not a table of numbers", _write("3D/s.000.P", "\x00\x01garbage\n")
    ),
    real_case(
        "real_binary_camera", r"3D/s\.000\.P: not a table of numbers", _write_bytes("3D/s.000.P", b"\xff\xfe\x00\x81")
    ),
    real_case("real_camera_2x4", r"3D/s\.001\.P: expected a 3×4 camera", _write("3D/s.001.P", "1 0 0 0\n0 1 0 0\n")),
    real_case("real_camera_nan", r"3D/s\.001\.P: contains NaN", _write("3D/s.001.P", "nan 0 0 0\n0 1 0 0\n0 0 1 0\n")),
    real_case(
        "real_camera_singular",
        r"3D/s\.001\.P: expected a 3×4 camera .* invertible",
        _write("3D/s.001.P", "1 0 0 0\n0 1 0 0\n0 0 0 1\n"),
    ),  # fmt: skip
    real_case(
        "real_corners_garbage", r"2D/s\.000\.corners: not a table of numbers", _write("2D/s.000.corners", "a b\n")
    ),
    real_case(
        "real_corners_one_column", r"2D/s\.000\.corners: expected 2 numbers", _write("2D/s.000.corners", "1\n2\n")
    ),
    real_case(
        "real_lines_short_rows", r"2D/s\.000\.lines: expected at least 4 numbers", _write("2D/s.000.lines", "1 2 3\n")
    ),  # fmt: skip
    real_case("real_unknown_view", r"views: '007' is not a view", views=("0", "7")),
    Case(
        "real_unknown_heldout",
        "real",
        lambda tmp, obs: _real(tmp, "--heldout", "1", "5"),
        pattern=r"heldout: '005' is not a view",
    ),  # fmt: skip
]

DTYPE_CASES = [
    synth_case(
        "complex_x_i",
        "dtype",
        pattern="x_i: expected an array of integers or floating point numbers, got complex",
        x_i=np.zeros((411, 2), complex),
    ),  # fmt: skip
    synth_case("string_x_j", "dtype", pattern="x_j: .* got strings", x_j=np.full((411, 2), "1.0")),
    synth_case("bytes_x_i", "dtype", pattern="x_i: .* got bytes", x_i=np.full((411, 2), b"1.0")),
    synth_case(
        "datetime_plane",
        "dtype",
        pattern="plane: .* got datetimes",
        plane=np.full(411, "2020-01-01", dtype="datetime64[D]"),
    ),  # fmt: skip
    synth_case("timedelta_vp_i", "dtype", pattern="vp_i: .* got time deltas", vp_i=np.ones((3, 3), "timedelta64[s]")),
    synth_case("bool_plane", "dtype", pattern="plane: .* got booleans", plane=np.ones(411, bool)),
    synth_case("bool_x_i", "dtype", pattern="x_i: .* got booleans", x_i=np.ones((411, 2), bool)),
    synth_case("complex_P_i", "dtype", pattern="P_i: .* got complex", P_i=np.eye(3, 4) * (1 + 1j)),
    synth_case(
        "structured_parallel",
        "dtype",
        pattern="parallel: .* got raw or structured",
        parallel=np.zeros(2, dtype=[("a", "i4"), ("b", "i4")]),
    ),  # fmt: skip
    Case(
        "float32_coordinates_are_real",
        "dtype",
        lambda tmp, obs: _synth(
            _scene(tmp, obs, x_i=obs.x_i.astype(np.float32), x_j=obs.x_j.astype(np.float32)), "--method", "ppm"
        ),
        0,
    ),
    synth_case(
        "uint8_plane_is_real",
        "dtype",
        0,
        plane=np.where(np.arange(411) < 400, np.arange(411) // 100, 255).astype(np.uint8),
        drop=("parallel", "reference"),
        options=("--method", "ppm"),
    ),  # fmt: skip
    synth_case("float_reference", "dtype", pattern="reference: expected one integer index", reference=np.float64(3)),
]

SENTINEL_CASES = [
    synth_case(
        "sentinel_in_parallel",
        "sentinel",
        pattern=r"parallel\[0, 0\]: label -1 is no plane",
        parallel=np.array([[-1, 1], [2, 3]]),
        drop=("P_i", "P_j"),
    ),  # fmt: skip
    synth_case(
        "sentinel_pair",
        "sentinel",
        pattern=r"parallel\[0, 0\]: label -1 is no plane",
        parallel=np.array([[-1, -1]]),
        drop=("P_i", "P_j"),
    ),  # fmt: skip
    synth_case(
        "label_below_sentinel", "sentinel", pattern="plane: labels are >= 0, or -1 for none", plane=np.full(411, -2)
    ),  # fmt: skip
    synth_case(
        "parallel_names_no_plane", "sentinel", pattern="label 9 names no plane", parallel=np.array([[0, 1], [2, 9]])
    ),
]


def demo_case(name, pattern, *options):
    return Case(name, "nonsense", lambda tmp, obs: ["demo", "--out", tmp + "/d", "--trials", "1", *options],
                pattern=pattern)  # fmt: skip


NONSENSE_CASES = [
    demo_case(f"demo_sigma_{name}", "argument --sigma: expected a", "--sigma", value)
    for name, value in (
        ("negative", "-1"),
        ("zero", "0"),
        ("nan", "nan"),
        ("inf", "inf"),
        ("huge", "1e6"),
        ("word", "x"),
    )
] + [
    demo_case("demo_trials_zero", "argument --trials", "--trials", "0"),
    demo_case("demo_trials_fraction", "argument --trials", "--trials", "2.5"),
    demo_case("demo_trials_huge", "argument --trials", "--trials", "10000000000"),
    demo_case("demo_device_unknown", "argument --device: expected cpu, cuda or cuda:N", "--device", "gpu"),
    demo_case("demo_device_missing", "--device: 'cuda:9' is not available here", "--device", "cuda:9"),
    demo_case("demo_motion_unknown", "argument --motion: invalid choice", "--motion", "open"),
    demo_case("demo_seed_negative", "argument --seed", "--seed", "-3"),
    synth_case(
        "coordinates_huge",
        "nonsense",
        pattern=r"x_i: coordinate 1e\+300 at index \(0, 0\) is beyond",
        x_i=np.full((411, 2), 1e300),
    ),  # fmt: skip
    synth_case(
        "coordinates_tiny",
        "nonsense",
        pattern="x_i: the points spread over .* px only",
        x_i=np.arange(822.0).reshape(411, 2) * 1e-300,
    ),  # fmt: skip
    synth_case("coordinates_inf", "nonsense", pattern="x_j: contains NaN or inf", x_j=np.full((411, 2), np.inf)),
    Case(
        "refine_threshold_tiny",
        "nonsense",
        lambda tmp, obs: _synth(
            _scene(tmp, _paper().observe(0.5, np.random.default_rng(0))), "--refine", "--threshold", "1e-40"
        ),
        pattern="F: only 0 inliers within the threshold, at least 8 are needed",
    ),  # fmt: skip
    synth_case("too_many_t", "nonsense", pattern="-t: at most 10,000 values", options=("-t", *["0.5"] * 10_001)),
    synth_case(
        "reference_out_of_range", "nonsense", pattern="reference: index 411 is out of range", reference=np.int64(411)
    ),  # fmt: skip
    synth_case("reference_negative", "nonsense", pattern="reference: index -1 is out of range", reference=np.int64(-1)),
    synth_case(
        "plane_fraction",
        "nonsense",
        pattern="plane: expected integers, got 0.5",
        plane=np.where(np.arange(411) == 0, 0.5, 0.0),
    ),  # fmt: skip
    synth_case(
        "vp_zero_vector",
        "nonsense",
        pattern=r"vp_i: row 0 is the zero vector",
        vp_i=np.zeros((3, 3)),
        options=("--method", "vp3"),
    ),  # fmt: skip
]

STDERR_CASES = [
    Case(
        "usage_missing_t",
        "stderr",
        lambda tmp, obs: ["synth", _scene(tmp, obs), "-o", tmp + "/o.npz"],
        pattern=r"the following arguments are required: -t \(see vsynth synth --help\)",
    ),  # fmt: skip
    Case(
        "usage_unknown_option",
        "stderr",
        lambda tmp, obs: ["synth", _scene(tmp, obs), "-t", "1", "-o", tmp + "/o.npz", "--fast"],
        pattern="unrecognized arguments: --fast",
    ),  # fmt: skip
    Case("usage_no_command", "stderr", lambda tmp, obs: [], pattern="the following arguments are required: command"),
    Case(
        "usage_unknown_command", "stderr", lambda tmp, obs: ["frobnicate"], pattern="argument command: invalid choice"
    ),
    Case(
        "usage_invalid_method",
        "stderr",
        lambda tmp, obs: _synth(_scene(tmp, obs), "--method", "best"),
        pattern="argument --method: invalid choice",
    ),  # fmt: skip
    Case(
        "t_negative_exponent_is_a_value",
        "stderr",
        lambda tmp, obs: ["synth", _scene(tmp, obs), "-t", "-1e-3", "-.5", "-2E+0", "-o", tmp + "/o.npz"],
        0,
    ),
    Case(
        "t_negative_inf_is_a_value",
        "stderr",
        lambda tmp, obs: ["synth", _scene(tmp, obs), "-t", "-inf", "-o", tmp + "/o.npz"],
        pattern="argument -t: expected a finite number, got '-inf'",
    ),  # fmt: skip
    Case(
        "t_nan",
        "stderr",
        lambda tmp, obs: ["synth", _scene(tmp, obs), "-t", "0.5", "nan", "-o", tmp + "/o.npz"],
        pattern="argument -t: expected a finite number",
    ),  # fmt: skip
    Case("t_equals_form", "stderr", lambda tmp, obs: ["synth", _scene(tmp, obs), "-t=-1e-3", "-o", tmp + "/o.npz"], 0),
    synth_case("warnings_then_error", "stderr", pattern="x_i: coordinate", x_i=np.full((411, 2), 1e200)),
    Case(
        "degenerate_one_line",
        "stderr",
        lambda tmp, obs: _synth(_scene(tmp, obs, vp_i=obs.vp_i[1:], vp_j=obs.vp_j[1:]), "--method", "plnvp"),
        pattern="vp_i: every vanishing point lies on the planes",
    ),  # fmt: skip
]

ABSENT_CASES = [
    synth_case("empty_parallel", "absent", 0, options=("--method", "ppm"), parallel=np.zeros((0, 2), np.int64)),
    synth_case(
        "empty_vanishing_points", "absent", 0, options=("--method", "pln"), vp_i=np.zeros((0, 3)), vp_j=np.zeros((0, 3))
    ),  # fmt: skip
    synth_case(
        "empty_plane_and_parallel",
        "absent",
        0,
        options=("--method", "ppm"),
        plane=np.zeros(0, np.int64),
        parallel=np.zeros((0, 2), np.int64),
        reference=np.zeros(0, np.int64),
    ),  # fmt: skip
    synth_case("empty_cameras", "absent", 0, options=("--method", "pln"), P_i=np.zeros((0, 4)), P_j=np.zeros((0, 4))),
    synth_case(
        "empty_everything_optional_picks_nothing",
        "absent",
        2,
        pattern="method: no source of A∞ is given",
        plane=np.zeros(0),
        parallel=np.zeros((0, 2)),
        vp_i=np.zeros((0, 3)),
        vp_j=np.zeros((0, 3)),
        P_i=np.zeros((0, 4)),
        P_j=np.zeros((0, 4)),
        reference=np.zeros(0, np.int64),
    ),  # fmt: skip
]

CRASH_CASES = [
    synth_case("vp3_refine", "crash", 0, options=("--refine",), drop=("plane", "parallel", "P_i", "P_j", "reference")),
    synth_case("vp3_refine_method", "crash", 0, options=("--refine", "--method", "vp3"), drop=("P_i", "P_j")),
]

CLI_CASES = (CRASH_CASES + FILE_CASES + OUTPUT_CASES + SEGMENT_CASES + OPTION_CASES + REAL_CASES + DTYPE_CASES
             + SENTINEL_CASES + NONSENSE_CASES + STDERR_CASES + ABSENT_CASES)  # fmt: skip


def _tree(folder) -> set:
    return {os.path.relpath(os.path.join(d, f), folder) for d, _, files in os.walk(folder) for f in files} | {
        os.path.relpath(d, folder) + "/" for d, _, _ in os.walk(folder)
    }


def test_the_catalogue_names_every_class_and_no_case_twice():
    names = [c.name for c in CLI_CASES]
    assert len(names) == len(set(names))
    assert {c.klass for c in CLI_CASES} == {
        "crash", "file", "output", "segments", "option", "real", "dtype", "sentinel", "nonsense", "stderr", "absent"
    }  # fmt: skip


def _check_success(argv, printed) -> None:
    """What a legitimate run wrote: synth's OUT.npz, whole and finite, the method asked for
    (``real`` writes nothing without --out: its printed table)."""
    if argv[0] != "synth":
        assert argv[0] == "real" and printed.strip(), printed
        return
    path = argv[argv.index("-o") + 1]
    assert os.path.isfile(path), path
    with np.load(path) as r:
        assert {"t", "x_t", "mu", "A_inf", "M", "F", "method", "motion", "inliers"} <= set(r.files)
        for key in r.files:
            if r[key].dtype.kind == "f":
                assert np.isfinite(r[key]).all(), key
        assert r["x_t"].shape == (len(r["t"]), len(r["mu"]), 2)
        if "--method" in argv:
            assert str(r["method"]) == argv[argv.index("--method") + 1]


@pytest.mark.parametrize("case", CLI_CASES, ids=lambda c: f"{c.klass}-{c.name}")
def test_cli_case(case, tmp_path, paper, capsys):
    if "UNWRITABLE" in case.build.__code__.co_names and UNWRITABLE is None:
        pytest.skip("no folder here refuses this process's writes")
    obs = paper.observe(0.0)
    tmp = str(tmp_path)
    argv = case.build(tmp, obs)
    before = _tree(tmp)
    status = main(argv)
    out, err = capsys.readouterr()
    lines = err.splitlines()
    if case.status == 0:
        assert status == 0 and lines == [], err
        _check_success(argv, out)
        return
    assert status == case.status, (status, err)
    assert len(lines) == 1 and lines[0].startswith("vsynth: error: "), err
    assert re.search(case.pattern, lines[0]), (case.pattern, lines[0])
    assert _tree(tmp) == before, "a refused run wrote something"


# ----------------------------------------------------------------------------- API

OBS = None


def _obs():
    global OBS
    if OBS is None:
        OBS = _paper().observe(0.0)
    return OBS


def fit(**changes):
    obs = _obs()
    args = dict(x_i=obs.x_i, x_j=obs.x_j, plane=obs.plane, parallel=obs.parallel, method="pln")
    args.update(changes)
    return lambda: ViewSynthesis.fit(**args)


def fit_many(configurations):
    obs = _obs()
    return lambda: ViewSynthesis.fit_many(obs.x_i, obs.x_j, configurations, plane=obs.plane, parallel=obs.parallel)


def fit_many_item(configurations):
    """A malformed value inside one configuration: that configuration's result is the error."""

    def call():
        (result,) = fit_many(configurations)()
        if isinstance(result, Exception):
            raise result
        return result

    return call


def _sampson(iterations):
    from vsynth import sampson_correction

    obs = _obs()
    return lambda: sampson_correction(np.eye(3)[[1, 0, 2]], obs.x_i, obs.x_j, iterations)


API_CASES = [
    ("threshold_string", "threshold", fit(refine=True, threshold="3")),
    ("threshold_bool", "threshold", fit(refine=True, threshold=True)),
    ("threshold_negative", "threshold", fit(refine=True, threshold=-1.0)),
    ("threshold_nan", "threshold", fit(refine=True, threshold=float("nan"))),
    ("threshold_list", "threshold", fit(refine=True, threshold=[1.0, 2.0])),
    ("threshold_array", "threshold", fit(refine=True, threshold=np.array([1.0, 2.0]))),
    ("threshold_complex", "threshold", fit(refine=True, threshold=1j)),
    ("threshold_huge_int", "threshold", fit(refine=True, threshold=10**400)),
    ("seed_negative", "seed", fit(refine=True, seed=-1)),
    ("seed_float", "seed", fit(refine=True, seed=1.5)),
    ("seed_string", "seed", fit(seed="0")),
    ("seed_bool", "seed", fit(seed=True)),
    ("seed_none", "seed", fit(seed=None)),
    ("seed_beyond_64_bits", "seed", fit(seed=2**70)),
    ("seed_array", "seed", fit(seed=np.array([1, 2]))),
    ("reference_float", "reference", fit(reference=1.5)),
    ("reference_whole_float", "reference", fit(reference=400.0)),
    ("reference_string", "reference", fit(reference="400")),
    ("reference_bool", "reference", fit(reference=True)),
    ("reference_negative", "reference", fit(reference=-1)),
    ("reference_huge", "reference", fit(reference=10**30)),
    ("reference_list", "reference", fit(reference=[400, 401])),
    ("plane_ragged", "plane", fit(plane=[[0, 1], [2]])),
    ("plane_strings", "plane", fit(plane=["a"] * 411)),
    ("plane_2d", "plane", fit(plane=np.zeros((411, 1), int))),
    ("plane_huge_float", "plane", fit(plane=np.full(411, 1e300))),
    ("plane_objects", "plane", fit(plane=[object()] * 411)),
    ("parallel_ragged", "parallel", fit(parallel=[[0, 1], [2]])),
    ("parallel_strings", "parallel", fit(parallel=[["a", "b"]])),
    ("parallel_fraction", "parallel", fit(parallel=[[0.5, 1], [2, 3]])),
    ("parallel_three_columns", "parallel", fit(parallel=[[0, 1, 2]])),
    ("parallel_sentinel", "parallel", fit(parallel=[[-1, 1], [2, 3]])),
    ("parallel_uint64_huge", "parallel", fit(parallel=np.array([[2**64 - 1, 1]], np.uint64))),
    ("vp_segments_scalar", "vp_segments_i", fit(method="vp3", vp_segments_i=5, vp_segments_j=5)),
    ("vp_segments_0d", "vp_segments_i", fit(method="vp3", vp_segments_i=np.array(5.0), vp_segments_j=np.array(5.0))),
    ("vp_segments_string", "vp_segments_i", fit(method="vp3", vp_segments_i="abc", vp_segments_j="abc")),
    (
        "vp_segments_empty_one_side",
        "vp_segments_i, vp_segments_j",
        fit(method="vp3", vp_segments_i=[], vp_segments_j=[np.ones((2, 2, 2))]),
    ),  # fmt: skip
    ("vp_segments_empty_is_absent", "method", fit(method="vp3", vp_segments_i=[], vp_segments_j=[])),
    (
        "vp_segments_ragged_inner",
        "vp_segments_i[0]",
        fit(method="vp3", vp_segments_i=[[[1, 2], [3]]], vp_segments_j=[[1]]),
    ),
    ("vp_i_complex", "vp_i", fit(method="vp3", vp_i=np.ones((3, 3), complex), vp_j=np.ones((3, 3)))),
    ("vp_i_strings", "vp_i", fit(method="vp3", vp_i=[["1", "2", "3"]] * 3, vp_j=np.ones((3, 3)))),
    ("P_i_bool", "P_i", fit(method="ppm", P_i=np.ones((3, 4), bool), P_j=np.eye(3, 4))),
    ("x_i_complex", "x_i", fit(x_i=np.ones((411, 2), complex))),
    ("x_i_ragged", "x_i", fit(x_i=[[1.0, 2.0], [3.0]])),
    ("x_i_objects", "x_i", fit(x_i=[[None, None]] * 411)),
    ("x_j_bool", "x_j", fit(x_j=np.ones((411, 2), bool))),
    ("method_list", "method", fit(method=["pln"])),
    ("method_array", "method", fit(method=np.array(["pln"]))),
    ("motion_array", "motion", fit(motion=np.array(["closed", "closed"]))),
    ("motion_none", "motion", fit(motion=None)),
    ("homography_list", "homography", fit(homography=["dlt"])),
    ("homography_array", "homography", fit(homography=np.array(["dlt", "x"]))),
    ("refine_string", "refine", fit(refine="no")),
    ("refine_int", "refine", fit(refine=1)),
    ("configurations_none", "configurations", fit_many(None)),
    ("configurations_string", "configurations", fit_many("pln")),
    ("configurations_empty", "configurations", fit_many([])),
    ("configurations_int", "configurations", fit_many(5)),
    ("configurations_short", "configurations[0]", fit_many([("pln", "closed")])),
    ("configurations_long", "configurations[1]", fit_many([("pln", "closed", None), ("pln", "closed", None, 1)])),
    ("configurations_dict", "configurations", fit_many({"method": "pln"})),
    ("configurations_item_int", "configurations[0]", fit_many([3])),
    ("configuration_method_list", "method", fit_many_item([(["pln"], "closed", None)])),
    ("configuration_motion_list", "motion", fit_many_item([("pln", ["closed"], None)])),
    ("configuration_reference_string", "reference", fit_many_item([("pln", "closed", "0")])),
    ("sampson_iterations_zero", "iterations", _sampson(0)),
    ("sampson_iterations_eleven", "iterations", _sampson(11)),
    ("sampson_iterations_float", "iterations", _sampson(2.5)),
    ("sampson_iterations_string", "iterations", _sampson("3")),
    ("sampson_iterations_bool", "iterations", _sampson(True)),
]


def test_the_api_catalogue_names_each_case_once():
    assert len({name for name, _, _ in API_CASES}) == len(API_CASES)


@pytest.mark.parametrize(("name", "argument", "call"), API_CASES, ids=[c[0] for c in API_CASES])
def test_api_case(name, argument, call):
    with pytest.raises(InvalidInput) as info:
        call()
    assert re.match(rf"{re.escape(argument)}(?!\w)", str(info.value)), str(info.value)


def test_output_paths_are_checked_before_any_work(tmp_path, paper, monkeypatch, capsys):
    """A run that cannot write its output fails before it reads, fits or simulates anything."""
    import vsynth.demo
    import vsynth.pipeline
    import vsynth.scenefile

    def no_work(*args, **kwargs):
        raise AssertionError("work started before the output path was checked")

    monkeypatch.setattr(vsynth.scenefile, "load_scene", no_work)
    monkeypatch.setattr(vsynth.pipeline.ViewSynthesis, "fit_many", no_work)
    monkeypatch.setattr(vsynth.demo, "synthetic_errors", no_work)
    scene = _scene(str(tmp_path), paper.observe(0.0))
    assert main(["synth", scene, "-t", "0.5", "-o", str(tmp_path / "missing" / "o.npz")]) == 2
    assert main(["demo", "--out", scene]) == 2
    assert main(["experiment", "fig6", "--out", scene]) == 2
    assert main(["real", str(tmp_path), "--views", "0", "1", "--out", scene]) == 2
    assert len(capsys.readouterr().err.splitlines()) == 4


def test_a_progress_bar_leaves_one_line(tmp_path, monkeypatch, capsys):
    """stderr class: the demo's progress bar (drawn only on a terminal, erased when it closes)
    is not left above the error line. Here stderr claims to be a terminal and the figure fails
    after the trials: what remains on the terminal is the bar erased by its carriage returns,
    then exactly one line."""
    import sys

    import vsynth.demo

    def failing_plot(*args, **kwargs):
        raise InvalidInput("out: the figure could not be drawn")

    monkeypatch.setattr(vsynth.demo, "plot_rmse", failing_plot)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert main(["demo", "--trials", "2", "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert "trial" in err  # the bar was drawn
    assert err.count("\n") == 1 and err.endswith("\n")
    assert err.rstrip("\n").split("\r")[-1] == "vsynth: error: out: the figure could not be drawn"
    assert not (tmp_path / "d").exists()
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False)
    assert main(["demo", "--trials", "2", "--out", str(tmp_path / "d")]) == 2
    assert capsys.readouterr().err == "vsynth: error: out: the figure could not be drawn\n"
