"""``vsynth demo``: the paper's synthetic setup at one noise level, the four A∞ sources.

For each trial the scene is observed with Gaussian noise (Sec. 6.2), every method is fitted
on the same observation, the 11 object points are transferred to every t by the Warp
kernels and compared with the ground truth of Eq. 22; the error of Eq. 43 is summarised as
RMSE and mean over the trials — the engine of the experiments (:mod:`vsynth.montecarlo`),
with one noise generator drawn in turn and the kernels for the transfer.
"""

from __future__ import annotations

import csv
import os

import numpy as np
from tqdm import tqdm

from ._checks import check_choice, check_integer, check_positive, check_seed
from ._io import atomic_path, check_output_dir, staged_outputs
from .montecarlo import Config, Tally, device_transfer, run_trials
from .reports import pyplot, save
from .synthetic import Scene, paper_scene

#: Display order of the A∞ sources.
DEMO_METHODS = ("ppm", "vp3", "plnvp", "pln")
#: What the demo writes in its folder.
DEMO_FILES = ("demo_rmse.csv", "demo_rmse.png")


def synthetic_errors(
    scene: Scene,
    methods,
    t,
    sigma: float,
    trials: int,
    rng: np.random.Generator,
    *,
    motion="closed",
    device=None,
    progress=True,
) -> dict[str, Tally]:
    """Monte-Carlo distances (Eq. 43) of the scene's object points for each method: the
    observations drawn from ``rng`` in turn, transferred by the Warp kernels on ``device``."""
    observations = ((0, scene.observe(sigma, rng)) for _ in range(trials))
    observations = tqdm(observations, total=trials, desc=f"σ = {sigma:g} px", unit="trial", disable=not progress,
                        leave=False)  # fmt: skip
    configs = [Config(m, motion) for m in methods]
    tallies = run_trials(scene, observations, configs, t, transfer=device_transfer(device))
    return {c.method: tallies[c] for c in configs}


def run_demo(
    out_dir: str,
    *,
    trials: int = 200,
    sigma: float = 1.0,
    seed: int = 0,
    motion: str = "closed",
    device=None,
    progress: bool = True,
) -> dict[str, Tally]:
    """Run the demo, print its table, write ``demo_rmse.csv`` and ``demo_rmse.png`` to
    ``out_dir`` (created if needed; both files appear together, at the end, or neither)."""
    out_dir = check_output_dir(out_dir, "out", DEMO_FILES)
    trials = check_integer(trials, "trials", low=1, what="integer count")
    sigma, seed = check_positive(sigma, "sigma", "pixels"), check_seed(seed)
    motion = check_choice(motion, "motion", ("closed", "correspondences"))
    t = np.linspace(0.0, 1.0, 11)
    scene = paper_scene()
    errors = synthetic_errors(
        scene,
        DEMO_METHODS,
        t,
        sigma,
        trials,
        np.random.default_rng(seed),
        motion=motion,
        device=device,
        progress=progress,
    )
    with staged_outputs(out_dir) as stage:
        write_csv(stage(DEMO_FILES[0]), t, errors, sigma)
        plot_rmse(stage(DEMO_FILES[1]), t, errors, f"Paper scene, σ = {sigma:g} px, {trials} trials, D {motion}")
    print(
        f"Paper scene (Sec. 6.1), σ = {sigma:g} px, {trials} trials, seed {seed}, D {motion}: RMSE of the "
        f"{len(scene.object_index)} object points (px)"
    )
    print(format_table(t, errors))
    csv_path, png_path = (os.path.join(out_dir, name) for name in DEMO_FILES)
    print(f"wrote {csv_path} and {png_path}")
    return errors


def _value(x: float, spec: str) -> str:
    """x formatted, or "" where no trial succeeded (every trial of a method failed: no RMSE)."""
    return format(x, spec) if np.isfinite(x) else ""


def format_table(t, errors: dict[str, Tally]) -> str:
    """The RMSE table; "—" where every trial of a method failed (the ``fail`` row says so)."""
    head = f"{'t':>5} " + " ".join(f"{m:>10}" for m in errors)
    rows = [head]
    for k, tk in enumerate(t):
        rows.append(f"{tk:5.2f} " + " ".join(f"{_value(e.rmse[k], '.3f') or '—':>10}" for e in errors.values()))
    rows.append(f"{'fail':>5} " + " ".join(f"{e.failed:10d}" for e in errors.values()))
    return "\n".join(rows)


def write_csv(path: str, t, errors: dict[str, Tally], sigma: float) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "sigma_px", "t", "rmse_px", "mean_px", "trials_ok", "trials_failed"])
        for m, e in errors.items():
            for k, tk in enumerate(t):
                rmse, mean = _value(e.rmse[k], ".6f"), _value(e.mean[k], ".6f")  # (empty: every trial failed)
                w.writerow([m, sigma, f"{tk:.4f}", rmse, mean, e.trials - e.failed, e.failed])


def plot_rmse(path: str, t, errors: dict[str, Tally], title: str) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    for m, e in errors.items():
        ax.plot(t, e.rmse, marker="o", ms=3, label=f"{m} ({e.failed} failed)" if e.failed else m)
    ax.set_xlabel("t")
    ax.set_ylabel("RMSE of the object points (px)")
    ax.set_yscale("log")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save(fig, path)
