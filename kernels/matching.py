"""Dense matching under the epipolar geometry: a μ sweep (a plane sweep in the projective frame).

For a pixel x of view a, the candidates in view b are ``x_b(μ) = dehom(A x + μ e)`` (Eq. 11
read backwards: A = A∞ and e the scaled epipole for view i; A∞⁻¹ and e' = −A∞⁻¹ e for view j).
Candidate k of pixel x has ``μ_k(x) = μ₀(x) + k Δμ``: μ₀ is one constant (a full sweep) or a
per-pixel prior from a coarser level (a band around it). A constant μ is one homography
``A + μ e (0, 0, 1)``: the fronto-parallel plane of that inverse depth in view a.

Grids. Images and per-pixel buffers of view a live on a *padded* grid (H + 2R) × (W + 2R),
R the window radius, borders replicated (the origins are computed at clamped pixels, so a
warped plane replicates its borders too); the cost volume and everything after it on the
*row-padded* grid H × (W + 2R) (pixel index r·Wp + c, c in padded columns; the 2R padding
columns of each row are computed and ignored). Flat 1-D arrays throughout: the form Warp's
CPU backend vectorises (see kernels/structure.py).

Cost volume (H, Wp, Dp) uint16, d fastest, Dp a multiple of BLOCK. Kernels whose accesses
depend on Dp, on the window radius R or on the padded width Wp are built per value
(closures, compiled once each and cached by Warp): with these as compile-time constants
their loops unroll and their accesses become affine in the thread index, the form the CPU
backend vectorises (measured 1.6× on the aggregation, 8× on the vertical window sums). Cost ``C = round(COST_SCALE · min(1 − ZNCC, 1))``; a candidate
outside view b (or behind its camera) costs COST_SCALE, like an uncorrelated one.

Semi-global aggregation: a path r visits the pixels front by front (a row, or a column for
horizontal paths); each front is one launch of :func:`sgm_step` over (front pixel, d) and
one of :func:`sgm_front_min` over the front pixels (it adds the front into S, takes its
minima and the next front's P2). L buffers hold K + 2 slots of Dp entries: slots 0 and K + 1
are virtual pixels beyond the image (L = 0, so the path restarts with L = C). ``L(p, d) = C(p, d) + min(L(p', d), L(p', d ± 1) + P1, m(p') + P2(p)) − m(p')``,
``m(p') = min_d L(p', d)``, ``P2(p) = P1 + (P2 − P1) / (1 + |I(p) − I(p')| / τ)``.
The sum over paths S ≤ paths × (COST_SCALE + P2) must fit uint16 (the host checks).
"""

import warp as wp

from .completion import scan_start

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time

#: Candidates are processed in unrolled blocks of this many (Dp is a multiple of it).
BLOCK = 16
#: Cost of an uncorrelated (or impossible) candidate; costs are in [0, COST_SCALE].
COST_SCALE = 1000
#: Guard value of the aggregation buffers (above any L, far from int32 overflow).
BIG = 1 << 24

_BLOCK = wp.constant(BLOCK)
_SCALE = wp.constant(float(COST_SCALE))
_BIG = wp.constant(BIG)


@wp.kernel
def sweep_origin(
    prior: wp.array(dtype=wp.float32),  # (H*W,) μ₀ per pixel of view a
    width: int,  # W
    height: int,  # H
    pad: int,  # R
    A: wp.mat33d,  # A∞ (view i) or A∞⁻¹ (view j), pixels of this level
    e: wp.vec3d,  # e or e' of this level
    y_u: wp.array(dtype=wp.float32),  # (Hp*Wp,) out: A x + μ₀ e at the clamped pixel
    y_v: wp.array(dtype=wp.float32),
    y_w: wp.array(dtype=wp.float32),
):
    n = wp.tid()
    wpad = width + 2 * pad
    r = n / wpad
    c = n - r * wpad
    u = wp.clamp(c - pad, 0, width - 1)
    v = wp.clamp(r - pad, 0, height - 1)
    y = A * wp.vec3d(wp.float64(u), wp.float64(v), wp.float64(1.0)) + wp.float64(prior[v * width + u]) * e  # Eq. 11
    y_u[n] = wp.float32(y[0])
    y_v[n] = wp.float32(y[1])
    y_w[n] = wp.float32(y[2])


@wp.func
def bilinear(image: wp.array(dtype=wp.float32), width: int, height: int, u: wp.float32, v: wp.float32):
    """Bilinear sample at (u, v) = (column, row) of pixel centres, clamped inside (float32:
    ~1e-4 px of position at 4K)."""
    uc = wp.clamp(u, 0.0, wp.float32(width - 1))
    vc = wp.clamp(v, 0.0, wp.float32(height - 1))
    c0 = wp.int32(wp.floor(uc))
    r0 = wp.int32(wp.floor(vc))
    c1 = wp.min(c0 + 1, width - 1)
    r1 = wp.min(r0 + 1, height - 1)
    fu = uc - wp.float32(c0)
    fv = vc - wp.float32(r0)
    top = image[r0 * width + c0] * (1.0 - fu) + image[r0 * width + c1] * fu
    bottom = image[r1 * width + c0] * (1.0 - fu) + image[r1 * width + c1] * fu
    return top * (1.0 - fv) + bottom * fv


@wp.kernel
def sweep_sample(
    y_u: wp.array(dtype=wp.float32),  # (Hp*Wp,) origins (sweep_origin)
    y_v: wp.array(dtype=wp.float32),
    y_w: wp.array(dtype=wp.float32),
    e: wp.vec3,  # e of this level (float32: candidate positions to ~1e-4 px)
    delta: float,  # μ − μ₀ of this candidate plane, k Δμ
    image: wp.array(dtype=wp.float32),  # (Hb*Wb,) grey view b
    width: int,  # Wb
    height: int,  # Hb
    margin: float,  # R: samples up to R px outside view b take its border (window taps)
    warped: wp.array(dtype=wp.float64),  # (Hp*Wp,) out: view b at the candidates, −1 beyond (float64: a
    # store of the type the gathers read may alias them, and the loop then stays scalar)
):
    n = wp.tid()
    qw = y_w[n] + delta * e[2]
    s = wp.where(qw > 0.0, 1.0 / qw, 0.0)
    u = (y_u[n] + delta * e[0]) * s
    v = (y_v[n] + delta * e[1]) * s
    inside = qw > 0.0 and u >= -margin and u <= wp.float32(width - 1) + margin
    inside = inside and v >= -margin and v <= wp.float32(height - 1) + margin
    warped[n] = wp.float64(wp.where(inside, bilinear(image, width, height, u, v), -1.0))


_BOX_ROWS: dict = {}
_STATS: dict = {}
_ZNCC: dict = {}
_STEP: dict = {}
_FRONT_MIN: dict = {}
_WINNER: dict = {}
_SCANLINE: dict = {}


def box_rows(radius: int):
    """The kernel of horizontal window sums for a window radius R (taps unrolled).

    Launched over ``Hp*Wp − 2R`` threads: padded index n + R. Sums of w, w², w·I and the count
    of taps outside view b (w < 0) over columns c − R … c + R."""
    if radius not in _BOX_ROWS:
        taps = 2 * radius + 1

        @wp.kernel(module="unique", module_options={"enable_backward": False})
        def box_rows_kernel(
            warped: wp.array(dtype=wp.float64),  # (Hp*Wp,)
            image: wp.array(dtype=wp.float32),  # (Hp*Wp,) grey view a, padded
            s_w: wp.array(dtype=wp.float32),  # (Hp*Wp,) out
            s_ww: wp.array(dtype=wp.float32),
            s_wi: wp.array(dtype=wp.float32),
            s_bad: wp.array(dtype=wp.float32),
        ):
            n = wp.tid() + radius
            a = wp.float32(0.0)
            b = wp.float32(0.0)
            c = wp.float32(0.0)
            bad = wp.float32(0.0)
            for t in range(taps):
                x = wp.float32(warped[n - radius + t])
                a += x
                b += x * x
                c += x * image[n - radius + t]
                bad += wp.where(x < wp.float32(0.0), wp.float32(1.0), wp.float32(0.0))
            s_w[n] = a
            s_ww[n] = b
            s_wi[n] = c
            s_bad[n] = bad

        _BOX_ROWS[radius] = box_rows_kernel
    return _BOX_ROWS[radius]


def window_stats(radius: int, wpad: int):
    """The kernel of the window mean and variance of view a from its horizontal sums, for a
    window radius R and a padded width Wp (compile-time: the vertical taps are then plain
    offsets, which Warp's CPU backend vectorises; a run-time stride made them 8× slower).

    Launched over ``H*Wp`` threads n (padded index n + R·Wp)."""
    key = (radius, wpad)
    if key not in _STATS:
        taps = 2 * radius + 1
        inv_n = 1.0 / float(taps * taps)

        @wp.kernel(module="unique", module_options={"enable_backward": False})
        def window_stats_kernel(
            s_w: wp.array(dtype=wp.float32),  # (Hp*Wp,) horizontal sums of I (box_rows)
            s_ww: wp.array(dtype=wp.float32),  # of I²
            mean: wp.array(dtype=wp.float32),  # (H*Wp,) out
            var: wp.array(dtype=wp.float32),  # (H*Wp,) out
        ):
            n = wp.tid()
            a = wp.float32(0.0)
            b = wp.float32(0.0)
            for t in range(taps):
                a += s_w[n + t * wpad]
                b += s_ww[n + t * wpad]
            mw = a * wp.float32(inv_n)
            mean[n] = mw
            var[n] = wp.max(b * wp.float32(inv_n) - mw * mw, wp.float32(0.0))

        _STATS[key] = window_stats_kernel
    return _STATS[key]


def zncc_cost(radius: int, wpad: int):
    """The kernel of vertical window sums, ZNCC and the quantised cost of one candidate plane,
    for a window radius R and a padded width Wp (compile-time, see :func:`window_stats`).

    Launched over ``H*Wp`` threads n (row-padded grid; padded index n + R·Wp). Writes plane
    t of a block of BLOCK planes, ``block[t·H·Wp + n]`` (contiguous; :func:`pack_block`
    moves the block into the d-fastest volume)."""
    key = (radius, wpad)
    if key not in _ZNCC:
        taps = 2 * radius + 1
        inv_n = 1.0 / float(taps * taps)

        @wp.kernel(module="unique", module_options={"enable_backward": False})
        def zncc_cost_kernel(
            s_w: wp.array(dtype=wp.float32),  # (Hp*Wp,) horizontal sums (box_rows)
            s_ww: wp.array(dtype=wp.float32),
            s_wi: wp.array(dtype=wp.float32),
            s_bad: wp.array(dtype=wp.float32),
            mean_a: wp.array(dtype=wp.float32),  # (H*Wp,) window mean of view a
            var_a: wp.array(dtype=wp.float32),  # (H*Wp,) window variance of view a
            offset: int,  # t·H·Wp: the plane of the block
            eps2: float,  # variance floor (noise²): flat windows correlate weakly
            block: wp.array(dtype=wp.uint16),  # (BLOCK*H*Wp,) out
        ):
            n = wp.tid()
            a = wp.float32(0.0)
            b = wp.float32(0.0)
            c = wp.float32(0.0)
            bad = wp.float32(0.0)
            for t in range(taps):
                a += s_w[n + t * wpad]
                b += s_ww[n + t * wpad]
                c += s_wi[n + t * wpad]
                bad += s_bad[n + t * wpad]
            mw = a * wp.float32(inv_n)
            vw = wp.max(b * wp.float32(inv_n) - mw * mw, wp.float32(0.0))
            cov = c * wp.float32(inv_n) - mean_a[n] * mw
            rho = cov / wp.sqrt((var_a[n] + eps2) * (vw + eps2))
            value = _SCALE * wp.min(wp.float32(1.0) - rho, wp.float32(1.0))
            value = wp.where(bad > wp.float32(0.0), _SCALE, value)
            block[offset + n] = wp.uint16(wp.int32(value + wp.float32(0.5)))

        _ZNCC[key] = zncc_cost_kernel
    return _ZNCC[key]


@wp.kernel
def pack_block(
    block: wp.array(dtype=wp.uint16),  # (BLOCK*N,) BLOCK planes of N = H*Wp costs
    count: int,  # N
    first: int,  # index of the block's first plane in the volume, b·BLOCK
    planes: int,  # Dp
    cost: wp.array(dtype=wp.uint16),  # (N*Dp,) out: cost[n·Dp + first + t] ← block[t·N + n]
):
    n = wp.tid()
    o = n * planes + first
    for t in range(_BLOCK):
        cost[o + t] = block[t * count + n]


#: Element types of the two L buffers of a path (ping-pong): a kernel that stores one type and
#: loads only others vectorises; loads and stores of one type may alias, and Warp's CPU code then
#: stays scalar (measured 3-4× slower).
L_TYPES = (wp.int32, wp.float32)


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
            q = next_base + k * pixel_stride + pad_offset
            g = wp.abs(wp.float64(image[q]) - wp.float64(image[q + prev_offset]))
            jumps[k] = wp.float64(p1 + wp.int32(wp.float64(p2 - p1) / (wp.float64(1.0) + g / tau)))  # P2 adapted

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
                    q = p + pad * wpad
                    g = wp.abs(wp.float64(image[q]) - wp.float64(image[q - dr * wpad - dc]))
                    jump = p1 + wp.int32(wp.float64(p2 - p1) / (wp.float64(1.0) + g / tau))  # P2 adapted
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
                        L = C + wp.min(wp.min(old, wp.min(left, right) + p1), m + jump) - m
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


def select_winner(planes: int):
    """The kernel of the winner of each pixel: integer argmin of S, parabola refinement, the
    least S more than 2 candidates away and the raw cost at the winner (Dp compile-time)."""
    if planes not in _WINNER:
        blocks = planes // BLOCK
        last = planes - 1

        @wp.kernel(module="unique", module_options={"enable_backward": False})
        def select_winner_kernel(
            S: wp.array(dtype=wp.uint16),  # (H*Wp*Dp,) aggregated costs
            cost: wp.array(dtype=wp.uint16),  # (H*Wp*Dp,) raw costs
            k_best: wp.array(dtype=wp.float32),  # (H*Wp,) out: sub-sample winner
            s_best: wp.array(dtype=wp.float32),  # out: S at the integer winner
            s_second: wp.array(dtype=wp.float32),  # out: least S more than 2 samples from it
            c_best: wp.array(dtype=wp.float32),  # out: raw cost at the integer winner
        ):
            n = wp.tid()
            base = n * planes
            best = wp.int32(BIG)
            kb = wp.int32(0)
            for b in range(blocks):
                for t in range(_BLOCK):
                    s = wp.int32(S[base + b * _BLOCK + t])
                    better = s < best
                    best = wp.where(better, s, best)
                    kb = wp.where(better, b * _BLOCK + t, kb)
            second = wp.int32(BIG)
            for b in range(blocks):
                for t in range(_BLOCK):
                    far = wp.abs(b * _BLOCK + t - kb) > 2
                    second = wp.where(far, wp.min(second, wp.int32(S[base + b * _BLOCK + t])), second)
            lo = wp.float64(cost[base + wp.max(kb - 1, 0)])  # the raw (windowed) cost curve is smooth near
            hi = wp.float64(cost[base + wp.min(kb + 1, last)])  # the match; the aggregated one is biased by P1
            mid = wp.float64(cost[base + kb])
            curvature = lo - wp.float64(2.0) * mid + hi
            inner = kb > 0 and kb < last and curvature > wp.float64(0.0)
            shift = wp.where(
                inner, (lo - hi) / (wp.float64(2.0) * wp.max(curvature, wp.float64(1e-30))), wp.float64(0.0)
            )
            k_best[n] = wp.float32(wp.float64(kb) + wp.clamp(shift, wp.float64(-0.5), wp.float64(0.5)))  # parabola
            s_best[n] = wp.float32(best)
            s_second[n] = wp.float32(second)
            c_best[n] = wp.float32(cost[base + kb])

        _WINNER[planes] = select_winner_kernel
    return _WINNER[planes]


@wp.kernel
def winner_structure(
    k_best: wp.array(dtype=wp.float32),  # (H*Wp,) select_winner
    s_best: wp.array(dtype=wp.float32),
    s_second: wp.array(dtype=wp.float32),
    var_a: wp.array(dtype=wp.float32),  # (H*Wp,) window variance of view a
    prior: wp.array(dtype=wp.float32),  # (H*W,) μ₀
    width: int,  # W
    pad: int,  # R
    delta_mu: wp.float64,  # Δμ
    planes: int,  # Dp
    texture2: wp.float64,  # variance at which the texture factor is 1/2
    distinct_full: wp.float64,  # distinctiveness 1 − S₁/S₂ of full confidence
    mu: wp.array(dtype=wp.float32),  # (H*W,) out
    confidence: wp.array(dtype=wp.float32),  # (H*W,) out, in [0, 1]
):
    n = wp.tid()
    r = n / width
    c = n - r * width
    q = r * (width + 2 * pad) + c + pad
    kb = wp.float64(k_best[q])
    mu[n] = wp.float32(wp.float64(prior[n]) + kb * delta_mu)
    distinct = wp.float64(1.0) - wp.float64(s_best[q]) / wp.max(wp.float64(s_second[q]), wp.float64(1.0))
    var = wp.float64(var_a[q])
    texture = var / (var + texture2)
    inside = kb > wp.float64(0.5) and kb < wp.float64(planes) - wp.float64(1.5)  # not at an end of the range
    value = wp.clamp(distinct / distinct_full, wp.float64(0.0), wp.float64(1.0)) * texture
    confidence[n] = wp.where(inside, wp.float32(value), wp.float32(0.0))


@wp.kernel
def lr_check(
    mu_a: wp.array(dtype=wp.float32),  # (Ha*Wa,) μ of view a
    width_a: int,
    A: wp.mat33d,  # view a → b: x_b ≅ A x + μ e
    e: wp.vec3d,
    mu_b: wp.array(dtype=wp.float32),  # (Hb*Wb,) μ of view b
    width_b: int,
    height_b: int,
    A_back: wp.mat33d,  # view b → a
    e_back: wp.vec3d,
    tolerance: wp.float64,  # px
    confidence: wp.array(dtype=wp.float32),  # (Ha*Wa,) in: of the match; out: 0 where inconsistent
    error: wp.array(dtype=wp.float32),  # (Ha*Wa,) out: |x_a − back(x_b)| px, −1 where x_b is outside b
):
    n = wp.tid()
    r = n / width_a
    c = n - r * width_a
    x = wp.vec3d(wp.float64(c), wp.float64(r), wp.float64(1.0))
    q = A * x + wp.float64(mu_a[n]) * e  # Eq. 11
    ok = q[2] > wp.float64(0.0)
    s = wp.where(ok, wp.float64(1.0) / q[2], wp.float64(0.0))
    u = q[0] * s
    v = q[1] * s
    cu = wp.int32(wp.floor(wp.clamp(u, wp.float64(-1.0), wp.float64(width_b)) + wp.float64(0.5)))
    rv = wp.int32(wp.floor(wp.clamp(v, wp.float64(-1.0), wp.float64(height_b)) + wp.float64(0.5)))
    inside = ok and cu >= 0 and cu < width_b and rv >= 0 and rv < height_b
    mb = wp.float64(mu_b[wp.clamp(rv, 0, height_b - 1) * width_b + wp.clamp(cu, 0, width_b - 1)])
    back = A_back * wp.vec3d(u, v, wp.float64(1.0)) + mb * e_back
    okb = back[2] > wp.float64(0.0)
    sb = wp.where(okb, wp.float64(1.0) / back[2], wp.float64(0.0))
    du = back[0] * sb - wp.float64(c)
    dv = back[1] * sb - wp.float64(r)
    err = wp.sqrt(du * du + dv * dv)
    valid = inside and okb
    error[n] = wp.where(valid, wp.float32(err), wp.float32(-1.0))
    confidence[n] = wp.where(valid and err <= tolerance, confidence[n], wp.float32(0.0))


__all__ = [
    "BIG",
    "BLOCK",
    "COST_SCALE",
    "bilinear",
    "box_rows",
    "lr_check",
    "pack_block",
    "select_winner",
    "sgm_front_min",
    "sgm_scanline",
    "sgm_step",
    "sweep_origin",
    "sweep_sample",
    "window_stats",
    "winner_structure",
    "zncc_cost",
]
