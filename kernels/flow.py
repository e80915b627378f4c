"""Dense μ from an optical flow: consistency of a flow field and the splat of μ into the
other view. Flat 1-D arrays, pixel (r, c) at r·W + c with its centre at (u, v) = (c, r);
a flow is two (H*W,) arrays (du, dv) of x_b − x_a.
"""

import warp as wp

from .sweepcost import bilinear

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time


@wp.kernel
def flow_confidence(
    du: wp.array(dtype=wp.float32),  # (Ha*Wa,) flow a → b
    dv: wp.array(dtype=wp.float32),
    width: int,  # Wa
    back_u: wp.array(dtype=wp.float32),  # (Hb*Wb,) flow b → a (unused if has_back == 0)
    back_v: wp.array(dtype=wp.float32),
    width_b: int,
    height_b: int,
    has_back: int,
    F: wp.mat33d,  # x_bᵀ F x_a = 0
    tolerance: float,  # px, forward–backward
    max_epipolar: float,  # px, distance of x_b to the epipolar line of x_a
    confidence: wp.array(dtype=wp.float32),  # (Ha*Wa,) out: 1 consistent, 0 not
    error: wp.array(dtype=wp.float32),  # (Ha*Wa,) out: forward–backward distance, −1 outside b
):
    n = wp.tid()
    r = n / width
    c = n - r * width
    ub = wp.float32(c) + du[n]
    vb = wp.float32(r) + dv[n]
    inside = ub >= 0.0 and ub <= wp.float32(width_b - 1) and vb >= 0.0 and vb <= wp.float32(height_b - 1)
    line = F * wp.vec3d(wp.float64(c), wp.float64(r), wp.float64(1.0))
    epi = wp.abs(line[0] * wp.float64(ub) + line[1] * wp.float64(vb) + line[2]) / wp.sqrt(
        line[0] * line[0] + line[1] * line[1]
    )
    fb = wp.float32(0.0)
    if has_back != 0:
        ua = ub + bilinear(back_u, width_b, height_b, ub, vb) - wp.float32(c)
        va = vb + bilinear(back_v, width_b, height_b, ub, vb) - wp.float32(r)
        fb = wp.sqrt(ua * ua + va * va)
    ok = inside and fb <= tolerance and epi <= wp.float64(max_epipolar)
    confidence[n] = wp.where(ok, 1.0, 0.0)
    error[n] = wp.where(inside, fb, -1.0)


@wp.kernel
def splat_nearest(
    mu: wp.array(dtype=wp.float32),  # (Ha*Wa,) μ of view a
    du: wp.array(dtype=wp.float32),  # flow a → b
    dv: wp.array(dtype=wp.float32),
    width: int,
    A: wp.mat33d,  # view a → b: x_b ≅ A x + μ e
    e: wp.vec3d,
    width_b: int,
    height_b: int,
    mu_b: wp.array(dtype=wp.float32),  # (Hb*Wb,) in/out: the largest (nearest) μ_b = μ/w splatted (init −inf)
):
    n = wp.tid()
    r = n / width
    c = n - r * width
    cu = wp.int32(wp.floor(wp.float32(c) + du[n] + 0.5))
    rv = wp.int32(wp.floor(wp.float32(r) + dv[n] + 0.5))
    if cu >= 0 and cu < width_b and rv >= 0 and rv < height_b:
        q = A * wp.vec3d(wp.float64(c), wp.float64(r), wp.float64(1.0)) + wp.float64(mu[n]) * e  # Eq. 11
        if q[2] > wp.float64(0.0):
            wp.atomic_max(mu_b, rv * width_b + cu, wp.float32(wp.float64(mu[n]) / q[2]))  # μ_b = μ / w


@wp.kernel
def splat_confidence(
    mu: wp.array(dtype=wp.float32),  # as in splat_nearest
    confidence: wp.array(dtype=wp.float32),  # (Ha*Wa,) of view a
    du: wp.array(dtype=wp.float32),
    dv: wp.array(dtype=wp.float32),
    width: int,
    A: wp.mat33d,
    e: wp.vec3d,
    width_b: int,
    height_b: int,
    mu_b: wp.array(dtype=wp.float32),  # (Hb*Wb,) the splat of splat_nearest
    confidence_b: wp.array(dtype=wp.float32),  # (Hb*Wb,) in/out (init 0): the winner's confidence
):
    n = wp.tid()
    r = n / width
    c = n - r * width
    cu = wp.int32(wp.floor(wp.float32(c) + du[n] + 0.5))
    rv = wp.int32(wp.floor(wp.float32(r) + dv[n] + 0.5))
    if cu >= 0 and cu < width_b and rv >= 0 and rv < height_b:
        q = A * wp.vec3d(wp.float64(c), wp.float64(r), wp.float64(1.0)) + wp.float64(mu[n]) * e
        if q[2] > wp.float64(0.0):
            m = wp.float32(wp.float64(mu[n]) / q[2])
            if m == mu_b[rv * width_b + cu]:
                wp.atomic_max(confidence_b, rv * width_b + cu, confidence[n])
