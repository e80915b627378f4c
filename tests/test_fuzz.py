"""Issue 13, item 6: the fuzz suite. Generated SCENE.npz files (valid scenes with one
mutation, wholly random ones, corrupted bytes) and options through the in-process CLI
entry point, API arguments through ``ViewSynthesis.fit`` and the kernel wrappers, image
files through ``read_image``. The promise checked on every example:

* exit 0, nothing on stderr, an output whose arrays are all finite — or
* exit 2 and exactly one stderr line ``vsynth: error: <name>: …`` whose leading part names a
  key, an option or an argument;
* either way no file left behind but the output (no temporary);
* API: a result, or a ``VSynthError`` naming an argument — never another exception.

CI runs 2,300 examples with fixed, database-free settings (``derandomize``); ``pytest -m
slow tests/test_fuzz.py -s`` runs the long 20,000-example CLI run and prints its tally.
"""

from __future__ import annotations

import collections
import contextlib
import io
import os
import re
import tempfile

import numpy as np
import pytest
from fuzzing import (
    FIT_ARGUMENTS,
    NAMES,
    bases,
    corrupt_file,
    image_file,
    mutated_scene,
    npz_bytes,
    options,
    random_scene,
    tree,
    wild_value,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vsynth.cli import main
from vsynth.errors import VSynthError


def fuzz_settings(n: int):
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=list(HealthCheck))  # fmt: skip


TALLY: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)


def names_something(line: str) -> bool:
    """The part before the message's first ': ' names a key, an option or an argument."""
    head = line.removeprefix("vsynth: error: ").split(": ")[0]
    return any(os.path.basename(token) in NAMES for token in re.findall(r"[-\w/.]+", head))


def run_cli(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(argv)
    return status, out.getvalue(), err.getvalue()


def synth_once(data: bytes, opts: list[str], tally: str) -> int:
    """Write SCENE.npz, run ``vsynth synth`` on it, check the promise → the exit status."""
    with tempfile.TemporaryDirectory() as d:
        scene, out = os.path.join(d, "scene.npz"), os.path.join(d, "out.npz")
        with open(scene, "wb") as f:
            f.write(data)
        status, _, err = run_cli(["synth", scene, *opts, "-o", out])
        lines = err.splitlines()
        TALLY[tally][status] += 1
        assert status in (0, 2), (status, err)
        if status == 0:
            assert lines == [], err
            assert tree(d) == ["out.npz", "scene.npz"]
            with np.load(out) as r:
                for key in r.files:
                    assert r[key].dtype.kind not in "fc" or np.isfinite(r[key]).all(), key
        else:
            assert len(lines) == 1 and lines[0].startswith("vsynth: error: "), err
            assert names_something(lines[0]), lines[0]
            assert tree(d) == ["scene.npz"], tree(d)
    return status


SCENES = st.one_of(
    mutated_scene().map(npz_bytes), mutated_scene().map(npz_bytes), random_scene().map(npz_bytes), corrupt_file()
)


@fuzz_settings(900)
@given(arrays=mutated_scene(), opts=options())
def test_valid_scenes_with_one_mutation(arrays, opts):
    synth_once(npz_bytes(arrays), opts, "mutated")


@fuzz_settings(600)
@given(arrays=random_scene(), opts=options())
def test_wholly_random_scenes(arrays, opts):
    synth_once(npz_bytes(arrays), opts, "random")


@fuzz_settings(200)
@given(data=corrupt_file())
def test_corrupted_files(data):
    synth_once(data, ["-t", "0.5"], "corrupt")


def test_the_valid_bases_succeed():
    """The mutations start from scenes that work (so a refusal is the mutation's doing)."""
    for _, arrays in bases():
        assert synth_once(npz_bytes(arrays), ["-t", "0.5"], "bases") == 0


# ------------------------------------------------------------------ API arguments


def _fit_call(argument, value, refine):
    from vsynth import ViewSynthesis

    arrays = dict(bases()[0][1])
    arrays[argument] = value
    return lambda: ViewSynthesis.fit(refine=refine, **arrays) if argument != "refine" else ViewSynthesis.fit(**arrays)


@fuzz_settings(300)
@given(argument=st.sampled_from(FIT_ARGUMENTS), value=wild_value(), refine=st.sampled_from([False, False, True]))
def test_fit_with_one_wild_argument(argument, value, refine):
    try:
        vs = _fit_call(argument, value, refine)()
    except VSynthError as exc:
        TALLY["api"]["error"] += 1
        assert names_something(str(exc)), str(exc)
        return
    TALLY["api"]["ok"] += 1
    assert np.isfinite(vs.M).all() and np.isfinite(vs.mu).all()


@fuzz_settings(100)
@given(
    configurations=st.one_of(
        wild_value(), st.lists(st.one_of(wild_value(), st.tuples(wild_value(), wild_value(), wild_value())), max_size=3)
    )
)
def test_fit_many_with_wild_configurations(configurations):
    from vsynth import ViewSynthesis

    arrays = {k: v for k, v in bases()[0][1].items() if k != "reference"}
    try:
        results = ViewSynthesis.fit_many(arrays.pop("x_i"), arrays.pop("x_j"), configurations, **arrays)
    except VSynthError as exc:
        TALLY["fit_many"]["error"] += 1
        assert str(exc).startswith("configurations"), str(exc)
        return
    TALLY["fit_many"]["results"] += 1
    for r in results:
        assert isinstance(r, VSynthError) and names_something(str(r)) or np.isfinite(r.M).all(), r


@fuzz_settings(200)
@given(which=st.sampled_from(["structure", "transfer", "correction", "t"]), slot=st.integers(0, 4), value=wild_value())
def test_kernel_wrappers_with_one_wild_argument(which, slot, value):
    from vsynth import relative_affine_structure, sampson_correction, transfer_points
    from vsynth.pipeline import ViewSynthesis

    arrays = dict(bases()[0][1])
    vs = ViewSynthesis.fit(arrays["x_i"], arrays["x_j"], P_i=arrays["P_i"], P_j=arrays["P_j"])
    calls = {
        "structure": (relative_affine_structure, [vs.A_inf, vs.epipole, vs.x_i, vs.x_j, None]),
        "transfer": (transfer_points, [vs.M, vs.x_i, vs.mu, [0.5], None]),
        "correction": (sampson_correction, [vs.F, vs.x_i, vs.x_j, 3, None]),
        "t": (vs.transfer, [[0.5], None, None, None]),
    }
    fn, args = calls[which]
    args[slot % len(args)] = value
    try:
        result = fn(*args)
    except VSynthError as exc:
        TALLY["kernels"]["error"] += 1
        assert names_something(str(exc)), str(exc)
        return
    TALLY["kernels"]["ok"] += 1
    for r in result if isinstance(result, tuple) else (result,):
        assert np.isfinite(np.asarray(r)).all()


# ------------------------------------------------------------------ image files


@fuzz_settings(200)
@given(data=image_file())
def test_image_files(data):
    from vsynth.errors import InvalidInput
    from vsynth.imagefile import read_image

    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "view.png")
        with open(path, "wb") as f:
            f.write(data)
        try:
            grey, rgb = read_image(path, "view.png", grey=True), read_image(path, "view.png")
        except InvalidInput as exc:
            TALLY["images"]["error"] += 1
            assert str(exc).startswith("view.png: ") and "\n" not in str(exc)
            return
        TALLY["images"]["ok"] += 1
        assert grey.dtype == rgb.dtype == np.uint8 and grey.ndim == 2 and rgb.shape == (*grey.shape, 3)


@fuzz_settings(40)
@given(data=image_file())
def test_real_with_a_fuzzed_image(data):
    """``vsynth real --out`` draws its figure on the set's image of view A: any image file."""
    from conftest import write_vgg_set

    from vsynth.synthetic import paper_scene

    with tempfile.TemporaryDirectory() as d:
        folder = write_vgg_set(os.path.join(d, "set"), _paper_scene(paper_scene))
        os.makedirs(os.path.join(folder, "images"))
        with open(os.path.join(folder, "images", "s.000.png"), "wb") as f:
            f.write(data)
        before = tree(d)
        status, _, err = run_cli(
            ["real", folder, "--views", "0", "1", "--method", "ppm", "--out", os.path.join(d, "fig")]
        )
        TALLY["real-images"][status] += 1
        if status == 0:
            assert err == "" and tree(d) == sorted(before + ["fig/set_000-001_ppm_3d.png"])
        else:
            assert status == 2 and len(err.splitlines()) == 1 and "images/s.000.png: " in err, err
            assert tree(d) == before


_PAPER = []


def _paper_scene(make):
    if not _PAPER:
        _PAPER.append(make())
    return _PAPER[0]


# ------------------------------------------------------------------ the long run


@pytest.mark.slow
@fuzz_settings(20_000)
@given(data=SCENES, opts=options())
def test_long_run(data, opts):
    synth_once(data, opts, "long")


def teardown_module(module):
    for name, counts in sorted(TALLY.items()):
        print(f"\nfuzz tally {name}: " + ", ".join(f"{k}: {v}" for k, v in sorted(counts.items(), key=str)))
