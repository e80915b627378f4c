"""``python -m bench``: throughput of the μ and transfer kernels against their peers.

For each N and operation (μ; transfer with K = 1, 9, 32 values of t in one launch) it times,
after a warm-up, the median of repeated runs of every implementation in ``peers`` on one
device, and a plain copy of the same number of bytes on that device (the roofline). It
reports points/s, achieved GB/s from the bytes each point must move, and the ratios to the
copy and to NumPy float32; prints a table and writes JSON. On CUDA every implementation is
timed with CUDA events on one stream (PyTorch's current stream, shared with Warp and CuPy).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass

import numpy as np
import warp as wp

from bench import peers


@dataclass
class Problem:
    x_i: np.ndarray  # (N,2) float32
    x_j: np.ndarray
    mu: np.ndarray  # (N,) float32
    A: np.ndarray  # (3,3)
    e: np.ndarray  # (3,)
    M: np.ndarray  # (4,4)
    t: np.ndarray  # (K,)
    mats: np.ndarray  # (K,3,4)
    F: np.ndarray  # (3,3)


def make_problem(n: int, k: int, rng) -> Problem:
    """Dense correspondences of the paper scene's geometry: x_i uniform over 1600×1200,
    μ in [0.8, 1.2], x_j their exact transfer (so μ is well defined)."""
    from vsynth import ViewSynthesis
    from vsynth.motion import transfer_matrices
    from vsynth.synthetic import paper_scene

    obs = paper_scene().observe(0.0)
    vs = ViewSynthesis.fit(obs.x_i, obs.x_j, method="ppm", **obs.fit_arguments())
    x_i = rng.uniform((0, 0), (1600, 1200), (n, 2))
    mu = rng.uniform(0.8, 1.2, n)
    y = x_i @ vs.A_inf[:, :2].T + vs.A_inf[:, 2] + mu[:, None] * vs.epipole
    x_j = y[:, :2] / y[:, 2:]
    t = np.linspace(0.0, 1.0, k) if k > 1 else np.array([0.5])
    mats = transfer_matrices(vs.M, t)
    f32 = np.float32
    x_j = x_j + rng.normal(0, 0.5, x_j.shape)  # off the epipolar lines, for the correction
    return Problem(x_i.astype(f32), x_j.astype(f32), mu.astype(f32), vs.A_inf, vs.epipole, vs.M, t, mats, vs.F)


class Clock:
    """Medians of repeated runs: CUDA events on one stream, or the host clock on the CPU."""

    def __init__(self, device: str):
        self.device = device
        self.cuda = device.startswith("cuda")
        if self.cuda:
            import torch

            self.torch = torch
            self.stream = torch.cuda.current_stream()
            self.warp_stream = wp.stream_from_torch(self.stream)

    def __call__(self, run, budget_s: float = 1.0, min_repeats: int = 3, max_repeats: int = 50) -> float:
        if not self.cuda:
            run()  # warm-up (compilation, first-touch)
            t0 = time.perf_counter()
            run()
            first = time.perf_counter() - t0
            times = [first]
            for _ in range(int(np.clip(budget_s / max(first, 1e-9), min_repeats, max_repeats)) - 1):
                t0 = time.perf_counter()
                run()
                times.append(time.perf_counter() - t0)
            return statistics.median(times)
        torch = self.torch
        import contextlib

        cupy_stream = contextlib.nullcontext()
        try:
            import cupy

            cupy_stream = cupy.cuda.ExternalStream(self.stream.cuda_stream)
        except ImportError:
            pass
        with wp.ScopedStream(self.warp_stream), cupy_stream:
            run()
            torch.cuda.synchronize()
            pairs = []
            for _ in range(max_repeats):
                a, b = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
                a.record(self.stream)
                run()
                b.record(self.stream)
                pairs.append((a, b))
            torch.cuda.synchronize()
        return statistics.median(a.elapsed_time(b) / 1e3 for a, b in pairs)


# op → its implementations: Warp, NumPy, PyTorch, OpenCV (None: no such peer), CuPy, raw CUDA
_PEERS = {
    "mu": (peers.warp_mu, peers.numpy_mu, peers.torch_mu, None, peers.cupy_mu, peers.cupy_raw_mu),
    "transfer": (peers.warp_transfer, peers.numpy_transfer, peers.torch_transfer, peers.opencv_transfer,
                 peers.cupy_transfer, peers.cupy_raw_transfer),
    "correction": (peers.warp_correction, peers.numpy_correction, peers.torch_correction, None,
                   peers.cupy_correction, None),
}  # fmt: skip


def implementations(op: str, device: str, threads: int):
    """(name, factory(problem) → run or None) for one operation and device."""
    warp, numpy_, torch_, opencv, cupy_, raw = _PEERS[op]
    cpu = device == "cpu"
    impls = [
        ("vsynth-warp", lambda p: warp(p, device)),
        ("vsynth-warp-columns", lambda p: warp(p, device, columns=True)),
    ]
    if cpu and threads > 1:
        impls.append((f"vsynth-warp-{threads}threads", lambda p: warp(p, device, threads)))
    impls += [("numpy-float32", lambda p: numpy_(p, np.float32) if cpu else None),
              ("numpy-float64", lambda p: numpy_(p, np.float64) if cpu else None),
              ("torch", lambda p: torch_(p, device))]  # fmt: skip
    if opencv is not None:
        impls.append(("opencv", lambda p: opencv(p, device)))
    impls += [("cupy", lambda p: cupy_(p, device))]
    if raw is not None:
        impls.append(("cupy-rawkernel-f32", lambda p: raw(p, device)))
    return impls


def memory_needed(op: str, name: str, n: int, k: int) -> float:
    """Rough peak bytes of an implementation (inputs, outputs, temporaries)."""
    scale = 8 if "float64" in name else 4
    if op in ("mu", "correction"):
        temporaries = 12 if op == "mu" else 30
        return (
            n * scale * (8 + (temporaries if name.startswith(("numpy", "torch", "cupy")) and "raw" not in name else 0))
        )
    out = n * k * 2 * scale
    temporaries = (
        n * k * 3 * scale * 2 if name.startswith(("numpy", "torch", "cupy", "opencv")) and "raw" not in name else 0
    )
    return n * 4 * scale + out + temporaries


def release_memory() -> None:
    """Give the frameworks' cached device memory back between implementations."""
    import gc

    gc.collect()
    try:
        import torch

        if torch.cuda.is_available():
            torch.cuda.empty_cache()
    except ImportError:
        pass
    try:
        import cupy

        cupy.get_default_memory_pool().free_all_blocks()
    except ImportError:
        pass


def add_copies_option(parser) -> None:
    """``--copies pinned|pageable``: how NumPy arrays reach a GPU (:func:`apply_copies`)."""
    parser.add_argument("--copies", choices=("pinned", "pageable"), default=None,
                        help="between NumPy and a GPU: through vsynth.staging's pinned buffers, or plain "
                             "(default: vsynth.staging.ENABLED's)")  # fmt: skip


def apply_copies(choice: str | None) -> None:
    """Set :data:`vsynth.staging.ENABLED` from ``--copies`` (None: leave it)."""
    from vsynth import staging

    if choice:
        staging.ENABLED = choice == "pinned"


def versions() -> dict:
    out = {"python": platform.python_version(), "numpy": np.__version__, "warp": wp.config.version}
    for name in ("torch", "cupy", "cv2", "scipy"):
        try:
            out[name] = __import__(name).__version__
        except ImportError:
            pass
    return out


def card(device: str) -> str:
    if device.startswith("cuda"):
        return wp.get_device(device).name
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip() + f" ({peers.cpu_threads()} cores available)"
    except OSError:
        pass
    return platform.processor()


def run(args) -> dict:
    device = args.device
    threads = peers.cpu_threads() if device == "cpu" else 1
    clock = Clock(device)
    rng = np.random.default_rng(0)
    budget = args.memory_gb * 1e9
    rows = []
    for n in args.sizes:
        for op, k in [("mu", 0)] + [("transfer", k) for k in args.ks] + [("correction", 0)]:
            problem = make_problem(n, max(k, 1), rng)
            nbytes = peers.bytes_per_point(op, k) * n
            copies = [("copy", lambda nbytes=nbytes: peers.copy_same_bytes(nbytes, device))]
            if device == "cpu" and threads > 1:
                copies.append(
                    (f"copy-{threads}threads", lambda nbytes=nbytes: peers.copy_same_bytes(nbytes, device, threads))
                )
            if device.startswith("cuda"):
                copies.append(("torch-copy", lambda nbytes=nbytes: peers.torch_copy_same_bytes(nbytes, device)))
            found = {}
            for name, factory in copies + [
                (nm, (lambda f=f, p=problem: f(p))) for nm, f in implementations(op, device, threads)
            ]:
                if memory_needed(op, name, n, max(k, 1)) > budget:
                    print(
                        f"  skip {name:24s} N={n:.0e} {op} K={k}: over the {args.memory_gb:g} GB budget",
                        file=sys.stderr,
                    )
                    continue
                try:
                    fn = factory()
                    if fn is None:
                        continue
                    found[name] = clock(fn, budget_s=args.budget)
                except (MemoryError, RuntimeError) as exc:  # torch/cupy/warp out-of-memory errors
                    if "memory" not in str(exc).lower() and not isinstance(exc, MemoryError):
                        raise
                    print(f"  skip {name:24s} N={n:.0e} {op} K={k}: out of memory ({exc})", file=sys.stderr)
                finally:
                    fn = None
                    release_memory()
            copy_s = min(v for key, v in found.items() if "copy" in key)
            numpy_s = found.get("numpy-float32")
            for name, seconds in found.items():
                rows.append(dict(op=op, K=k, N=n, impl=name, seconds=seconds, points_per_s=n / seconds,
                                 GBps=nbytes / seconds / 1e9, bytes_per_point=peers.bytes_per_point(op, k),
                                 vs_copy=copy_s / seconds, vs_numpy32=(numpy_s / seconds) if numpy_s else None))  # fmt: skip
            print(format_rows([r for r in rows if r["N"] == n and r["op"] == op and r["K"] == k]), flush=True)
    return dict(device=device, card=card(device), versions=versions(),
                date=datetime.datetime.now().isoformat(timespec="seconds"),
                command="python -m bench " + " ".join(sys.argv[1:]), rows=rows)  # fmt: skip


def format_rows(rows) -> str:
    if not rows:
        return ""
    r0 = rows[0]
    what = {"mu": "μ", "correction": "Sampson correction"}.get(r0["op"], f"transfer K={r0['K']}")
    lines = [f"{what}, N = {r0['N']:,} ({r0['bytes_per_point']} B/point)",
             f"  {'implementation':26s} {'median':>10s} {'Mpoints/s':>11s} {'GB/s':>8s} {'× copy':>7s} {'× numpy32':>9s}"]  # fmt: skip
    for r in rows:
        ratio = f"{r['vs_numpy32']:9.2f}" if r["vs_numpy32"] is not None else f"{'':9s}"
        lines.append(
            f"  {r['impl']:26s} {r['seconds'] * 1e3:8.3f}ms {r['points_per_s'] / 1e6:11.1f} {r['GBps']:8.2f} {r['vs_copy']:7.2f} {ratio}"
        )
    return "\n".join(lines)


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if "--api" in argv:  # the public functions, NumPy in and out: bench/api.py
        from bench import api

        return api.main([a for a in argv if a != "--api"])
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda" if wp.is_cuda_available() else "cpu")
    parser.add_argument(
        "--sizes", type=float, nargs="+", default=None, help="N values (default: 1e5 … 16e6 CPU, 64e6 GPU)"
    )
    parser.add_argument("--ks", type=int, nargs="+", default=[1, 9, 32], help="values of K for the transfer")
    parser.add_argument("--budget", type=float, default=1.0, help="seconds of repeats per measurement (CPU)")
    parser.add_argument(
        "--memory-gb", type=float, default=None, help="skip implementations needing more (default: 12 CPU, 60 GPU)"
    )
    parser.add_argument("--out", default=None, help="JSON file to write (default: bench/results-<device>.json)")
    parser.add_argument("--api", action="store_true", help="time the public functions instead (python -m bench.api)")
    args = parser.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    gpu = args.device.startswith("cuda")
    args.sizes = [int(s) for s in (args.sizes or ([1e5, 1e6, 4e6, 16e6, 64e6] if gpu else [1e5, 1e6, 4e6, 16e6]))]
    args.memory_gb = args.memory_gb or (60.0 if gpu else 12.0)
    result = run(args)
    out = args.out or os.path.join(os.path.dirname(__file__), f"results-{args.device.replace(':', '')}.json")
    with open(out, "w") as f:
        json.dump(result, f, indent=1)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
