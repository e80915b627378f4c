"""The outputs of an experiment: CSV, figures and the markdown summary against the paper.

Everything here reads :class:`~vsynth.montecarlo.Tally` tables (configuration → one tally
per noise level) of a :class:`~vsynth.specs.Spec`; nothing runs the pipeline.
"""

from __future__ import annotations

import csv
import os

import numpy as np

from ._io import atomic_path
from .conventions import homogeneous, skew
from .montecarlo import Config
from .specs import Spec
from .synthetic import Scene, paper_scene


def triangulation_floor(scene: Scene) -> tuple[float, float]:
    """Lower bound on RMSE/σ at t = 0 and t = 1 for the object points (first order).

    With F known, a correspondence is 3 unknowns measured by 4 coordinates with noise σ; the
    Cramér-Rao bound of its projection into view j is ``σ² (I₂ − ν_j ν_jᵀ)``, ν the unit
    normal of the epipolar constraint in the 4-D measurement space. Summed over the points,
    RMSE(t = 1) >= σ √mean(2 − ‖ν_j‖²), likewise at t = 0 with ν_i. Estimating F only adds.
    """
    C_i = np.linalg.svd(scene.P_i)[2][-1]
    F = skew(scene.P_j @ C_i) @ scene.P_j @ np.linalg.pinv(scene.P_i)
    obj = scene.object_index
    x_i = homogeneous(scene.project(scene.points[obj], scene.P_i))
    x_j = homogeneous(scene.project(scene.points[obj], scene.P_j))
    g_i = (x_j @ F)[:, :2]  # ∂(x_jᵀ F x_i)/∂x_i
    g_j = (x_i @ F.T)[:, :2]  # ∂/∂x_j
    norm2 = (g_i**2).sum(1) + (g_j**2).sum(1)
    return float(np.sqrt(np.mean(2 - (g_i**2).sum(1) / norm2))), float(np.sqrt(np.mean(2 - (g_j**2).sum(1) / norm2)))


def write_csv(path: str, spec: Spec, tallies: dict) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["experiment", "method", "motion", "refine", spec.level_name, "t", "rmse_px", "mean_px", "trials", "failed"]
        )
        for c, per_level in tallies.items():
            for level, tally in zip(spec.levels, per_level):
                for k, tk in enumerate(spec.t):
                    w.writerow([spec.name, c.method, c.motion, int(c.refine), f"{level:g}", f"{tk:.4f}",
                                f"{tally.rmse[k]:.6f}", f"{tally.mean[k]:.6f}", tally.trials, tally.failed])  # fmt: skip


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: str) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    pyplot().close(fig)


def plot_fig6(path_maps: str, path_curves: str, spec: Spec, tallies: dict, refine: bool) -> None:
    plt = pyplot()
    levels, t = np.asarray(spec.levels), np.asarray(spec.t)
    variants = [False, True] if refine else [False]
    grid = {(c.method, c.motion, c.refine): np.array([tl.rmse for tl in per]) for c, per in tallies.items()}  # (L,K)
    vmax = max(np.nanmax(v) for v in grid.values())
    fig, axes = plt.subplots(
        2, 2 * len(variants), figsize=(4.6 * len(variants) * 2 + 1, 8), dpi=110, squeeze=False, layout="constrained"
    )
    panel = "abcd"
    for v, refined in enumerate(variants):
        for r, method in enumerate(("plnvp", "pln")):
            for c, motion in enumerate(("closed", "correspondences")):
                ax = axes[r, 2 * v + c]
                z = grid[(method, motion, refined)].T  # (K,L): t up, σ across
                im = ax.imshow(z, origin="lower", aspect="auto", cmap="viridis", vmin=0, vmax=vmax,
                               extent=[levels[0], levels[-1], t[0], t[-1]])  # fmt: skip
                cs = ax.contour(levels, t, z, colors="white", linewidths=0.6, levels=6)
                ax.clabel(cs, fontsize=7, fmt="%.1f")
                tag = " (refined)" if refined else ""
                ax.set_title(f"({panel[2 * r + c]}) {method}, D {motion}{tag}", fontsize=9)
                ax.set_xlabel("σ (px)")
                ax.set_ylabel("t")
    fig.colorbar(im, ax=axes, label="RMSE (px)", shrink=0.8)
    save(fig, path_maps)

    fig, axes = plt.subplots(1, 4, figsize=(17, 4.2), dpi=110, sharey=True, layout="constrained")
    for ax, (method, motion) in zip(axes, [(m, mo) for m in ("plnvp", "pln") for mo in ("closed", "correspondences")]):
        for refined in variants:
            z = grid[(method, motion, refined)]
            for k, tk in enumerate(t):
                if k % 5 == 0:
                    ax.plot(levels, z[:, k], ls="--" if refined else "-", marker="o", ms=3,
                            label=f"t = {tk:.1f}" + (" refined" if refined else ""))  # fmt: skip
        ax.set_title(f"{method}, D {motion}", fontsize=9)
        ax.set_xlabel("σ (px)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("RMSE (px)")
    axes[-1].legend(fontsize=7)
    save(fig, path_curves)


def plot_levels(path: str, spec: Spec, tallies: dict, k: int = -1) -> None:
    """RMSE at t[k] against the noise level, one line per configuration."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.3), dpi=120)
    for c, per in tallies.items():
        ax.plot(spec.levels, [tl.rmse[k] for tl in per], ls="--" if c.refine else "-", marker="o", ms=3, label=c.label)
    ax.set_xlabel(f"{spec.level_name} ({spec.level_unit})" if spec.level_unit else spec.level_name)
    ax.set_ylabel(f"RMSE at t = {spec.t[k]:.1f} (px)")
    if spec.log_scale:
        ax.set_yscale("log")
    ax.set_title(spec.title, fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save(fig, path)


def _table(spec: Spec, tallies: dict, t_values, level_values) -> str:
    t = np.asarray(spec.t)
    cols = [(tv, lv) for tv in t_values for lv in level_values]
    head = "| configuration | " + " | ".join(f"t={tv:g}, {spec.level_name}={lv:g}" for tv, lv in cols) + " | failed |"
    rows = [head, "|" + "---|" * (len(cols) + 2)]
    for c, per in tallies.items():
        cells = []
        for tv, lv in cols:
            k = int(np.argmin(np.abs(t - tv)))
            li = int(np.argmin(np.abs(np.asarray(spec.levels) - lv)))
            cells.append(f"{per[li].rmse[k]:.3f}")
        failures = {}
        for tl in per:
            for name, count in tl.failures.items():
                failures[name] = failures.get(name, 0) + count
        failed = ", ".join(f"{v} {k}" for k, v in failures.items()) or "0"
        rows.append(f"| {c.label} | " + " | ".join(cells) + f" | {failed} |")
    return "\n".join(rows)


def _rmse(tallies, method, motion, refine, spec, level, tv) -> float:
    c = Config(method, motion, refine)
    li = int(np.argmin(np.abs(np.asarray(spec.levels) - level)))
    k = int(np.argmin(np.abs(np.asarray(spec.t) - tv)))
    return float(tallies[c][li].rmse[k])


def summary(spec: Spec, tallies: dict, *, command: str, trials: int, seed: int, seconds: float, refine: bool) -> str:
    lines = [
        f"# {spec.title}",
        "",
        f"Command: `{command}` — {trials} trials per level, seed {seed}, {seconds:.0f} s wall on "
        f"{os.cpu_count()} cores. Scene: `vsynth.synthetic.paper_scene()` (documented there and in "
        "docs/experiments.md). Metric: Eq. 43 on the 11 object points; RMSE in pixels.",
        "",
        _table(spec, tallies, spec.table_t, spec.table_levels),
        "",
    ]
    lines += STATEMENTS[spec.name](spec, tallies, refine)
    return "\n".join(lines) + "\n"


def _fig6(spec: Spec, tallies: dict, refine: bool) -> list[str]:
    lines = []
    a4 = max(_rmse(tallies, "plnvp", "closed", False, spec, 4.0, tv) for tv in spec.t)
    lines.append(f"- Paper, Fig. 6a: \"when σ = 4 px the RMSE maintains lower than 5 px\" — ours (plnvp, D closed "
                 f"form): max over t at σ = 4 is {a4:.2f} px.")  # fmt: skip
    grow = all(_rmse(tallies, m, mo, False, spec, 4.0, 1.0) >= _rmse(tallies, m, mo, False, spec, 4.0, 0.0)
               for m in ("plnvp", "pln") for mo in ("closed", "correspondences"))  # fmt: skip
    lines.append(f"- Paper: error lower near t = 0, growing with t — ours: RMSE(t=1) >= RMSE(t=0) at σ = 4 for all "
                 f"four panels: {grow}.")  # fmt: skip
    for m in ("plnvp", "pln"):
        c, d = (_rmse(tallies, m, mo, False, spec, 4.0, 0.5) for mo in ("closed", "correspondences"))
        lines.append(f"- {m}: D closed form vs from correspondences at σ = 4, t = 0.5: {c:.2f} vs {d:.2f} px "
                     "(paper: correspondences slightly worse for plnvp, Fig. 6b; for pln comparable to plnvp, Fig. 6d).")  # fmt: skip
    for s in (1.0, 2.0):
        a, b = (_rmse(tallies, m, "closed", False, spec, s, 0.5) for m in ("plnvp", "pln"))
        lines.append(
            f"- σ = {s:g}, t = 0.5, D closed: plnvp {a:.2f} px vs pln {b:.2f} px (paper: comparable for σ < 2)."
        )
    return lines + (_refined_against_algebraic(spec, tallies) if refine else [])


def _at_highest(spec: Spec, tallies: dict) -> tuple[float, dict]:
    hi = spec.levels[-1]
    return hi, {m: _rmse(tallies, m, "correspondences", False, spec, hi, 0.5) for m in ("ppm", "plnvp", "pln")}


def _fig7a(spec: Spec, tallies: dict, refine: bool) -> list[str]:
    hi, vals = _at_highest(spec, tallies)
    return [f"- Paper, Fig. 7a: \"the three methods are equally tolerant to correspondence noise\" — ours at "
                f"σ = {hi:g}: ppm {vals['ppm']:.2f}, plnvp {vals['plnvp']:.2f}, pln {vals['pln']:.2f} px."]  # fmt: skip


def _fig7b(spec: Spec, tallies: dict, refine: bool) -> list[str]:
    hi, vals = _at_highest(spec, tallies)
    lo = {m: _rmse(tallies, m, "correspondences", False, spec, 0.0, 0.5) for m in vals}
    return [f"- Paper, Fig. 7b: both methods deteriorate, plnvp considerably less resilient than pln, the "
            f"optimal insensitive — ours from σ₃d = 0 to {hi:g}: ppm {lo['ppm']:.3f} → {vals['ppm']:.3f}, "
            f"plnvp {lo['plnvp']:.2f} → {vals['plnvp']:.2f}, pln {lo['pln']:.2f} → {vals['pln']:.2f} px."]  # fmt: skip


def _outliers(spec: Spec, tallies: dict, refine: bool) -> list[str]:
    lines = []
    if refine:
        for m in ("plnvp", "pln"):
            clean = _rmse(tallies, m, "closed", True, spec, 0.0, 1.0)
            dirty = _rmse(tallies, m, "closed", True, spec, 0.2, 1.0)
            lines.append(f"- {m} refined, t = 1: {clean:.3f} px without outliers, {dirty:.3f} px with 20 % "
                         f"({100 * (dirty / clean - 1):+.1f} %; target within +10 %).")  # fmt: skip
    return lines


#: The paper's statements each experiment's summary checks, by experiment.
STATEMENTS = {"fig6": _fig6, "fig7a": _fig7a, "fig7b": _fig7b, "outliers": _outliers}


def _refined_against_algebraic(spec: Spec, tallies: dict) -> list[str]:
    f0, f1 = triangulation_floor(paper_scene())
    lines = ["", "Refined against algebraic (same observations):", "",
             "| method | D | σ | t=0.5 algebraic | refined | change | t=1 algebraic | refined | change | t=1 floor |",
             "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for m in ("plnvp", "pln"):
        for mo in ("closed", "correspondences"):
            for s in (1.0, 2.0, 4.0):
                a5, r5 = (_rmse(tallies, m, mo, ref, spec, s, 0.5) for ref in (False, True))
                a1, r1 = (_rmse(tallies, m, mo, ref, spec, s, 1.0) for ref in (False, True))
                lines.append(f"| {m} | {mo} | {s:g} | {a5:.3f} | {r5:.3f} | {100 * (r5 / a5 - 1):+.1f} % | {a1:.3f} | "
                             f"{r1:.3f} | {100 * (r1 / a1 - 1):+.1f} % | {f1 * s:.3f} |")  # fmt: skip
    lines += ["", f"t = 1 floor: the first-order Cramér-Rao bound of `triangulation_floor` for unbiased estimates "
                  f"of the object points from these observations, even with F known (RMSE ≥ {f1:.3f} σ; at t = 0, "
                  f"{f0:.3f} σ)."]  # fmt: skip
    return lines
