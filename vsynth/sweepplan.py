"""What a μ sweep searches: its parameters, its μ range and candidate spacing, its levels.

:class:`SweepParameters` (the matcher's settings); :func:`sweep_range` (the range from the
model's sparse μ), :func:`candidate_step` (Δμ: consecutive candidates at most ``max_step``
px apart), :func:`round_planes` (candidate counts rounded to the sizes the kernels are
compiled for); the geometry of one direction of the sweep and the similarity of a pyramid
level. The matcher itself: :mod:`vsynth.matching`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vsynth.kernels import matching as mk

from .errors import DegenerateConfiguration, InvalidInput
from .planefit import transfer_rate
from .twins import relative_affine_structure

#: The eight path directions (dr, dc); the first four are the 4-path set.
DIRECTIONS = ((0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1))


@dataclass(frozen=True)
class SweepParameters:
    """Settings of the sweep matcher (intensities in [0, 1], costs in units of
    ``kernels.matching.COST_SCALE`` = 1000 for an uncorrelated candidate)."""

    radius: int = 4  # ZNCC window (2R+1)²
    directions: int | None = None  # aggregation paths, 4 or 8 (default: 8 on a GPU, 4 on the CPU, where
    # 8 doubles the time for 1.4 / 1.5 points more left–right consistent pixels on Corridor 000–004)
    p1: int = 200  # penalty of a one-candidate step between neighbours
    p2: int = 2000  # penalty of a larger jump (lowered across edges)
    tau: float = 0.04  # intensity step between neighbours that halves P2 − P1
    noise: float = 0.01  # ZNCC variance floor ε (intensity σ): flat windows correlate weakly
    texture: float = 0.01  # window σ at which the texture factor is 1/2
    distinct_full: float = 0.15  # distinctiveness 1 − S₁/S₂ given full confidence
    max_step: float = 1.0  # px between consecutive candidates in the other view
    max_planes: int = 1024  # candidates per pixel beyond which the sweep goes coarse-to-fine (256 cost 7 dB at
    # t = 0.5 on the ray-cast corridor at 7.4°: its 832 candidates went to a 128 × 96 level; measured when
    # commit 0db1c46 raised it from 256)
    max_pixels: int = 1_100_000  # pixels of the full sweep's level: larger images go coarse-to-fine (4K: 2 levels)
    band: int = 16  # candidates per pixel at the finer levels (a multiple of 16)
    levels: int | None = None  # pyramid levels above the full resolution (default: from max_planes)
    aggregation: str | None = None  # "fronts" (a launch per row/column, vectorised: the CPU) or "scanlines"
    # (a launch per path, a thread per scanline: a GPU); default by device
    margin: float = 0.15  # the μ range is widened by this fraction on both sides
    percentiles: tuple = (1.0, 99.0)  # of the sparse μ that bound the range
    lr_tolerance: float = 1.0  # px
    mu_range_i: tuple | None = None  # (lo, hi) overriding the range of view i
    mu_range_j: tuple | None = None  # (lo, hi) of view j
    tilt: bool = True  # candidate 0 on the plane μ₀(x) that needs the fewest candidates, where that at least
    # halves them (False: a constant μ₀; a view whose mu_range is given is never tilted)

    def checked(self) -> SweepParameters:
        if self.directions not in (None, 4, 8):
            raise InvalidInput(f"directions: expected 4 or 8, got {self.directions!r}")
        if not (isinstance(self.radius, (int, np.integer)) and 1 <= self.radius <= 8):
            raise InvalidInput(f"radius: expected an integer window radius in 1…8, got {self.radius!r}")
        if not 0 <= self.p1 <= self.p2:
            raise InvalidInput(f"p1, p2: expected 0 <= p1 <= p2, got {self.p1}, {self.p2}")
        paths = self.directions or 8
        if paths * (mk.COST_SCALE + self.p2) > 65535:
            raise InvalidInput(
                f"p2: {paths} paths × (cost {mk.COST_SCALE} + p2 {self.p2}) overflow the uint16 sums; "
                f"at most {65535 // paths - mk.COST_SCALE}"
            )
        if self.band < mk.BLOCK or self.band % mk.BLOCK:
            raise InvalidInput(f"band: expected a positive multiple of {mk.BLOCK}, got {self.band}")
        for name in ("tau", "noise", "texture", "distinct_full", "max_step", "lr_tolerance"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise InvalidInput(f"{name}: expected a positive number, got {value!r}")
        if self.aggregation not in (None, "fronts", "scanlines"):
            raise InvalidInput(f"aggregation: expected 'fronts' or 'scanlines', got {self.aggregation!r}")
        _integer("max_planes", self.max_planes, mk.BLOCK)
        _integer("max_pixels", self.max_pixels, 1)
        if self.levels is not None:
            _integer("levels", self.levels, 0)  # (against the image sizes: the matcher)
        if not (_is_real(self.margin) and np.isfinite(self.margin) and self.margin >= 0):
            raise InvalidInput(f"margin: expected a finite number >= 0, got {self.margin!r}")
        if not (_pair(self.percentiles) and 0 <= self.percentiles[0] < self.percentiles[1] <= 100):
            raise InvalidInput(f"percentiles: expected (lo, hi) with 0 <= lo < hi <= 100, got {self.percentiles!r}")
        if not isinstance(self.tilt, (bool, np.bool_)):
            raise InvalidInput(f"tilt: expected True or False, got {self.tilt!r}")
        for name in ("mu_range_i", "mu_range_j"):
            value = getattr(self, name)
            if value is not None and not (_pair(value) and value[0] < value[1]):
                raise InvalidInput(f"{name}: expected None or finite (lo, hi) with lo < hi, got {value!r}")
        return self


def _is_real(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def _pair(value) -> bool:
    """Two finite real numbers."""
    return (
        isinstance(value, (tuple, list, np.ndarray))
        and len(value) == 2
        and all(_is_real(v) and np.isfinite(v) for v in value)
    )


def _integer(name: str, value, minimum: int) -> None:
    if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= minimum):
        raise InvalidInput(f"{name}: expected an integer >= {minimum}, got {value!r}")


def sparse_structure_j(model) -> np.ndarray:
    """μ_j of the model's F-inlier correspondences: ``x_i ≅ A∞⁻¹ x_j + μ_j e'`` (Eq. 11, views swapped)."""
    A_inv = np.linalg.inv(model.A_inf)
    use = model.inliers
    return relative_affine_structure(A_inv, -A_inv @ model.epipole, model.x_j[use], model.x_i[use])


def sweep_range(mu: np.ndarray, params: SweepParameters) -> tuple[float, float]:
    """The μ range of a sweep from sparse μ: percentiles widened by the margin."""
    mu = np.asarray(mu, np.float64)
    mu = mu[np.isfinite(mu)]
    if mu.size < 2:
        raise DegenerateConfiguration(f"mu: {mu.size} finite sparse μ cannot bound a sweep")
    lo, hi = np.percentile(mu, params.percentiles)
    span = max(hi - lo, 0.05 * max(abs(lo), abs(hi)), 1e-9)
    return float(lo - params.margin * span), float(hi + params.margin * span)


def candidate_step(A, e, lo: float, hi: float, width: int, height: int, max_step: float, *, size_b=None,
                   margin: float = 16.0, grid: int = 17, samples: int = 33) -> float:  # fmt: skip
    """Δμ such that consecutive candidates ``dehom(A x + μ e)`` move at most ``max_step`` px
    for every pixel and μ in [lo, hi]: ``|dx/dμ| = |e₁₂ − x e₃| / w`` (largest at an end of
    the range while w > 0), evaluated on a ``grid`` × ``grid`` grid of pixels.

    size_b : (width, height) of view b, or None. Given, only candidates within ``margin`` px
    of view b count (``samples`` values of μ across the range): where w → 0 the candidates run off to
    infinity, far outside view b, and would set Δμ for every pixel (Corridor 000–004 under
    the two-pair A∞: 11× smaller, 2,800 candidates instead of 256)."""
    u, v = np.meshgrid(np.linspace(0, width - 1, grid), np.linspace(0, height - 1, grid))
    mus = np.array([lo, hi], np.float64) if size_b is None else np.linspace(lo, hi, samples)
    x = np.tile(np.column_stack([u.ravel(), v.ravel()]), (len(mus), 1))  # every grid pixel at every μ
    mu = np.repeat(mus, u.size)
    q = np.column_stack([x, np.ones(len(x))]) @ np.asarray(A, np.float64).T + mu[:, None] * np.asarray(e, np.float64)
    front = q[:, 2] > 0
    rate = anywhere = transfer_rate(A, e, x[front], mu[front])
    if size_b is not None:
        wb, hb = size_b
        xb = q[front, :2] / q[front, 2:]
        rate = rate[np.all((xb >= -margin) & (xb <= (wb - 1 + margin, hb - 1 + margin)), axis=1)]
    if rate.size == 0:  # no candidate near view b: the whole line decides
        rate = anywhere
    if rate.size == 0 or not np.isfinite(rate).all() or rate.max() <= 0:
        raise DegenerateConfiguration("epipole: the candidates do not move with μ (or lie behind the camera)")
    return max_step / float(rate.max())


def _level_similarity(level: int) -> np.ndarray:
    """S with ``x_ℓ = S x`` (pixel centres; x = s x_ℓ + (s − 1)/2, s = 2^ℓ)."""
    s = 2.0**level
    o = -(s - 1) / (2 * s)
    return np.array([[1 / s, 0, o], [0, 1 / s, o], [0, 0, 1]])


@dataclass(frozen=True)
class _Geometry:
    """One direction of the sweep: view a → view b."""

    A: np.ndarray  # x_b ≅ A x_a + μ e
    e: np.ndarray
    lo: float  # range of μ − tiltᵀ[x; 1]
    hi: float
    step: float  # Δμ at level 0
    tilt: np.ndarray = field(default_factory=lambda: np.zeros(3))  # μ of candidate 0: tiltᵀ[x; 1] + lo

    @property
    def candidates(self) -> float:
        """Candidates per pixel of the full-resolution sweep (before rounding)."""
        return (self.hi - self.lo) / self.step

    def origin(self, level: int) -> np.ndarray:
        """c with μ of candidate 0 = cᵀ[x_ℓ; 1] at the pixels x_ℓ of pyramid level ℓ."""
        c = np.linalg.inv(_level_similarity(level)).T @ self.tilt
        return c + np.array([0.0, 0.0, self.lo])


#: A tilt is taken where it needs at most this share of the untilted candidates (see :func:`sweep_plan`).
TILT_GAIN = 0.5


def sweep_plan(A, e, x_a, mu, size_a, size_b, params: SweepParameters, mu_range=None) -> _Geometry:
    """One direction of the sweep, view a → view b: its candidates
    ``μ_k(x) = tᵀ[x; 1] + lo + k Δμ``, k = 0 … ⌈(hi − lo)/Δμ⌉.

    The tilt t is a plane of μ over the pixels, ``μ − tᵀ[x; 1]`` being the structure relative to
    the plane A + e tᵀ (Eq. 11): a constant μ sweeps one pencil of planes, and where the sparse μ
    of view a lie on a tilted plane (an A∞ estimated off the true one adds a plane to every μ)
    a constant range must cover that tilt at every pixel. t minimises the candidate count
    ``(hi − lo)/Δμ`` (:func:`sweep_range` of ``μ − tᵀx``, :func:`candidate_step` under
    A + e tᵀ), by Nelder–Mead over its two slopes (its constant moves only lo and hi) on a 9 × 9 grid
    of pixels and 17 values of μ (0.1 s), the count then taken on the full sampling. Corridor
    000 → 004 under the two-pair A∞: 401 candidates untilted, 124 tilted; under the cameras'
    A∞ 138 and 123.

    The tilt is taken only where it at least halves the count (:data:`TILT_GAIN`): the plane
    fitted to the sparse μ is extrapolated to every pixel, and where the sparse points miss part
    of the scene it can move the range off it. The exact ray-cast corridor at 7.4°, whose
    sparse points leave the near left wall out, would tilt from 285 to 177 candidates and put
    25 % of view i outside the range (6 % untilted), the matcher's frames falling from
    27.6 to 20.4 dB at t = 0.5; an A∞ off the true one (the two-pair fit above) tilts the μ of
    every pixel alike, and there the tilt gains both time and PSNR (docs/images.md).

    x_a : (N, 2) pixels of view a's sparse correspondences; mu : (N,) their μ; size_a, size_b :
    (width, height); mu_range : (lo, hi) given by the user (then untilted)."""
    from scipy.optimize import minimize

    A, e = np.asarray(A, np.float64), np.asarray(e, np.float64)
    (w, h), x = size_a, np.column_stack([np.asarray(x_a, np.float64), np.ones(len(x_a))])
    if mu_range is not None:
        lo, hi = mu_range
        return _Geometry(A, e, float(lo), float(hi), candidate_step(A, e, lo, hi, w, h, params.max_step, size_b=size_b))

    def plan(slopes, coarse: bool = False) -> _Geometry:
        t = np.array([slopes[0] / w, slopes[1] / h, -0.5 * (slopes[0] + slopes[1])])  # slopes across the image
        A_t = A + np.outer(e, t)
        lo, hi = sweep_range(mu - x @ t, params)
        sampling = dict(grid=9, samples=17) if coarse else {}  # the search: a seventh of the samples
        step = candidate_step(A_t, e, lo, hi, w, h, params.max_step, size_b=size_b, **sampling)
        return _Geometry(A, e, lo, hi, step, t)

    flat = plan((0.0, 0.0))
    if not params.tilt:
        return flat
    span = flat.hi - flat.lo

    def count(slopes) -> float:
        try:
            return plan(slopes, coarse=True).candidates
        except DegenerateConfiguration:  # a tilt that sends candidates behind the camera
            return np.inf

    found = minimize(count, np.zeros(2), method="Nelder-Mead",
                     options=dict(initial_simplex=[[0, 0], [0.3 * span, 0], [0, 0.3 * span]], xatol=1e-3 * span,
                                  fatol=1.0, maxiter=200))  # fmt: skip
    try:
        tilted = plan(found.x) if np.isfinite(found.fun) else flat
    except DegenerateConfiguration:  # behind the camera on the full sampling only
        tilted = flat
    return tilted if tilted.candidates <= TILT_GAIN * flat.candidates else flat


def round_planes(count: int) -> int:
    """Candidates per pixel rounded up to a few sizes (each size compiles its own kernels):
    multiples of 16 to 64, of 32 to 256, then of 64."""
    for quantum, limit in ((mk.BLOCK, 64), (32, 256), (64, 1 << 30)):
        if count <= limit:
            return -(-count // quantum) * quantum
    raise InvalidInput(f"planes: {count} candidates per pixel is beyond any sweep")


__all__ = ["DIRECTIONS", "SweepParameters", "candidate_step", "round_planes", "sparse_structure_j", "sweep_plan",
           "sweep_range"]  # fmt: skip
