"""Dense relative affine structure by a sweep along the epipolar lines (issue 10, item 1).

For each pixel x of view i the candidates in view j are ``x_j(μ) = dehom(A∞ x + μ e)`` for
μ on a uniform grid ``μ₀(x) + k Δμ`` (a plane sweep in the projective frame; Eq. 11). Δμ is
chosen so that consecutive candidates move at most ``max_step`` px anywhere in the image; the
range comes from the fitted model's sparse μ (percentiles, widened by a margin), and μ₀ is
constant or, where that at least halves the candidates, a plane of the pixel (the tilt of
:func:`vsynth.sweepplan.sweep_plan`: an A∞ off the true one adds a plane to every μ). Each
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

Memory per pixel of a level and view (float32 unless said): cost volume and aggregated
volume 2 × 2 B × Dp (uint16), a block of 16 planes (2 B × 16), 10 padded-grid buffers (two of
them float64: 48 B), 6 row-padded ones (24 B), 3 per-pixel ones (12 B) ≈ 4·Dp + 116 B, every
level kept allocated; see :meth:`SweepMatcher.memory_bytes`.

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

from .errors import InvalidInput
from .images import check_matcher_image, grey_on_device
from .render import check_threads
from .staging import download, to_numpy
from .sweepplan import DIRECTIONS as DIRECTIONS
from .sweepplan import SweepParameters as SweepParameters
from .sweepplan import _level_similarity, candidate_step, sparse_structure_j, sweep_plan, sweep_range
from .sweepplan import round_planes as round_planes
from .sweepview import _ViewSweep as _ViewSweep
from .sweepview import load_kernels as load_kernels

#: Where :meth:`SweepMatcher.match` leaves its fields.
OUTPUTS = ("numpy", "device")
#: The fields of a :class:`SweepResult`, in order.
FIELDS = ("mu_i", "conf_i", "mu_j", "conf_j", "lr_error_i", "lr_error_j")


@dataclass
class SweepResult:
    """μ and confidence of both views, (H, W) float32 each (NumPy, or ``wp.array`` on the
    matcher's device with ``output="device"``), and what the sweep did."""

    mu_i: np.ndarray
    conf_i: np.ndarray
    mu_j: np.ndarray
    conf_j: np.ndarray
    lr_error_i: np.ndarray  # px, −1 where the match leaves the other view
    lr_error_j: np.ndarray
    info: dict = field(default_factory=dict)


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


def _download_into(result: SweepResult, sources) -> list:
    """The device fields (``sources``: (sweep, flat array), in :data:`FIELDS` order) copied
    into ``result``'s host arrays → those arrays."""
    return [download(getattr(result, name), x.reshape((s.h, s.w))) for name, (s, x) in zip(FIELDS, sources)]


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
        (h_i, w_i), (h_j, w_j) = self.shape_i, self.shape_j
        use = model.inliers
        self.geometry = (
            sweep_plan(A, e, model.x_i[use], model.mu[use], (w_i, h_i), (w_j, h_j), p, p.mu_range_i),
            sweep_plan(A_inv, -A_inv @ e, model.x_j[use], sparse_structure_j(model), (w_j, h_j), (w_i, h_i), p,
                       p.mu_range_j),
        )  # fmt: skip
        full = max(int(np.ceil(g.candidates)) + 1 for g in self.geometry)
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
                    planes = round_planes(int(np.ceil(g.candidates / 2**level)) + 1)
                else:
                    planes = p.band
                sizes.append((h >> level, w >> level, planes))
            self.plan.append((level, tuple(sizes)))
        self._sweeps = {}
        self._pinned = None  # the page-locked result new NumPy fields are downloaded through (CUDA)

    def memory_bytes(self) -> int:
        """Device bytes of the matcher's buffers: both views, every level (each level's stay
        allocated from the first match on, for the next); the images' grey copies and
        pyramids, made per match, not counted."""
        scanlines = self.params.aggregation == "scanlines"
        return sum(_ViewSweep.memory_bytes(h, w, d, self.params.radius, scanlines, self.params.directions)
                   for _, sizes in self.plan for h, w, d in sizes)  # fmt: skip

    def _sweep(self, view: int, level: int, size) -> _ViewSweep:
        key = (view, level)
        if key not in self._sweeps:
            self._sweeps[key] = _ViewSweep(*size, self.params.radius, self.device)
        return self._sweeps[key]

    def empty_result(self) -> SweepResult:
        """A result to pass as ``out`` to :meth:`match`: six (H, W) float32 NumPy arrays, in
        page-locked host memory where the matcher runs on CUDA (a download into them is a
        DMA, not a copy through the driver's staging into fresh pages), plain ones on the CPU."""
        pinned = self.device.is_cuda

        def field(shape):
            return wp.empty(shape, dtype=wp.float32, device="cpu", pinned=pinned).numpy()

        return SweepResult(*(field(shape) for shape in self._field_shapes()))

    def _download_new(self, sources) -> list:
        """The six device fields (``sources``: (sweep, array)) as new NumPy arrays: a DMA into
        the matcher's own page-locked result (made on first use), then one host copy per field,
        the six on six threads. Into new pageable arrays directly, the driver copies through its
        bounce buffer while the fresh pages fault in: 54-122 ms for the six 4K fields on H200s
        against 4 ms into page-locked ones, and 18-22 ms this way (bench/RESULTS.md, requests
        162-164)."""
        if self._pinned is None:
            self._pinned = self.empty_result()
        staged = _download_into(self._pinned, sources)
        with ThreadPoolExecutor(len(staged)) as pool:  # NumPy's copy releases the GIL
            return list(pool.map(np.copy, staged))

    def _field_shapes(self) -> tuple:
        """(H, W) of each of :data:`FIELDS`."""
        i, j = self.shape_i, self.shape_j
        return i, i, j, j, i, j

    def _check_out(self, out, output: str) -> None:
        if output != "numpy":
            raise InvalidInput(f'out: given with output "{output}"; it receives NumPy fields (output "numpy")')
        if not isinstance(out, SweepResult):
            raise InvalidInput(f"out: expected a SweepResult (e.g. empty_result()), got {type(out).__name__}")
        for name, shape in zip(FIELDS, self._field_shapes()):
            a = getattr(out, name)
            if not (isinstance(a, np.ndarray) and a.dtype == np.float32 and a.shape == shape and a.flags.c_contiguous
                    and a.flags.writeable):  # fmt: skip
                got = f"{a.dtype} {a.shape}" if isinstance(a, np.ndarray) else type(a).__name__
                raise InvalidInput(f"out: {name} must be a writeable C-contiguous float32 array of shape {shape}, "
                                   f"got {got}")  # fmt: skip

    def match(
        self,
        image_i,
        image_j,
        *,
        threads: int | None = None,
        profile: bool = False,
        output: str = "numpy",
        out: SweepResult | None = None,
    ) -> SweepResult:
        """μ and confidence of both views.

        image_i, image_j : (H, W) grey or (H, W, C) colour (C = 1, 3, 4), uint8 or float in
            [0, 1], of the shapes given at construction: NumPy arrays (checked value by value),
            or Warp arrays, PyTorch tensors or DLPack exporters on the matcher's device, uint8
            or float32 (read in place, no upload; their values are not inspected, which would
            synchronise the host).
        threads : on the CPU, 2 (the default there) matches the two views concurrently.
        profile : synchronise after each stage and report its time in ``info["times"]``.
        output : ``"numpy"`` (new host arrays; on CUDA downloaded through a page-locked
            result the matcher keeps from its first such match, 12 B of host memory per pixel
            of each view) or ``"device"``: the six fields stay on the
            matcher's device as new (H, W) ``wp.array``s (a device copy, for a render loop or a
            GPU pipeline that would otherwise download them and upload them again).
        out : output ``"numpy"``: a result whose arrays receive the fields (e.g. one of
            :meth:`empty_result`, reused from match to match: no allocation) → ``out``.
        """
        if output not in OUTPUTS:
            raise InvalidInput(f"output: expected one of {OUTPUTS}, got {output!r}")
        if out is not None:
            self._check_out(out, output)
        dev, p = self.device, self.params
        images = [check_matcher_image(image_i, "image_i", self.shape_i, dev),
                  check_matcher_image(image_j, "image_j", self.shape_j, dev)]  # fmt: skip
        check_threads(threads)  # (more than 2: as 2, one per view)
        load_kernels(p.radius, dev, [size for _, sizes in self.plan for size in sizes], p.aggregation)
        timer = _Timer(profile, dev)
        grey = [grey_on_device(image, dev) for image in images]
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
                wp.launch(pk.plane_prior, dim=h * w, inputs=[w, wp.vec3d(*g.origin(level))], outputs=[sw.prior],
                          device=dev)  # fmt: skip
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
        timer.lap("lr")
        # new arrays, or out's (the sweep's buffers serve the next match)
        sources = [(a, a.mu), (a, a.conf), (b, b.mu), (b, b.conf), (a, errors[0]), (b, errors[1])]
        if out is not None:
            fields = _download_into(out, sources)
        elif output == "numpy" and dev.is_cuda:
            fields = self._download_new(sources)
        else:
            fetch = to_numpy if output == "numpy" else wp.clone
            fields = [fetch(x).reshape((s.h, s.w)) for s, x in sources]
        timer.lap("download")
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
            tilt_i=self.geometry[0].tilt,
            tilt_j=self.geometry[1].tilt,
            memory_bytes=self.memory_bytes(),
            times=times,
        )
        if out is not None:
            out.info = info
            return out
        return SweepResult(*fields, info)


__all__ = ["DIRECTIONS", "OUTPUTS", "SweepMatcher", "SweepParameters", "SweepResult", "candidate_step", "load_kernels",
           "round_planes", "sweep_range"]  # fmt: skip
