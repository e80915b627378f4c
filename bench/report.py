"""``python -m bench.report results-*.json``: markdown tables and a throughput plot.

Writes ``bench/throughput.png`` (points/s against N for μ and the transfer with K = 1, per
implementation and device) and prints one table per (device, operation, N).
"""

from __future__ import annotations

import argparse
import json
import os


def load(paths):
    return [json.load(open(p)) for p in paths]


def tables(result, sizes=None) -> str:
    rows = result["rows"]
    out = [f"### {result['device']} — {result['card']}", "",
           f"`{result['command']}` on {result['date']}; versions: "
           + ", ".join(f"{k} {v}" for k, v in result["versions"].items()), ""]  # fmt: skip
    keys = sorted({(r["op"], r["K"], r["N"]) for r in rows}, key=lambda k: (k[2], k[0] != "mu", k[1]))
    for op, k, n in keys:
        if sizes and n not in sizes:
            continue
        group = [r for r in rows if (r["op"], r["K"], r["N"]) == (op, k, n)]
        what = "μ" if op == "mu" else f"transfer, K = {k}"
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
    for r in results:
        print(tables(r))
    plot(results, args.plot)
    print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
