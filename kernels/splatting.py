"""Forward splatting of whole images to a virtual view (paper Eq. 29 per pixel), with a
joint soft z-buffer over two source views and push–pull hole filling.

Pixel convention: pixel (row r, column c) has its centre at (u, v) = (c, r); images are
row-major, pixel n = r·W + c, channels interleaved (n·C + k). One frame is

1. :func:`transform_pixels` per view (a vectorisable 1-D loop): ``y = [A | b] [c; r; 1; μ]``,
   the target position ``dehom(y)`` and the inverse depth ``μ / y₃`` in the virtual view
   (Eq. 29; larger = nearer; negative marks a pixel that takes no part), and its weight.
2. :func:`splat_depth` per view: the nearest inverse depth of each target pixel, over the
   sources that land in it (a z-buffer of the nearest target pixel of each source).
3. ``splat_colour`` per view (from :func:`colour_kernels`): the colour, divided by the
   lens's vignetting V at the source pixel (a table of 1/V per source pixel) and mapped by
   the view's exposure gain and offset at t, × bilinear weight × view weight × confidence
   into each of the 4 target pixels around the source, for the contributions within the
   relative tolerance ``tolerance`` of that pixel's nearest inverse depth (the soft
   z-buffer). A clipped channel (255 in a uint8 image) splats at least what becomes the
   output's 255 at its target: the light it saw was at least that bright, so a darker
   exposure or the vignetting does not make it grey (VGG Corridor's white ceiling, clipped in
   both views).
4. ``normalise``: per 2×2 block of output pixels, the normalised colour of each reached
   pixel × V at that pixel (:class:`Vignetting`), written in the output's dtype (0
   elsewhere), the block's mean (without V) into level 1 of a pyramid and a bit per pixel
   saying which were reached; ``pull`` and ``push`` (:mod:`kernels.pushpull`): push–pull over
   the pyramid (Gortler et al. 1996: weights min(1, Σ), filled coarse levels bilinearly
   interpolated into the pixels of weight < 1); ``fill_holes``: the filled level 1, bilinearly, × V, into every
   output pixel no contribution reached. Reached pixels keep their normalised colour
   exactly.

Vignetting: one lens, ``V = 1 + k₁ρ² + k₂ρ⁴`` with ρ the distance from the image centre in
units of the half diagonal (``vsynth.exposure.vignetting``), each image its own centre and
size; the colours are splatted as the lens would see them without it, and the virtual view
has it again. Without vignetting (the default) neither V nor the table is touched; with
it, ``splat_colour`` reads 4 B more per source: a table rather than V computed per source
pixel, which made a 1080p two-view frame on 2 CPU threads 1.25× slower than without
vignetting, the table 1.045× (medians of 12 frames, alternating in one process).

Steps 2-3 scatter: on a GPU they use atomics; on Warp's CPU backend atomics are plain
read-modify-writes, so CPU threads must scatter into disjoint buffers ("lanes"), merged by
:func:`merge_depth` and by ``normalise`` reading both lanes. The accumulators are zero
between frames: allocated zero and cleared by ``normalise``, their last reader.

Bytes per pixel and step (float32 buffers; C channels; B = C bytes per pixel for uint8
images, 4C for float32; S = 4(C + 1) the accumulator of one target pixel; "source": per
pixel of each view, "target": per output pixel and lane):

======================  ============================================  ============================
step                    reads                                         writes
======================  ============================================  ============================
clear z-buffer                                                        4 per target
transform_pixels        μ, confidence 8 per source                    u, v, z, q 16 per source
splat_depth             u, v, z 12 per source; z-buffer 4 per target  z-buffer 4 per target
merge_depth (2 lanes)   2 × 4 per output pixel                        4 per output pixel
splat_colour            u, v, z, q 16 + image B (+ 1/V 4) per         accumulator S per target
                        source; z-buffer 4 + accumulator S per target
normalise               accumulator S per target                      accumulator S per target
                                                                      (clearing); output B and
                                                                      level 1 (S + 1)/4 per
                                                                      output pixel
push–pull, fill_holes   levels ≥ 1 (a third of the output pixels),    the same; B per hole
                        S each, twice; 1/4 per output pixel
======================  ============================================  ============================

In all (``bench/render_images.py`` ``frame_bytes``): two 1920×1080 uint8 colour views on
two CPU lanes move 55 B per source pixel and 190 B per output pixel, 622 MB a frame; one
lane (a GPU), 432 MB.

Each kernel has a float64 NumPy twin of the same name in :mod:`vsynth.splat_twins`.
"""

import functools
from typing import Any

import warp as wp

from .pushpull import pushpull_kernels
from .transfer import mat34d

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time

# Positions are clamped to this margin outside the output: still off it, and within int32.
_MARGIN = 4.0


@wp.struct
class Vignetting:
    """The lens's fall-off ``V = 1 + k1·ρ² + k2·ρ⁴`` on the output image: ρ² = |x − centre|² ·
    inv_s2 (s the half diagonal). ``on`` = 0: V = 1, not computed."""

    on: int
    k1: float
    k2: float
    cx: float
    cy: float
    inv_s2: float


@wp.func
def vignetting_at(lens: Vignetting, x: float, y: float):
    """V at pixel (x, y) of the image of ``lens``."""
    dx = x - lens.cx
    dy = y - lens.cy
    rho2 = (dx * dx + dy * dy) * lens.inv_s2
    return 1.0 + rho2 * (lens.k1 + lens.k2 * rho2)


@wp.func
def footprint(u: float, v: float, z: float, out_w: int, out_h: int):
    """The bilinear footprint of a source at (u, v) of inverse depth z: its top-left target
    pixel (x0, y0), its fractions (ax, ay) there, and 1 if the source takes part (z >= 0, not
    NaN) and any of its 4 pixels is in the output, else 0."""
    if not (z >= 0.0 and u >= -_MARGIN and v >= -_MARGIN):  # (NaN included)
        return 0, 0, 0.0, 0.0, 0
    x = u + _MARGIN  # >= 0: the truncation is a floor
    y = v + _MARGIN
    x0 = int(x) - int(_MARGIN)
    y0 = int(y) - int(_MARGIN)
    ax = x - float(x0 + int(_MARGIN))
    ay = y - float(y0 + int(_MARGIN))
    if x0 < -1 or y0 < -1 or x0 >= out_w or y0 >= out_h:
        return x0, y0, ax, ay, 0
    return x0, y0, ax, ay, 1


@wp.kernel
def transform_pixels(
    mu: wp.array(dtype=wp.float32),  # (N,) μ of each source pixel (Eq. 11), row-major
    conf: wp.array(dtype=wp.float32),  # (N,) confidence in [0, 1]
    mats: wp.array(dtype=mat34d),  # (V,) [A | b] of each view (top rows of M^t or M^(t−1))
    weights: wp.array(dtype=wp.float32),  # (V,) view weights (1 − t, t)
    view: int,
    index0: wp.float64,  # pixel index of mu[0] in its image (a launch over a slice)
    width: wp.float64,  # source width
    inv_width: wp.float64,  # 1 / width
    out_w: wp.float32,  # output width and height
    out_h: wp.float32,
    u: wp.array(dtype=wp.float32),  # (N,) out: target column
    v: wp.array(dtype=wp.float32),  # (N,) out: target row
    z: wp.array(dtype=wp.float32),  # (N,) out: inverse depth μ/w in the virtual view
    q: wp.array(dtype=wp.float32),  # (N,) out: view weight × confidence
):
    # Branch-free and indexed by tid alone: an offset index, an `and` or the validity tests
    # as selects made Warp's CPU loop scalar or 2× slower (measured); launched on slices.
    n = wp.tid()
    fn = wp.float64(n) + index0
    r = wp.floor((fn + wp.float64(0.5)) * inv_width)  # exact: (n + ½)/W is ≥ ½/W off an integer
    c = fn - r * width
    mun = mu[n]
    y = mats[view] * wp.vec4d(c, r, wp.float64(1.0), wp.float64(mun))  # Eq. 29: [A_t | b_t] [x; μ]
    iw = wp.float64(1.0) / y[2]
    k = weights[view] * conf[n]
    u[n] = wp.clamp(wp.float32(y[0] * iw), -_MARGIN, out_w + _MARGIN)
    v[n] = wp.clamp(wp.float32(y[1] * iw), -_MARGIN, out_h + _MARGIN)
    # μ/w ∝ inverse depth in the virtual view; < 0 (or NaN): takes no part (behind the
    # virtual camera, μ < 0, no weight)
    z[n] = wp.where(wp.min(wp.float32(y[2]), k) > 0.0, wp.float32(wp.float64(mun) * iw), -1.0)
    q[n] = k


@wp.kernel
def splat_depth(
    u: wp.array(dtype=wp.float32),  # (N,) from transform_pixels
    v: wp.array(dtype=wp.float32),
    z: wp.array(dtype=wp.float32),
    out_w: int,
    out_h: int,
    zbuf: wp.array(dtype=wp.float32),  # (out_h·out_w,) in/out: nearest inverse depth, 0: none
):
    """Each source claims the target pixel it lands in (the nearest, ``round(x(t))``)."""
    n = wp.tid()
    d = z[n]
    if d >= 0.0 and u[n] >= -_MARGIN and v[n] >= -_MARGIN:  # (false for NaN)
        x = int(u[n] + (_MARGIN + 0.5)) - int(_MARGIN)  # round: the truncation of a positive
        y = int(v[n] + (_MARGIN + 0.5)) - int(_MARGIN)
        if x >= 0 and x < out_w and y >= 0 and y < out_h:
            wp.atomic_max(zbuf, y * out_w + x, d)


@wp.kernel
def merge_depth(
    zbuf: wp.array(dtype=wp.float32),  # (P,) in/out: the nearest of both lanes
    other: wp.array(dtype=wp.float32),  # (P,) the other lane's z-buffer
):
    n = wp.tid()
    zbuf[n] = wp.max(zbuf[n], other[n])


@functools.cache
def colour_kernels(channels: int):
    """The kernels that carry colour, for ``channels`` = C ≥ 1 interleaved channels.

    Accumulators and pyramid levels are arrays of ``vector(C + 1)``: C weighted colour sums
    (normalised colours on the pyramid) and the weight.
    """
    C = channels
    COLOUR = min(C, 3)  # the channels vignetting acts on (a fourth is alpha)
    pyramid = pushpull_kernels(C)
    vec, sample = pyramid.vec, pyramid.sample

    @wp.func
    def write(out: wp.array(dtype=Any), first: int, a: vec, lens: Vignetting, x: int, y: int, offset: float,
              lo: float, hi: float):  # fmt: skip
        """Pixel (x, y)'s C channels from ``first``: a × V (colour channels), clamped to [lo, hi]."""
        g = wp.float32(1.0)  # (a dynamic variable: assigned in a branch)
        if lens.on != 0:
            g = vignetting_at(lens, float(x), float(y))
        for k in range(C):
            out[first + k] = out.dtype(wp.clamp(a[k] * wp.where(k < COLOUR, g, 1.0) + offset, lo, hi))

    @wp.func
    def add(acc: wp.array(dtype=vec), zbuf: wp.array(dtype=wp.float32), i: int, near: float, w: float, col: vec):
        if near >= zbuf[i]:  # within the tolerance of the nearest (the soft z-buffer)
            wp.atomic_add(acc, i, w * col)

    @wp.kernel(module="unique", enable_backward=False)
    def splat_colour(
        u: wp.array(dtype=wp.float32),  # (N,) from transform_pixels
        v: wp.array(dtype=wp.float32),
        z: wp.array(dtype=wp.float32),
        q: wp.array(dtype=wp.float32),
        image: wp.array(dtype=Any),  # (N·C,) uint8 | float32, interleaved channels
        exposure: wp.array(dtype=vec),  # (2·views,) per view its gain and offset (first C components):
        # the colour splatted is gain·colour/V + offset
        view: int,
        inv_v: wp.array(dtype=wp.float32),  # (N,) 1 / V of the lens at each source pixel, if scaled
        scaled: int,  # 0: no vignetting (inv_v is not read)
        top: float,  # the top of the images' range (255 for uint8; float: none reaches it): a colour
        # channel there is clipped and splats at least top / V of the output
        lens: Vignetting,  # of the output
        out_w: int,
        out_h: int,
        tolerance: float,  # relative: a contribution counts if z·(1 + tolerance) >= nearest
        zbuf: wp.array(dtype=wp.float32),  # (P,) merged z-buffer
        acc: wp.array(dtype=vec),  # (P,) in/out accumulator
    ):
        n = wp.tid()
        x0, y0, ax, ay, inside = footprint(u[n], v[n], z[n], out_w, out_h)
        if inside == 0:
            return
        col = vec()
        qn = q[n]
        gain = exposure[2 * view]
        offset = exposure[2 * view + 1]
        s = wp.float32(1.0)
        if scaled != 0:  # 1 / V at the source pixel, on the colour channels (a fourth is alpha)
            s = inv_v[n]
        for k in range(C):
            raw = wp.float32(image[C * n + k])
            value = gain[k] * wp.where(k < COLOUR, s, 1.0) * raw + offset[k]
            if k < COLOUR and raw >= top:  # clipped: its radiance is at least what it shows, and it
                g = wp.float32(1.0)  # stays clipped where the exposure or the vignetting darkens it:
                if lens.on != 0:  # at least the ceiling at each of its 4 pixels (the least V of them)
                    fx = float(x0)
                    fy = float(y0)
                    g = wp.min(wp.min(vignetting_at(lens, fx, fy), vignetting_at(lens, fx + 1.0, fy)),
                               wp.min(vignetting_at(lens, fx, fy + 1.0), vignetting_at(lens, fx + 1.0, fy + 1.0)))  # fmt: skip
                value = wp.max(value, top / g)
            col[k] = qn * value
        col[C] = qn
        near = z[n] * (1.0 + tolerance)
        bx = 1.0 - ax
        by = 1.0 - ay
        i = y0 * out_w + x0
        if x0 >= 0 and y0 >= 0 and x0 + 1 < out_w and y0 + 1 < out_h:  # the usual case
            add(acc, zbuf, i, near, bx * by, col)
            add(acc, zbuf, i + 1, near, ax * by, col)
            add(acc, zbuf, i + out_w, near, bx * ay, col)
            add(acc, zbuf, i + out_w + 1, near, ax * ay, col)
            return
        left = x0 >= 0
        right = x0 + 1 < out_w
        if y0 >= 0:
            if left:
                add(acc, zbuf, i, near, bx * by, col)
            if right:
                add(acc, zbuf, i + 1, near, ax * by, col)
        if y0 + 1 < out_h:
            if left:
                add(acc, zbuf, i + out_w, near, bx * ay, col)
            if right:
                add(acc, zbuf, i + out_w + 1, near, ax * ay, col)

    @wp.kernel(module="unique", enable_backward=False)
    def normalise(
        acc_a: wp.array(dtype=vec),  # (h0·w0,) in/out: accumulator of lane A, cleared after reading
        acc_b: wp.array(dtype=vec),  # (h0·w0,) of lane B (read and cleared if lanes == 2)
        lanes: int,
        w0: int,  # output width and height (pyramid level 0)
        h0: int,
        w1: int,  # level 1 width
        first: int,  # level-1 pixel of thread 0
        offset: float,  # 0.5 for integer outputs (rounding), 0 for float
        lo: float,  # output range
        hi: float,
        lens: Vignetting,  # of the output
        out: wp.array(dtype=Any),  # (h0·w0·C,) out: the normalised colour × V, 0 where not reached
        level1: wp.array(dtype=vec),  # (h1·w1,) out: mean colour of the reached children, min(1, count)
        reached: wp.array(dtype=wp.uint8),  # (h1·w1,) out: bit 2·dy + dx: child reached or absent
    ):
        """Per pixel of level 1, its 2×2 children of the output: normalise, write, pull."""
        n = first + wp.tid()
        r = n / w1
        c = n - r * w1
        total = vec()
        mask = 0
        bit = 1
        for dy in range(2):
            for dx in range(2):
                x = 2 * c + dx
                y = 2 * r + dy
                if x < w0 and y < h0:
                    i = y * w0 + x
                    a = acc_a[i]
                    acc_a[i] = vec()
                    if lanes > 1:
                        a = a + acc_b[i]
                        acc_b[i] = vec()
                    if a[C] > 0.0:
                        a = a * (1.0 / a[C])
                        total = total + a
                        mask = mask + bit
                    else:
                        a = vec()
                    write(out, C * i, a, lens, x, y, offset, lo, hi)
                else:
                    mask = mask + bit
                bit = bit * 2
        mean = vec()
        if total[C] > 0.0:
            mean = total * (1.0 / total[C])
        mean[C] = wp.min(total[C], 1.0)
        level1[n] = mean
        reached[n] = wp.uint8(mask)

    @wp.kernel(module="unique", enable_backward=False)
    def fill_holes(
        reached: wp.array(dtype=wp.uint8),  # (h1·w1,) from normalise
        level1: wp.array(dtype=vec),  # (h1·w1,) filled by push–pull
        w1: int,
        h1: int,
        w0: int,
        first: int,
        offset: float,
        lo: float,
        hi: float,
        lens: Vignetting,  # of the output
        out: wp.array(dtype=Any),  # (h0·w0·C,) in/out: its holes get the pyramid's value × V
    ):
        n = first + wp.tid()
        mask = int(reached[n])
        if mask == 15:
            return
        r = n / w1
        c = n - r * w1
        for dy in range(2):
            for dx in range(2):
                if (mask / ((1 + dx) * (1 + 3 * dy))) % 2 == 0:  # bit 2·dy + dx (1, 2, 4, 8) clear
                    x = 2 * c + dx
                    y = 2 * r + dy
                    a = sample(level1, w1, h1, 0.5 * float(x) - 0.25, 0.5 * float(y) - 0.25)
                    write(out, C * (y * w0 + x), a, lens, x, y, offset, lo, hi)

    return type(
        f"ColourKernels{C}",
        (),
        dict(
            vec=vec,
            splat_colour=splat_colour,
            normalise=normalise,
            pull=pyramid.pull,
            push=pyramid.push,
            fill_holes=fill_holes,
        ),
    )
