"""Forward splatting of whole images to a virtual view (paper Eq. 29 per pixel), with a
joint soft z-buffer over two source views and push–pull hole filling.

Pixel convention: pixel (row r, column c) has its centre at (u, v) = (c, r); images are
row-major, pixel n = r·W + c, channels interleaved (n·C + k). One frame is

1. :func:`transform_pixels` per view (a vectorisable 1-D loop): ``y = [A | b] [c; r; 1; μ]``,
   the target position ``dehom(y)`` and the inverse depth ``μ / y₃`` in the virtual view
   (Eq. 29; larger = nearer), 0 marking a pixel that does not take part.
2. :func:`splat_depth` per view: the nearest inverse depth of each target pixel, over the
   sources that land in it (a z-buffer of the nearest target pixel of each source).
3. ``splat_colour`` per view (from :func:`colour_kernels`): colour × bilinear weight ×
   view weight × confidence into each of the 4 target pixels around the source, for the
   contributions within the relative tolerance ``tolerance`` of that pixel's nearest
   inverse depth (the soft z-buffer).
4. ``pull_accumulated``, ``pull``, ``push``: a push–pull pyramid over the pixels no
   contribution reached; ``resolve``: the normalised colour of every reached pixel, the
   pyramid's value in every other one, written in the output's dtype.

Steps 2-3 scatter: on a GPU they use atomics; on Warp's CPU backend atomics are plain
read-modify-writes, so CPU threads must scatter into disjoint buffers ("lanes"), merged by
:func:`merge_depth` and by ``resolve`` / ``pull_accumulated`` reading both lanes.

Bytes per pixel and step (float32 buffers; C channels; image bytes B = C for uint8,
4C for float32; S = 4(C + 1) the accumulator of one target pixel; per source pixel unless
"per target"):

============================  ====================================  ==================
step                          reads                                 writes
============================  ====================================  ==================
transform_pixels              μ 4 (+ confidence 4)                  u, v, z 12
splat_depth                   u, v, z 12; z-buffer 4 per target     z-buffer 4 per target
merge_depth (2 lanes)         2 × 4 per target                      4 per target
splat_colour                  u, v, z 12, image B (+ conf. 4),      accumulator S
                              z-buffer 4 and accumulator S per      per target
                              target
pull_accumulated + resolve    accumulator S per lane, twice,        output B per target
                              per target
============================  ====================================  ==================

plus clearing the z-buffer (4) and accumulator (S) per target and lane, and the pyramid
(levels ≥ 1, a third of the pixels, S per pixel). Each kernel has a float64 NumPy twin of
the same name in :mod:`vsynth.splat_twins`.
"""

import functools
from typing import Any

import warp as wp

from .transfer import mat34d

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time

# Positions are clamped to this margin outside the output: still off it, and within int32;
# a pixel that takes no part is put at _NONE, further out.
_MARGIN = 4.0
_NONE = -8.0


@wp.kernel
def transform_pixels(
    mu: wp.array(dtype=wp.float32),  # (N,) μ of each source pixel (Eq. 11), row-major
    conf: wp.array(dtype=wp.float32),  # (N,) confidence in [0, 1], or (0,): all 1
    mats: wp.array(dtype=mat34d),  # (V,) [A | b] of each view (top rows of M^t or M^(t−1))
    weights: wp.array(dtype=wp.float32),  # (V,) view weights (1 − t, t)
    view: int,
    first: int,  # pixel index of thread 0
    width: wp.float64,  # source width
    out_w: wp.float32,  # output width and height
    out_h: wp.float32,
    u: wp.array(dtype=wp.float32),  # (N,) out: target column
    v: wp.array(dtype=wp.float32),  # (N,) out: target row
    z: wp.array(dtype=wp.float32),  # (N,) out: inverse depth μ/w in the virtual view
):
    n = first + wp.tid()
    fn = wp.float64(n)
    r = wp.floor((fn + wp.float64(0.5)) / width)  # exact for any n < 2^52
    c = fn - r * width
    m = mats[view]
    mun = mu[n]
    y = m * wp.vec4d(c, r, wp.float64(1.0), wp.float64(mun))  # Eq. 29: [A_t | b_t] [x; μ]
    iw = wp.float64(1.0) / y[2]
    x_t = wp.float32(y[0] * iw)
    y_t = wp.float32(y[1] * iw)
    zt = wp.float32(wp.float64(mun) * iw)  # μ/w ∝ inverse depth in the virtual view
    k = wp.float32(1.0)
    if conf.shape[0] > 0:
        k = conf[n]
    ok = (zt >= 0.0) and (y[2] > wp.float64(0.0)) and (k > 0.0) and (weights[view] > 0.0)
    ok = ok and wp.isfinite(x_t) and wp.isfinite(y_t) and wp.isfinite(zt)
    u[n] = wp.where(ok, wp.clamp(x_t, -_MARGIN, out_w + _MARGIN), _NONE)
    v[n] = wp.where(ok, wp.clamp(y_t, -_MARGIN, out_h + _MARGIN), _NONE)
    z[n] = wp.where(ok, zt, 0.0)


@wp.kernel
def splat_depth(
    u: wp.array(dtype=wp.float32),  # (N,) from transform_pixels
    v: wp.array(dtype=wp.float32),
    z: wp.array(dtype=wp.float32),
    first: int,
    out_w: int,
    out_h: int,
    zbuf: wp.array(dtype=wp.float32),  # (out_h·out_w,) in/out: nearest inverse depth, 0: none
):
    """Each source claims the target pixel it lands in (the nearest, ``round(x(t))``)."""
    n = first + wp.tid()
    x = int(wp.floor(u[n] + 0.5))
    y = int(wp.floor(v[n] + 0.5))
    if x >= 0 and x < out_w and y >= 0 and y < out_h:
        wp.atomic_max(zbuf, y * out_w + x, z[n])


@wp.kernel
def merge_depth(
    zbuf: wp.array(dtype=wp.float32),  # (P,) in/out: the nearest of both lanes
    other: wp.array(dtype=wp.float32),  # (P,) the other lane's z-buffer
    first: int,
):
    n = first + wp.tid()
    zbuf[n] = wp.max(zbuf[n], other[n])


@functools.cache
def colour_kernels(channels: int):
    """The kernels that carry colour, for ``channels`` = C ≥ 1 interleaved channels.

    Accumulators and pyramid levels are arrays of ``vector(C + 1)``: C weighted colour sums
    (normalised colours on the pyramid) and the weight.
    """
    C = channels
    vec = wp.types.vector(length=C + 1, dtype=wp.float32)

    @wp.func
    def sample(level: wp.array(dtype=vec), w: int, h: int, x: float, y: float):
        """Bilinear value of a level at (x, y) in its pixels, clamped to its border."""
        x = wp.clamp(x, 0.0, float(w - 1))
        y = wp.clamp(y, 0.0, float(h - 1))
        x0 = wp.min(int(x), w - 2)
        y0 = wp.min(int(y), h - 2)
        x0 = wp.max(x0, 0)
        y0 = wp.max(y0, 0)
        x1 = wp.min(x0 + 1, w - 1)
        y1 = wp.min(y0 + 1, h - 1)
        ax = x - float(x0)
        ay = y - float(y0)
        top = (1.0 - ax) * level[y0 * w + x0] + ax * level[y0 * w + x1]
        bottom = (1.0 - ax) * level[y1 * w + x0] + ax * level[y1 * w + x1]
        return (1.0 - ay) * top + ay * bottom

    @wp.kernel(module="unique")
    def splat_colour(
        u: wp.array(dtype=wp.float32),  # (N,) from transform_pixels
        v: wp.array(dtype=wp.float32),
        z: wp.array(dtype=wp.float32),
        image: wp.array(dtype=Any),  # (N·C,) uint8 | float32, interleaved channels
        conf: wp.array(dtype=wp.float32),  # (N,) or (0,): all 1
        weights: wp.array(dtype=wp.float32),  # (V,) view weights
        view: int,
        first: int,
        out_w: int,
        out_h: int,
        tolerance: float,  # relative: a contribution counts if z·(1 + tolerance) >= nearest
        zbuf: wp.array(dtype=wp.float32),  # (P,) merged z-buffer
        acc: wp.array(dtype=vec),  # (P,) in/out accumulator
    ):
        n = first + wp.tid()
        fx = wp.floor(u[n])
        fy = wp.floor(v[n])
        ax = u[n] - fx
        ay = v[n] - fy
        x0 = int(fx)
        y0 = int(fy)
        if x0 < -1 or y0 < -1 or x0 >= out_w or y0 >= out_h:
            return
        q = weights[view]
        if conf.shape[0] > 0:
            q = q * conf[n]
        col = vec()
        for k in range(C):
            col[k] = q * wp.float32(image[C * n + k])
        col[C] = q
        near = z[n] * (1.0 + tolerance)
        bx = 1.0 - ax
        by = 1.0 - ay
        left = x0 >= 0 and bx > 0.0
        right = x0 + 1 < out_w and ax > 0.0
        i = y0 * out_w + x0
        if y0 >= 0 and by > 0.0:
            if left and near >= zbuf[i]:
                wp.atomic_add(acc, i, (bx * by) * col)
            if right and near >= zbuf[i + 1]:
                wp.atomic_add(acc, i + 1, (ax * by) * col)
        if y0 + 1 < out_h and ay > 0.0:
            j = i + out_w
            if left and near >= zbuf[j]:
                wp.atomic_add(acc, j, (bx * ay) * col)
            if right and near >= zbuf[j + 1]:
                wp.atomic_add(acc, j + 1, (ax * ay) * col)

    @wp.kernel(module="unique")
    def pull_accumulated(
        acc_a: wp.array(dtype=vec),  # (h0·w0,) accumulator of lane A
        acc_b: wp.array(dtype=vec),  # (h0·w0,) of lane B (read only if lanes == 2)
        lanes: int,
        w0: int,
        h0: int,
        w1: int,
        level1: wp.array(dtype=vec),  # (h1·w1,) out: mean colour of the reached children, weight
    ):
        n = wp.tid()
        r = n / w1
        c = n - r * w1
        total = vec()
        for dy in range(2):
            for dx in range(2):
                x = 2 * c + dx
                y = 2 * r + dy
                if x < w0 and y < h0:
                    a = acc_a[y * w0 + x]
                    if lanes > 1:
                        a = a + acc_b[y * w0 + x]
                    if a[C] > 0.0:  # reached: its normalised colour, weight 1
                        a = a / a[C]
                        total = total + a
        out = vec()
        if total[C] > 0.0:
            out = total / total[C]
        out[C] = wp.min(total[C], 1.0)
        level1[n] = out

    @wp.kernel(module="unique")
    def pull(
        fine: wp.array(dtype=vec),  # (hf·wf,) colour, weight in [0, 1]
        wf: int,
        hf: int,
        wc: int,
        coarse: wp.array(dtype=vec),  # (hc·wc,) out: weighted mean colour, min(1, Σ weight)
    ):
        n = wp.tid()
        r = n / wc
        c = n - r * wc
        total = vec()
        for dy in range(2):
            for dx in range(2):
                x = 2 * c + dx
                y = 2 * r + dy
                if x < wf and y < hf:
                    a = fine[y * wf + x]
                    w = a[C]
                    a[C] = 1.0
                    total = total + w * a
        out = vec()
        if total[C] > 0.0:
            out = total / total[C]
        out[C] = wp.min(total[C], 1.0)
        coarse[n] = out

    @wp.kernel(module="unique")
    def push(
        coarse: wp.array(dtype=vec),  # (hc·wc,) filled
        wc: int,
        hc: int,
        wf: int,
        fine: wp.array(dtype=vec),  # (hf·wf,) in/out: w·colour + (1 − w)·coarse, weight 1
    ):
        n = wp.tid()
        r = n / wf
        c = n - r * wf
        up = sample(coarse, wc, hc, 0.5 * float(c) - 0.25, 0.5 * float(r) - 0.25)
        a = fine[n]
        w = a[C]
        a = w * a + (1.0 - w) * up
        a[C] = 1.0
        fine[n] = a

    @wp.kernel(module="unique")
    def resolve(
        acc_a: wp.array(dtype=vec),  # (P,) accumulators, as in pull_accumulated
        acc_b: wp.array(dtype=vec),
        lanes: int,
        level1: wp.array(dtype=vec),  # (h1·w1,) filled pyramid level 1 (read if fill)
        w1: int,
        h1: int,
        fill: int,
        first: int,
        out_w: int,
        offset: float,  # 0.5 for integer outputs (rounding), 0 for float
        lo: float,  # output range
        hi: float,
        out: wp.array(dtype=Any),  # (P·C,) out, interleaved channels, the input's dtype
    ):
        n = first + wp.tid()
        a = acc_a[n]
        if lanes > 1:
            a = a + acc_b[n]
        if a[C] > 0.0:
            a = a / a[C]
        elif fill != 0:
            r = n / out_w
            c = n - r * out_w
            a = sample(level1, w1, h1, 0.5 * float(c) - 0.25, 0.5 * float(r) - 0.25)
        for k in range(C):
            out[C * n + k] = out.dtype(wp.clamp(a[k] + offset, lo, hi))

    return type(
        f"ColourKernels{C}",
        (),
        dict(
            vec=vec, splat_colour=splat_colour, pull_accumulated=pull_accumulated, pull=pull, push=push, resolve=resolve
        ),
    )
