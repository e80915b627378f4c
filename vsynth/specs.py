"""The paper's synthetic experiments (Sec. 6.1-6.5) and an outlier study, as data.

A :class:`Spec` names its noise levels, values of t, configurations, whether every object
point in turn is the reference, its noise model (a key of :data:`NOISE`), and the cells of
its summary table; :mod:`vsynth.experiments` runs any of them the same way.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .montecarlo import Config
from .synthetic import Observation, Scene, with_outliers

#: Noise models: ``(scene, level, rng) → Observation``.
NOISE: dict[str, Callable[[Scene, float, np.random.Generator], Observation]] = {
    # i.i.d. Gaussian noise of σ = level pixels on every image coordinate (Sec. 6.2)
    "pixels": lambda scene, level, rng: scene.observe(level, rng),
    # Gaussian noise of σ = level scene units on the 3D points of the planes and the vertices
    "3d": lambda scene, level, rng: scene.observe(0.0, rng, sigma_3d=level),
    # σ = 1 px, and a fraction = level of the plane correspondences made gross outliers
    "outliers": lambda scene, level, rng: with_outliers(scene.observe(1.0, rng), level, rng, scene.image_size),
}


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
    noise: str  # key of NOISE
    table_t: tuple  # the summary table's cells: these t …
    table_levels: tuple  # … at these levels
    always_refined: bool = False  # run the refined twins even without --refine
    log_scale: bool = False  # RMSE axis of the figure

    def observe(self, scene: Scene, level: float, rng: np.random.Generator) -> Observation:
        return NOISE[self.noise](scene, level, rng)


def _configs(*pairs) -> tuple:
    return tuple(Config(m, mo) for m, mo in pairs)


_SIGMAS = tuple(np.linspace(0, 4, 9))
_THREE = _configs(("ppm", "correspondences"), ("plnvp", "correspondences"), ("pln", "correspondences"))
SPECS = {
    "fig6": Spec(
        "fig6", "Fig. 6: RMSE over t and σ", "sigma_px", "px", _SIGMAS, tuple(np.linspace(0, 1, 11)),
        _configs(("plnvp", "closed"), ("plnvp", "correspondences"), ("pln", "closed"), ("pln", "correspondences")),
        False, "pixels", (0.0, 0.5, 1.0), (1.0, 2.0, 4.0),
    ),
    "fig7a": Spec(
        "fig7a", "Fig. 7a: correspondence noise, t = 0.5", "sigma_px", "px", _SIGMAS, (0.5,), _THREE, True, "pixels",
        (0.5,), _SIGMAS[::2],
    ),
    "fig7b": Spec(
        "fig7b", "Fig. 7b: 3D noise on the planes and vertices, t = 0.5", "sigma_3d", "scene units",
        tuple(np.linspace(0, 0.2, 9)), (0.5,), _THREE, True, "3d", (0.5,), tuple(np.linspace(0, 0.2, 9))[::2],
    ),
    "outliers": Spec(
        "outliers", "Gross outliers among the plane correspondences, σ = 1 px", "outlier_fraction", "",
        (0.0, 0.1, 0.2, 0.3, 0.4), tuple(np.linspace(0, 1, 11)), _configs(("plnvp", "closed"), ("pln", "closed")),
        False, "outliers", (0.5, 1.0), (0.0, 0.1, 0.2, 0.3, 0.4), always_refined=True, log_scale=True,
    ),
}  # fmt: skip
#: Every experiment ``vsynth experiment`` runs: the specs, and the fig9 picture.
EXPERIMENTS = (*SPECS, "fig9")
