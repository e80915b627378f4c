"""Dense relative affine structure by a sweep along the epipolar lines (issue 10, item 1).

For each pixel x of view i the candidates in view j are ``x_j(μ) = dehom(A∞ x + μ e)`` for
μ on a uniform grid ``μ₀ + k Δμ`` (a plane sweep in the projective frame; Eq. 11). Δμ is
chosen so that consecutive candidates move at most ``max_step`` px anywhere in the image; the
range comes from the fitted model's sparse μ (percentiles, widened by a margin). Each
candidate costs ``1 − ZNCC`` over a (2R+1)² window (view j resampled bilinearly through the
plane's homography), the costs are aggregated along 4 or 8 paths in the manner of
semi-global matching (P1, and P2 lowered across image edges), the winner is refined by a
parabola, and the same is done for view j (A∞⁻¹, e' = −A∞⁻¹ e, its own μ_j). A left–right
check maps each pixel to the other view with its μ, reads the other view's μ at the nearest
pixel, maps back, and keeps pixels that land within ``lr_tolerance`` px.

Where the candidates would exceed ``max_planes``, or the image ``max_pixels``, the sweep runs
on a 2× pyramid: the full range at the coarsest level, then a band of ``band`` candidates
around the upsampled result at each finer level (Δμ halves with the pixel size). A 4K pair
thus costs about ``band`` candidates per full-resolution pixel instead of hundreds.

Memory per pixel of the level (float32 unless said): cost volume and aggregated volume
2 × 2 B × Dp (uint16), a block of 16 planes (2 B × 16), 9 padded-grid buffers (two of them float64), 6
row-padded ones, 4 per-pixel ones ≈ 4·Dp + 116 B; see :meth:`SweepMatcher.memory_bytes`.

Confidence of a pixel (float32 in [0, 1]): ``min(1, (1 − S₁/S₂)/distinct_full)`` (S₁ the
aggregated cost of the winner, S₂ the best one more than two candidates away) times the
texture factor ``σ²/(σ² + texture²)`` of its window in its own view; 0 at either end of the
range and where the left–right check fails.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np
import warp as wp

from vsynth.kernels import matching as mk
from vsynth.kernels import pyramid as pk

from .errors import DegenerateConfiguration, InvalidInput
from .images import check_image_pair, grey_on_device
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
    max_planes: int = 256  # candidates per pixel beyond which the sweep goes coarse-to-fine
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
        if self.max_planes < mk.BLOCK:
            raise InvalidInput(f"max_planes: expected at least {mk.BLOCK}, got {self.max_planes}")
        return self


@dataclass
class SweepResult:
    """μ and confidence of both views, (H, W) float32 each, and what the sweep did."""

    mu_i: np.ndarray
    conf_i: np.ndarray
    mu_j: np.ndarray
    conf_j: np.ndarray
    lr_error_i: np.ndarray  # px, −1 where the match leaves the other view
    lr_error_j: np.ndarray
    info: dict = field(default_factory=dict)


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


def candidate_step(A, e, lo: float, hi: float, width: int, height: int, max_step: float) -> float:
    """Δμ such that consecutive candidates ``dehom(A x + μ e)`` move at most ``max_step`` px
    for every pixel and μ in [lo, hi]: ``|dx/dμ| = |e₁₂ − x e₃| / w`` is largest at an end
    of the range (it is monotone along the line while w > 0), evaluated on a 17 × 17 grid."""
    u, v = np.meshgrid(np.linspace(0, width - 1, 17), np.linspace(0, height - 1, 17))
    x = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], axis=1)
    y = x @ np.asarray(A).T
    rate = []
    for mu in (lo, hi):
        q = y + mu * np.asarray(e)
        front = q[:, 2] > 0
        xb = q[front, :2] / q[front, 2:]
        rate.append(np.linalg.norm(e[:2] - xb * e[2], axis=1) / q[front, 2])
    rate = np.concatenate(rate)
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
    lo: float
    hi: float
    step: float  # Δμ at level 0


class _ViewSweep:
    """Device buffers of one view at one level, and the launches that fill them."""

    def __init__(self, height: int, width: int, planes: int, radius: int, device):
        self.h, self.w, self.planes, self.radius, self.device = height, width, planes, radius, device
        R = radius
        self.wp_, self.hp = width + 2 * R, height + 2 * R
        npad, nrow, n = self.wp_ * self.hp, self.wp_ * height, width * height
        f32 = dict(dtype=wp.float32, device=device)
        self.grey = wp.empty(npad, **f32)
        self.y = [wp.empty(npad, **f32) for _ in range(3)]
        self.warped = wp.empty(npad, dtype=wp.float64, device=device)
        self.grey64 = wp.empty(npad, dtype=wp.float64, device=device)  # view a's own sums go through box_rows too
        self.sums = [wp.zeros(npad, **f32) for _ in range(4)]
        self.mean, self.var = wp.empty(nrow, **f32), wp.empty(nrow, **f32)
        self.winner = [wp.empty(nrow, **f32) for _ in range(4)]
        self.prior, self.mu, self.conf = (wp.empty(n, **f32) for _ in range(3))
        self.cost = wp.empty(nrow * planes, dtype=wp.uint16, device=device)
        self.block = wp.empty(nrow * mk.BLOCK, dtype=wp.uint16, device=device)
        self.S = wp.zeros(nrow * planes, dtype=wp.uint16, device=device)
        K = max(height, width)
        self.L = [wp.zeros((K + 2) * planes, dtype=t, device=device) for t in mk.L_TYPES]  # virtual slots 0
        self.m = [wp.zeros(K + 2, dtype=wp.int64, device=device) for _ in range(2)]
        self.jumps = wp.zeros(K, dtype=wp.float64, device=device)
        self.scratch = None  # scanline aggregation: L of each scanline, allocated on first use

    @staticmethod
    def memory_bytes(height: int, width: int, planes: int, radius: int) -> int:
        npad = (width + 2 * radius) * (height + 2 * radius)
        nrow = (width + 2 * radius) * height
        return 4 * nrow * planes + 2 * mk.BLOCK * nrow + 4 * (11 * npad + 6 * nrow + 4 * width * height)

    def run(self, grey_a, grey_b, size_b, A, e, prior, delta_mu: float, params: SweepParameters, timer) -> None:
        """Fill ``mu`` and ``conf`` (before the LR check) for view a against view b.

        grey_a : (H*W,) device grey; grey_b : (Hb*Wb,); size_b : (Wb, Hb); prior : (H*W,) μ₀."""
        dev, R, Wp = self.device, self.radius, self.wp_
        A64, e64 = wp.mat33d(*np.asarray(A, np.float64).ravel()), wp.vec3d(*np.asarray(e, np.float64))
        npad, nrow = Wp * self.hp, Wp * self.h
        wp.launch(pk.pad_replicate, dim=npad, inputs=[grey_a, self.w, self.h, R], outputs=[self.grey], device=dev)
        wp.launch(mk.sweep_origin, dim=npad, inputs=[prior, self.w, self.h, R, A64, e64], outputs=self.y, device=dev)
        box, zncc = mk.box_rows(R), mk.zncc_cost(R, Wp)
        wp.launch(pk.to_float64, dim=npad, inputs=[self.grey], outputs=[self.grey64], device=dev)
        wp.launch(box, dim=npad - 2 * R, inputs=[self.grey64, self.grey], outputs=self.sums, device=dev)
        wp.launch(mk.window_stats(R, Wp), dim=nrow, inputs=self.sums[:2], outputs=[self.mean, self.var], device=dev)
        eps2 = float(params.noise**2)
        e32 = wp.vec3(*np.asarray(e, np.float64))
        sample = wp.launch(mk.sweep_sample, dim=npad, inputs=[*self.y, e32, 0.0, grey_b, *size_b, float(R)],
                           outputs=[self.warped], device=dev, record_cmd=True)  # fmt: skip
        rows = wp.launch(box, dim=npad - 2 * R, inputs=[self.warped, self.grey], outputs=self.sums, device=dev,
                         record_cmd=True)  # fmt: skip
        cost = wp.launch(zncc, dim=nrow, inputs=[*self.sums, self.mean, self.var, 0, eps2],
                         outputs=[self.block], device=dev, record_cmd=True)  # fmt: skip
        pack = wp.launch(mk.pack_block, dim=nrow, inputs=[self.block, nrow, 0, self.planes], outputs=[self.cost],
                         device=dev, record_cmd=True)  # fmt: skip
        timer.lap("prepare")
        for k in range(self.planes):
            sample.set_param_at_index(4, k * delta_mu)
            sample.launch()
            rows.launch()
            cost.set_param_at_index(6, (k % mk.BLOCK) * nrow)
            cost.launch()
            if k % mk.BLOCK == mk.BLOCK - 1:
                pack.set_param_at_index(2, k + 1 - mk.BLOCK)
                pack.launch()
        timer.lap("cost")
        self._aggregate(params)
        timer.lap("aggregate")
        wp.launch(mk.select_winner(self.planes), dim=nrow, inputs=[self.S, self.cost], outputs=self.winner, device=dev)
        inputs = [*self.winner[:3], self.var, prior, self.w, R, float(delta_mu), self.planes,
                  float(params.texture**2), float(params.distinct_full)]  # fmt: skip
        wp.launch(mk.winner_structure, dim=self.w * self.h, inputs=inputs, outputs=[self.mu, self.conf], device=dev)
        timer.lap("winner")

    def _aggregate(self, params: SweepParameters) -> None:
        """S = Σ over paths of L (the recursion in kernels/matching.py), front by front: front t
        reads L[t % 2] and m[t % 2], writes L[1 − t % 2]; its closing launch writes m[1 − t % 2].
        Or, ``aggregation="scanlines"``, one launch per path."""
        dev, R, Wp, D = self.device, self.radius, self.wp_, self.planes
        self.S.zero_()
        if params.aggregation == "scanlines":
            lines = self.h + self.w - 1
            if getattr(self, "scratch", None) is None:
                self.scratch = wp.zeros(lines * D, dtype=wp.int32, device=dev)
            for dr, dc in DIRECTIONS[: params.directions]:
                count = self.h if dr == 0 else self.w if dc == 0 else lines
                inputs = [self.cost, self.grey, self.w, self.h, R, dr, dc, int(params.p1), int(params.p2),
                          float(params.tau), self.scratch]  # fmt: skip
                wp.launch(mk.sgm_scanline(D), dim=count, inputs=inputs, outputs=[self.S], device=dev)
            return
        for dr, dc in DIRECTIONS[: params.directions]:
            for buffer in (*self.L, *self.m, self.jumps):
                buffer.zero_()
            if dr == 0:  # column fronts
                K, fronts = self.h, [c if dc > 0 else self.w - 1 - c for c in range(self.w)]
                bases, stride, shift = [R + c for c in fronts], Wp, 0
            else:
                K, fronts = self.w, [r if dr > 0 else self.h - 1 - r for r in range(self.h)]
                bases, stride, shift = [r * Wp + R for r in fronts], 1, -dc
            step, close = [], []
            for s in (0, 1):
                kernel = mk.sgm_step(D, dr != 0, s)
                inputs = [self.cost, 0, stride, shift, int(params.p1), self.L[s], self.m[s], self.jumps]
                step.append(wp.launch(kernel, dim=K * D, inputs=inputs, outputs=[self.L[1 - s]], device=dev,
                                      record_cmd=True))  # fmt: skip
                inputs = [self.L[1 - s], 0, stride, 0, -(dr * Wp + dc), R * Wp, self.grey, int(params.p1),
                          int(params.p2), float(params.tau), self.S]  # fmt: skip
                close.append(wp.launch(mk.sgm_front_min(D, s), dim=K, inputs=inputs, outputs=[self.m[1 - s], self.jumps],
                                       device=dev, record_cmd=True))  # fmt: skip
            for t, base in enumerate(bases):
                s = t % 2
                step[s].set_param_at_index(1, base)
                step[s].launch()
                close[s].set_param_at_index(1, base)
                close[s].set_param_at_index(3, bases[min(t + 1, len(bases) - 1)])
                close[s].launch()


def load_kernels(radius: int, device, sizes=()) -> None:
    """Compile and load every kernel the sweep launches for these (H, W, Dp) (before any
    thread launches them: two threads loading one module at once race in Warp)."""
    for module in (mk, pk):
        wp.load_module(module, device=device)
    kernels = [mk.box_rows(radius)]
    for _, w, planes in sizes:
        wpad = w + 2 * radius
        kernels += [mk.window_stats(radius, wpad), mk.zncc_cost(radius, wpad), mk.select_winner(planes)]
        kernels += [mk.sgm_step(planes, rows, s) for rows in (True, False) for s in (0, 1)]
        kernels += [mk.sgm_front_min(planes, s) for s in (0, 1)] + [mk.sgm_scanline(planes)]
    for kernel in kernels:
        wp.load_module(kernel.module, device=device)


def round_planes(count: int) -> int:
    """Candidates per pixel rounded up to a few sizes (each size compiles its own kernels):
    multiples of 16 to 64, of 32 to 256, then of 64."""
    for quantum, limit in ((mk.BLOCK, 64), (32, 256), (64, 1 << 30)):
        if count <= limit:
            return -(-count // quantum) * quantum
    raise InvalidInput(f"planes: {count} candidates per pixel is beyond any sweep")


class _Timer:
    def __init__(self, enabled: bool, device):
        self.enabled, self.device = enabled, device
        self.times: dict[str, float] = {}
        self._t = time.perf_counter()

    def lap(self, stage: str) -> None:
        if not self.enabled:
            return
        wp.synchronize_device(self.device)
        now = time.perf_counter()
        self.times[stage] = self.times.get(stage, 0.0) + now - self._t
        self._t = now


class SweepMatcher:
    """The sweep matcher of one fitted model and one pair of image sizes.

    Parameters
    ----------
    model : a fitted :class:`~vsynth.pipeline.ViewSynthesis` (A_inf, epipole, x_i, x_j, mu,
        inliers, pixels).
    shape_i, shape_j : (H, W) of the two images.
    params : :class:`SweepParameters`.
    device : Warp device.
    """

    def __init__(self, model, shape_i, shape_j, params: SweepParameters | None = None, device=None):
        self.device = wp.get_device(device)
        params = (params or SweepParameters()).checked()
        if params.directions is None:
            params = replace(params, directions=4 if self.device.is_cpu else 8)
        if params.aggregation is None:
            params = replace(params, aggregation="fronts" if self.device.is_cpu else "scanlines")
        self.params = params
        self.shape_i, self.shape_j = tuple(int(s) for s in shape_i), tuple(int(s) for s in shape_j)
        A = np.asarray(model.A_inf, np.float64)
        e = np.asarray(model.epipole, np.float64)
        A_inv = np.linalg.inv(A)
        p = self.params
        lo_i, hi_i = p.mu_range_i or sweep_range(model.mu[model.inliers], p)
        lo_j, hi_j = p.mu_range_j or sweep_range(sparse_structure_j(model), p)
        (h_i, w_i), (h_j, w_j) = self.shape_i, self.shape_j
        self.geometry = (
            _Geometry(A, e, lo_i, hi_i, candidate_step(A, e, lo_i, hi_i, w_i, h_i, p.max_step)),
            _Geometry(
                A_inv, -A_inv @ e, lo_j, hi_j, candidate_step(A_inv, -A_inv @ e, lo_j, hi_j, w_j, h_j, p.max_step)
            ),
        )
        full = max(int(np.ceil((g.hi - g.lo) / g.step)) + 1 for g in self.geometry)
        levels = 0
        pixels = max(h_i * w_i, h_j * w_j)
        while (int(np.ceil(full / 2**levels)) > p.max_planes or pixels >> (2 * levels) > p.max_pixels) and min(
            *self.shape_i, *self.shape_j
        ) >> (levels + 1) >= 32:
            levels += 1
        if p.levels is not None:
            levels = int(p.levels)
            if levels < 0 or min(*self.shape_i, *self.shape_j) >> levels < 8:
                raise InvalidInput(f"levels: {levels} pyramid levels leave fewer than 8 pixels of {shape_i}, {shape_j}")
        self.levels = levels
        self.plan = []  # per level, coarsest first: (level, ((H, W, planes) of view i, of view j))
        for level in range(levels, -1, -1):
            sizes = []
            for g, (h, w) in zip(self.geometry, (self.shape_i, self.shape_j)):
                if level == levels:
                    planes = round_planes(int(np.ceil((g.hi - g.lo) / (g.step * 2**level))) + 1)
                else:
                    planes = p.band
                sizes.append((h >> level, w >> level, planes))
            self.plan.append((level, tuple(sizes)))
        self._sweeps = {}

    def memory_bytes(self) -> int:
        """Device bytes of the largest level's buffers (both views)."""
        return max(sum(_ViewSweep.memory_bytes(h, w, d, self.params.radius) for h, w, d in sizes)
                   for _, sizes in self.plan)  # fmt: skip

    def _sweep(self, view: int, level: int, size) -> _ViewSweep:
        key = (view, level)
        if key not in self._sweeps:
            self._sweeps[key] = _ViewSweep(*size, self.params.radius, self.device)
        return self._sweeps[key]

    def match(self, image_i, image_j, *, threads: int | None = None, profile: bool = False) -> SweepResult:
        """μ and confidence of both views.

        image_i, image_j : (H, W) grey or (H, W, C) colour, uint8 or float in [0, 1], of the
            shapes given at construction.
        threads : on the CPU, 2 (the default there) matches the two views concurrently.
        profile : synchronise after each stage and report its time in ``info["times"]``.
        """
        check_image_pair(image_i, image_j, self.shape_i, self.shape_j)
        dev, p = self.device, self.params
        load_kernels(p.radius, dev, [size for _, sizes in self.plan for size in sizes])
        timer = _Timer(profile, dev)
        grey = [grey_on_device(image_i, dev), grey_on_device(image_j, dev)]
        pyramids = [[g] for g in grey]
        for level in range(1, self.levels + 1):
            for view, pyr in enumerate(pyramids):
                h, w = (s >> (level - 1) for s in (self.shape_i, self.shape_j)[view])
                coarse = wp.empty((h // 2) * (w // 2), dtype=wp.float32, device=dev)
                wp.launch(
                    pk.downsample2, dim=coarse.shape[0], inputs=[pyr[-1], w, w // 2], outputs=[coarse], device=dev
                )
                pyr.append(coarse)
        timer.lap("prepare")
        threads = (2 if dev.is_cpu else 1) if threads is None else int(threads)
        timers = [timer, _Timer(profile, dev) if threads > 1 else timer]
        coarse_mu = [None, None]

        def one_view(view: int, level: int, sizes) -> None:
            h, w, planes = sizes[view]
            g = self.geometry[view]
            S = _level_similarity(level)
            A = S @ g.A @ np.linalg.inv(S)
            e = S @ g.e
            step = g.step * 2**level
            sw = self._sweep(view, level, sizes[view])
            if coarse_mu[view] is None:
                sw.prior.fill_(g.lo)
            else:
                src = coarse_mu[view]
                wp.launch(pk.upsample_prior, dim=h * w, inputs=[src.mu, src.w, src.h, w, -(planes // 2) * step],
                          outputs=[sw.prior], device=dev)  # fmt: skip
            other = 1 - view
            hb, wb = (s >> level for s in (self.shape_i, self.shape_j)[other])
            sw.run(pyramids[view][level], pyramids[other][level], (wb, hb), A, e, sw.prior, step, p, timers[view])

        for level, sizes in self.plan:
            if threads > 1:
                pool = ThreadPoolExecutor(2)
                futures = [pool.submit(one_view, v, level, sizes) for v in (0, 1)]
                for f in futures:
                    f.result()
                pool.shutdown()
            else:
                for v in (0, 1):
                    one_view(v, level, sizes)
            coarse_mu = [self._sweeps[(0, level)], self._sweeps[(1, level)]]
        a, b = coarse_mu
        errors = [wp.empty(a.w * a.h, dtype=wp.float32, device=dev), wp.empty(b.w * b.h, dtype=wp.float32, device=dev)]
        for view, (s, o) in enumerate(((a, b), (b, a))):
            g, back = self.geometry[view], self.geometry[1 - view]
            inputs = [s.mu, s.w, wp.mat33d(*g.A.ravel()), wp.vec3d(*g.e), o.mu, o.w, o.h, wp.mat33d(*back.A.ravel()),
                      wp.vec3d(*back.e), float(p.lr_tolerance), s.conf]  # fmt: skip
            wp.launch(mk.lr_check, dim=s.w * s.h, inputs=inputs, outputs=[errors[view]], device=dev)
        consistent = [a.conf, b.conf]
        timer.lap("lr")
        out = [x.numpy().reshape(s.h, s.w) for s, c in zip((a, b), consistent) for x in (s.mu, c)]
        err = [x.numpy().reshape(s.h, s.w) for s, x in zip((a, b), errors)]
        times = {k: timers[0].times.get(k, 0.0) for k in timers[0].times}
        if threads > 1 and profile:
            times = {k: max(timers[0].times.get(k, 0.0), timers[1].times.get(k, 0.0)) for k in
                     set(timers[0].times) | set(timers[1].times)}  # fmt: skip
        info = dict(
            levels=self.levels,
            planes=[sizes for _, sizes in self.plan],
            mu_range_i=(self.geometry[0].lo, self.geometry[0].hi),
            mu_range_j=(self.geometry[1].lo, self.geometry[1].hi),
            step_i=self.geometry[0].step,
            step_j=self.geometry[1].step,
            memory_bytes=self.memory_bytes(),
            times=times,
        )
        return SweepResult(out[0], out[1], out[2], out[3], err[0], err[1], info)


__all__ = ["DIRECTIONS", "SweepMatcher", "SweepParameters", "SweepResult", "candidate_step", "load_kernels",
           "round_planes", "sweep_range"]  # fmt: skip
