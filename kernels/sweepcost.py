"""The cost volume of the μ sweep: candidates, warped planes, window sums, 1 − ZNCC.

For a pixel x of view a, the candidates in view b are ``x_b(μ) = dehom(A x + μ e)`` (Eq. 11
read backwards); candidate k has ``μ_k(x) = μ₀(x) + k Δμ``. :func:`sweep_origin` computes
``A x + μ₀ e`` once, :func:`sweep_sample` view b at one plane's candidates, :func:`box_rows`
and :func:`window_stats` / :func:`zncc_cost` the window sums and the cost of a block of
:data:`BLOCK` planes, :func:`pack_block` the block into the volume (H, Wp, Dp) uint16, d
fastest. Cost ``C = round(COST_SCALE · min(1 − ZNCC, 1))``; a candidate outside view b (or
behind its camera) costs COST_SCALE, like an uncorrelated one. Grids and the compile-time
closures: :mod:`vsynth.kernels.matching`. Twins: :mod:`vsynth.matching_twins`.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time

#: Candidates are processed in unrolled blocks of this many (Dp is a multiple of it).
BLOCK = 16
#: Cost of an uncorrelated (or impossible) candidate; costs are in [0, COST_SCALE].
COST_SCALE = 1000

_BLOCK = wp.constant(BLOCK)
_SCALE = wp.constant(float(COST_SCALE))

_BOX_ROWS: dict = {}
_STATS: dict = {}
_ZNCC: dict = {}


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


__all__ = ["BLOCK", "COST_SCALE", "bilinear", "box_rows", "pack_block", "sweep_origin", "sweep_sample", "window_stats",
           "zncc_cost"]  # fmt: skip
