"""``vsynth experiment``: the paper's synthetic experiments (Sec. 6.1-6.5) and an outlier study.

Protocol (Sec. 6.2): the paper scene (:func:`vsynth.synthetic.paper_scene`) is observed with
i.i.d. Gaussian noise σ on every image coordinate; each configuration is fitted to the same
observation; the 11 object points are transferred to each t and compared with the ground
truth of Eq. 22; the distance of Eq. 43 is summarised as RMSE (root of the mean squared
distance over points and trials) and as mean distance. Trial k of noise level l draws its
noise from ``default_rng([seed, l, k])``, so results do not depend on how the trials are
spread over processes.

Experiments:

* ``fig6`` — RMSE over t × σ for {plnvp, pln} × {D closed form, D from correspondences};
* ``fig7a`` — ppm, plnvp, pln against σ at t = 0.5, D from correspondences, every object
  point in turn the reference;
* ``fig7b`` — the same three against Gaussian noise on the 3D points of the planes and on
  the cube vertices (σ₃d from 0 to 0.2 scene units; exact image measurements);
* ``fig9`` — nine virtual views, t from 0 to 1: ground truth and the synthesis at σ = 1, 2,
  3 px (pln, D closed form) as images of the projected scene points;
* ``outliers`` — 0-40 % of the plane correspondences replaced by gross outliers (uniform
  over image j), σ = 1 px, algebraic and refined pipelines side by side.

With ``refine`` every experiment also runs the refined pipeline on the same observations.
"""

from __future__ import annotations

import csv
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context

import numpy as np
from tqdm import tqdm

from ._io import atomic_path
from .conventions import homogeneous
from .errors import InvalidInput, VSynthError
from .motion import transfer_matrices
from .pipeline import ViewSynthesis
from .synthetic import Observation, Scene, paper_scene, with_outliers
from .twins import transfer_points


@dataclass(frozen=True)
class Config:
    """One way of running the pipeline."""

    method: str
    motion: str
    refine: bool = False

    @property
    def label(self) -> str:
        return f"{self.method}/{self.motion}" + (" refined" if self.refine else "")


@dataclass(frozen=True)
class Spec:
    """An experiment: noise levels, values of t, configurations, references, noise model."""

    name: str
    title: str
    level_name: str  # column name of the noise level
    level_unit: str
    levels: tuple
    t: tuple
    configs: tuple  # Config without refine; refined twins are added on request
    all_references: bool  # every object point in turn, else the scene's reference

    def observe(self, scene: Scene, level: float, rng: np.random.Generator) -> Observation:
        if self.name == "fig7b":
            return scene.observe(0.0, rng, sigma_3d=level)
        if self.name == "outliers":
            return with_outliers(scene.observe(1.0, rng), level, rng, scene.image_size)
        return scene.observe(level, rng)


def _configs(*pairs) -> tuple:
    return tuple(Config(m, mo) for m, mo in pairs)


SPECS = {
    "fig6": Spec(
        "fig6", "Fig. 6: RMSE over t and σ", "sigma_px", "px", tuple(np.linspace(0, 4, 9)), tuple(np.linspace(0, 1, 11)),
        _configs(("plnvp", "closed"), ("plnvp", "correspondences"), ("pln", "closed"), ("pln", "correspondences")), False,
    ),
    "fig7a": Spec(
        "fig7a", "Fig. 7a: correspondence noise, t = 0.5", "sigma_px", "px", tuple(np.linspace(0, 4, 9)), (0.5,),
        _configs(("ppm", "correspondences"), ("plnvp", "correspondences"), ("pln", "correspondences")), True,
    ),
    "fig7b": Spec(
        "fig7b", "Fig. 7b: 3D noise on the planes and vertices, t = 0.5", "sigma_3d", "scene units",
        tuple(np.linspace(0, 0.2, 9)), (0.5,),
        _configs(("ppm", "correspondences"), ("plnvp", "correspondences"), ("pln", "correspondences")), True,
    ),
    "outliers": Spec(
        "outliers", "Gross outliers among the plane correspondences, σ = 1 px", "outlier_fraction", "",
        (0.0, 0.1, 0.2, 0.3, 0.4), tuple(np.linspace(0, 1, 11)),
        _configs(("plnvp", "closed"), ("pln", "closed")), False,
    ),
}  # fmt: skip
EXPERIMENTS = (*SPECS, "fig9")


@dataclass
class Tally:
    """Running sums of Eq. 43 distances for one (configuration, level)."""

    sq: np.ndarray  # (K,) Σ d²
    d: np.ndarray  # (K,) Σ d
    points: int = 0  # number of (trial, reference, point) terms
    trials: int = 0
    failures: dict = field(default_factory=dict)

    def add(self, other: Tally) -> None:
        self.sq += other.sq
        self.d += other.d
        self.points += other.points
        self.trials += other.trials
        for k, v in other.failures.items():
            self.failures[k] = self.failures.get(k, 0) + v

    @property
    def rmse(self) -> np.ndarray:
        return np.sqrt(self.sq / self.points) if self.points else np.full_like(self.sq, np.nan)

    @property
    def mean(self) -> np.ndarray:
        return self.d / self.points if self.points else np.full_like(self.d, np.nan)

    @property
    def failed(self) -> int:
        return sum(self.failures.values())


def _fit_arguments(obs: Observation) -> dict:
    args = obs.fit_arguments()
    del args["reference"]
    return args


def run_trials(spec: Spec, configs, level_index: int, trials: range, seed: int) -> dict:
    """Tallies per configuration for some trials of one noise level (a worker's chunk)."""
    scene = paper_scene()
    obj = scene.object_index
    t = np.asarray(spec.t)
    truth = scene.ground_truth(t, scene.points[obj])  # (K,M,2)
    references = [int(r) for r in obj] if spec.all_references else [scene.reference]
    tallies = {c: Tally(np.zeros(len(t)), np.zeros(len(t))) for c in configs}
    for k in trials:
        rng = np.random.default_rng([seed, level_index, k])
        obs = spec.observe(scene, spec.levels[level_index], rng)
        for refine in sorted({c.refine for c in configs}):
            group = [c for c in configs if c.refine == refine]
            wanted = [(c.method, c.motion, r) for c in group for r in references]
            try:
                fitted = ViewSynthesis.fit_many(obs.x_i, obs.x_j, wanted, refine=refine, seed=k, **_fit_arguments(obs))
            except VSynthError as exc:  # the shared stage failed (e.g. robust F)
                fitted = [exc] * len(wanted)
            for n, c in enumerate(group):
                tally = tallies[c]
                tally.trials += 1
                results = fitted[n * len(references) : (n + 1) * len(references)]
                errors = [r for r in results if isinstance(r, VSynthError)]
                if errors:
                    name = type(errors[0]).__name__
                    tally.failures[name] = tally.failures.get(name, 0) + 1
                    continue
                for vs in results:
                    x = transfer_points(transfer_matrices(vs.M, t), vs.x_i[obj], vs.mu[obj])
                    dist = np.linalg.norm(x - truth, axis=-1)  # (K,M)  Eq. 43
                    tally.sq += (dist**2).sum(axis=1)
                    tally.d += dist.sum(axis=1)
                    tally.points += dist.shape[1]
    return tallies


def _worker_init() -> None:
    import warp as wp
    from threadpoolctl import threadpool_limits

    wp.config.log_level = wp.LOG_WARNING
    threadpool_limits(1, user_api="blas")


def _chunk(args):
    name, configs, level_index, start, stop, seed = args
    return level_index, run_trials(SPECS[name], configs, level_index, range(start, stop), seed)


def monte_carlo(spec: Spec, configs, trials: int, seed: int, workers: int | None = None, progress: bool = True) -> dict:
    """Tallies[config][level_index] over ``trials`` trials per level, on ``workers`` processes."""
    workers = workers or os.cpu_count() or 1
    chunk = max(1, min(25, trials // (2 * workers) or 1))
    tasks = [
        (spec.name, tuple(configs), li, s, min(s + chunk, trials), seed)
        for li in range(len(spec.levels))
        for s in range(0, trials, chunk)
    ]
    out = {c: [Tally(np.zeros(len(spec.t)), np.zeros(len(spec.t))) for _ in spec.levels] for c in configs}
    bar = tqdm(total=trials * len(spec.levels), desc=spec.name, unit="trial", disable=not progress)
    if workers == 1:
        _worker_init()
        results = map(_chunk, tasks)
    else:
        pool = ProcessPoolExecutor(workers, mp_context=get_context("spawn"), initializer=_worker_init)
        results = pool.map(_chunk, tasks)
    try:
        for task, (li, tallies) in zip(tasks, results):
            for c, tally in tallies.items():
                out[c][li].add(tally)
            bar.update(task[4] - task[3])
    finally:
        bar.close()
        if workers != 1:
            pool.shutdown(cancel_futures=True)
    return out


def triangulation_floor(scene: Scene) -> tuple[float, float]:
    """Lower bound on RMSE/σ at t = 0 and t = 1 for the object points (first order).

    With F known, a correspondence is 3 unknowns measured by 4 coordinates with noise σ; the
    Cramér-Rao bound of its projection into view j is ``σ² (I₂ − ν_j ν_jᵀ)``, ν the unit
    normal of the epipolar constraint in the 4-D measurement space. Summed over the points,
    RMSE(t = 1) >= σ √mean(2 − ‖ν_j‖²), likewise at t = 0 with ν_i. Estimating F only adds.
    """
    from .conventions import skew

    C_i = np.linalg.svd(scene.P_i)[2][-1]
    F = skew(scene.P_j @ C_i) @ scene.P_j @ np.linalg.pinv(scene.P_i)
    obj = scene.object_index
    x_i = homogeneous(scene.project(scene.points[obj], scene.P_i))
    x_j = homogeneous(scene.project(scene.points[obj], scene.P_j))
    g_i = (x_j @ F)[:, :2]  # ∂(x_jᵀ F x_i)/∂x_i
    g_j = (x_i @ F.T)[:, :2]  # ∂/∂x_j
    norm2 = (g_i**2).sum(1) + (g_j**2).sum(1)
    return float(np.sqrt(np.mean(2 - (g_i**2).sum(1) / norm2))), float(np.sqrt(np.mean(2 - (g_j**2).sum(1) / norm2)))


# ----------------------------------------------------------------------------- outputs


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


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    _pyplot().close(fig)


def plot_fig6(path_maps: str, path_curves: str, spec: Spec, tallies: dict, refine: bool) -> None:
    plt = _pyplot()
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
    _save(fig, path_maps)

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
    _save(fig, path_curves)


def plot_levels(path: str, spec: Spec, tallies: dict, k: int = -1) -> None:
    """RMSE at t[k] against the noise level, one line per configuration."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.3), dpi=120)
    for c, per in tallies.items():
        ax.plot(spec.levels, [tl.rmse[k] for tl in per], ls="--" if c.refine else "-", marker="o", ms=3, label=c.label)
    ax.set_xlabel(f"{spec.level_name} ({spec.level_unit})" if spec.level_unit else spec.level_name)
    ax.set_ylabel(f"RMSE at t = {spec.t[k]:.1f} (px)")
    if spec.name == "outliers":
        ax.set_yscale("log")
    ax.set_title(spec.title, fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)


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
    ]
    if spec.name == "fig6":
        lines += [_table(spec, tallies, (0.0, 0.5, 1.0), (1.0, 2.0, 4.0)), ""]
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
    elif spec.name in ("fig7a", "fig7b"):
        lines += [_table(spec, tallies, (0.5,), spec.levels[::2]), ""]
        hi = spec.levels[-1]
        vals = {m: _rmse(tallies, m, "correspondences", False, spec, hi, 0.5) for m in ("ppm", "plnvp", "pln")}
        if spec.name == "fig7a":
            lines.append(f"- Paper, Fig. 7a: \"the three methods are equally tolerant to correspondence noise\" — ours at "
                         f"σ = {hi:g}: ppm {vals['ppm']:.2f}, plnvp {vals['plnvp']:.2f}, pln {vals['pln']:.2f} px.")  # fmt: skip
        else:
            lo = {m: _rmse(tallies, m, "correspondences", False, spec, 0.0, 0.5) for m in vals}
            lines.append(f"- Paper, Fig. 7b: both methods deteriorate, plnvp considerably less resilient than pln, the "
                         f"optimal insensitive — ours from σ₃d = 0 to {hi:g}: ppm {lo['ppm']:.3f} → {vals['ppm']:.3f}, "
                         f"plnvp {lo['plnvp']:.2f} → {vals['plnvp']:.2f}, pln {lo['pln']:.2f} → {vals['pln']:.2f} px.")  # fmt: skip
    elif spec.name == "outliers":
        lines += [_table(spec, tallies, (0.5, 1.0), spec.levels), ""]
        if refine:
            for m in ("plnvp", "pln"):
                clean = _rmse(tallies, m, "closed", True, spec, 0.0, 1.0)
                dirty = _rmse(tallies, m, "closed", True, spec, 0.2, 1.0)
                lines.append(f"- {m} refined, t = 1: {clean:.3f} px without outliers, {dirty:.3f} px with 20 % "
                             f"({100 * (dirty / clean - 1):+.1f} %; target within +10 %).")  # fmt: skip
    if refine and spec.name == "fig6":
        f0, f1 = triangulation_floor(paper_scene())
        lines += ["", "Refined against algebraic (same observations):", "",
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
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- fig9


def run_fig9(out: str, seed: int, refine: bool) -> str:
    """Nine virtual views, ground truth vs synthesis at σ = 1, 2, 3 px (pln, D closed form)."""
    plt = _pyplot()
    scene = paper_scene()
    t = np.linspace(0, 1, 9)
    truth = scene.ground_truth(t)
    rows = [("ground truth", None, False)] + [(f"σ = {s:g} px", s, False) for s in (1, 2, 3)]
    if refine:
        rows += [(f"σ = {s:g} px, refined", s, True) for s in (1, 2, 3)]
    fig, axes = plt.subplots(len(rows), 9, figsize=(18, 2.1 * len(rows)), dpi=100, sharex=True, sharey=True)
    colours = np.where(scene.plane[:, None] >= 0, np.array([[0.25, 0.45, 0.85]]), np.array([[0.95, 0.75, 0.1]]))
    table = ["| row | " + " | ".join(f"t={tk:.3f}" for tk in t) + " |", "|" + "---|" * 10]
    for r, (name, sigma, refined) in enumerate(rows):
        if sigma is None:
            x_t = truth
        else:
            obs = scene.observe(sigma, np.random.default_rng([seed, int(sigma)]))
            args = obs.fit_arguments()
            vs = ViewSynthesis.fit(obs.x_i, obs.x_j, method="pln", motion="closed", refine=refined, **args)
            x_t = vs.transfer(t, dtype=np.float64)
            err = np.sqrt(((x_t - truth) ** 2).sum(-1).mean(-1))
            table.append(f"| {name} | " + " | ".join(f"{e:.2f}" for e in err) + " |")
        for k in range(9):
            ax = axes[r, k]
            if sigma is not None:
                ax.scatter(*truth[k].T, s=2, c="0.8")
            ax.scatter(*x_t[k].T, s=3, c=colours)
            ax.set_xlim(0, scene.image_size[0])
            ax.set_ylim(scene.image_size[1], 0)
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(f"t = {t[k]:.3f}", fontsize=9)
            if k == 0:
                ax.set_ylabel(name, fontsize=9)
    fig.suptitle("Fig. 9: virtual views (pln, D closed form); grey: ground truth", fontsize=11)
    fig.tight_layout()
    _save(fig, os.path.join(out, "fig9.png"))
    return "RMSE of all 411 points per view (px), one realisation per row:\n\n" + "\n".join(table) + "\n"


# ----------------------------------------------------------------------------- entry point


def run_experiment(name: str, *, trials: int = 1000, seed: int = 0, out: str = "experiments", refine: bool = False,
                   workers: int | None = None, progress: bool = True, command: str = "") -> str:  # fmt: skip
    """Run one experiment, write ``<name>.csv``, ``<name>.png`` and ``<name>.md`` to ``out``;
    return the markdown summary."""
    if name not in EXPERIMENTS:
        raise InvalidInput(f"experiment: expected one of {EXPERIMENTS}, got {name!r}")
    if trials < 1:
        raise InvalidInput(f"trials: expected a positive count, got {trials}")
    os.makedirs(out, exist_ok=True)
    command = command or f"vsynth experiment {name} --trials {trials} --seed {seed}" + (" --refine" if refine else "")
    started = time.perf_counter()
    if name == "fig9":
        text = f"# Fig. 9: virtual views\n\nCommand: `{command}`.\n\n" + run_fig9(out, seed, refine)
    else:
        spec = SPECS[name]
        configs = list(spec.configs)
        if refine or name == "outliers":
            configs += [Config(c.method, c.motion, True) for c in spec.configs]
        tallies = monte_carlo(spec, configs, trials, seed, workers, progress)
        write_csv(os.path.join(out, f"{name}.csv"), spec, tallies)
        if name == "fig6":
            plot_fig6(os.path.join(out, "fig6.png"), os.path.join(out, "fig6_curves.png"), spec, tallies, refine)
        else:
            plot_levels(os.path.join(out, f"{name}.png"), spec, tallies)
        seconds = time.perf_counter() - started
        text = summary(spec, tallies, command=command, trials=trials, seed=seed, seconds=seconds,
                       refine=refine or name == "outliers")  # fmt: skip
    with atomic_path(os.path.join(out, f"{name}.md")) as tmp, open(tmp, "w") as f:
        f.write(text)
    return text
