"""Backward sampling of the views into the virtual view ("gathering"), after a forward
splat of their inverse depths: the renderer's second way to make a frame
(``RenderPlan(resample="gather")``, the default; ``kernels/splatting.py`` the first).

Pixel convention, flat layouts, lanes and the z-buffer as in :mod:`kernels.splatting`. One
frame is

1. ``transform_pixels`` and ``splat_depth`` per view (:mod:`kernels.splatting`): each
   source's target position and inverse depth z = μ/w in the virtual view, and the nearest z
   of each target pixel.
2. :func:`splat_inverse_depth` per view: Σ bilinear weight × view weight × confidence × z and
   Σ of those weights per target pixel, over the contributions within the soft z-buffer's
   relative tolerance of its nearest z — the mean inverse depth of the surface it sees.
3. ``gather_colour`` (from :func:`gather_kernels`) per output pixel x: with its mean z, the
   point of each view ``[x_v; 1; μ_v] ≅ N · [x; 1; z]`` (N the inverse of ``[M^t | 0 0 0 1]``
   for view i, of ``[M^(t−1) | 0 0 0 1]`` for view j: Eq. 29 backwards), and where it lies in
   the view, the view's colour there by Keys's cubic convolution (16 taps; a = −0.5), divided
   by the lens's vignetting V at x_v and mapped by the view's exposure at t, with weight view
   weight × the confidence of x_v's nearest pixel. A view counts only where the μ of that
   nearest pixel agrees with μ_v within the relative ``tolerance`` (it sees this point, not
   an occluder); an output pixel no view agrees on is a hole. A clipped colour channel of
   the nearest pixel (255 in a uint8 view) gives at least what becomes the output's 255.
   Written as the accumulator ``normalise`` reads (Σ weight × colour, Σ weight), which then
   normalises, applies V of the output and fills holes by push–pull as for the splat.

Why (``docs/images.md``, "Gathering"): a splat of colours at a magnification above 1 leaves
each target pixel the nearer of its sources rather than an interpolation between them, and
bilinear weights blur where a view is shown at its own scale; sampling each view at the
exact back-projected point by a cubic gains 0.6-1.3 dB on the ray-cast corridor with exact μ
and 0.1-1.3 dB with the matcher's, 0.45 dB on VGG Corridor 000 → 004.

Bytes per output pixel and step (uint8: B = C bytes a source pixel, float32 4C; S = 4(C + 1)
the accumulator; "source" per pixel of each view, "target" per output pixel and lane):

======================  ============================================  ============================
step                    reads                                         writes
======================  ============================================  ============================
splat_inverse_depth     u, v, z, q 16 per source; z-buffer 4 and      accumulator 8 per target
                        accumulator 8 per target
gather_colour           accumulators 8 per target; per view 16 taps   accumulators 8 per target
                        × B (mostly from cache: neighbouring outputs  (clearing); accumulator S
                        share taps), μ and confidence 8               per output pixel
======================  ============================================  ============================

Twins: :mod:`vsynth.gather_twins`.
"""

import functools
from typing import Any

import warp as wp

from .splatting import Vignetting, colour_kernels, footprint, vignetting_at

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time

mat44d = wp.types.matrix(shape=(4, 4), dtype=wp.float64)

#: Keys's cubic convolution parameter (−0.5: Catmull–Rom; ``vsynth.gather_twins.KEYS_A``).
KEYS_A = -0.5


@wp.kernel
def splat_inverse_depth(
    u: wp.array(dtype=wp.float32),  # (N,) from transform_pixels
    v: wp.array(dtype=wp.float32),
    z: wp.array(dtype=wp.float32),
    q: wp.array(dtype=wp.float32),
    out_w: int,
    out_h: int,
    tolerance: float,  # relative: a contribution counts if z·(1 + tolerance) >= nearest
    zbuf: wp.array(dtype=wp.float32),  # (P,) merged z-buffer
    zacc: wp.array(dtype=wp.vec2f),  # (P,) in/out: Σ weight·z, Σ weight
):
    n = wp.tid()
    x0, y0, ax, ay, inside = footprint(u[n], v[n], z[n], out_w, out_h)
    if inside == 0:
        return
    d = z[n]
    qn = q[n]
    near = d * (1.0 + tolerance)
    for dy in range(2):
        yy = y0 + dy
        wy = wp.where(dy == 0, 1.0 - ay, ay)
        for dx in range(2):
            xx = x0 + dx
            if xx >= 0 and xx < out_w and yy >= 0 and yy < out_h:
                i = yy * out_w + xx
                if near >= zbuf[i]:  # within the tolerance of the nearest (the soft z-buffer)
                    w = wy * wp.where(dx == 0, 1.0 - ax, ax) * qn
                    wp.atomic_add(zacc, i, wp.vec2f(w * d, w))


@wp.func
def keys_near(d: float):
    """Keys's cubic kernel at a distance 0 ≤ d ≤ 1."""
    a = KEYS_A
    return ((a + 2.0) * d - (a + 3.0)) * d * d + 1.0


@wp.func
def keys_far(d: float):
    """Keys's cubic kernel at a distance 1 ≤ d ≤ 2."""
    a = KEYS_A
    return ((a * d - 5.0 * a) * d + 8.0 * a) * d - 4.0 * a


@functools.cache
def gather_kernels(channels: int):
    """``gather_colour`` for ``channels`` = C ≥ 1 interleaved channels (its accumulator the
    ``vec`` of :func:`kernels.splatting.colour_kernels`)."""
    C = channels
    COLOUR = min(C, 3)  # the channels vignetting acts on (a fourth is alpha)
    vec = colour_kernels(C).vec

    @wp.func
    def sample_view(
        image: wp.array(dtype=Any), mu: wp.array(dtype=wp.float32), conf: wp.array(dtype=wp.float32), w: int,
        h: int, lens: Vignetting, inverse: mat44d, weight: float, gain: vec, offset: vec, top: float, v_out: float,
        x: float, y: float, z: float, tolerance: float,
    ):  # fmt: skip
        """One view's contribution to output pixel (x, y) of mean inverse depth z: (weight ×
        colour, weight) and whether the view sees that point (1) or not (0)."""
        col = vec()
        p = inverse * wp.vec4d(wp.float64(x), wp.float64(y), wp.float64(1.0), wp.float64(z))  # Eq. 29 backwards
        if not (weight > 0.0 and p[2] > wp.float64(0.0)):
            return col, 0
        iw = wp.float64(1.0) / p[2]
        xs = float(p[0] * iw)
        ys = float(p[1] * iw)
        if not (xs >= 0.0 and ys >= 0.0 and xs <= float(w - 1) and ys <= float(h - 1)):  # (false for NaN)
            return col, 0
        nearest = int(ys + 0.5) * w + int(xs + 0.5)
        mus = float(p[3] * iw)
        if wp.abs(mu[nearest] - mus) > tolerance * wp.abs(mus):  # another surface there: not seen
            return col, 0
        cx = int(xs)
        cy = int(ys)
        fx = xs - float(cx)
        fy = ys - float(cy)
        # the 4 × 4 taps at columns cx − 1 … cx + 2 and rows cy − 1 … cy + 2, clamped to the view
        c0 = wp.max(cx - 1, 0)
        c2 = wp.min(cx + 1, w - 1)
        c3 = wp.min(cx + 2, w - 1)
        wx0 = keys_far(1.0 + fx)
        wx1 = keys_near(fx)
        wx2 = keys_near(1.0 - fx)
        wx3 = keys_far(2.0 - fx)
        wys = wp.vec4f(keys_far(1.0 + fy), keys_near(fy), keys_near(1.0 - fy), keys_far(2.0 - fy))
        raw = vec()
        for j in range(4):
            r = wp.clamp(cy - 1 + j, 0, h - 1) * w
            wy = wys[j]
            a0 = C * (r + c0)
            a1 = C * (r + cx)
            a2 = C * (r + c2)
            a3 = C * (r + c3)
            for k in range(C):
                row = (wx0 * wp.float32(image[a0 + k]) + wx1 * wp.float32(image[a1 + k])
                       + wx2 * wp.float32(image[a2 + k]) + wx3 * wp.float32(image[a3 + k]))  # fmt: skip
                raw[k] = raw[k] + wy * row
        s = wp.float32(1.0)
        if lens.on != 0:  # 1 / V of the view's lens at x_v, on the colour channels
            s = 1.0 / vignetting_at(lens, xs, ys)
        k_n = weight * conf[nearest]
        for k in range(C):
            value = gain[k] * wp.where(k < COLOUR, s, 1.0) * raw[k] + offset[k]
            if k < COLOUR and wp.float32(image[C * nearest + k]) >= top:  # clipped: at least the ceiling
                value = wp.max(value, top / v_out)
            col[k] = k_n * value
        col[C] = k_n
        return col, 1

    @wp.kernel(module="unique", enable_backward=False)
    def gather_colour(
        zacc_a: wp.array(dtype=wp.vec2f),  # (P,) in/out: inverse-depth sums of lane A, cleared after reading
        zacc_b: wp.array(dtype=wp.vec2f),  # (P,) of lane B (read and cleared if lanes == 2)
        lanes: int,
        out_w: int,
        first: int,  # output pixel of thread 0
        inverses: wp.array(dtype=mat44d),  # (2,) per view N: [x_v; 1; μ_v] ≅ N [x; 1; z]
        weights: wp.array(dtype=wp.float32),  # (2,) view weights (1 − t, t)
        exposure: wp.array(dtype=vec),  # (4,) per view its gain and offset
        views: int,
        image0: wp.array(dtype=Any),  # view i: (N·C,) uint8 | float32, μ, confidence, size, lens
        mu0: wp.array(dtype=wp.float32),
        conf0: wp.array(dtype=wp.float32),
        w0: int,
        h0: int,
        lens0: Vignetting,
        image1: wp.array(dtype=Any),  # view j (view i's again if views == 1: not read)
        mu1: wp.array(dtype=wp.float32),
        conf1: wp.array(dtype=wp.float32),
        w1: int,
        h1: int,
        lens1: Vignetting,
        top: float,  # the top of the images' range (255 for uint8; float: none reaches it)
        lens: Vignetting,  # of the output
        tolerance: float,  # relative agreement of μ that makes a view see the point
        acc: wp.array(dtype=vec),  # (P,) out: Σ weight × colour, Σ weight (normalise's input)
    ):
        n = first + wp.tid()
        zs = zacc_a[n]
        zacc_a[n] = wp.vec2f()
        if lanes > 1:
            zs = zs + zacc_b[n]
            zacc_b[n] = wp.vec2f()
        total = vec()
        if zs[1] > 0.0:
            z = zs[0] / zs[1]
            r = n / out_w
            x = float(n - r * out_w)
            y = float(r)
            v_out = wp.float32(1.0)
            if lens.on != 0:
                v_out = vignetting_at(lens, x, y)
            col, seen = sample_view(image0, mu0, conf0, w0, h0, lens0, inverses[0], weights[0], exposure[0],
                                    exposure[1], top, v_out, x, y, z, tolerance)  # fmt: skip
            if seen != 0:
                total = total + col
            if views > 1:
                col, seen = sample_view(image1, mu1, conf1, w1, h1, lens1, inverses[1], weights[1], exposure[2],
                                        exposure[3], top, v_out, x, y, z, tolerance)  # fmt: skip
                if seen != 0:
                    total = total + col
        acc[n] = total

    return type(f"GatherKernels{C}", (), dict(vec=vec, gather_colour=gather_colour))
