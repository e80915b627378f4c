"""Semi-global aggregation of the sweep's cost volume along 4 or 8 paths.

A path visits the pixels front by front (a row, or a column for horizontal paths); each
front is one launch of :func:`sgm_step` over (front pixel, d) and one of
:func:`sgm_front_min` over the front pixels (it adds the front into S, takes its minima and
the next front's P2) — the CPU form; :func:`sgm_paths` runs every path at once, a thread per
scanline, L in registers, the sum by int32 atomics (Dp ≤ 64; beyond, :func:`sgm_scanline`, a
launch per path); the GPU's form is its packed-word version, :mod:`kernels.packedpaths`
(``vsynth.sweepview.SUMS``; both timed by ``python -m bench.aggregation``). L buffers hold K + 2 slots of Dp entries: slots 0 and K + 1 are
virtual pixels beyond the image (L = 0, so the path restarts with L = C).
``L(p, d) = C(p, d) + min(L(p', d), L(p', d ± 1) + P1, m(p') + P2(p)) − m(p')``,
``m(p') = min_d L(p', d)``, ``P2(p) = P1 + (P2 − P1) / (1 + |I(p) − I(p')| / τ)``.
The sum over paths S ≤ paths × (COST_SCALE + P2) must fit uint16 (the host checks). Twins:
:mod:`vsynth.matching_twins`.
"""

import warp as wp

from .completion import scan_start
from .sweepcost import BLOCK

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time

#: Guard value of the aggregation buffers (above any L, far from int32 overflow).
BIG = 1 << 24

_BLOCK = wp.constant(BLOCK)
_BIG = wp.constant(BIG)

_STEP: dict = {}
_FRONT_MIN: dict = {}
_SCANLINE: dict = {}
_PATHS: dict = {}

#: Most candidates for :func:`sgm_paths` (its L lives in registers, fully unrolled).
PATHS_MAX_PLANES = 64


#: Element types of the two L buffers of a path (ping-pong): a kernel that stores one type and
#: loads only others vectorises; loads and stores of one type may alias, and Warp's CPU code then
#: stays scalar (measured 3-4× slower).
L_TYPES = (wp.int32, wp.float32)


@wp.func
def scan_p2(image: wp.array(dtype=wp.float32), q: int, back: int, p1: int, p2: int, tau: wp.float64):
    """P2 of padded pixel q after the pixel ``back`` entries before it on its path: lowered
    across an intensity step (every aggregation kernel)."""
    g = wp.abs(wp.float64(image[q]) - wp.float64(image[q - back]))
    return p1 + wp.int32(wp.float64(p2 - p1) / (wp.float64(1.0) + g / tau))


@wp.func
def path_scanline(t: int, paths: wp.array(dtype=wp.vec3i), width: int, height: int):
    """dr, dc, r, c: the step of the path of scanline t of the one-launch aggregation
    (``paths[k] = (dr, dc, first scanline)``, in order) and the scanline's first pixel (r, c)."""
    k = wp.int32(0)
    for j in range(1, paths.shape[0]):
        if t >= paths[j][2]:
            k = j
    start = scan_start(t - paths[k][2], paths[k][0], paths[k][1], width, height)
    return paths[k][0], paths[k][1], start[0], start[1]


@wp.func
def sgm_value(C: wp.int32, old: wp.int32, left: wp.int32, right: wp.int32, m: wp.int32, jump: wp.int32, p1: int):
    """The recursion at one candidate: C + min(L(d), L(d ± 1) + P1, m + P2) − m."""
    return C + wp.min(wp.min(old, wp.min(left, right) + p1), m + jump) - m


def sgm_step(planes: int, rows: bool, parity: int):
    """The kernel of one front of one aggregation path, for Dp = ``planes`` candidates
    (compile-time) on a row front (``rows``: consecutive front pixels are consecutive pixels,
    so every access is affine in the thread index) or a column front, reading the L buffer of
    type ``L_TYPES[parity]`` and writing the other.

    Launched over ``K*Dp`` threads n = k·Dp + d. L buffers hold K + 2 slots of Dp entries,
    slot s at s·Dp (slots 0 and K + 1 are the virtual zero pixels); d ± 1 beyond the range
    reads as BIG. ``m_prev`` and ``jumps`` come from :func:`sgm_front_min` of the previous
    front."""
    key = (planes, bool(rows), parity)
    if key not in _STEP:
        last = planes - 1
        T_prev, T_cur = L_TYPES[parity], L_TYPES[1 - parity]

        @wp.kernel(module="unique", module_options={"enable_backward": False})
        def sgm_step_kernel(
            cost: wp.array(dtype=wp.uint16),  # (H*Wp*Dp,)
            base: int,  # row-padded pixel index of the front's first pixel
            pixel_stride: int,  # Wp on a column front (unused on a row front)
            slot_shift: int,  # slot of p' minus slot of p: −dc on a row front, 0 on a column front
            p1: int,
            L_prev: wp.array(dtype=T_prev),  # ((K+2)*Dp,) the previous front
            m_prev: wp.array(dtype=wp.int64),  # (K+2,) its minima
            jumps: wp.array(dtype=wp.float64),  # (K,) P2(p) of this front's pixels
            L_cur: wp.array(dtype=T_cur),  # out: this front
        ):
            n = wp.tid()
            k = n / planes
            d = n - k * planes
            c = (base + k * pixel_stride) * planes + d
            if rows:
                c = base * planes + n
            i = n + (1 + slot_shift) * planes
            m = wp.int32(m_prev[k + 1 + slot_shift])
            lo = wp.where(d > 0, wp.int32(L_prev[wp.max(i - 1, 0)]), _BIG)  # (clamped: no read outside)
            hi = wp.where(d < last, wp.int32(L_prev[wp.min(i + 1, L_prev.shape[0] - 1)]), _BIG)
            best = wp.min(wp.min(wp.int32(L_prev[i]), wp.min(lo, hi) + p1), m + wp.int32(jumps[k]))
            L_cur[n + planes] = T_cur(wp.int32(cost[c]) + best - m)

        _STEP[key] = sgm_step_kernel
    return _STEP[key]


def sgm_front_min(planes: int, parity: int):
    """The kernel that closes a front: adds its L (of type ``L_TYPES[1 − parity]``, the one
    :func:`sgm_step` of that parity wrote) into S, writes its minima, and the gradient-adapted
    P2 of the next front's pixels. Dp compile-time (up to 256 fully unrolled). Launched over K
    threads."""
    key = (planes, parity)
    if key not in _FRONT_MIN:
        blocks = planes // BLOCK
        T = L_TYPES[1 - parity]

        @wp.kernel(module="unique", module_options={"enable_backward": False})
        def sgm_front_min_kernel(
            L: wp.array(dtype=T),  # ((K+2)*Dp,) this front
            base: int,  # row-padded pixel index of this front's first pixel
            pixel_stride: int,  # 1 (row front) or Wp (column front)
            next_base: int,  # of the next front's first pixel
            prev_offset: int,  # pixel index of p' minus that of p, −(dr·Wp + dc)
            pad_offset: int,  # R·Wp: row-padded → padded pixel index
            image: wp.array(dtype=wp.float32),  # (Hp*Wp,) grey view a, padded
            p1: int,
            p2: int,
            tau: wp.float64,  # intensity step that halves P2 − P1
            S: wp.array(dtype=wp.uint16),  # (H*Wp*Dp,) in/out: the sum over paths
            m: wp.array(dtype=wp.int64),  # (K+2,) out: slot k + 1 ← min_d L
            jumps: wp.array(dtype=wp.float64),  # (K,) out: P2 of the next front's pixel k
        ):
            k = wp.tid()
            first = (k + 1) * planes
            c = (base + k * pixel_stride) * planes
            lowest = wp.int32(BIG)
            for b in range(blocks):
                for t in range(_BLOCK):
                    value = wp.int32(L[first + b * _BLOCK + t])
                    lowest = wp.min(lowest, value)
                    S[c + b * _BLOCK + t] = wp.uint16(wp.int32(S[c + b * _BLOCK + t]) + value)
            m[k + 1] = wp.int64(lowest)
            jumps[k] = wp.float64(scan_p2(image, next_base + k * pixel_stride + pad_offset, -prev_offset, p1, p2, tau))

        _FRONT_MIN[key] = sgm_front_min_kernel
    return _FRONT_MIN[key]


def sgm_scanline(planes: int):
    """The kernel of one whole aggregation path, one thread per scanline (the GPU form: one
    launch per path instead of one per front; on the CPU its loops stay scalar). Dp
    compile-time. Launched over the scanlines of direction (dr, dc) of the H × W image (H, W
    or H + W − 1 of them; see ``kernels/completion.py:scan_start``); thread t keeps its L in
    ``scratch[t·Dp …]`` and adds it into S pixel by pixel."""
    if planes not in _SCANLINE:

        @wp.kernel(module="unique", module_options={"enable_backward": False})
        def sgm_scanline_kernel(
            cost: wp.array(dtype=wp.uint16),  # (H*Wp*Dp,)
            image: wp.array(dtype=wp.float32),  # (Hp*Wp,) grey view a, padded
            width: int,  # W
            height: int,  # H
            pad: int,  # R
            dr: int,
            dc: int,
            p1: int,
            p2: int,
            tau: wp.float64,
            scratch: wp.array(dtype=wp.int32),  # (lines*Dp,) L of each scanline
            S: wp.array(dtype=wp.uint16),  # (H*Wp*Dp,) in/out
        ):
            t = wp.tid()
            start = scan_start(t, dr, dc, width, height)
            r = start[0]
            c = start[1]
            wpad = width + 2 * pad
            o = t * planes
            m = wp.int32(0)
            first = wp.int32(1)  # (wp.int32: a dynamic variable; ruff rewrites int(1) as the constant 1)
            while r >= 0 and r < height and c >= 0 and c < width:
                p = r * wpad + c + pad
                jump = int(p1)
                if first == 0:
                    jump = scan_p2(image, p + pad * wpad, dr * wpad + dc, p1, p2, tau)
                lowest = wp.int32(BIG)
                left = wp.int32(BIG)  # the previous pixel's L at d − 1
                for d in range(planes):
                    C = wp.int32(cost[p * planes + d])
                    L = int(C)
                    old = scratch[o + d]
                    if first == 0:
                        right = wp.int32(BIG)
                        if d < planes - 1:
                            right = scratch[o + d + 1]
                        L = sgm_value(C, old, left, right, m, jump, p1)
                    left = old
                    scratch[o + d] = L
                    lowest = wp.min(lowest, L)
                    S[p * planes + d] = wp.uint16(wp.int32(S[p * planes + d]) + L)
                m = lowest
                first = wp.int32(0)
                r = r + dr
                c = c + dc

        _SCANLINE[planes] = sgm_scanline_kernel
    return _SCANLINE[planes]


def sgm_paths(planes: int):
    """The kernel of every aggregation path at once, a thread per scanline of each path (the
    GPU form for Dp ≤ :data:`PATHS_MAX_PLANES`): the L of a scanline lives in registers (a
    vector of Dp, the candidate loop unrolled), and the paths, run concurrently, add into S by
    atomics on int32 (exact: integer sums do not depend on their order). The same recursion
    as :func:`sgm_scanline`, which launches one path at a time and keeps L in memory: on an
    H100 at 4K, 8 such launches of 2160-3840 threads each took 1.1 s (bench/RESULTS.md, GPU).
    Bytes per pixel and path: 2·Dp of cost and 8 of image read, Dp int32 atomic adds (4·Dp B
    read and written where the sum lives; the host zeroes it before and narrows it after).

    Launched over the scanlines of all paths; ``paths[k] = (dr, dc, first thread)``, in order."""
    if planes not in _PATHS:
        vec = wp.types.vector(length=planes, dtype=wp.int32)
        last = planes - 1

        @wp.kernel(module="unique", module_options={"enable_backward": False, "max_unroll": planes})
        def sgm_paths_kernel(
            cost: wp.array(dtype=wp.uint16),  # (H*Wp*Dp,)
            image: wp.array(dtype=wp.float32),  # (Hp*Wp,) grey view a, padded
            width: int,  # W
            height: int,  # H
            pad: int,  # R
            paths: wp.array(dtype=wp.vec3i),  # (P,) (dr, dc, first thread) of each path
            p1: int,
            p2: int,
            tau: wp.float64,
            S: wp.array(dtype=wp.int32),  # (H*Wp*Dp,) in/out: the sum over paths
        ):
            t = wp.tid()
            dr, dc, r, c = path_scanline(t, paths, width, height)
            wpad = width + 2 * pad
            L = vec()
            m = wp.int32(0)
            first = wp.int32(1)
            while r >= 0 and r < height and c >= 0 and c < width:
                p = r * wpad + c + pad
                jump = int(p1)
                if first == 0:
                    jump = scan_p2(image, p + pad * wpad, dr * wpad + dc, p1, p2, tau)
                lowest = wp.int32(BIG)
                left = wp.int32(BIG)  # the previous pixel's L at d − 1
                for d in range(planes):
                    C = wp.int32(cost[p * planes + d])
                    value = int(C)
                    old = L[d]
                    if first == 0:
                        right = wp.where(d < last, L[wp.min(d + 1, last)], _BIG)
                        value = sgm_value(C, old, left, right, m, jump, p1)
                    left = old
                    L[d] = value
                    lowest = wp.min(lowest, value)
                    wp.atomic_add(S, p * planes + d, value)
                m = lowest
                first = wp.int32(0)
                r = r + dr
                c = c + dc

        _PATHS[planes] = sgm_paths_kernel
    return _PATHS[planes]


@wp.kernel
def narrow_sum(S: wp.array(dtype=wp.int32), out: wp.array(dtype=wp.uint16)):
    """out ← S (the host checks that the sum over paths fits uint16)."""
    n = wp.tid()
    out[n] = wp.uint16(S[n])


__all__ = ["BIG", "L_TYPES", "PATHS_MAX_PLANES", "narrow_sum", "path_scanline", "scan_p2", "sgm_front_min",
           "sgm_paths", "sgm_scanline", "sgm_step", "sgm_value"]  # fmt: skip
