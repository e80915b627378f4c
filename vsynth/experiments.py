"""``vsynth experiment``: the paper's synthetic experiments (Sec. 6.1-6.5) and an outlier study.

Protocol (Sec. 6.2): the paper scene (:func:`vsynth.synthetic.paper_scene`) is observed with
i.i.d. Gaussian noise σ on every image coordinate; each configuration is fitted to the same
observation; the 11 object points are transferred to each t and compared with the ground
truth of Eq. 22; the distance of Eq. 43 is summarised as RMSE (root of the mean squared
distance over points and trials) and as mean distance. Trial k of noise level l draws its
noise from ``default_rng([seed, l, k])``, so results do not depend on how the trials are
spread over processes.

Experiments (their data: :mod:`vsynth.specs`; the engine: :mod:`vsynth.montecarlo`; the
outputs: :mod:`vsynth.reports`):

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

import contextlib
import signal
import time
from multiprocessing import get_context

import numpy as np
from tqdm import tqdm

from ._checks import check_flag, check_integer, check_seed
from ._io import check_output_dir, staged_outputs
from .errors import InvalidInput
from .montecarlo import Config, Tally, run_trials
from .pipeline import ViewSynthesis
from .reports import plot_fig6, plot_levels, pyplot, save, summary, triangulation_floor, write_csv
from .specs import EXPERIMENTS, SPECS, Spec
from .synthetic import paper_scene
from .workers import available, sigint_ignored

__all__ = ["EXPERIMENTS", "SPECS", "Config", "Spec", "Tally", "monte_carlo", "run_experiment", "spec_trials",
           "triangulation_floor"]  # fmt: skip


def spec_trials(spec: Spec, configs, level_index: int, trials: range, seed: int) -> dict:
    """Tallies per configuration for some trials of one noise level (a worker's chunk)."""
    scene = paper_scene()
    level = spec.levels[level_index]

    def observations():
        for k in trials:
            yield k, spec.observe(scene, level, np.random.default_rng([seed, level_index, k]))

    return run_trials(scene, observations(), configs, spec.t, all_references=spec.all_references)


def _worker_init(pool_worker: bool = True) -> None:
    import warp as wp
    from threadpoolctl import threadpool_limits

    if pool_worker:  # Ctrl-C reaches the whole process group: the parent alone handles it (it
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # terminates the pool), no worker traceback
    wp.config.log_level = wp.LOG_WARNING
    threadpool_limits(1, user_api="blas")


def _chunk(args):
    name, configs, level_index, start, stop, seed = args
    return level_index, spec_trials(SPECS[name], configs, level_index, range(start, stop), seed)


def monte_carlo(spec: Spec, configs, trials: int, seed: int, workers: int | None = None, progress: bool = True) -> dict:
    """Tallies[config][level_index] over ``trials`` trials per level, on ``workers`` processes.

    Interrupted (any exception, SIGINT and SIGTERM included), the worker processes are
    terminated at once."""
    workers = workers or available()
    chunk = max(1, min(25, trials // (2 * workers) or 1))
    tasks = [
        (spec.name, tuple(configs), li, s, min(s + chunk, trials), seed)
        for li in range(len(spec.levels))
        for s in range(0, trials, chunk)
    ]
    out = {c: [Tally.zeros(len(spec.t)) for _ in spec.levels] for c in configs}
    with contextlib.ExitStack() as stack:
        bar = stack.enter_context(tqdm(total=trials * len(spec.levels), desc=spec.name, unit="trial",
                                       disable=not progress, leave=False))  # fmt: skip
        if workers == 1:
            _worker_init(pool_worker=False)
            results = map(_chunk, tasks)
        else:
            with sigint_ignored():  # inherited across exec: a worker ignores Ctrl-C from its first instruction
                pool = get_context("spawn").Pool(workers, initializer=_worker_init)
            stack.callback(pool.join)
            stack.callback(pool.terminate)  # runs first: no worker outlives the run, however it ends
            results = pool.imap(_chunk, tasks)
        for task, (li, tallies) in zip(tasks, results):
            for c, tally in tallies.items():
                out[c][li].add(tally)
            bar.update(task[4] - task[3])
    return out


def run_fig9(path: str, seed: int, refine: bool) -> str:
    """Nine virtual views, ground truth vs synthesis at σ = 1, 2, 3 px (pln, D closed form),
    drawn to the PNG ``path``."""
    plt = pyplot()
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
    save(fig, path)
    return "RMSE of all 411 points per view (px), one realisation per row:\n\n" + "\n".join(table) + "\n"


def run_experiment(name: str, *, trials: int = 1000, seed: int = 0, out: str = "experiments", refine: bool = False,
                   workers: int | None = None, progress: bool = True, command: str = "") -> str:  # fmt: skip
    """Run one experiment, write ``<name>.csv``, ``<name>.png`` and ``<name>.md`` to ``out``;
    return the markdown summary."""
    if not isinstance(name, str) or name not in EXPERIMENTS:
        raise InvalidInput(f"experiment: expected one of {EXPERIMENTS}, got {name!r}")
    trials = check_integer(trials, "trials", low=1, what="integer count")
    seed, refine = check_seed(seed), check_flag(refine, "refine")
    if workers is not None:
        workers = check_integer(workers, "workers", low=1, what="integer count")
    out = check_output_dir(out, "out", _outputs(name))
    command = command or f"vsynth experiment {name} --trials {trials} --seed {seed}" + (" --refine" if refine else "")
    started = time.perf_counter()
    with staged_outputs(out) as stage:
        if name == "fig9":
            text = f"# Fig. 9: virtual views\n\nCommand: `{command}`.\n\n" + run_fig9(stage("fig9.png"), seed, refine)
        else:
            spec = SPECS[name]
            configs = list(spec.configs)
            if refine or spec.always_refined:
                configs += [Config(c.method, c.motion, True) for c in spec.configs]
            tallies = monte_carlo(spec, configs, trials, seed, workers, progress)
            write_csv(stage(f"{name}.csv"), spec, tallies)
            if name == "fig6":
                plot_fig6(stage("fig6.png"), stage("fig6_curves.png"), spec, tallies, refine)
            else:
                plot_levels(stage(f"{name}.png"), spec, tallies)
            seconds = time.perf_counter() - started
            text = summary(spec, tallies, command=command, trials=trials, seed=seed, seconds=seconds,
                           refine=refine or spec.always_refined)  # fmt: skip
        with open(stage(f"{name}.md"), "w") as f:
            f.write(text)
    return text


def _outputs(name: str) -> tuple[str, ...]:
    """The files an experiment writes in its folder."""
    figures = ("fig6.png", "fig6_curves.png") if name == "fig6" else (f"{name}.png",)
    return (*(() if name == "fig9" else (f"{name}.csv",)), *figures, f"{name}.md")
