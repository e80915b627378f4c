"""``python -m bench.api`` (or ``python -m bench --api``): the public functions as users call
them — NumPy arrays in, NumPy arrays out — against what they would otherwise write.

For μ (``relative_affine_structure``), the transfer to K views (``transfer_points``) and the
Sampson correction (``sampson_correction``), at each N it times, round-robin in one process
(so that load on a shared machine hits every implementation alike), the medians of:

* ``vsynth`` — the public function, default threads; ``vsynth-1thread`` — the same on one;
  ``vsynth-out`` — into a preallocated ``out=`` (no fresh result: what remains is the
  wrapper's own cost; a fresh array's first touch costs the OS's page faults and zeroing);
* ``kernel`` — the launch alone, on arrays already wrapped (the wrapper's cost is the rest;
  same threads as ``vsynth``), and ``kernel-1thread``;
* ``numpy-float32`` and ``torch`` (PyTorch eager on the CPU, from and to NumPy zero-copy);
* on CUDA: ``vsynth`` with ``device="cuda"`` (NumPy in and out: one upload, one download),
  ``vsynth-device`` (Warp arrays in and out, synchronised for the clock), ``kernel``, and
  ``torch`` (NumPy to the GPU and back).

It reports ×NumPy float32, the fraction of ``vsynth``'s time outside the kernel, and the
memory a call allocates beyond its output (tracemalloc peak; NumPy reports its buffers to
it). ``--small`` adds the crossovers that set :data:`vsynth.dense.SMALL_N` (twins against a
launch) and :data:`vsynth.render.THREADS_MIN_N` (one thread against all).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
import tracemalloc

import numpy as np
import warp as wp

import vsynth
from bench.__main__ import add_copies_option, apply_copies, card, make_problem, versions
from bench.peers import _sampson, _stacked
from vsynth import dense
from vsynth.render import TransferPlan, cpu_threads, launch_correction, launch_structure


def _aliased(a: np.ndarray) -> wp.array:
    """A Warp array on the CPU reading the NumPy buffer itself (what the public path does)."""
    return wp.array(ptr=a.ctypes.data, dtype=wp.dtype_from_numpy(a.dtype), shape=a.shape, device="cpu")


def _synchronised(run, device):
    def timed():
        out = run()
        wp.synchronize_device(device)
        return out

    return timed


def implementations(op: str, p, device: str) -> dict:
    """name → run() for one function and problem (NumPy inputs already made)."""
    k = len(p.t)
    cpu = device == "cpu"
    if op == "mu":
        public = lambda **kw: lambda: vsynth.relative_affine_structure(p.A, p.e, p.x_i, p.x_j, device=device, **kw)
    elif op == "transfer":
        public = lambda **kw: lambda: vsynth.transfer_points(p.M, p.x_i, p.mu, p.t, device=device, **kw)
    else:
        public = lambda **kw: lambda: vsynth.sampson_correction(p.F, p.x_i, p.x_j, 3, device=device, **kw)
    impls = {"vsynth": public()}
    if cpu:
        impls["vsynth-1thread"] = public(threads=1)
        n, shape = len(p.x_i), {"mu": (len(p.x_i),), "transfer": (k, len(p.x_i), 2)}.get(op)
        out = np.empty(shape, np.float32) if shape else (np.empty((n, 2), np.float32), np.empty((n, 2), np.float32))
        impls["vsynth-out"] = public(out=out)  # the result written into the caller's array: no allocation
        xi, xj, mu = _aliased(p.x_i), _aliased(p.x_j), _aliased(p.mu)
    else:
        xi, xj, mu = (wp.array(a, device=device) for a in (p.x_i, p.x_j, p.mu))
    n = len(p.x_i)
    if op == "mu":
        out = wp.empty(n, dtype=wp.float32, device=device)
        kernel = lambda threads=None: lambda: launch_structure(p.A, p.e, xi, xj, out, threads=threads)
        device_call = lambda: vsynth.relative_affine_structure(p.A, p.e, xi, xj, out=out)
    elif op == "transfer":
        plan = TransferPlan(p.M, k, device)
        plan.set_times(p.t)
        out = wp.empty((k, n, 2), dtype=wp.float32, device=device)
        kernel = lambda threads=None: lambda: plan.launch(xi, mu, out, threads=threads)
        device_call = lambda: vsynth.transfer_points(p.M, xi, mu, p.t, out=out)
    else:
        y_i, y_j = wp.empty((n, 2), dtype=wp.float32, device=device), wp.empty((n, 2), dtype=wp.float32, device=device)
        kernel = lambda threads=None: lambda: launch_correction(p.F, xi, xj, y_i, y_j, 3, threads=threads)
        device_call = lambda: vsynth.sampson_correction(p.F, xi, xj, 3, out=(y_i, y_j))
    impls["kernel"] = kernel() if cpu else _synchronised(kernel(), device)
    if cpu:
        impls["kernel-1thread"] = kernel(1)
        impls["numpy-float32"] = _numpy(op, p)
    else:
        impls["vsynth-device"] = _synchronised(device_call, device)
    torch_run = _torch(op, p, device)
    if torch_run is not None:
        impls["torch"] = torch_run
    return impls


def _numpy(op: str, p):
    """Vectorised NumPy float32 from NumPy inputs to a fresh NumPy result (as users write it)."""
    if op == "mu":
        A, e = p.A.astype(np.float32), p.e.astype(np.float32)

        def run():
            u, v = p.x_j[:, 0], p.x_j[:, 1]
            y = p.x_i @ A[:, :2].T + A[:, 2]
            ax, ay = e[2] * u - e[0], e[2] * v - e[1]
            bx, by = y[:, 0] - y[:, 2] * u, y[:, 1] - y[:, 2] * v
            return (ax * bx + ay * by) / (ax * ax + ay * ay)

        return run
    if op == "transfer":
        Mt = p.mats.reshape(-1, 4).T.astype(np.float32)

        def run():
            X = np.column_stack([p.x_i, np.ones(len(p.x_i), np.float32), p.mu])
            Y = (X @ Mt).reshape(len(X), -1, 3)
            return np.ascontiguousarray((Y[..., :2] / Y[..., 2:]).transpose(1, 0, 2))

        return run
    return lambda: _sampson(p.x_i, p.x_j, p.F, 3, np.empty_like(p.x_i), np.empty_like(p.x_j))


def _torch(op: str, p, device: str):
    try:
        import torch
    except ImportError:
        return None
    cuda = device.startswith("cuda")
    if cuda and not torch.cuda.is_available():
        return None
    dev = "cuda" if cuda else "cpu"
    get = (lambda a: torch.from_numpy(a).to(dev)) if cuda else torch.from_numpy
    put = (lambda t: t.cpu().numpy()) if cuda else (lambda t: t.numpy())
    if op == "mu":
        A, e = torch.tensor(p.A, dtype=torch.float32, device=dev), torch.tensor(p.e, dtype=torch.float32, device=dev)

        def run():
            xi, xj = get(p.x_i), get(p.x_j)
            u, v = xj[:, 0], xj[:, 1]
            y = xi @ A[:, :2].T + A[:, 2]
            ax, ay = e[2] * u - e[0], e[2] * v - e[1]
            bx, by = y[:, 0] - y[:, 2] * u, y[:, 1] - y[:, 2] * v
            return put((ax * bx + ay * by) / (ax * ax + ay * ay))

        return run
    if op == "transfer":
        Mt = torch.tensor(_stacked(p, np.float32)[1], device=dev)

        def run():
            X = torch.column_stack([get(p.x_i), torch.ones(len(p.x_i), device=dev), get(p.mu)])
            Y = (X @ Mt).reshape(len(X), -1, 3)
            return put((Y[..., :2] / Y[..., 2:]).permute(1, 0, 2).contiguous())

        return run

    def run():
        xi, xj = get(p.x_i), get(p.x_j)
        y = _sampson(xi, xj, p.F, 3, torch.empty_like(xi), torch.empty_like(xj))
        return tuple(put(t) for t in y)

    return run


def round_robin(impls: dict, budget_s: float, min_repeats: int = 5, max_repeats: int = 40) -> dict:
    """Medians of each implementation, timed in turns after one warm-up call each."""
    first = {}
    for name, run in impls.items():
        run()
        t0 = time.perf_counter()
        run()
        first[name] = time.perf_counter() - t0
    repeats = int(np.clip(budget_s / max(sum(first.values()), 1e-9), min_repeats, max_repeats))
    times = {name: [] for name in impls}
    for _ in range(repeats):
        for name, run in impls.items():
            t0 = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(v) for name, v in times.items()}


def extra_memory(run, out_bytes: int) -> int:
    """Peak bytes a call allocates beyond its output (tracemalloc; after a warm-up call)."""
    run()
    tracemalloc.start()
    result = run()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    del result
    return peak - out_bytes


def output_bytes(op: str, n: int, k: int) -> int:
    return {"mu": 4 * n, "correction": 16 * n}.get(op, 8 * n * k)


def run(args) -> dict:
    rng = np.random.default_rng(0)
    rows = []
    cpu = args.device == "cpu"
    for n in args.sizes:
        for op, k in [("mu", 0)] + [("transfer", k) for k in args.ks] + [("correction", 0)]:
            p = make_problem(n, max(k, 1), rng)
            impls = implementations(op, p, args.device)
            medians = round_robin(impls, args.budget)
            numpy_s = medians.get("numpy-float32")
            kernel_s = medians["kernel"]
            extra = extra_memory(impls["vsynth"], output_bytes(op, n, k)) if cpu else None
            row = dict(op=op, K=k, N=n, seconds=medians, outside_kernel=1 - kernel_s / medians["vsynth"],
                       extra_bytes=extra)  # fmt: skip
            if "vsynth-out" in medians:
                row["outside_kernel_out"] = 1 - kernel_s / medians["vsynth-out"]
            if numpy_s:
                row["vs_numpy32"] = {name: numpy_s / s for name, s in medians.items()}
            rows.append(row)
            print(format_row(row), flush=True)
    result = dict(device=args.device, card=card(args.device), versions=versions(), threads=cpu_threads(),
                  date=time.strftime("%Y-%m-%dT%H:%M:%S"), command="python -m bench --api " + " ".join(args.argv),
                  rows=rows)  # fmt: skip
    if args.small and cpu:
        result["small"] = crossovers(rng, args.budget)
    return result


def crossovers(rng, budget_s: float) -> list:
    """The twins' host path against a launch at small N, and one thread against all."""
    out = []
    try:
        for n in (256, 512, 1024, 2048, 4096, 8192, 16384, 32768):
            for op, k in (("mu", 0), ("transfer", 1), ("transfer", 3), ("transfer", 9), ("correction", 0)):
                p = make_problem(n, max(k, 1), rng)
                call = implementations(op, p, "cpu")["vsynth-1thread"]
                paths = {"twins": _with_small_n(1 << 40, call), "kernel": _with_small_n(0, call),
                         "numpy-float32": _numpy(op, p)}  # fmt: skip
                medians = round_robin(paths, budget_s / 4)
                out.append(dict(kind="small_n", op=op, N=n, K=k, seconds=medians))
                print(
                    f"  small N={n:6d} {op:10s} K={k} "
                    + "  ".join(f"{a} {v * 1e6:8.1f} µs" for a, v in medians.items())
                )
    finally:
        dense.SMALL_N = dict(saved_small_n)
    for n in (65_536, 131_072, 262_144, 524_288, 1_048_576, 2_097_152):
        p = make_problem(n, 1, rng)
        for op in ("mu", "transfer", "correction"):
            impls = implementations(op, p, "cpu")
            threads = {"1": impls["kernel-1thread"], str(cpu_threads()): _with_threads(op, p, cpu_threads())}
            medians = round_robin(threads, budget_s / 4)
            out.append(dict(kind="threads", op=op, N=n, K=1 if op == "transfer" else 0, seconds=medians))
            line = "  ".join(f"{t} thread(s) {s * 1e3:7.3f} ms" for t, s in medians.items())
            print(f"  threads N={n:8d} {op:10s} {line}")
    return out


def _with_small_n(small: int, call):
    """``call`` with every :data:`vsynth.dense.SMALL_N` set to ``small`` (read at call time)
    to force a path."""

    def run():
        dense.SMALL_N = dict.fromkeys(saved_small_n, small)
        return call()

    return run


saved_small_n = dict(dense.SMALL_N)


def _with_threads(op, p, threads):
    xi, xj, mu = _aliased(p.x_i), _aliased(p.x_j), _aliased(p.mu)
    n = len(p.x_i)
    if op == "mu":
        out = wp.empty(n, dtype=wp.float32, device="cpu")
        return lambda: launch_structure(p.A, p.e, xi, xj, out, threads=threads)
    if op == "transfer":
        plan = TransferPlan(p.M, len(p.t), "cpu")
        plan.set_times(p.t)
        out = wp.empty((len(p.t), n, 2), dtype=wp.float32, device="cpu")
        return lambda: plan.launch(xi, mu, out, threads=threads)
    y_i, y_j = wp.empty((n, 2), dtype=wp.float32, device="cpu"), wp.empty((n, 2), dtype=wp.float32, device="cpu")
    return lambda: launch_correction(p.F, xi, xj, y_i, y_j, 3, threads=threads)


def format_row(r) -> str:
    what = {"mu": "μ", "correction": "Sampson correction"}.get(r["op"], f"transfer K={r['K']}")
    into = f" ({100 * r['outside_kernel_out']:.1f} % with out=)" if "outside_kernel_out" in r else ""
    lines = [f"{what}, N = {r['N']:,}: outside the kernel {100 * r['outside_kernel']:.1f} %{into}"
             + (f", allocated beyond the output {r['extra_bytes'] / 1024:.1f} KiB" if r["extra_bytes"] is not None else "")]  # fmt: skip
    for name, s in r["seconds"].items():
        ratio = f"  ×numpy32 {r['vs_numpy32'][name]:6.2f}" if "vs_numpy32" in r else ""
        lines.append(f"  {name:16s} {s * 1e3:10.3f} ms{ratio}")
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.api", description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--sizes", type=float, nargs="+", default=[1e5, 1e6, 4e6, 16e6])
    parser.add_argument("--ks", type=int, nargs="+", default=[1, 9])
    parser.add_argument("--budget", type=float, default=2.0, help="seconds of round-robin repeats per row")
    parser.add_argument("--small", action="store_true", help="also the small-N and thread crossovers (CPU)")
    parser.add_argument("--out", default=None, help="JSON file (default: bench/api-<device>.json)")
    add_copies_option(parser)
    args = parser.parse_args(argv)
    apply_copies(args.copies)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    args.sizes = [int(s) for s in args.sizes]
    wp.config.log_level = wp.LOG_WARNING
    result = run(args)
    out = args.out or os.path.join(os.path.dirname(__file__), f"api-{args.device.replace(':', '')}.json")
    with open(out, "w") as f:
        json.dump(result, f, indent=1)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
