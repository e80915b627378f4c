"""Frames per second of the image renderer (``vsynth.splat.RenderPlan``) from precomputed μ.

``python -m bench.render_images [--device cpu|cuda] [--sizes 512x384 1920x1080] [--frames 30]
[--dtype uint8|float32] [--channels 1 3] [--views 1 2] [--json FILE]``

Per size, grey and colour, one and two views: a plan over synthetic images and smooth μ
fields (a camera turned by 3° and stepped sideways, so nearly every pixel lands in the
frame), then a t-sweep of ``--frames`` frames. Reported: the median frame time, frames/s,
the bytes a frame must move (each buffer read or written once per step, the table in
``kernels/splatting.py``), the GB/s that makes, and the time of a copy of the same bytes
measured in the same run (``× copy``: frame time over copy time).

CPU: the host clock around each frame (Warp's CPU launches are synchronous); with 1 thread
and with 2 (views, or halves of one view, scattered into separate buffers). CUDA: CUDA
events on the plan's stream; ``render`` is set_time (M^t on the host, an asynchronous copy
from pinned memory) + the frame's launches; ``graph`` is set_time + one replay of the
frame captured once as a CUDA graph (``wp.ScopedCapture``); the copy is device-to-device.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import statistics
import time

import numpy as np
import warp as wp

from bench.peers import copy_same_bytes
from vsynth.splat import RESAMPLE, RESAMPLING, RenderPlan


def synthetic_model(width: int, height: int) -> np.ndarray:
    """M = [[A∞, e], [0, 1]] of a camera turned by 3° about the vertical axis and stepped
    sideways (f = 0.8·width): A∞ = K R K⁻¹, e = K t."""
    f = 0.8 * width
    K = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]])
    a = np.deg2rad(3.0)
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    M = np.eye(4)
    M[:3, :3] = K @ R @ np.linalg.inv(K)
    M[:3, 3] = K @ np.array([-0.05, 0.0, 0.0])
    return M


def scene(width: int, height: int, channels: int, dtype, rng):
    """Random images and smooth μ fields in [0.5, 1.5] (inverse depths 2:1)."""
    c, r = np.meshgrid(np.arange(width) / width, np.arange(height) / height)
    mu = (1.0 + 0.5 * np.sin(6.0 * c) * np.cos(4.0 * r)).astype(np.float32)
    shape = (height, width) if channels == 1 else (height, width, channels)
    image = rng.integers(0, 256, shape).astype(dtype) if dtype == np.uint8 else rng.random(shape, np.float32)
    return image, mu


def frame_bytes(plan: RenderPlan) -> int:
    """Bytes one frame reads and writes, each buffer once per step (the tables in
    kernels/splatting.py and, gathering, kernels/gathering.py: a view's pixels read once)."""
    C, B = plan.channels, plan.channels * np.dtype(plan.dtype).itemsize
    S, P, L = 4 * (C + 1), plan.pixels, plan.lanes
    sources = sum(v["n"] for v in plan._views)
    pyramid = B + (S + 1) / 4 + 2 * S / 3 + 1 / 4  # output, level 1, push–pull
    if plan.resample == "gather":
        per_source = (8 + 16) + 12 + 16 + B  # transform, depth, inverse depth, the image gathered
        per_target = 4 + 8 + (4 + 16) + 16  # clear, depth, inverse depth, its read and clearing (per lane)
        per_output = (12 if L == 2 else 0) + 8 * len(plan._views) + S + 2 * S + pyramid  # μ, conf; acc; normalise
        return int(sources * per_source + P * (L * per_target + per_output))
    per_source = (8 + 16) + 12 + (16 + B) + (4 if plan.vignetting else 0)  # transform, depth, colour (1/V)
    per_target = 4 + 8 + (4 + 2 * S) + 2 * S  # clear, depth, colour, normalise (per lane)
    per_output = (12 if L == 2 else 0) + pyramid  # merge
    return int(sources * per_source + P * (L * per_target + per_output))


class Clock:
    """Seconds of ``run()``: host clock on the CPU, CUDA events on the device's stream."""

    def __init__(self, device):
        self.device = device
        self.cpu = []  # CPU: process CPU seconds (all threads) of each run of the last time()

    def time(self, run, repeats: int) -> list[float]:
        if self.device.is_cpu:
            out, self.cpu = [], []
            for k in range(repeats):
                c0, t0 = time.process_time(), time.perf_counter()
                run(k)
                out.append(time.perf_counter() - t0)
                self.cpu.append(time.process_time() - c0)
            return out
        events = [
            (wp.Event(self.device, enable_timing=True), wp.Event(self.device, enable_timing=True))
            for _ in range(repeats)
        ]
        stream = wp.get_stream(self.device)  # the plan's launches and copies go to it
        wp.synchronize_device(self.device)
        for k, (a, b) in enumerate(events):
            stream.record_event(a)
            run(k)
            stream.record_event(b)
        wp.synchronize_device(self.device)
        return [wp.get_event_elapsed_time(a, b) / 1e3 for a, b in events]


#: ``--lens``: an exposure and a vignetting as ``vsynth render`` fits them (VGG Corridor-like).
LENS = dict(exposure=(0.98, -1.0), vignetting=(-0.1, -0.08))


def measure(device, width, height, channels, views, dtype, frames, threads, rng, lens=False,
            resample=RESAMPLE) -> list[dict]:  # fmt: skip
    image, mu = scene(width, height, channels, dtype, rng)
    second = dict(image_j=image[::-1].copy(), mu_j=mu[::-1].copy()) if views == 2 else {}
    options = LENS if lens else {}
    plan = RenderPlan(synthetic_model(width, height), image, mu, device=device, threads=threads, resample=resample,
                      **second, **options)  # fmt: skip
    times = np.linspace(0.0, 1.0, frames)
    clock = Clock(device)
    nbytes = frame_bytes(plan)
    copy = copy_same_bytes(nbytes, str(device), threads if device.is_cpu else 1)
    rows = []

    def row(mode, seconds):
        med = statistics.median(seconds)
        cpu = statistics.median(clock.cpu) if device.is_cpu else None
        copy_s = statistics.median(clock.time(lambda k: copy(), max(5, frames // 2)))
        rows.append(
            dict(
                device=str(device),
                name=device.name,
                size=f"{width}x{height}",
                channels=channels,
                views=views,
                dtype=np.dtype(dtype).name,
                threads=plan.lanes if device.is_cpu else None,
                mode=mode + ("+lens" if lens else ""),
                resample=resample,
                ms=med * 1e3,
                cpu_ms=cpu * 1e3 if cpu is not None else None,
                fps=1.0 / med,
                bytes=nbytes,
                GBps=nbytes / med / 1e9,
                copy_ms=copy_s * 1e3,
                x_copy=med / copy_s,
            )  # fmt: skip
        )

    plan.render(0.5)  # warm
    row("render", clock.time(lambda k: plan.render(times[k]), frames))
    if device.is_cuda:
        with wp.ScopedCapture(device=device) as capture:
            plan.launch()

        def replay(k):
            plan.set_time(times[k])
            wp.capture_launch(capture.graph)

        replay(0)
        row("graph", clock.time(replay, frames))
    return rows


def profile(width, height, channels, views, dtype, frames, rng) -> dict:
    """CPU milliseconds per frame of each kernel (one lane; each launch timed on its thread)."""
    image, mu = scene(width, height, channels, dtype, rng)
    second = dict(image_j=image[::-1].copy(), mu_j=mu[::-1].copy()) if views == 2 else {}
    plan = RenderPlan(synthetic_model(width, height), image, mu, device="cpu", threads=1, **second)
    spent: dict[str, float] = {}
    launch = plan._launch

    def timed(kernel, dim, inputs):
        t0 = time.thread_time()
        launch(kernel, dim, inputs)
        name = kernel.key.split("__locals__")[-1]
        spent[name] = spent.get(name, 0.0) + time.thread_time() - t0

    plan._launch = timed
    for t in np.linspace(0.2, 0.8, frames):
        plan.render(t)
    return {name: 1e3 * s / frames for name, s in spent.items()}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.render_images", description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda" if wp.is_cuda_available() else "cpu")
    parser.add_argument("--sizes", nargs="+", default=["512x384", "1920x1080"])
    parser.add_argument("--frames", type=int, default=30)
    parser.add_argument("--dtype", choices=["uint8", "float32"], default="uint8")
    parser.add_argument("--channels", type=int, nargs="+", default=[1, 3])
    parser.add_argument("--views", type=int, nargs="+", default=[1, 2], choices=[1, 2])
    parser.add_argument("--profile", action="store_true", help="CPU: per-kernel CPU time per frame, one lane")
    parser.add_argument("--lens", action="store_true", help="also each row with exposure and vignetting on (LENS)")
    parser.add_argument("--resample", nargs="+", choices=RESAMPLING, default=list(RESAMPLING),
                        help="how the frames take the views' colours (default: both)")  # fmt: skip
    parser.add_argument("--json", help="also write the rows as JSON")
    args = parser.parse_args(argv)
    wp.config.quiet = True
    device = wp.get_device(args.device)
    rng = np.random.default_rng(0)
    rows = []
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    print(f"image renderer on {device} ({device.name}), {args.dtype} pixels, median of {args.frames} frames")
    if device.is_cpu and load:  # other processes on the machine slow every row alike
        print(f"  load average at the start: {load[0]:.2f} on {os.cpu_count()} CPUs")
    print(
        f"  {'size':>9s} {'C':>2s} {'views':>5s} {'resample':>8s} {'mode':>10s} {'ms':>8s} {'frames/s':>9s} {'MB':>7s} {'GB/s':>6s} "
        f"{'copy ms':>8s} {'× copy':>6s}" + (f" {'CPU ms':>7s}" if device.is_cpu else "")
    )
    for size in args.sizes:
        width, height = (int(s) for s in size.lower().split("x"))
        for channels in args.channels:
            for views in args.views:
                lanes, lenses = (1, 2) if device.is_cpu else (1,), (False, True) if args.lens else (False,)
                for resample, threads, lens in itertools.product(args.resample, lanes, lenses):
                    for r in measure(device, width, height, channels, views, np.dtype(args.dtype), args.frames, threads,
                                     rng, lens, resample):  # fmt: skip
                        rows.append(r)
                        mode = r["mode"] + (f", {r['threads']} thr" if device.is_cpu else "")
                        print(
                            f"  {r['size']:>9s} {channels:2d} {views:5d} {resample:>8s} {mode:>10s} {r['ms']:8.2f} {r['fps']:9.1f} "
                            f"{r['bytes'] / 1e6:7.1f} {r['GBps']:6.1f} {r['copy_ms']:8.2f} {r['x_copy']:6.1f}"
                            + (f" {r['cpu_ms']:7.1f}" if device.is_cpu else "")
                        )
    if device.is_cpu and args.profile:
        for size in args.sizes:
            width, height = (int(s) for s in size.lower().split("x"))
            for channels in args.channels:
                for views in args.views:
                    ms = profile(width, height, channels, views, np.dtype(args.dtype), args.frames, rng)
                    cells = ", ".join(f"{name} {v:.1f}" for name, v in ms.items())
                    print(f"  CPU ms per frame by kernel, {size} C={channels} views={views}: {cells}")
    if device.is_cpu and load:
        print(f"  load average at the end: {os.getloadavg()[0]:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(device=str(device), name=device.name, warp=wp.__version__, rows=rows), f, indent=1)


if __name__ == "__main__":
    main()
