"""``vsynth demo``: the paper's synthetic setup at one noise level, the four A∞ sources.

For each trial the scene is observed with Gaussian noise (Sec. 6.2), every method is fitted
on the same observation, the 11 object points are transferred to every t by the Warp
kernels and compared with the ground truth of Eq. 22; the error of Eq. 43 is summarised as
RMSE and mean over the trials.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from ._io import atomic_path
from .errors import VSynthError
from .pipeline import ViewSynthesis
from .synthetic import Scene, paper_scene

#: Display order of the A∞ sources.
DEMO_METHODS = ("ppm", "vp3", "plnvp", "pln")


@dataclass
class Errors:
    """Eq. 43 distances of the evaluation points for one method: (trials, K, points)."""

    method: str
    distances: np.ndarray  # (trials_ok, K, M)
    failures: dict[str, int]  # exception class name → count

    @property
    def rmse(self) -> np.ndarray:
        return (
            np.sqrt(np.mean(self.distances**2, axis=(0, 2)))
            if len(self.distances)
            else np.full(self.distances.shape[1], np.nan)
        )

    @property
    def mean(self) -> np.ndarray:
        return np.mean(self.distances, axis=(0, 2)) if len(self.distances) else np.full(self.distances.shape[1], np.nan)

    @property
    def n_failed(self) -> int:
        return sum(self.failures.values())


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
) -> dict[str, Errors]:
    """Monte-Carlo distances (Eq. 43) of the scene's object points for each method."""
    t = np.asarray(t, dtype=np.float64)
    obj = scene.object_index
    truth = scene.ground_truth(t, scene.points[obj])  # (K,M,2)
    found = {m: [] for m in methods}
    failures = {m: {} for m in methods}
    for _ in tqdm(range(trials), desc=f"σ = {sigma:g} px", unit="trial", disable=not progress, leave=False):
        obs = scene.observe(sigma, rng)
        for m in methods:
            try:
                vs = ViewSynthesis.fit(obs.x_i, obs.x_j, method=m, motion=motion, **obs.fit_arguments())
                x_t = vs.transfer(t, obs.x_i[obj], obs.x_j[obj], device=device)
            except VSynthError as exc:
                name = type(exc).__name__
                failures[m][name] = failures[m].get(name, 0) + 1
                continue
            found[m].append(np.linalg.norm(x_t - truth, axis=-1))
    return {m: Errors(m, np.array(found[m]).reshape(-1, len(t), len(obj)), failures[m]) for m in methods}


def run_demo(
    out_dir: str,
    *,
    trials: int = 200,
    sigma: float = 1.0,
    seed: int = 0,
    motion: str = "closed",
    device=None,
    progress: bool = True,
) -> dict[str, Errors]:
    """Run the demo, print its table, write ``demo_rmse.csv`` and ``demo_rmse.png``."""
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
    print(
        f"Paper scene (Sec. 6.1), σ = {sigma:g} px, {trials} trials, seed {seed}, D {motion}: RMSE of the "
        f"{len(scene.object_index)} object points (px)"
    )
    print(format_table(t, errors))
    os.makedirs(out_dir, exist_ok=True)
    csv_path = os.path.join(out_dir, "demo_rmse.csv")
    png_path = os.path.join(out_dir, "demo_rmse.png")
    write_csv(csv_path, t, errors, sigma)
    plot_rmse(png_path, t, errors, f"Paper scene, σ = {sigma:g} px, {trials} trials, D {motion}")
    print(f"wrote {csv_path} and {png_path}")
    return errors


def format_table(t, errors: dict[str, Errors]) -> str:
    head = f"{'t':>5} " + " ".join(f"{m:>10}" for m in errors)
    rows = [head]
    for k, tk in enumerate(t):
        rows.append(f"{tk:5.2f} " + " ".join(f"{e.rmse[k]:10.3f}" for e in errors.values()))
    rows.append(f"{'fail':>5} " + " ".join(f"{e.n_failed:10d}" for e in errors.values()))
    return "\n".join(rows)


def write_csv(path: str, t, errors: dict[str, Errors], sigma: float) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "sigma_px", "t", "rmse_px", "mean_px", "trials_ok", "trials_failed"])
        for m, e in errors.items():
            for k, tk in enumerate(t):
                w.writerow(
                    [m, sigma, f"{tk:.4f}", f"{e.rmse[k]:.6f}", f"{e.mean[k]:.6f}", len(e.distances), e.n_failed]
                )


def plot_rmse(path: str, t, errors: dict[str, Errors], title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    for m, e in errors.items():
        ax.plot(t, e.rmse, marker="o", ms=3, label=f"{m} ({e.n_failed} failed)" if e.n_failed else m)
    ax.set_xlabel("t")
    ax.set_ylabel("RMSE of the object points (px)")
    ax.set_yscale("log")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
