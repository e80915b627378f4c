"""Hypothesis strategies for the fuzz suite (tests/test_fuzz.py): SCENE.npz files (valid
scenes with one mutation, wholly random ones, corrupted bytes), command-line options, API
arguments and image files. Small scenes (42 points) keep thousands of examples fast."""

from __future__ import annotations

import io
import os
from functools import cache

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from vsynth.scenefile import SCENE_KEYS

#: Everything an error line may name: the SCENE.npz keys, the options, fit's arguments.
NAMES = SCENE_KEYS + (
    "-t", "--seed", "--threshold", "--method", "--motion", "--device", "--dtype", "-o/--out", "--refine",
    "scene.npz", "method", "motion", "threshold", "seed", "refine", "homography", "configurations", "t",
    "vp_segments", "x_t", "mu", "A_inf", "M", "F", "epipole", "iterations", "device", "dtype", "out", "e_ji",
)  # fmt: skip

FLOAT_KEYS = ("x_i", "x_j", "vp_i", "vp_j", "P_i", "P_j", "vp_segments_i", "vp_segments_j")
INT_KEYS = ("plane", "parallel", "reference")


@cache
def bases() -> tuple:
    """(name, SCENE.npz arrays) of a few valid small scenes: noise-free and noisy."""
    from vsynth.synthetic import paper_scene, random_scene

    out = []
    for k, scene in enumerate([random_scene(np.random.default_rng(s), grid=3, n_object=6) for s in (1, 2)]):
        for sigma in (0.0, 0.5):
            out.append((f"random{k}-σ{sigma}", _arrays(scene.observe(sigma, np.random.default_rng(k)))))
    out.append(("paper", _arrays(paper_scene().observe(0.0))))
    return tuple(out)


def _arrays(obs) -> dict:
    L = min(len(s) for s in obs.segments_i)
    return dict(
        x_i=obs.x_i, x_j=obs.x_j, plane=obs.plane, parallel=obs.parallel, vp_i=obs.vp_i, vp_j=obs.vp_j,
        reference=np.int64(obs.reference), P_i=obs.P_i, P_j=obs.P_j,
        vp_segments_i=np.array([s[:L] for s in obs.segments_i]), vp_segments_j=np.array([s[:L] for s in obs.segments_j]),
    )  # fmt: skip


DTYPES = [np.float64, np.float32, np.float16, np.int64, np.int8, np.uint8, np.uint64, np.bool_, np.complex128,
          "<U3", "S3", "datetime64[D]", "timedelta64[s]"]  # fmt: skip
MAGNITUDES = [1e300, 1e-300, 1e8, 1e-8, 1e154, -1.0, 0.0, 1e-320]


def _floats():
    return st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.floats(-2000, 2000),
        st.sampled_from([0.0, -1.0, 1e300, -1e300, 1e-300, 5e-324, np.inf, -np.inf, np.nan]),
    )


def random_array(key: str | None = None):
    """An array of any dtype; for a known key, often of a plausible shape."""
    plausible = {"x_i": (st.integers(0, 20), 2), "x_j": (st.integers(0, 20), 2), "plane": (st.integers(0, 20),),
                 "parallel": (st.integers(0, 3), 2), "vp_i": (st.integers(0, 4), 3), "vp_j": (st.integers(0, 4), 3),
                 "P_i": (3, 4), "P_j": (3, 4), "reference": (),
                 "vp_segments_i": (st.integers(0, 3), st.integers(0, 3), 2, 2),
                 "vp_segments_j": (st.integers(0, 3), st.integers(0, 3), 2, 2)}  # fmt: skip

    @st.composite
    def build(draw):
        dtype = np.dtype(draw(st.sampled_from(DTYPES)))
        if key in plausible and draw(st.booleans()):
            shape = tuple(draw(s) if isinstance(s, st.SearchStrategy) else s for s in plausible[key])
        else:
            shape = draw(hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=5))
        if dtype.kind == "f":
            elements = _floats().map(lambda v: _cast(v, dtype))
            return draw(hnp.arrays(dtype, shape, elements=elements if dtype.itemsize >= 4 else None))
        if dtype.kind in "iu" and draw(st.booleans()):
            return draw(
                hnp.arrays(dtype, shape, elements=st.integers(-2, 5).filter(lambda v: v >= 0 or dtype.kind == "i"))
            )
        return draw(hnp.arrays(dtype, shape))

    return build()


def _cast(v: float, dtype) -> float:
    with np.errstate(all="ignore"):
        return np.array(v).astype(dtype, casting="unsafe").item()


def _astype(a: np.ndarray, dtype) -> np.ndarray:
    try:
        return np.asarray(a).astype(dtype)
    except (TypeError, ValueError, OverflowError):
        return np.zeros(np.shape(a), dtype)


@st.composite
def mutated_scene(draw):
    """A valid scene (some optional keys dropped) with one mutation of one key."""
    name, arrays = draw(st.sampled_from(bases()))
    arrays = {k: np.array(v) for k, v in arrays.items()}
    if draw(rarely(3)):
        for key in draw(st.sets(st.sampled_from([k for k in SCENE_KEYS if k not in ("x_i", "x_j")]), max_size=3)):
            arrays.pop(key, None)
    # Hypothesis favours the first choices of a list: the most telling ones come first.
    key = draw(st.sampled_from(tuple(reversed(SCENE_KEYS)) + ("extra",)))
    op = draw(st.sampled_from(["noise", "nonfinite", "scale", "dtype", "empty", "labels", "shape", "truncate",
                               "random", "scalar", "duplicate", "swap", "drop"]))  # fmt: skip
    a = arrays.get(key)
    if a is None or op == "random":
        arrays[key] = draw(random_array(key))
    elif op == "drop":
        del arrays[key]
    elif op == "empty":
        arrays[key] = a.reshape(-1)[:0].reshape((0, *a.shape[1:])) if a.ndim else a.reshape(-1)[:0]
    elif op == "dtype":
        arrays[key] = _astype(a, draw(st.sampled_from(DTYPES)))
    elif op == "nonfinite" and a.size:
        b = a.astype(np.float64)
        b.reshape(-1)[draw(st.integers(0, a.size - 1))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
        arrays[key] = b
    elif op == "scale":
        with np.errstate(all="ignore"):
            arrays[key] = a * draw(st.sampled_from(MAGNITUDES))
    elif op == "shape":
        arrays[key] = draw(
            st.sampled_from([a.T, a.reshape(-1), a[..., None], a[None]] + ([a[..., :1]] if a.ndim else []))
        )
    elif op == "truncate":
        arrays[key] = a[: draw(st.integers(0, max(len(a) - 1, 0)))] if a.ndim else a[None][:0]
    elif op == "scalar":
        arrays[key] = np.asarray(a.reshape(-1)[0] if a.size else 0.0)
    elif op == "labels" and a.size:
        b = a.astype(np.int64) if key in INT_KEYS else np.asarray(a)
        b = b.copy()
        b.reshape(-1)[draw(st.integers(0, a.size - 1))] = draw(st.sampled_from([-1, -2, 2**40, 7, 0]))
        arrays[key] = b
    elif op == "noise" and a.dtype.kind == "f":
        rng = np.random.default_rng(draw(st.integers(0, 2**16)))
        arrays[key] = a + rng.normal(0.0, draw(st.sampled_from([0.1, 5.0, 500.0])), a.shape)
    elif op == "duplicate" and a.ndim:
        arrays[key] = a[np.zeros(len(a), int)]
    elif op == "swap" and key in ("x_i", "x_j"):
        arrays["x_i"], arrays["x_j"] = arrays["x_j"], arrays["x_i"]
    return arrays


@st.composite
def random_scene(draw):
    """Wholly random: any subset of the keys (x_i and x_j usually there), any dtype, shape, value."""
    keys = draw(st.sets(st.sampled_from(SCENE_KEYS + ("extra",)), max_size=6))
    keys |= set() if draw(rarely(6)) else {"x_i", "x_j"}
    arrays = {k: draw(random_array(k)) for k in sorted(keys)}
    if not draw(rarely(3)):  # random but plausible correspondences: a step further in
        n = draw(st.integers(8, 30))
        x_i = draw(hnp.arrays(np.float64, (n, 2), elements=st.floats(-1000, 1000), unique=True))
        arrays["x_i"], arrays["x_j"] = x_i, x_i + draw(hnp.arrays(np.float64, (n, 2), elements=st.floats(-50, 50)))
        if draw(rarely(2)):
            arrays["P_i"], arrays["P_j"] = (draw(hnp.arrays(np.float64, (3, 4), elements=st.floats(-10, 10)))
                                            for _ in range(2))  # fmt: skip
    return arrays


def npz_bytes(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


@st.composite
def corrupt_file(draw) -> bytes:
    """A valid SCENE.npz's bytes, truncated, with bytes flipped or inserted, or pure noise."""
    data = bytearray(npz_bytes(draw(st.sampled_from(bases()))[1]))
    op = draw(st.sampled_from(["truncate", "flip", "insert", "noise", "npy"]))
    if op == "truncate":
        return bytes(data[: draw(st.integers(0, len(data) - 1))])
    if op == "flip":
        for _ in range(draw(st.integers(1, 8))):
            k = draw(st.integers(0, len(data) - 1))
            data[k] = draw(st.integers(0, 255))
        return bytes(data)
    if op == "insert":
        k = draw(st.integers(0, len(data)))
        return bytes(data[:k]) + draw(st.binary(min_size=1, max_size=64)) + bytes(data[k:])
    if op == "npy":
        buf = io.BytesIO()
        np.save(buf, draw(random_array()))
        return buf.getvalue()
    return draw(st.binary(max_size=512))


def _number_text(bad: bool = True):
    good = st.one_of(st.floats(-3, 3).map(repr), st.floats(-3, 3).map(lambda v: f"{v:.3e}"),
                     st.sampled_from(["-1e-3", "-0", "-.5", "1", "0.5"]))  # fmt: skip
    return st.one_of(good, st.sampled_from(["-inf", "inf", "nan", "1e999", "x", "", "0x1"])) if bad else good


def rarely(k: int = 4):
    """True about once in ``k`` draws (Hypothesis favours the first entry, False)."""
    return st.sampled_from([False] * (k - 1) + [True])


@st.composite
def options(draw) -> list[str]:
    """Command-line options of ``synth`` after the scene: mostly valid, sometimes not."""
    argv = ["-t", *draw(st.lists(_number_text(bad=draw(rarely(10))), min_size=1, max_size=3))]
    if draw(rarely(2)):
        argv += [
            "--method",
            draw(st.sampled_from(["pln", "ppm", "plnvp", "vp3", "pln", "ppm", "plnvp", "vp3", "best"])),
        ]
    if draw(rarely(4)):
        argv += ["--motion", draw(st.sampled_from(["correspondences", "closed", "correspondences", "open"]))]
    if draw(rarely(5)):
        argv += ["--refine"]
        if draw(rarely(2)):
            argv += ["--threshold", draw(_number_text(bad=draw(rarely(4))))]
    if draw(rarely(6)):
        argv += ["--seed", draw(st.sampled_from(["7", "0", "123456789", "7", "-1", "1.5", str(2**64)]))]
    if draw(rarely(6)):
        argv += ["--dtype", draw(st.sampled_from(["float64", "float32", "float64", "float16"]))]
    if draw(rarely(20)):
        argv += ["--device", draw(st.sampled_from(["cpu", "cpu", "cuda", "gpu"]))]
    return argv


def wild_value():
    """Any Python value an API caller might pass by mistake."""
    scalars = st.one_of(
        st.none(), st.booleans(), st.integers(-(2**70), 2**70), _floats(), st.text(max_size=4),
        st.binary(max_size=4), st.complex_numbers(max_magnitude=1e3), st.just(object()),
        st.sampled_from(["pln", "ppm", "vp3", "plnvp", "closed", "dlt", "compatible", np.datetime64("2020-01-01")]),
    )  # fmt: skip
    return st.one_of(
        scalars,
        st.lists(scalars, max_size=4),
        st.lists(st.lists(_floats(), max_size=3), max_size=4),  # ragged
        random_array(),
        st.dictionaries(st.text(max_size=2), scalars, max_size=2),
    )


FIT_ARGUMENTS = ("x_i", "x_j", "plane", "parallel", "vp_i", "vp_j", "vp_segments_i", "vp_segments_j", "P_i", "P_j",
                 "reference", "method", "motion", "homography", "refine", "threshold", "seed")  # fmt: skip


@st.composite
def image_file(draw) -> bytes:
    """An image file: a small valid PNG/PGM/JPEG/TIFF/BMP of some mode, maybe mangled; or noise."""
    from PIL import Image

    mode = draw(st.sampled_from(["L", "RGB", "RGBA", "P", "I;16", "1", "LA", "F"]))
    w, h = draw(st.integers(1, 40)), draw(st.integers(1, 40))
    fmt = draw(st.sampled_from(["PNG", "PPM", "JPEG", "TIFF", "BMP"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    img = Image.fromarray(rng.integers(0, 255, (h, w), dtype=np.uint8)).convert(mode)
    buf = io.BytesIO()
    try:
        img.save(buf, format=fmt)
    except (OSError, ValueError, KeyError):
        img.convert("L").save(buf, format="PNG")
    data = bytearray(buf.getvalue())
    op = draw(st.sampled_from(["keep", "keep", "truncate", "flip", "noise", "huge"]))
    if op == "truncate":
        return bytes(data[: draw(st.integers(0, len(data) - 1))])
    if op == "flip":
        for _ in range(draw(st.integers(1, 6))):
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
    if op == "noise":
        return draw(st.binary(max_size=256))
    if op == "huge" and data[:8] == b"\x89PNG\r\n\x1a\n":  # IHDR declares 100000 × 100000
        data[16:24] = (100000).to_bytes(4, "big") * 2
    return bytes(data)


def tree(folder: str) -> list[str]:
    return sorted(os.path.relpath(os.path.join(d, f), folder) for d, _, files in os.walk(folder) for f in files)
