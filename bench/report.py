"""``python -m bench.report results-*.json api-*.json``: markdown tables and a throughput plot.

Writes ``bench/throughput.png`` (points/s against N for μ and the transfer with K = 1, per
implementation and device, from the kernel benchmark) and prints one table per (device,
operation, N) of the kernel benchmark, and one table per device of the API benchmark
(``python -m bench --api``), with its small-N and thread crossovers.
"""

from __future__ import annotations

import argparse
import json
import os


def load(paths):
    return [json.load(open(p)) for p in paths]


_API_WHAT = {"mu": "μ", "correction": "Sampson correction"}


def api_tables(result) -> str:
    """The public functions, NumPy in and out: medians, ×NumPy float32, the share of time
    outside the kernel (fresh result / into out=), memory beyond the output."""
    out = [f"### API, {result['device']} — {result['card']}", "",
           f"`{result['command']}` on {result['date']}; versions: "
           + ", ".join(f"{k} {v}" for k, v in result["versions"].items()), "",
           "| function | N | vsynth | × NumPy f32 | vsynth, out= | × NumPy f32 | kernel alone | outside the kernel (fresh / out=) "
           "| 1 thread | NumPy f32 | PyTorch | beyond the output |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in result["rows"]:
        s, x = r["seconds"], r.get("vs_numpy32", {})
        what = _API_WHAT.get(r["op"], f"transfer K = {r['K']}")
        ms = lambda name, s=s: f"{s[name] * 1e3:.3f} ms" if name in s else "—"  # noqa: E731
        ratio = lambda name, x=x: f"{x[name]:.1f}" if name in x else "—"  # noqa: E731
        into = f"{100 * r['outside_kernel_out']:.0f} %" if "outside_kernel_out" in r else "—"
        extra = f"{r['extra_bytes'] / 1024:.0f} KiB" if r.get("extra_bytes") is not None else "—"
        out.append(f"| {what} | {r['N']:,} | {ms('vsynth')} | {ratio('vsynth')} | {ms('vsynth-out')} | {ratio('vsynth-out')} "
                   f"| {ms('kernel')} | {100 * r['outside_kernel']:.0f} % / {into} | {ms('vsynth-1thread')} "
                   f"| {ms('numpy-float32')} | {ms('torch')} | {extra} |")  # fmt: skip
    small = [r for r in result.get("small", []) if r["kind"] == "small_n"]
    if small:
        out += ["", "Small N (one thread; the public function on its float64-twins path and on its kernel path, "
                "and NumPy float32 — for the transfer, NumPy is given the matrices [A_t | b_t]):", "",
                "| function | N | twins | kernel | NumPy f32 |", "|---|---|---|---|---|"]  # fmt: skip
        for r in small:
            what = _API_WHAT.get(r["op"], f"transfer K = {r['K']}")
            cells = [
                f"{r['seconds'][k] * 1e6:.0f} µs" if k in r["seconds"] else "—"
                for k in ("twins", "kernel", "numpy-float32")
            ]
            out.append(f"| {what} | {r['N']:,} | " + " | ".join(cells) + " |")
    threads = [r for r in result.get("small", []) if r["kind"] == "threads"]
    if threads:
        names = sorted(threads[0]["seconds"], key=int)
        out += ["", "Thread split (the launch alone):", "", "| function | N | " + " | ".join(f"{t} thread(s)" for t in names) + " |",
                "|---|---|" + "---|" * len(names)]  # fmt: skip
        for r in threads:
            what = _API_WHAT.get(r["op"], f"transfer K = {r['K']}")
            out.append(
                f"| {what} | {r['N']:,} | " + " | ".join(f"{r['seconds'][t] * 1e3:.3f} ms" for t in names) + " |"
            )
    return "\n".join(out) + "\n"


def tables(result) -> str:
    rows = result["rows"]
    out = [f"### {result['device']} — {result['card']}", "",
           f"`{result['command']}` on {result['date']}; versions: "
           + ", ".join(f"{k} {v}" for k, v in result["versions"].items()), ""]  # fmt: skip
    keys = sorted({(r["op"], r["K"], r["N"]) for r in rows}, key=lambda k: (k[2], k[0] != "mu", k[1]))
    for op, k, n in keys:
        group = [r for r in rows if (r["op"], r["K"], r["N"]) == (op, k, n)]
        what = _API_WHAT.get(op, f"transfer, K = {k}")
        out += [f"**{what}, N = {n:,}** ({group[0]['bytes_per_point']} B/point)", "",
                "| implementation | median | Mpoints/s | GB/s | × copy | × NumPy f32 |", "|---|---|---|---|---|---|"]  # fmt: skip
        for r in group:
            ratio = f"{r['vs_numpy32']:.1f}" if r["vs_numpy32"] else "—"
            out.append(
                f"| {r['impl']} | {r['seconds'] * 1e3:.3f} ms | {r['points_per_s'] / 1e6:.0f} | {r['GBps']:.1f} | {r['vs_copy']:.2f} | {ratio} |"
            )
        out.append("")
    return "\n".join(out)


def plot(results, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6), dpi=110, layout="constrained")
    for ax, (op, k) in zip(axes, [("mu", 0), ("transfer", 1)]):
        for res in results:
            rows = [r for r in res["rows"] if r["op"] == op and r["K"] == k]
            for impl in sorted({r["impl"] for r in rows}):
                pts = sorted((r["N"], r["points_per_s"]) for r in rows if r["impl"] == impl)
                style = "-" if impl.startswith("vsynth") else (":" if "copy" in impl else "--")
                ax.plot(*zip(*pts), style, marker="o", ms=3, label=f"{res['device']}: {impl}")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("N (points)")
        ax.set_ylabel("points / s (copy: same bytes)")
        ax.set_title("μ" if op == "mu" else "transfer, K = 1")
        ax.grid(alpha=0.3, which="both")
    axes[1].legend(fontsize=6, ncol=2)
    fig.savefig(path)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.report")
    parser.add_argument("results", nargs="+")
    parser.add_argument("--plot", default=os.path.join(os.path.dirname(__file__), "throughput.png"))
    args = parser.parse_args(argv)
    results = load(args.results)
    kernels = [r for r in results if r["rows"] and "impl" in r["rows"][0]]
    for r in results:
        print(tables(r) if r in kernels else api_tables(r))
    if kernels:
        plot(kernels, args.plot)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
