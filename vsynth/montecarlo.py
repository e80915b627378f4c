"""One Monte-Carlo engine for the demo and the experiments.

For each observation every configuration is fitted to it (one :meth:`ViewSynthesis.fit_many`
per refinement mode, sharing F and the plane homographies), the scene's object points are
transferred to each t and compared with the ground truth of Eq. 22, and the distances of
Eq. 43 are summed into a :class:`Tally` per configuration. Where the observations come
from (one generator in sequence, or one seeded generator per trial) and how the points are
transferred (the float64 twins on the host, or the Warp kernels) are the caller's choice.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from .errors import VSynthError
from .motion import transfer_rows
from .pipeline import ViewSynthesis
from .synthetic import Observation, Scene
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


@dataclass
class Tally:
    """Running sums of Eq. 43 distances for one (configuration, level)."""

    sq: np.ndarray  # (K,) Σ d²
    d: np.ndarray  # (K,) Σ d
    points: int = 0  # number of (trial, reference, point) terms
    trials: int = 0
    failures: dict = field(default_factory=dict)  # exception class name → trials

    @classmethod
    def zeros(cls, k: int) -> Tally:
        return cls(np.zeros(k), np.zeros(k))

    def add(self, other: Tally) -> None:
        self.sq += other.sq
        self.d += other.d
        self.points += other.points
        self.trials += other.trials
        for k, v in other.failures.items():
            self.failures[k] = self.failures.get(k, 0) + v

    def fail(self, exc: VSynthError) -> None:
        name = type(exc).__name__
        self.failures[name] = self.failures.get(name, 0) + 1

    def record(self, dist: np.ndarray) -> None:
        """Distances (K, M) of M points at K values of t."""
        self.sq += (dist**2).sum(axis=1)
        self.d += dist.sum(axis=1)
        self.points += dist.shape[1]

    @property
    def rmse(self) -> np.ndarray:
        return np.sqrt(self.sq / self.points) if self.points else np.full_like(self.sq, np.nan)

    @property
    def mean(self) -> np.ndarray:
        return self.d / self.points if self.points else np.full_like(self.d, np.nan)

    @property
    def failed(self) -> int:
        return sum(self.failures.values())


#: ``(fitted, observation, object indices (M,), t (K,)) → (K, M, 2)`` transferred points.
Transfer = Callable[[ViewSynthesis, Observation, np.ndarray, np.ndarray], np.ndarray]


def host_transfer(vs: ViewSynthesis, obs: Observation, obj: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The fitted object points (corrected in refine mode) and their μ by the float64 twins."""
    return transfer_points(transfer_rows(vs.M, t), vs.x_i[obj], vs.mu[obj])


def device_transfer(device=None) -> Transfer:
    """The observed object correspondences through the Warp kernels (μ, then x(t)) on ``device``."""

    def transfer(vs: ViewSynthesis, obs: Observation, obj: np.ndarray, t: np.ndarray) -> np.ndarray:
        return vs.transfer(t, obs.x_i[obj], obs.x_j[obj], device=device)

    return transfer


def run_trials(
    scene: Scene,
    observations: Iterable[tuple[int, Observation]],
    configs,
    t,
    *,
    all_references: bool = False,
    transfer: Transfer = host_transfer,
) -> dict[Config, Tally]:
    """Tallies per configuration over ``(seed, observation)`` pairs.

    ``seed`` seeds the refined fits' sampling. ``all_references``: every object point in
    turn is the reference (a trial fails for a configuration if any of them fails), else the
    scene's reference.
    """
    configs = list(configs)
    obj = scene.object_index
    t = np.asarray(t, dtype=np.float64)
    truth = scene.ground_truth(t, scene.points[obj])  # (K,M,2)
    references = [int(r) for r in obj] if all_references else [scene.reference]
    tallies = {c: Tally.zeros(len(t)) for c in configs}
    for seed, obs in observations:
        args = obs.fit_arguments()
        del args["reference"]
        for refine in sorted({c.refine for c in configs}):
            group = [c for c in configs if c.refine == refine]
            wanted = [(c.method, c.motion, r) for c in group for r in references]
            try:
                fitted = ViewSynthesis.fit_many(obs.x_i, obs.x_j, wanted, refine=refine, seed=seed, **args)
            except VSynthError as exc:  # the shared stage failed (e.g. robust F)
                fitted = [exc] * len(wanted)
            for n, c in enumerate(group):
                tallies[c].trials += 1
                _record(
                    tallies[c], fitted[n * len(references) : (n + 1) * len(references)], obs, obj, t, truth, transfer
                )
    return tallies


def _record(tally: Tally, results: list, obs, obj, t, truth, transfer: Transfer) -> None:
    errors = [r for r in results if isinstance(r, VSynthError)]
    if errors:
        tally.fail(errors[0])
        return
    try:
        dists = [np.linalg.norm(transfer(vs, obs, obj, t) - truth, axis=-1) for vs in results]  # (K,M) Eq. 43
    except VSynthError as exc:
        tally.fail(exc)
        return
    for dist in dists:
        tally.record(dist)
