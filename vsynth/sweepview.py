"""One view of the μ sweep at one pyramid level: its device buffers and the launches that
fill them — the cost volume (:mod:`vsynth.kernels.sweepcost`), the semi-global aggregation
(:mod:`vsynth.kernels.aggregation`) and the winner (:mod:`vsynth.kernels.matching`).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from vsynth.kernels import aggregation as ak
from vsynth.kernels import matching as mk
from vsynth.kernels import packedpaths as kp
from vsynth.kernels import pyramid as pk
from vsynth.kernels import sweepcost as ck

from .sweepplan import DIRECTIONS, SweepParameters

#: How the one-launch scanline aggregation (Dp ≤ 64, the GPU's) sums its paths: ``"packed"``
#: (:func:`~vsynth.kernels.packedpaths.sgm_paths_packed`: int64 atomics on words of four uint16
#: candidates straight into S, no scratch; the default since 2026-12-24) or ``"int32"``
#: (:func:`~vsynth.kernels.aggregation.sgm_paths`: int32 atomics into a scratch volume, 4·Dp B
#: per pixel, narrowed into S). Both exact (tested against the twin). The 4K match, 8 paths, on
#: one NVIDIA H200 (``python -m bench.matching``, bench/RESULTS.md): aggregation 111 ms int32,
#: 25 ms packed, 11-12 ms packed with 4 threads per scanline.
SUMS = "packed"
#: On CUDA, threads of a warp on each scanline of the ``"packed"`` form (1: one thread; a
#: power of two up to 16; see :func:`vsynth.kernels.packedpaths.sgm_paths_packed`).
GROUP = 4
#: The forms of :data:`SUMS`.
SUM_FORMS = ("int32", "packed")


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
        self.scratch = None  # scanline aggregation: L of each scanline beyond 64 candidates, else by SUMS
        self.paths = None  # scanline aggregation up to 64: (dr, dc, first thread) of each path
        self.words = None  # and the cost and sum volumes read as int64 words

    @staticmethod
    def memory_bytes(height: int, width: int, planes: int, radius: int, scanlines: bool = False, paths: int = 8) -> int:
        """Device bytes of the buffers of ``__init__`` (and, ``scanlines``, of the scanline
        aggregation's scratch: beyond 64 candidates L per line, else by :data:`SUMS` the int32
        sum (4·Dp B per pixel of the row-padded grid) or nothing): per pixel of the padded grid 8 float32 + 2 float64 (48 B),
        of the row-padded grid 6 float32 (24 B) and the cost, aggregated and block volumes
        (uint16: 4·Dp + 32 B), per pixel 3 float32 (12 B); per line the fronts' L, m and jumps."""
        npad = (width + 2 * radius) * (height + 2 * radius)
        nrow = (width + 2 * radius) * height
        lines = max(height, width)
        per_pixel = 4 * nrow * planes + 2 * mk.BLOCK * nrow + 48 * npad + 24 * nrow + 12 * width * height
        per_line = (lines + 2) * planes * sum(wp.types.type_size_in_bytes(t) for t in mk.L_TYPES)
        per_line += 2 * 8 * (lines + 2) + 8 * lines
        scratch = 0
        if scanlines:
            if planes > mk.PATHS_MAX_PLANES:
                scratch = 4 * (height + width - 1) * planes
            else:  # the (dr, dc, first) table, and the sum's scratch by SUMS
                scratch = 12 * paths + (4 * nrow * planes if SUMS == "int32" else 0)
        return per_pixel + per_line + scratch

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
        Or, ``aggregation="scanlines"``, a thread per scanline: for Dp ≤ 64 every path in one
        launch (L in registers; the paths summed as :data:`SUMS` says), else one launch per path."""
        dev, R, Wp, D = self.device, self.radius, self.wp_, self.planes
        if params.aggregation == "scanlines":
            directions = DIRECTIONS[: params.directions]
            lines = [self.h if dr == 0 else self.w if dc == 0 else self.h + self.w - 1 for dr, dc in directions]
            common = [self.w, self.h, R]
            rest = [int(params.p1), int(params.p2), float(params.tau)]
            if D <= mk.PATHS_MAX_PLANES:  # every path in one launch, L in registers
                if self.paths is None or self.paths.shape[0] != len(directions):
                    firsts = np.concatenate([[0], np.cumsum(lines)[:-1]])
                    table = np.array([(dr, dc, f) for (dr, dc), f in zip(directions, firsts)], np.int32)
                    self.paths = wp.array(table, dtype=wp.vec3i, device=dev)
                    self.words = (mk.as_words(self.cost), mk.as_words(self.S))  # views: 4 uint16 lanes a word
                kernel, group = _paths_kernel(D, dev)
                if SUMS == "int32":  # int32 atomics into the scratch, then narrowed into S
                    if self.scratch is None or self.scratch.size != self.S.size:
                        self.scratch = wp.zeros(self.S.size, dtype=wp.int32, device=dev)
                    self.scratch.zero_()
                    inputs = [self.cost, self.grey, *common, self.paths, *rest]
                    wp.launch(kernel, dim=sum(lines), inputs=inputs, outputs=[self.scratch], device=dev)
                    wp.launch(mk.narrow_sum, dim=self.S.size, inputs=[self.scratch], outputs=[self.S], device=dev)
                    return
                inputs = [self.words[0], self.grey, *common, self.paths, *rest]
                self.S.zero_()  # packed: int64 atomics straight into S
                wp.launch(kernel, dim=group * sum(lines), inputs=inputs, outputs=[self.words[1]], device=dev)
                return
            if self.scratch is None:
                self.scratch = wp.zeros((self.h + self.w - 1) * D, dtype=wp.int32, device=dev)
            self.S.zero_()
            for (dr, dc), count in zip(directions, lines):  # one launch per path, L in memory
                inputs = [self.cost, self.grey, *common, dr, dc, *rest, self.scratch]
                wp.launch(mk.sgm_scanline(D), dim=count, inputs=inputs, outputs=[self.S], device=dev)
            return
        self.S.zero_()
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


def _paths_kernel(planes: int, device):
    """The one-launch aggregation kernel of :data:`SUMS` for Dp ≤ 64, and its threads per scanline."""
    if SUMS not in SUM_FORMS:
        raise ValueError(f"sweepview.SUMS: expected one of {SUM_FORMS}, got {SUMS!r}")
    if SUMS == "int32":
        return mk.sgm_paths(planes), 1
    group = _group(planes, device)
    return mk.sgm_paths_packed(planes, group), group


def _group(planes: int, device) -> int:
    """Threads per scanline of the packed aggregation: on CUDA the largest power of two up to
    :data:`GROUP` that divides the Dp/4 words, else 1."""
    group = GROUP if wp.get_device(device).is_cuda else 1
    while group > 1 and (planes // mk.LANES) % group:
        group //= 2
    return group


def load_kernels(radius: int, device, sizes=(), aggregation: str | None = None) -> None:
    """Compile and load every kernel the sweep launches for these (H, W, Dp) (before any
    thread launches them: two threads loading one module at once race in Warp), with the
    aggregation's of ``aggregation`` ("fronts" or "scanlines"; None: both)."""
    for module in (ck, ak, kp, mk, pk):
        wp.load_module(module, device=device)
    kernels = [mk.box_rows(radius)]
    for _, w, planes in sizes:
        wpad = w + 2 * radius
        kernels += [mk.window_stats(radius, wpad), mk.zncc_cost(radius, wpad), mk.select_winner(planes)]
        if aggregation != "scanlines":
            kernels += [mk.sgm_step(planes, rows, s) for rows in (True, False) for s in (0, 1)]
            kernels += [mk.sgm_front_min(planes, s) for s in (0, 1)]
        if aggregation != "fronts":
            kernels.append(
                mk.sgm_scanline(planes) if planes > mk.PATHS_MAX_PLANES else _paths_kernel(planes, device)[0]
            )
    for kernel in kernels:
        wp.load_module(kernel.module, device=device)


__all__ = ["load_kernels"]
