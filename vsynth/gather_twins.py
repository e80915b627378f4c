"""Float64 NumPy twins of the gathering kernels (``vsynth.kernels.gathering``), same names.

Flat arrays as the kernels see them (:mod:`vsynth.splat_twins`): sources of N = H·W pixels
row-major, a target of P = out_h·out_w pixels; the inverse-depth accumulator ``(P, 2)``
(Σ weight·z, Σ weight), the colour accumulator ``(P, C + 1)`` that ``normalise`` reads.
"""

from __future__ import annotations

import numpy as np

from .exposure import vignetting as falloff
from .splat_twins import _corners, fill_holes, merge_depth, normalise, push_pull, pyramid_shapes, splat_depth

#: Keys's cubic convolution parameter (−0.5: Catmull–Rom, which reproduces quadratics).
KEYS_A = -0.5


def splat_inverse_depth(u, v, z, q, out_shape, tolerance: float, zbuf) -> np.ndarray:
    """Σ bilinear weight × q × z and Σ bilinear weight × q per target pixel, over the
    contributions within ``tolerance`` of its nearest inverse depth (the soft z-buffer of
    ``splat_colour``) → (P, 2)."""
    z = np.asarray(z, np.float64)
    q = np.asarray(q, np.float64)
    acc = np.zeros((out_shape[0] * out_shape[1], 2))
    near = z * (1.0 + tolerance)
    for idx, inside, dx, dy in _corners(u, v, z, out_shape):
        ok = inside & (near >= zbuf[idx])
        w = (1.0 - dx) * (1.0 - dy) * q
        np.add.at(acc, idx[ok], np.stack([w * z, w], 1)[ok])
    return acc


def keys(s) -> np.ndarray:
    """Keys's cubic weights of the 4 taps at offsets −1, 0, 1, 2 for fractions s → (…, 4)."""
    s = np.asarray(s, np.float64)[..., None]
    d = np.abs(s - np.array([-1.0, 0.0, 1.0, 2.0]))
    a = KEYS_A
    near = ((a + 2) * d - (a + 3)) * d * d + 1
    far = ((a * d - 5 * a) * d + 8 * a) * d - 4 * a
    return np.where(d <= 1, near, np.where(d < 2, far, 0.0))


def bicubic(image, shape, x, y) -> np.ndarray:
    """``image`` (N, C) of ``shape`` (H, W) at (x, y) (within the image) by Keys's cubic
    convolution, taps beyond the border clamped to it → (M, C)."""
    H, W = shape
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    wx, wy = keys(x - x0), keys(y - y0)
    out = np.zeros((len(x), image.shape[1]))
    for j in range(4):
        r = np.clip(y0 - 1 + j, 0, H - 1)
        for i in range(4):
            c = np.clip(x0 - 1 + i, 0, W - 1)
            out += (wy[:, j] * wx[:, i])[:, None] * image[r * W + c]
    return out


def gather_colour(zacc, out_shape, views, inverses, weights, tolerance: float, top: float, vignetting=None):
    """The colour accumulator of the output, gathered: per output pixel its mean inverse
    depth z (``zacc``, (P, 2)), and per view the point [x; 1; μ] ≅ inverse · [x_t; 1; z]
    (``inverses``: (V, 4, 4), the inverses of [M^t or M^(t−1) | 0 0 0 1]), sampled there by
    :func:`bicubic` if it lies in the view, 1/V at it and the view's gain and offset applied,
    with weight view weight × the confidence of its nearest pixel — kept where that pixel's
    μ agrees with μ to within ``tolerance`` (relative; the view sees this point, not an
    occluder); a pixel no view agrees on stays 0 (a hole). ``views``: (image (N, C), μ (N,),
    conf (N,), (H, W), gain (C,), offset (C,)) each; a clipped colour channel of its nearest
    pixel (``top`` or more) gives at least ``top`` / V of the output. → (P, C + 1)."""
    h, w = out_shape
    P = h * w
    C = views[0][0].shape[1]
    colour = min(C, 3)
    rows, cols = np.divmod(np.arange(P), w)
    reached = zacc[:, 1] > 0
    z = np.where(reached, zacc[:, 0] / np.where(reached, zacc[:, 1], 1.0), 0.0)
    lens_out = np.ones(P) if vignetting is None else falloff(vignetting, out_shape, cols, rows)
    acc = np.zeros((P, C + 1))
    for (image, mu, conf, shape, gain, offset), inverse, weight in zip(views, inverses, weights):
        H, W = shape
        X = np.asarray(inverse, np.float64) @ np.stack([cols, rows, np.ones(P), z])
        with np.errstate(divide="ignore", invalid="ignore"):
            xs, ys, mus = X[0] / X[2], X[1] / X[2], X[3] / X[2]
        seen = reached & (X[2] > 0) & (xs >= 0) & (xs <= W - 1) & (ys >= 0) & (ys <= H - 1) & (weight > 0)
        xs, ys = np.where(seen, xs, 0.0), np.where(seen, ys, 0.0)
        nearest = np.floor(ys + 0.5).astype(np.int64) * W + np.floor(xs + 0.5).astype(np.int64)
        raw = bicubic(np.asarray(image, np.float64), shape, xs, ys)
        s = np.ones(P) if vignetting is None else 1.0 / falloff(vignetting, shape, xs, ys)
        scale = np.where(np.arange(C) < colour, 1.0, 0.0)[None, :] * (s[:, None] - 1.0) + 1.0
        value = np.asarray(gain, np.float64) * scale * raw + np.asarray(offset, np.float64)
        clipped = (np.asarray(image, np.float64)[nearest] >= top) & (np.arange(C) < colour)[None, :]
        value = np.where(clipped, np.maximum(value, (top / lens_out)[:, None]), value)
        k = np.where(seen, weight * np.asarray(conf, np.float64)[nearest], 0.0)
        with np.errstate(invalid="ignore"):
            agree = np.abs(np.asarray(mu, np.float64)[nearest] - mus) <= tolerance * np.abs(mus)
        k = np.where(agree, k, 0.0)
        acc[:, :C] += k[:, None] * value
        acc[:, C] += k
    return acc


def render(sources, views, inverses, weights, out_shape, tolerance: float, visibility: float, fill: bool, dtype,
           vignetting=None, top: float = 255.0) -> np.ndarray:  # fmt: skip
    """The whole gathered frame: ``sources`` (u, v, z, q) per view as
    :func:`vsynth.splat_twins.transform_pixels` gives them; ``views``, ``inverses``,
    ``weights`` as :func:`gather_colour` takes them → the image (out_h, out_w, C) of
    ``dtype`` (what ``RenderPlan(resample="gather")`` computes, in float64)."""
    zbuf = np.zeros(out_shape[0] * out_shape[1])
    for u, v, z, _ in sources:
        zbuf = merge_depth(zbuf, splat_depth(u, v, z, out_shape))
    zacc = sum(splat_inverse_depth(u, v, z, q, out_shape, tolerance, zbuf) for u, v, z, q in sources)
    acc = gather_colour(zacc, out_shape, views, inverses, weights, visibility, top, vignetting)
    lens = None if vignetting is None else falloff(vignetting, out_shape, *np.divmod(np.arange(len(acc)),
                                                                                     out_shape[1])[::-1])  # fmt: skip
    image, level1, reached = normalise(acc, out_shape, dtype, lens)
    if not fill:
        return image
    shapes = pyramid_shapes(out_shape)[1:] or [(1, 1)]
    return fill_holes(reached, push_pull(level1, shapes), shapes[0], image, lens)
