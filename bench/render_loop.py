"""A render loop: re-synthesise a 60-step t-sweep of a 1920×1080 grid of dense correspondences.

``python -m bench.render_loop [--device cpu|cuda] [--steps 60] [--sweeps 5]``

The correspondences are a dense field over a 1920×1080 image (2,073,600 points) with the
paper scene's geometry and a smooth synthetic depth. μ is computed once; each step of the
sweep enqueues one transfer launch into a preallocated output. Reported: steps per second
(median over sweeps) when t is set per step (M^t on the host, pinned upload), when the
sweep's matrices were uploaded once, as a CUDA graph of the sweep (CUDA), and for one
launch writing all 60 views (K = 60); on the CPU also split over every core.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import warp as wp

from bench.peers import bytes_per_point, copy_same_bytes, cpu_threads
from vsynth import ViewSynthesis
from vsynth.render import TransferPlan, launch_structure
from vsynth.synthetic import paper_scene


def dense_field(width=1920, height=1080):
    obs = paper_scene().observe(0.0)
    vs = ViewSynthesis.fit(obs.x_i, obs.x_j, method="pln", **obs.fit_arguments())
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    x_i = np.column_stack([u.ravel(), v.ravel()])
    mu = 1.0 + 0.15 * np.sin(u.ravel() / 240.0) * np.cos(v.ravel() / 180.0)  # smooth depth
    y = x_i @ vs.A_inf[:, :2].T + vs.A_inf[:, 2] + mu[:, None] * vs.epipole
    return vs, x_i.astype(np.float32), (y[:, :2] / y[:, 2:]).astype(np.float32)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.render_loop", description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda" if wp.is_cuda_available() else "cpu")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--sweeps", type=int, default=5)
    args = parser.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    device = wp.get_device(args.device)
    vs, x_i, x_j = dense_field()
    n, steps = len(x_i), args.steps
    t = np.linspace(0.0, 1.0, steps)
    wi = wp.array(np.ascontiguousarray(x_i.T), device=device)  # (2, N) columns: the kernels' layout
    wj = wp.array(np.ascontiguousarray(x_j.T), device=device)
    mu = wp.empty(n, dtype=wp.float32, device=device)
    out = wp.empty((1, 2, n), dtype=wp.float32, device=device)  # (K, 2, N)
    threads = cpu_threads() if device.is_cpu else None
    launch_structure(vs.A_inf, vs.epipole, wi, wj, mu, threads=threads)

    def sweep(step):
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        step()
        wp.synchronize_device(device)
        return steps / (time.perf_counter() - t0)

    interactive = TransferPlan(vs.M, capacity=1, device=device)
    known = TransferPlan(vs.M, capacity=steps, device=device)
    known.set_times(t)

    def per_step_times(threads=None):  # t not known ahead: M^t on the host, upload, launch
        for tk in t:
            interactive.set_times(tk)
            interactive.launch(wi, mu, out, threads=threads)

    def per_step_known(threads=None):  # the sweep's matrices uploaded once
        for k in range(steps):
            known.launch(wi, mu, out, first=k, count=1, threads=threads)

    all_out = wp.empty((steps, 2, n), dtype=wp.float32, device=device)
    variants = {
        "set_times + launch per step": per_step_times,
        "launch per step (sweep uploaded once)": per_step_known,
        f"one launch, K = {steps}": lambda threads=None: known.launch(wi, mu, all_out, threads=threads),
    }
    results = {}
    for name, run in variants.items():
        run()  # warm-up
        results[name] = statistics.median(sweep(run) for _ in range(args.sweeps))
        if device.is_cpu and threads and threads > 1:
            run(threads)
            results[f"{name}, {threads} threads"] = statistics.median(
                sweep(lambda run=run: run(threads)) for _ in range(args.sweeps)
            )
    if device.is_cuda:
        with wp.ScopedCapture(device=device) as capture:
            per_step_known()
        wp.capture_launch(capture.graph)
        results["CUDA graph of the sweep's launches"] = statistics.median(
            sweep(lambda: wp.capture_launch(capture.graph)) for _ in range(args.sweeps)
        )
    # the roofline: a copy of the bytes one step must move (read x_i, μ; write one view), per step
    step_bytes = bytes_per_point("transfer", 1) * n
    copy = copy_same_bytes(step_bytes, str(device), threads or 1)
    copy()
    roofline = statistics.median(sweep(lambda: [copy() for _ in range(steps)]) for _ in range(args.sweeps))
    print(f"render loop: {n:,} correspondences (1920×1080), {steps}-step t-sweep, device {device} ({device.name})")
    print(f"  {'implementation':48s} {'steps/s':>10s}   {'Gpoints/s':>9s} {'GB/s':>7s} {'× copy':>6s}")
    for name, rate in results.items():
        print(
            f"  {name:48s} {rate:10.1f}   {rate * n / 1e9:9.2f} {rate * step_bytes / 1e9:7.1f} {rate / roofline:6.2f}"
        )
    label = f"copy of one step's {step_bytes / 1e6:.0f} MB"
    print(f"  {label:48s} {roofline:10.1f}   {'':9s} {roofline * step_bytes / 1e9:7.1f}   1.00")


if __name__ == "__main__":
    main()
