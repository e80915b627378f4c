"""Per-pixel image plumbing of the dense matcher: grey conversion, replicated borders, the
2× pyramid and the upsampled prior. Flat 1-D arrays, pixel (r, c) at index r·W + c with its
centre at (u, v) = (c, r).

A level-(ℓ+1) pixel averages a 2×2 block of level ℓ, so its centre x_{ℓ+1} satisfies
``x_ℓ = 2 x_{ℓ+1} + 0.5``; μ is the same number at every level (the level's A and e are the
similarity-conjugated ones).
"""

from typing import Any

import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time


@wp.kernel
def grey_from_channels(
    image: wp.array(dtype=Any),  # (H*W*C,) uint8 or float32, channels fastest
    channels: int,  # C: 1 (grey) or >= 3 (the first three are R, G, B)
    scale: float,  # 1/255 for uint8, 1 for float
    grey: wp.array(dtype=wp.float32),  # (H*W,) out
):
    n = wp.tid()
    if channels == 1:
        grey[n] = wp.float32(image[n]) * scale
    else:
        o = n * channels
        value = 0.299 * wp.float32(image[o]) + 0.587 * wp.float32(image[o + 1]) + 0.114 * wp.float32(image[o + 2])
        grey[n] = value * scale


@wp.kernel
def pad_replicate(
    image: wp.array(dtype=wp.float32),  # (H*W,)
    width: int,
    height: int,
    pad: int,
    padded: wp.array(dtype=wp.float32),  # ((H+2R)*(W+2R),) out, borders replicated
):
    n = wp.tid()
    wpad = width + 2 * pad
    r = n / wpad
    c = n - r * wpad
    padded[n] = image[wp.clamp(r - pad, 0, height - 1) * width + wp.clamp(c - pad, 0, width - 1)]


@wp.kernel
def downsample2(
    image: wp.array(dtype=wp.float32),  # (H*W,)
    width: int,  # W
    coarse_width: int,  # W // 2
    coarse: wp.array(dtype=wp.float32),  # ((H//2)*(W//2),) out: 2×2 block means
):
    n = wp.tid()
    r = n / coarse_width
    c = n - r * coarse_width
    o = 2 * r * width + 2 * c
    coarse[n] = wp.float32(0.25) * (image[o] + image[o + 1] + image[o + width] + image[o + width + 1])


@wp.kernel
def upsample_prior(
    coarse: wp.array(dtype=wp.float32),  # (Hc*Wc,) μ of the coarser level
    coarse_width: int,
    coarse_height: int,
    width: int,  # W of this level
    offset: float,  # added to every value (−band/2 · Δμ: the band starts below the prior)
    prior: wp.array(dtype=wp.float32),  # (H*W,) out
):
    n = wp.tid()
    r = n / width
    c = n - r * width
    u = wp.clamp((wp.float32(c) - 0.5) * 0.5, 0.0, wp.float32(coarse_width - 1))
    v = wp.clamp((wp.float32(r) - 0.5) * 0.5, 0.0, wp.float32(coarse_height - 1))
    c0 = wp.int32(wp.floor(u))
    r0 = wp.int32(wp.floor(v))
    c1 = wp.min(c0 + 1, coarse_width - 1)
    r1 = wp.min(r0 + 1, coarse_height - 1)
    fu = u - wp.float32(c0)
    fv = v - wp.float32(r0)
    top = coarse[r0 * coarse_width + c0] * (1.0 - fu) + coarse[r0 * coarse_width + c1] * fu
    bottom = coarse[r1 * coarse_width + c0] * (1.0 - fu) + coarse[r1 * coarse_width + c1] * fu
    prior[n] = top * (1.0 - fv) + bottom * fv + offset


@wp.kernel
def plane_prior(
    width: int,  # W of this level
    origin: wp.vec3d,  # c: μ₀ = c · (c, r, 1) at the pixel (r, c) of this level
    prior: wp.array(dtype=wp.float32),  # (H*W,) out
):
    n = wp.tid()
    r = n / width
    c = n - r * width
    prior[n] = wp.float32(origin[0] * wp.float64(c) + origin[1] * wp.float64(r) + origin[2])


@wp.kernel
def to_float64(
    image: wp.array(dtype=wp.float32),
    out: wp.array(dtype=wp.float64),  # out
):
    n = wp.tid()
    out[n] = wp.float64(image[n])
