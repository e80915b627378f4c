"""Float64 NumPy twins of the splatting kernels (``vsynth.kernels.splatting``), same names.

They define what the kernels compute; the tests compare kernel and twin on random inputs.
Flat arrays as the kernels see them: a source of N = H·W pixels row-major, a target of
P = out_h·out_w pixels; accumulators and pyramid levels ``(P, C + 1)`` (colour, weight).
"""

from __future__ import annotations

import numpy as np

MARGIN = 4.0  # kernels/splatting.py _MARGIN


def transform_pixels(mu, conf, m, weight, width: int, out_shape):
    """Target positions, inverse depths and weights of every source pixel → u, v, z, q (N,).

    mu : (N,) μ; conf : (N,) or None (all 1); m : (3, 4) ``[A | b]``; weight : the view's
    weight; width : source width; out_shape : (out_h, out_w). Positions are clipped to
    MARGIN px outside the output; z < 0 (or NaN) marks a pixel that takes no part: μ < 0,
    behind the virtual camera, zero confidence or view weight. q = weight × confidence.
    """
    mu = np.asarray(mu, np.float64)
    n = np.arange(mu.size)
    X = np.stack([n % width, n // width, np.ones(mu.size), mu])  # (4, N)
    y = np.asarray(m, np.float64) @ X  # Eq. 29
    k = weight * (np.ones(mu.size) if conf is None else np.asarray(conf, np.float64))
    h, w = out_shape
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.clip(y[0] / y[2], -MARGIN, w + MARGIN)
        v = np.clip(y[1] / y[2], -MARGIN, h + MARGIN)
        z = np.where(np.minimum(y[2], k) > 0, mu / y[2], -1.0)
    return u, v, z, k


def _valid(u, v, z) -> np.ndarray:
    """Sources that take part: z >= 0 and positions not NaN."""
    with np.errstate(invalid="ignore"):
        return (np.asarray(z) >= 0) & (np.asarray(u) >= -MARGIN) & (np.asarray(v) >= -MARGIN)


def _corners(u, v, z, out_shape):
    """The 4 target pixels around each source: (index, in-bounds, distance x, distance y)
    for the corners (0, 0), (1, 0), (0, 1), (1, 1)."""
    h, w = out_shape
    valid = _valid(u, v, z)
    u, v = np.where(valid, u, -MARGIN), np.where(valid, v, -MARGIN)
    x0, y0 = np.floor(u), np.floor(v)
    ax, ay = u - x0, v - y0
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    for dy in (0, 1):
        for dx in (0, 1):
            x, y = x0 + dx, y0 + dy
            inside = valid & (x >= 0) & (x < w) & (y >= 0) & (y < h)
            yield np.where(inside, y * w + x, 0), inside, np.abs(ax - dx), np.abs(ay - dy)


def splat_depth(u, v, z, out_shape) -> np.ndarray:
    """Nearest inverse depth per target pixel over the sources that land in it (whose
    nearest target pixel it is) → (P,), 0 where none."""
    h, w = out_shape
    valid = _valid(u, v, z)
    x = np.floor(np.where(valid, u, -MARGIN) + 0.5).astype(np.int64)
    y = np.floor(np.where(valid, v, -MARGIN) + 0.5).astype(np.int64)
    inside = valid & (x >= 0) & (x < w) & (y >= 0) & (y < h)
    zbuf = np.zeros(h * w)
    np.maximum.at(zbuf, (y * w + x)[inside], np.asarray(z, np.float64)[inside])
    return zbuf


def merge_depth(zbuf, other) -> np.ndarray:
    return np.maximum(zbuf, other)


def _colour_channels(channels: int) -> np.ndarray:
    """(C,) bool: the channels vignetting acts on (a fourth is alpha)."""
    return np.arange(channels) < min(channels, 3)


def splat_colour(u, v, z, q, image, out_shape, tolerance: float, zbuf, gain=1.0, offset=0.0,
                 vignetting=None, clipped_floor=None) -> np.ndarray:  # fmt: skip
    """Bilinear, weighted colour of the contributions within the soft z-buffer's tolerance
    → (P, C + 1): Σ w·q·colour and Σ w·q, w the bilinear weight, q the source's weight.

    image : (N, C) source colours; zbuf : (P,) the merged z-buffer; gain, offset : scalars or
    (C,), the colour splatted is gain·colour/V + offset (the view's exposure at t);
    vignetting : (N,) V at each source pixel (its colour channels), or None (1);
    clipped_floor : (N,) for a uint8 image, the least colour a clipped channel (255) splats
    (:func:`clipped_floor`), or None (no clipping).
    """
    z = np.asarray(z, np.float64)
    raw = np.asarray(image, np.float64).reshape(len(z), -1)
    image = raw
    if vignetting is not None:
        image = np.where(_colour_channels(image.shape[1]), image / np.asarray(vignetting, np.float64)[:, None], image)
    image = image * np.asarray(gain, np.float64) + offset
    if clipped_floor is not None:
        clipped = (raw >= 255.0) & _colour_channels(raw.shape[1])
        image = np.where(clipped, np.maximum(image, np.asarray(clipped_floor, np.float64)[:, None]), image)
    col = np.column_stack([image, np.ones(len(z))]) * np.asarray(q, np.float64)[:, None]
    acc = np.zeros((out_shape[0] * out_shape[1], col.shape[1]))
    for i, inside, ex, ey in _corners(u, v, z, out_shape):
        bilinear = (1 - ex) * (1 - ey)
        keep = inside & (z * (1 + tolerance) >= zbuf[i])
        np.add.at(acc, i[keep], bilinear[keep, None] * col[keep])
    return acc


def _children(level, shape):
    """(h', w', 4, S) the 2×2 children of each coarse pixel, and (h', w', 4) which exist."""
    h, w = shape
    hc, wc = (h + 1) // 2, (w + 1) // 2
    grid = np.zeros((2 * hc, 2 * wc, level.shape[1]))
    present = np.zeros((2 * hc, 2 * wc), bool)
    grid[:h, :w], present[:h, :w] = level.reshape(h, w, -1), True
    blocks = grid.reshape(hc, 2, wc, 2, -1).transpose(0, 2, 1, 3, 4).reshape(hc, wc, 4, -1)
    return blocks, present.reshape(hc, 2, wc, 2).transpose(0, 2, 1, 3).reshape(hc, wc, 4)


def _mean(colour, weight):
    """Weighted mean colour and min(1, Σ weight) per coarse pixel → (h'·w', S)."""
    total = weight.sum(-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(total[..., None] > 0, (weight[..., None] * colour).sum(-2) / total[..., None], 0.0)
    return np.concatenate([mean, np.minimum(total, 1.0)[..., None]], -1).reshape(-1, colour.shape[-1] + 1)


def _to_pixels(colour, dtype):
    if np.dtype(dtype) == np.uint8:
        return np.floor(np.clip(colour + 0.5, 0, 255)).astype(np.uint8)
    return colour.astype(dtype)


def _vignetted(colour, vignetting):
    """colour (P, C) × V (P,) on its colour channels, or as it is for None."""
    if vignetting is None:
        return colour
    return np.where(_colour_channels(colour.shape[1]), colour * np.asarray(vignetting, np.float64)[:, None], colour)


def normalise(acc, shape, dtype, vignetting=None):
    """The output's reached pixels and level 1 of the pyramid from the (summed)
    accumulators of the output ``shape`` (h0, w0) → (image (h0, w0, C) of ``dtype``, 0 where
    not reached, × ``vignetting`` ((h0·w0,) V of each output pixel, or None); level 1
    (h1·w1, C + 1): mean colour (without V) of the reached children, min(1, their count);
    reached (h1·w1,) uint8: bit 2·dy + dx set if child (dx, dy) was reached or is outside the
    output)."""
    acc = np.asarray(acc, np.float64)
    reached = acc[:, -1] > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        colour = np.where(reached[:, None], acc[:, :-1] / acc[:, -1:], 0.0)
    image = _to_pixels(_vignetted(colour, vignetting), dtype).reshape(*shape, -1)
    blocks, present = _children(np.column_stack([colour, reached]), shape)
    got = blocks[..., -1] > 0
    level1 = _mean(blocks[..., :-1], got.astype(np.float64))
    bits = ((got | ~present) * np.array([1, 2, 4, 8])).sum(-1).ravel().astype(np.uint8)
    return image, level1, bits


def pull(fine, shape) -> np.ndarray:
    """The next level of the pyramid from a level ``shape`` of colours and weights."""
    blocks, present = _children(np.asarray(fine, np.float64), shape)
    return _mean(blocks[..., :-1], np.where(present, blocks[..., -1], 0.0))


def sample(level, shape, x, y) -> np.ndarray:
    """Bilinear values of a level (h·w, S) at (x, y) (arrays), clamped to its border."""
    h, w = shape
    x, y = np.clip(x, 0, w - 1), np.clip(y, 0, h - 1)
    x0 = np.clip(np.minimum(np.floor(x), w - 2), 0, None).astype(np.int64)
    y0 = np.clip(np.minimum(np.floor(y), h - 2), 0, None).astype(np.int64)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    ax, ay = (x - x0)[:, None], (y - y0)[:, None]
    top = (1 - ax) * level[y0 * w + x0] + ax * level[y0 * w + x1]
    bottom = (1 - ax) * level[y1 * w + x0] + ax * level[y1 * w + x1]
    return (1 - ay) * top + ay * bottom


def _up(coarse, coarse_shape, shape):
    """The coarser level sampled at the centres of a level of ``shape``."""
    r, c = np.divmod(np.arange(shape[0] * shape[1]), shape[1])
    return sample(np.asarray(coarse, np.float64), coarse_shape, 0.5 * c - 0.25, 0.5 * r - 0.25)


def push(coarse, coarse_shape, fine, shape) -> np.ndarray:
    """A level filled from its filled coarser level: w·colour + (1 − w)·up(coarse), weight 1."""
    fine = np.asarray(fine, np.float64)
    w = fine[:, -1:]
    out = w * fine + (1 - w) * _up(coarse, coarse_shape, shape)
    out[:, -1] = 1.0
    return out


def fill_holes(reached, level1, level1_shape, image, vignetting=None):
    """``image`` (h0, w0, C) with every pixel whose bit in ``reached`` is clear set to the
    filled ``level1`` sampled at its centre (× ``vignetting``, (h0·w0,) V, or None)."""
    h0, w0 = image.shape[:2]
    bits = np.asarray(reached).reshape(level1_shape)
    r, c = np.divmod(np.arange(h0 * w0), w0)
    hole = (bits[r // 2, c // 2] >> (2 * (r % 2) + c % 2)) & 1 == 0
    out = image.reshape(h0 * w0, -1).copy()
    value = sample(np.asarray(level1, np.float64), level1_shape, 0.5 * c[hole] - 0.25, 0.5 * r[hole] - 0.25)
    out[hole] = _to_pixels(_vignetted(value[:, :-1], None if vignetting is None else vignetting[hole]), image.dtype)
    return out.reshape(image.shape)


def pyramid_shapes(shape) -> list[tuple[int, int]]:
    """Level shapes from ``shape`` (level 0) halving (rounded up) down to 1 × 1."""
    shapes = [tuple(shape)]
    while shapes[-1] != (1, 1):
        h, w = shapes[-1]
        shapes.append(((h + 1) // 2, (w + 1) // 2))
    return shapes


def push_pull(level1, shapes) -> np.ndarray:
    """Level 1 filled: pulled up to 1 × 1, pushed back down (``shapes`` of levels 1, 2, …)."""
    levels = [np.asarray(level1, np.float64)]
    for k in range(1, len(shapes)):
        levels.append(pull(levels[-1], shapes[k - 1]))
    for k in range(len(levels) - 2, -1, -1):
        levels[k] = push(levels[k + 1], shapes[k + 1], levels[k], shapes[k])
    return levels[0]


def clipped_floor(u, v, lens_at=None):
    """(N,) the least colour a clipped channel of a uint8 image splats from (u, v): 255 at each
    of its 4 target pixels, 255 / their least V (``lens_at(x, y)``: V of the output, or None:
    1)."""
    if lens_at is None:
        return np.full(len(np.atleast_1d(u)), 255.0)
    x0, y0 = np.floor(np.asarray(u, np.float64)), np.floor(np.asarray(v, np.float64))
    return 255.0 / np.min([lens_at(x0 + dx, y0 + dy) for dx in (0, 1) for dy in (0, 1)], axis=0)


def render(sources, out_shape, tolerance: float, fill: bool, dtype, vignetting=None, lens_at=None) -> np.ndarray:
    """The whole frame from splat positions: ``sources`` a list of (u, v, z, q, image (N, C))
    per view, as :func:`transform_pixels` gives them, optionally followed by the view's gain
    and offset (``vsynth.exposure.exposure_at``) and V at its pixels → the image (out_h, out_w,
    C) of ``dtype`` (what ``RenderPlan`` computes, in float64); vignetting: (out_h·out_w,) V
    of the output pixels, or None; lens_at: V of the output at (x, y) (for the clipped
    channels of uint8 images), or None (1)."""
    zbuf = np.zeros(out_shape[0] * out_shape[1])
    for u, v, z, *_ in sources:
        zbuf = merge_depth(zbuf, splat_depth(u, v, z, out_shape))

    clipping = np.dtype(dtype) == np.uint8  # a uint8 channel at 255 is clipped
    acc = sum(splat_colour(u, v, z, q, img, out_shape, tolerance, zbuf, *rest,
                           clipped_floor=clipped_floor(u, v, lens_at) if clipping else None)
              for u, v, z, q, img, *rest in sources)  # fmt: skip
    image, level1, reached = normalise(acc, out_shape, dtype, vignetting)
    if not fill:
        return image
    shapes = pyramid_shapes(out_shape)[1:] or [(1, 1)]
    return fill_holes(reached, push_pull(level1, shapes), shapes[0], image, vignetting)
