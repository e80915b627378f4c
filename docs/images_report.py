"""Issue 10's measured targets: whole-image synthesis against ground truth, on real views, and speed.

``python docs/images_report.py [--write] [--set PATH]`` (a few minutes on a 2-core CPU)

Prints the table of ``docs/images.md`` (section "Measured targets") and, with ``--write``,
puts it there (between the ``images_report`` markers) and writes the strip of frames
``docs/images/corridor_000-004_strip.png``.

* Ray-cast corridor (``vsynth.groundtruth.corridor_pair``, 512 × 384) at 3.7° and 7.4°, PSNR
  (RGB in [0, 1]) over the whole image against the ray-cast view of the path's camera at
  t ∈ {0.25, 0.5, 0.75}: with the exact μ of both views; with μ from the matcher on the two
  rendered images alone (uint8, completed; :func:`vsynth.dense_structure` defaults), the
  geometry (A∞, e, M) of the exact fit (ppm, as ``vsynth real`` falls back to); with the
  completion's plane steps off (``merge_px = refine_iterations = region_sigma = 0``); and a
  linear morph given the exact correspondences (``bench.splat_quality.linear_morph``).
* VGG Corridor 000 → 004 (``--set``): the model ``vsynth render`` fits (and the cameras',
  ppm), dense μ by the sweep; the frame at t = 1 from image 000 alone against the real 004,
  over the whole image and over the co-visible pixels: the pixels p of 004 whose position in
  000 by 004's own completed μ_j (``x_i ≅ A∞⁻¹ x_j + μ_j e'``) lies inside image 000 and
  that pass the left–right check on the completed fields (000's μ at the nearest pixel of
  that position maps it back to within 1 px of p), off 004's blank border (its last two
  rows are 0, its first and last columns broken: no image, ``vsynth.render_cmd.blank_border``;
  "whole image" is given with and without it; the blank border takes no part in the frames,
  as in ``vsynth render``). Lens distortion: the distance of OpenCV
  DIS matches (forward–backward consistent within 1 px) from the epipolar lines of the
  model's F, and the PSNR of the co-visible pixels, by radius from the image centre.
* Vignetting over six pairs of the set: the fitted fall-off and what it gives at t = 1.
* Speed: ``bench.render_images`` (1920 × 1080 colour, two views, from precomputed μ, two
  threads) and the sweep matcher on Corridor 000–004 (512 × 512), each beside a copy of the
  same bytes timed in the same process; the load average.
"""

from __future__ import annotations

import argparse
import functools
import os
import statistics
import sys
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)  # bench/ (a package at the repository root)

import warp as wp  # noqa: E402

from bench.splat_quality import linear_morph, psnr  # noqa: E402
from vsynth import staging  # noqa: E402
from vsynth.completion import CompletionParameters  # noqa: E402
from vsynth.fields import dense_structure  # noqa: E402
from vsynth.groundtruth import corridor_pair  # noqa: E402
from vsynth.splat import RenderPlan  # noqa: E402

DEFAULT_SET = os.path.join(ROOT, "..", "shared", "data", "oxford_corridor")
DOC = os.path.join(ROOT, "docs", "images.md")
STRIP = os.path.join(ROOT, "docs", "images", "corridor_000-004_strip.png")
BEGIN, END = "<!-- images_report:begin -->", "<!-- images_report:end -->"
TIMES = (0.25, 0.5, 0.75)
NO_PLANE_STEPS = CompletionParameters(merge_px=0.0, refine_iterations=0, region_sigma=0.0)


def synthetic(deg: float) -> dict:
    """PSNR rows of one set-up at TIMES."""
    pair = corridor_pair(deg, (512, 384))
    exact = pair.view_synthesis()
    truth = {t: pair.render_at(t).image for t in TIMES}
    rows = {}

    def frames(mu_i, mu_j, conf_i=None, conf_j=None, resample="gather"):
        plan = RenderPlan(exact.fit, pair.view_i.image, mu_i, image_j=pair.view_j.image, mu_j=mu_j, conf_i=conf_i,
                          conf_j=conf_j, resample=resample)  # fmt: skip
        return [psnr(plan.render(t).numpy(), truth[t]) for t in TIMES]

    rows["exact"] = frames(exact.mu_i.astype(np.float32), exact.mu_j.astype(np.float32))
    rows["exact splat"] = frames(exact.mu_i.astype(np.float32), exact.mu_j.astype(np.float32), resample="splat")
    images = pair.view_i.uint8(), pair.view_j.uint8()
    t0 = time.perf_counter()
    ds = dense_structure(exact.fit, *images)
    seconds = time.perf_counter() - t0
    rows["matcher"] = frames(ds.mu_i, ds.mu_j, ds.conf_i, ds.conf_j)
    rows["matcher splat"] = frames(ds.mu_i, ds.mu_j, ds.conf_i, ds.conf_j, resample="splat")
    old = dense_structure(exact.fit, *images, completion=NO_PLANE_STEPS)
    rows["no plane steps"] = frames(old.mu_i, old.mu_j, old.conf_i, old.conf_j)
    rows["morph"] = [psnr(linear_morph(pair, t, 0.02), truth[t]) for t in TIMES]
    seen = [float(np.mean(ds.matched_i)), float(np.mean(ds.matched_j))]
    return dict(rows=rows, seconds=seconds, matched=seen, planes=(len(ds.info["planes_i"]), len(ds.info["planes_j"])))


def in_view_i(model, mu_j):
    """Where each pixel of view j lies in view i by its own μ_j, ``x_i ≅ A∞⁻¹ x_j + μ_j e'``
    → the pixel grid of view j (H_j, W_j, 3), x_i (H_j, W_j, 2) and the third coordinate (H_j, W_j)."""
    A, e = np.asarray(model.A_inf, np.float64), np.asarray(model.epipole, np.float64)
    A_inv = np.linalg.inv(A)
    H, W = mu_j.shape
    grid = np.stack([*np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float)), np.ones((H, W))], -1)
    q = grid @ A_inv.T + np.asarray(mu_j, np.float64)[..., None] * (-A_inv @ e)
    with np.errstate(divide="ignore", invalid="ignore"):
        return grid, q[..., :2] / q[..., 2:], q[..., 2]


def covisible(model, ds) -> np.ndarray:
    """The co-visible pixels of view j (the module docstring) → (H_j, W_j) bool."""
    A, e = np.asarray(model.A_inf, np.float64), np.asarray(model.epipole, np.float64)
    H, W = ds.mu_j.shape
    Hi, Wi = ds.mu_i.shape
    grid, xi, w = in_view_i(model, ds.mu_j)
    inside = (w > 0) & (xi[..., 0] >= 0) & (xi[..., 0] <= Wi - 1) & (xi[..., 1] >= 0) & (xi[..., 1] <= Hi - 1)
    xi = np.where(inside[..., None], xi, 0.0)
    r, c = np.round(xi[..., 1]).astype(int), np.round(xi[..., 0]).astype(int)
    back = np.concatenate([xi, np.ones((H, W, 1))], -1) @ A.T + ds.mu_i[r, c][..., None].astype(np.float64) * e
    with np.errstate(divide="ignore", invalid="ignore"):
        xj = back[..., :2] / back[..., 2:]
    return inside & (np.linalg.norm(xj - grid[..., :2], axis=-1) <= 1.0)


def psnr8(a, b, mask=None) -> float:
    e = ((np.asarray(a, np.float64) - b) / 255.0) ** 2
    return float(10 * np.log10(1.0 / (e.mean() if mask is None else e[mask].mean())))


def epipolar_offsets(model, image_i, image_j) -> list[tuple[int, int, float, int]]:
    """Median distance (px, in view j) of DIS matches from the epipolar lines of F, by radius in view i."""
    import cv2

    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    forward, backward = dis.calc(image_i, image_j, None), dis.calc(image_j, image_i, None)
    H, W = image_i.shape[:2]
    u, v = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    back = cv2.remap(backward, u + forward[..., 0], v + forward[..., 1], cv2.INTER_LINEAR)
    ok = np.linalg.norm(forward + back, axis=-1) < 1.0
    x_i = np.stack([u.ravel(), v.ravel(), np.ones(H * W)], 1).astype(np.float64)
    x_j = x_i + np.column_stack([forward.reshape(-1, 2), np.zeros(H * W)])
    line = x_i @ np.asarray(model.F).T  # x_jᵀ F x_i = 0
    d = np.abs(np.sum(line * x_j, 1)) / np.hypot(line[:, 0], line[:, 1])
    radius = np.hypot(x_i[:, 0] - (W - 1) / 2, x_i[:, 1] - (H - 1) / 2)
    out = []
    for lo, hi in ((0, 100), (100, 200), (200, 300)):
        m = ok.ravel() & (radius >= lo) & (radius < hi)
        out.append((lo, hi, float(np.median(d[m])), int(m.sum())))
    return out


@functools.cache
def at_one(set_dir: str, a: str, b: str, method: str | None = None) -> dict:
    """View b from view a alone at t = 1, as ``vsynth render`` fits and renders it (its model,
    or ``method``; dense μ; conf off the blank border; the exposure and vignetting it fits):
    the frames with both ("lens"), with the exposure alone ("flat"), with neither ("plain") and
    with both but the colours splatted ("splat"), and the co-visible pixels of view b off its
    blank border."""
    from vsynth.datasets import VGGSet
    from vsynth.render_cmd import blank_border, fit_exposure, fit_set, off_border, set_image

    data = VGGSet(set_dir)
    image_i, image_j = set_image(data, a), set_image(data, b)
    model, method, note = fit_set(set_dir, a, b, method=method)
    ds = dense_structure(model, image_i, image_j)
    exposure = fit_exposure(model, image_i, image_j, ds)
    flat = fit_exposure(model, image_i, image_j, ds, fit_vignetting=False)
    options = dict(lens=exposure.options(), flat=dict(exposure=flat.pair()), plain={},
                   splat=dict(**exposure.options(), resample="splat"))  # fmt: skip
    frames = {name: RenderPlan(model, image_i, ds.mu_i, conf_i=off_border(ds.conf_i, image_i), shape=image_j.shape,
                               **o).render(1.0).numpy().copy() for name, o in options.items()}  # fmt: skip
    content = ~blank_border(image_j)  # 004's last two rows are 0, its first and last columns broken: no image
    return dict(image_i=image_i, image_j=image_j, model=model, method=method, note=note, ds=ds, exposure=exposure,
                frames=frames, content=content, cov=covisible(model, ds) & content)  # fmt: skip


def real(set_dir: str, write: bool) -> dict:
    first = at_one(set_dir, "000", "004")
    out = dict(models={}, identity=psnr8(first["image_i"], first["image_j"]), blank=int((~first["content"]).sum()))
    for which in (None, "ppm"):
        r = at_one(set_dir, "000", "004", which)
        image_i, image_j, model, ds, exposure, cov, content = (
            r[k] for k in ("image_i", "image_j", "model", "ds", "exposure", "cov", "content")
        )
        frame = r["frames"]["lens"]
        H, W = image_j.shape
        u, v = np.meshgrid(np.arange(W), np.arange(H))
        radius = np.hypot(u - (W - 1) / 2, v - (H - 1) / 2)
        bands = [(lo, hi, psnr8(frame, image_j, cov & (radius >= lo) & (radius < hi)),
                  float(np.mean(cov[(radius >= lo) & (radius < hi)])))
                 for lo, hi in ((0, 100), (100, 200), (200, 300), (300, 400))]  # fmt: skip
        out["models"][r["method"]] = dict(
            note=r["note"], exposure=exposure.note, **{name: (psnr8(f, image_j), psnr8(f, image_j, content),
                                                              psnr8(f, image_j, cov))
                                                       for name, f in r["frames"].items() if name != "lens"},
            whole=psnr8(frame, image_j), content=psnr8(frame, image_j, content),
            bound=psnr8(np.where(content, image_j, frame), image_j),  # perfect but for 004's blank border
            covisible=psnr8(frame, image_j, cov), fraction=float(cov.mean()),
            matched=psnr8(frame, image_j, ds.matched_j), matched_fraction=float(np.mean(ds.matched_j)), bands=bands,
            offsets=epipolar_offsets(model, image_i, image_j),
        )  # fmt: skip
        if which is None and write:  # the strip: what `vsynth render SET --views 000 004 --frames 5` writes
            import cv2
            import imageio.v3 as iio

            from vsynth.render_cmd import off_border

            plan = RenderPlan(model, image_i, ds.mu_i, conf_i=off_border(ds.conf_i, image_i), image_j=image_j,
                              mu_j=ds.mu_j, conf_j=off_border(ds.conf_j, image_j), **exposure.options())  # fmt: skip
            tiles = [cv2.resize(plan.render(t).numpy(), (256, 256), interpolation=cv2.INTER_AREA)
                     for t in np.linspace(0, 1, 5)]  # fmt: skip
            gap = np.full((256, 4), 255, np.uint8)
            iio.imwrite(STRIP, np.concatenate([x for tile in tiles for x in (tile, gap)][:-1], axis=1))
    return out


#: σ (px) of the Gaussian that brings 004 down to what 000 resolves there (the best of 0.4 / 0.6 /
#: 0.8 for the oracle rows of :func:`ceilings`, 2026-12-24).
TRUTH_BLUR = 0.6


def ceilings(set_dir: str) -> dict:
    """How far the co-visible PSNR at t = 1 could rise with this μ: image 000 sampled backwards at
    each co-visible pixel of 004 through 004's own completed μ_j (``x_i ≅ A∞⁻¹ x_j + μ_j e'``,
    OpenCV's bilinear / bicubic remap instead of the splat), under the exposure and vignetting
    ``vsynth render`` fits, against 004 as it is and against 004 blurred by :data:`TRUTH_BLUR`
    (the detail 000 lacks where 004 magnifies it) — oracles, not renders."""
    import cv2

    from vsynth.exposure import vignetting

    r = at_one(set_dir, "000", "004")
    model, ds, cov, exposure = r["model"], r["ds"], r["cov"], r["exposure"]
    image_i, image_j = r["image_i"].astype(np.float32), r["image_j"].astype(np.float64)
    grid, xi, _ = in_view_i(model, ds.mu_j)
    u, v = grid[..., 0], grid[..., 1]
    x, y = (np.nan_to_num(xi[..., k]).astype(np.float32) for k in (0, 1))
    gain, offset = (float(np.ravel(a)[0]) for a in exposure.pair())
    k = exposure.vignetting
    lens_i = 1.0 if k is None else vignetting(k, image_i.shape, x, y)
    lens_j = 1.0 if k is None else vignetting(k, image_j.shape, u, v)
    blurred = cv2.GaussianBlur(image_j, (0, 0), TRUTH_BLUR)
    out = {name: (psnr8(r["frames"][key], image_j, cov), psnr8(r["frames"][key], blurred, cov))
           for name, key in (("gather", "lens"), ("splat", "splat"))}  # the renderer's frames  # fmt: skip
    for name, interpolation in (("bilinear", cv2.INTER_LINEAR), ("bicubic", cv2.INTER_CUBIC)):
        c = cv2.remap(image_i, x, y, interpolation).astype(np.float64)
        frame = np.clip(lens_j * (gain * c / lens_i + offset), 0, 255)
        out[name] = (psnr8(frame, image_j, cov), psnr8(frame, blurred, cov))
    return out


#: Seeds of the completion's plane RANSAC (``CompletionParameters.seed``; 0 is the default).
COMPLETION_SEEDS = (1, 2, 3, 4, 5)


def completion_spread(set_dir: str) -> dict:
    """Corridor 000 → 004 at t = 1 as :func:`at_one` renders it, with the completion's other
    seeds: PSNR off the blank border and over each seed's own co-visible pixels."""
    from vsynth.render_cmd import fit_exposure, off_border

    r = at_one(set_dir, "000", "004")
    model, image_i, image_j = r["model"], r["image_i"], r["image_j"]
    out = dict(content=[], covisible=[])
    for seed in COMPLETION_SEEDS:
        ds = dense_structure(model, image_i, image_j, completion=CompletionParameters(seed=seed))
        options = fit_exposure(model, image_i, image_j, ds).options()
        frame = RenderPlan(model, image_i, ds.mu_i, conf_i=off_border(ds.conf_i, image_i), shape=image_j.shape,
                           **options).render(1.0).numpy()  # fmt: skip
        out["content"].append(psnr8(frame, image_j, r["content"]))
        out["covisible"].append(psnr8(frame, image_j, covisible(model, ds) & r["content"]))
    return out


PAIRS = (("000", "002"), ("002", "004"), ("000", "004"), ("004", "006"), ("006", "008"), ("004", "008"))


def vignetting_pairs(set_dir: str) -> list[dict]:
    """Per pair of VGG Corridor (:data:`PAIRS`, :func:`at_one`; 000-004 is that of :func:`real`):
    the fitted V at ρ = 1 and the PSNR at t = 1 from view i alone with the exposure without
    and with the vignetting (co-visible pixels; off the blank border)."""
    rows = []
    for a, b in PAIRS:
        r = at_one(set_dir, a, b)
        frames = [r["frames"][k] for k in ("flat", "lens")]
        rows.append(dict(pair=f"{a}-{b}", method=r["method"], corner=1 + sum(r["exposure"].vignetting),
                         covisible=[psnr8(f, r["image_j"], r["cov"]) for f in frames],
                         content=[psnr8(f, r["image_j"], r["content"]) for f in frames]))  # fmt: skip
    return rows


def speed(set_dir: str) -> dict:
    from bench.matching import _median_time
    from bench.peers import copy_same_bytes
    from bench.render_images import LENS, Clock, frame_bytes, scene, synthetic_model
    from vsynth.datasets import VGGSet
    from vsynth.matching import SweepMatcher
    from vsynth.render_cmd import fit_set, set_image

    device = wp.get_device("cpu")
    rng = np.random.default_rng(0)
    image, mu = scene(1920, 1080, 3, np.uint8, rng)
    plan = RenderPlan(synthetic_model(1920, 1080), image, mu, image_j=image[::-1].copy(), mu_j=mu[::-1].copy(),
                      device=device, threads=2)  # fmt: skip
    times = np.linspace(0.0, 1.0, 30)
    clock = Clock(device)
    plan.render(0.5)
    frame = statistics.median(clock.time(lambda k: plan.render(times[k]), len(times)))
    nbytes = frame_bytes(plan)
    copy = copy_same_bytes(nbytes, "cpu", 2)
    copy_s = statistics.median(clock.time(lambda k: copy(), 15))
    out = dict(frame_s=frame, bytes=nbytes, pixels=plan.pixels, copy_s=copy_s)
    lens = RenderPlan(synthetic_model(1920, 1080), image, mu, image_j=image[::-1].copy(), mu_j=mu[::-1].copy(),
                      device=device, threads=2, **LENS)  # fmt: skip
    lens.render(0.5)
    splat = RenderPlan(synthetic_model(1920, 1080), image, mu, image_j=image[::-1].copy(), mu_j=mu[::-1].copy(),
                       device=device, threads=2, resample="splat", **LENS)  # fmt: skip
    splat.render(0.5)
    plans = [plan, lens, splat]  # in turn, so that the load of the machine falls on all alike
    runs = clock.time(lambda k: plans[k % 3].render(times[k // 3]), 3 * len(times))
    out.update(plain_s=statistics.median(runs[0::3]), lens_s=statistics.median(runs[1::3]),
               splat_s=statistics.median(runs[2::3]))  # fmt: skip
    out["lens_bytes"], out["splat_bytes"] = frame_bytes(lens), frame_bytes(splat)
    data = VGGSet(set_dir)
    image_i, image_j = set_image(data, "000"), set_image(data, "004")
    out["matching"] = []
    for which in (None, "ppm"):
        model, method, _ = fit_set(set_dir, "000", "004", method=which)
        matcher = SweepMatcher(model, image_i.shape, image_j.shape, device=device)
        matcher.match(image_i, image_j)  # compile, allocate
        seconds = _median_time(lambda m=matcher: m.match(image_i, image_j), 5, device)
        volume = max(h * (w + 2 * matcher.params.radius) * d for _, sizes in matcher.plan for h, w, d in sizes)
        src = wp.zeros(volume, dtype=wp.uint16, device=device)
        dst = wp.zeros_like(src)
        copy_s = _median_time(lambda d=dst, s=src: wp.copy(d, s), 20, device)
        candidates = [d for _, sizes in matcher.plan for _, _, d in sizes]
        out["matching"].append(dict(method=method, seconds=seconds, candidates=candidates, volume_bytes=2 * volume,
                                    copy_s=copy_s, memory=matcher.memory_bytes()))  # fmt: skip
    return out


#: The image renderer's GPU run (folder under bench, file): both ways of taking the colours
#: (H200, request 169).
IMAGE_RUN = ("gpu-h200/request-169", "images-cuda.json")
#: The 4K match's JSON, newest first: the fields' download through the matcher's page-locked
#: result, the code of now, on the H200 hosts of requests 167 (twice), 166 and 164 (twice)
#: (``CURRENT_MATCH_RUNS`` of them); then earlier code: the defaults' run (packed sums, 4 threads a
#: scanline; H200, request 162), gpu_check.sh's run with the copies vsynth.staging makes by
#: default (H200, request 138), the first run on the H200 (request 111), the H100's of 2026-12-23.
MATCH_RUNS = [("gpu-h200/request-167", "matching-committed-2.json"), ("gpu-h200/request-167", "matching-committed-1.json"),
              ("gpu-h200/request-166", "matching-cuda.json"), ("gpu-h200/request-164", "matching-new-2.json"),
              ("gpu-h200/request-164", "matching-new-1.json"), ("gpu-h200", "matching-cuda-8-default.json"),
              ("gpu-h200", f"matching-cuda-8-{'pinned' if staging.ENABLED else 'pageable'}.json"),
              ("gpu-h200", "matching-cuda-8.json"), ("gpu-h100", "matching-cuda-8.json"),
              ("gpu-h100", "matching-cuda.json")]  # fmt: skip
CURRENT_MATCH_RUNS = 5


def _card(folder: str) -> str:
    """The card's name in ``bench/<folder>/card.txt`` (nvidia-smi's CSV)."""
    with open(os.path.join(ROOT, "bench", folder, "card.txt")) as f:
        return f.read().splitlines()[1].split(",")[0]


def _numpy_median(match: dict) -> float:
    """A 4K match JSON's median with NumPy images in and NumPy fields out (s)."""
    runs = {(r.get("input", "numpy"), r["output"]): r for r in match.get("runs", [])}
    return runs["numpy", "numpy"]["median_s"] if ("numpy", "numpy") in runs else match["median_s"]


def gpu_rows() -> list[str]:
    """The GPU targets' rows from the JSON of the last GPU runs (this machine has no GPU): the
    1080p colour frame of two views, graph-captured (:data:`IMAGE_RUN`), and the 4K match
    (the newest of :data:`MATCH_RUNS`), each with its card."""
    import json

    def read(folder, name):
        with open(os.path.join(ROOT, "bench", folder, name)) as f:
            return json.load(f)

    try:
        images = read(*IMAGE_RUN)
        folder, name = next(r for r in MATCH_RUNS if os.path.exists(os.path.join(ROOT, "bench", *r)))
        match = read(folder, name)
    except (OSError, StopIteration):
        return ["| 1080p frames/s graph-captured, GPU | not run (bench/RESULTS.md, section GPU) | | | ≥ 1,000 frames/s |",
                "| matching a 4K pair, GPU | not run (bench/RESULTS.md, section GPU) | | | ≤ 100 ms |"]  # fmt: skip
    frame = {r.get("resample", "splat"): r for r in images["rows"] if r["size"] == "1920x1080" and r["channels"] == 3
             and r["views"] == 2 and r["mode"] == "graph+lens"}  # fmt: skip
    r = frame.get("gather", frame.get("splat"))
    splat = (
        f"; colours splatted {frame['splat']['fps']:,.0f} frames/s" if "gather" in frame and "splat" in frame else ""
    )
    m, stages, also = match["median_s"], match["stages_s_threads1"], ""
    runs = {(r.get("input", "numpy"), r["output"]): r for r in match.get("runs", [])}
    if ("numpy", "numpy") in runs:  # the verdict on what most users call: NumPy images in, NumPy fields out
        m, stages = runs["numpy", "numpy"]["median_s"], runs["numpy", "numpy"]["stages_s_threads1"]
        named = {("numpy", "device"): "fields left on the device", ("device", "device"): "images and fields on it"}
        also = "; " + ", ".join(
            f"{label} {runs[k]['median_s'] * 1e3:.0f} ms" for k, label in named.items() if k in runs
        )
    rest = ", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in stages.items() if k != "aggregate")
    current = [(f, n) for f, n in MATCH_RUNS[:CURRENT_MATCH_RUNS] if os.path.exists(os.path.join(ROOT, "bench", f, n))]
    medians = [_numpy_median(read(f, n)) for f, n in current]
    within = sum(x <= 0.1 for x in medians)
    verdict = "✓" if m <= 0.1 else "✗"
    if (folder, name) in current and len(medians) > 1:
        also += (f"; the same code in {len(medians)} runs on H200 hosts (`bench/gpu-h200/request-16[4-7]`): "
                 + ", ".join(f"{x * 1e3:.0f}" for x in medians) + f" ms NumPy in and out, {within} of them ≤ 100 ms "
                 "(the host's preparation and download vary, the device's stages do not)")  # fmt: skip
        verdict = "✓" if within == len(medians) else f"✓ in {within} of {len(medians)} runs"

    return [
        f"| 1920 × 1080 colour uint8, two views, exposure and vignetting, CUDA graph, {images['name']} "
        f"(`bench/{IMAGE_RUN[0]}`) | {r['ms']:.2f} ms = {r['fps']:,.0f} frames/s{' gathered' if splat else ''}{splat} | "
        f"{r['bytes'] / 1e6:.0f} MB a frame | {r['copy_ms']:.2f} ms ({r['x_copy']:.1f}×) | ≥ 1,000 frames/s "
        f"{'✓' if r['fps'] >= 1000 else '✗'} |",
        f"| matching a 3840 × 2160 planar pair, both views, {match['directions']} paths ({match['aggregation']}), "
        f"{_card(folder)} (`bench/{folder}/{name}`) | {m * 1e3:.0f} ms NumPy in and out, {'median of ' + str(match['repeats']) if 'repeats' in match else 'median'} "
        f"(the stages, timed one at a time: aggregation {stages['aggregate'] * 1e3:.0f} ms, {rest}){also} | "
        f"{match['memory_bytes'] / 2**30:.2f} GiB of buffers | "
        f"{match['copy_of_cost_volume_s'] * 1e3:.1f} ms (a cost volume) | ≤ 100 ms {verdict} |",
    ]


def _row(label, cells, target="", met=None) -> str:
    verdict = "" if met is None else (" ✓" if met else " ✗")
    return f"| {label} | " + " | ".join(f"{c:.2f}" for c in cells) + f" | {target}{verdict} |"


def report(set_dir: str, write: bool) -> str:
    load0 = os.getloadavg()[0]
    t_start = time.perf_counter()
    lines = [
        "Command: `python docs/images_report.py --write` (2-core CPU, Warp's CPU backend; "
        f"load average {load0:.1f} at the start, {{load1}} at the end; {{minutes}} min).",
        "",
        "**Ray-cast corridor, 512 × 384, PSNR (dB) over the whole image against the ray-cast view at t**",
        "",
        "| | t = 0.25 | t = 0.5 | t = 0.75 | target |",
        "|---|---|---|---|---|",
    ]
    figures = {}
    for deg in (3.7, 7.4):
        s = synthetic(deg)
        figures[deg] = s
        r = s["rows"]
        gain = [a - b for a, b in zip(r["exact"], r["morph"])]
        if deg == 3.7:
            lines.append(_row(f"{deg}°: exact μ, both views", r["exact"], "≥ 35", min(r["exact"]) >= 35))
            lines.append(_row(f'{deg}°: exact μ, colours splatted (`resample="splat"`)', r["exact splat"]))
            lines.append(_row(f"{deg}°: matcher from the two images", r["matcher"], "≥ 32", min(r["matcher"]) >= 32))
        else:
            lines.append(_row(f"{deg}°: exact μ, both views", r["exact"]))
            lines.append(_row(f"{deg}°: exact μ, colours splatted", r["exact splat"]))
            lines.append(_row(f"{deg}°: matcher from the two images", r["matcher"], "≥ 28", min(r["matcher"]) >= 28))
        lines.append(_row(f"{deg}°: matcher, colours splatted", r["matcher splat"]))
        lines.append(_row(f"{deg}°: matcher, completion without the plane steps", r["no plane steps"]))
        lines.append(_row(f"{deg}°: linear morph, exact correspondences", r["morph"]))
        lines.append(_row(f"{deg}°: exact μ − linear morph", gain, "≥ 4" if deg == 3.7 else "", min(gain) >= 4 if
                          deg == 3.7 else None))  # fmt: skip
    notes = ", ".join(f"{d}°: {figures[d]['seconds']:.1f} s, matched {figures[d]['matched'][0]:.0%} / "
                      f"{figures[d]['matched'][1]:.0%}, planes {figures[d]['planes'][0]} / {figures[d]['planes'][1]}"
                      for d in figures)  # fmt: skip
    lines += ["", f"Dense μ (match and completion, both views): {notes}.", ""]
    rl = real(set_dir, write)
    lines += [
        "**VGG Corridor 000 → 004 (512 × 512 grey), t = 1 from image 000 alone against the real 004**",
        "",
        "| model | whole image | off 004's blank border | co-visible (fraction) | matched in 004 (fraction) | target "
        "(off the blank border / co-visible) |",
        "|---|---|---|---|---|---|",
    ]
    for method, m in rl["models"].items():
        met = m["content"] >= 26 and m["covisible"] >= 31
        lines.append(f"| {method} | {m['whole']:.2f} | {m['content']:.2f} | {m['covisible']:.2f} ({m['fraction']:.0%}) | "
                     f"{m['matched']:.2f} ({m['matched_fraction']:.0%}) | ≥ 26 / ≥ 31 {'✓' if met else '✗'} |")  # fmt: skip
        for key, label in (("splat", "colours splatted (`--resample splat`)"), ("flat", "exposure without vignetting"),
                           ("plain", "exposures left equal, no vignetting")):  # fmt: skip
            lines.append(f"| {method}, {label} | {m[key][0]:.2f} | {m[key][1]:.2f} | {m[key][2]:.2f} | | |")
    first = next(iter(rl["models"].values()))
    lines += ["", f"Identity (image 000 as 004): {rl['identity']:.2f} dB. 004's blank border: {rl['blank']} pixels "
              f"(its last two rows are 0, its first and last columns broken, `vsynth.render_cmd.blank_border`): a "
              f"frame exact on every other pixel of 004 would score {first['bound']:.2f} dB over the whole image, so "
              "the whole-image target is read off it. "
              f"`vsynth render`'s {first['note']}; its {first['exposure']} "
              "(`vsynth.exposure`; the rows without either: `--no-exposure`).", ""]  # fmt: skip
    spread = completion_spread(set_dir)
    lines += [f"The same frame with the completion's plane RANSAC seeded {COMPLETION_SEEDS[0]}-{COMPLETION_SEEDS[-1]} "
              f"instead of 0: co-visible {min(spread['covisible']):.2f}-{max(spread['covisible']):.2f} dB, off the "
              f"blank border {min(spread['content']):.2f}-{max(spread['content']):.2f} dB. The figures above carry "
              "that much chance: a change of A∞ by 2e-7 of its entries (the refinement's analytic Jacobian, "
              "2026-12-18) moved the co-visible PSNR from 29.53 to 29.83 dB; one of about 1e-9 of them (the analytic "
              "Jacobian of F's refinement, 2026-12-24: F the same to 7e-11) from 29.83 to 29.72 dB, and the region "
              "off the blank border from 27.60 to 27.96 dB.", ""]  # fmt: skip
    ceiling = ceilings(set_dir)
    lines += ["With this μ, how far another resampling could go (`ceilings`, oracles on the same co-visible pixels, "
              "pln, under the same exposure and vignetting): image 000 sampled backwards through 004's own completed "
              f"μ_j scores {ceiling['bilinear'][0]:.2f} dB bilinear and {ceiling['bicubic'][0]:.2f} dB bicubic, "
              f"the renderer {ceiling['gather'][0]:.2f} dB gathering and {ceiling['splat'][0]:.2f} splatting; against "
              f"004 blurred by a Gaussian of σ = {TRUTH_BLUR} px (the detail 000 lacks where 004 magnifies it) "
              f"{ceiling['bilinear'][1]:.2f} / {ceiling['bicubic'][1]:.2f} and {ceiling['gather'][1]:.2f} / "
              f"{ceiling['splat'][1]:.2f} dB.", ""]  # fmt: skip
    lines += ["Lens distortion, by radius from the image centre (px):", "",
              "| model | | 0–100 | 100–200 | 200–300 | 300–400 |", "|---|---|---|---|---|---|"]  # fmt: skip
    for method, m in rl["models"].items():
        lines.append(f"| {method} | DIS matches off F's epipolar lines, median px (matches) | "
                     + " | ".join(f"{d:.2f} ({n})" for _, _, d, n in m["offsets"]) + " | |")  # fmt: skip
        lines.append(f"| {method} | PSNR of the co-visible pixels at t = 1 (their fraction) | "
                     + " | ".join(f"{p:.2f} ({f:.0%})" for _, _, p, f in m["bands"]) + " |")  # fmt: skip
    lines += ["", "Vignetting over pairs of VGG Corridor (t = 1 from view i alone against view j, "
              "`vsynth render`'s model and dense μ; the exposure without → with the vignetting):", "",
              "| pair | model | fitted V at ρ = 1 | co-visible (dB) | off the blank border (dB) |",
              "|---|---|---|---|---|"]  # fmt: skip
    for r in vignetting_pairs(set_dir):
        lines.append(f"| {r['pair']} | {r['method']} | {r['corner']:.3f} | {r['covisible'][0]:.2f} → "
                     f"{r['covisible'][1]:.2f} | {r['content'][0]:.2f} → {r['content'][1]:.2f} |")  # fmt: skip
    sp = speed(set_dir)
    fps, x_copy = 1.0 / sp["frame_s"], sp["frame_s"] / sp["copy_s"]
    lines += [
        "",
        "**Speed** (medians in one process; the copy moves the same bytes on the same threads)",
        "",
        "| what | measured | bytes | copy of those bytes | target |",
        "|---|---|---|---|---|",
        f"| 1920 × 1080 colour uint8, two views, from precomputed μ, gathered, 2 threads (30 frames) | "
        f"{sp['frame_s'] * 1e3:.1f} ms = {fps:.1f} frames/s | {sp['bytes'] / 1e6:.0f} MB a frame ({sp['bytes'] / sp['pixels']:.0f} B "
        f"per output pixel; steps: `kernels/gathering.py`) | {sp['copy_s'] * 1e3:.1f} ms (the frame takes {x_copy:.1f}× the copy) "
        f"| ≥ 10 frames/s {'✓' if fps >= 10 else '✗'} |",
        f"| the same with the exposure and vignetting on, as `vsynth render` (in turn with the above and below) | "
        f"{sp['lens_s'] * 1e3:.1f} ms = {1 / sp['lens_s']:.1f} frames/s ({sp['lens_s'] / sp['plain_s']:.3f}× the "
        f"above's {sp['plain_s'] * 1e3:.1f} ms in the same run) | {sp['lens_bytes'] / 1e6:.0f} MB | | ≥ 10 frames/s "
        f"{'✓' if sp['lens_s'] <= 0.1 else '✗'} |",
        f"| the same, colours splatted (`--resample splat`) | {sp['splat_s'] * 1e3:.1f} ms = {1 / sp['splat_s']:.1f} "
        f"frames/s | {sp['splat_bytes'] / 1e6:.0f} MB (+ 1/V, 4 B per source pixel) | | |",
    ]
    for m in sp["matching"]:
        lines.append(
            f"| matching Corridor 000–004, 512 × 512, both views, 2 threads, model {m['method']} (candidates "
            f"{' / '.join(map(str, m['candidates']))}) | {m['seconds']:.2f} s | {m['memory'] / 2**20:.0f} MiB of "
            f"buffers; cost volume {m['volume_bytes'] / 2**20:.0f} MiB | {m['copy_s'] * 1e3:.1f} ms "
            f"(the match takes {m['seconds'] / m['copy_s']:.0f}× the copy) | ≤ 2 s {'✓' if m['seconds'] <= 2 else '✗'} |"
        )
    lines += gpu_rows()
    text = "\n".join(lines)
    return text.replace("{load1}", f"{os.getloadavg()[0]:.1f}").replace(
        "{minutes}", f"{(time.perf_counter() - t_start) / 60:.1f}"
    )


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", default=DEFAULT_SET, help="the VGG Corridor set (default: ../shared/data/...)")
    parser.add_argument("--write", action="store_true", help="update docs/images.md and the strip PNG")
    args = parser.parse_args(argv)
    wp.config.quiet = True
    if not os.path.isdir(args.set):
        parser.error(f"the Corridor set is not at {os.path.abspath(args.set)}")
    text = report(args.set, args.write)
    print(text)
    if args.write:
        with open(DOC) as f:
            doc = f.read()
        if BEGIN not in doc or END not in doc:
            raise SystemExit(f"{DOC}: the markers {BEGIN} … {END} are missing")
        head, rest = doc.split(BEGIN, 1)
        tail = rest.split(END, 1)[1]
        with open(DOC, "w") as f:
            f.write(f"{head}{BEGIN}\n{text}\n{END}{tail}")


if __name__ == "__main__":
    main()
