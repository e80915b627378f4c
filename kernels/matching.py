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

Three concepts, three modules: :mod:`.sweepcost` (the cost volume), :mod:`.aggregation`
(semi-global aggregation along paths) and this one (the winner of each pixel, its μ and
confidence, and the left–right check); their kernels are re-exported here.
"""

import warp as wp

from .aggregation import BIG as BIG
from .aggregation import L_TYPES as L_TYPES
from .aggregation import PATHS_MAX_PLANES as PATHS_MAX_PLANES
from .aggregation import narrow_sum as narrow_sum
from .aggregation import sgm_front_min as sgm_front_min
from .aggregation import sgm_paths as sgm_paths
from .aggregation import sgm_scanline as sgm_scanline
from .aggregation import sgm_step as sgm_step
from .packedpaths import LANES as LANES
from .packedpaths import as_words as as_words
from .packedpaths import sgm_paths_packed as sgm_paths_packed
from .sweepcost import BLOCK as BLOCK
from .sweepcost import COST_SCALE as COST_SCALE
from .sweepcost import bilinear as bilinear
from .sweepcost import box_rows as box_rows
from .sweepcost import pack_block as pack_block
from .sweepcost import sweep_origin as sweep_origin
from .sweepcost import sweep_sample as sweep_sample
from .sweepcost import window_stats as window_stats
from .sweepcost import zncc_cost as zncc_cost

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time

_BLOCK = wp.constant(BLOCK)
_WINNER: dict = {}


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
    "PATHS_MAX_PLANES",
    "lr_check",
    "narrow_sum",
    "pack_block",
    "select_winner",
    "sgm_front_min",
    "sgm_paths",
    "sgm_paths_packed",
    "as_words",
    "LANES",
    "sgm_scanline",
    "sgm_step",
    "sweep_origin",
    "sweep_sample",
    "window_stats",
    "winner_structure",
    "zncc_cost",
]
