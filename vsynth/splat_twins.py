"""Float64 NumPy twins of the splatting kernels (``vsynth.kernels.splatting``), same names.

They define what the kernels compute; the tests compare kernel and twin on random inputs.
Flat arrays as the kernels see them: a source of N = H·W pixels row-major, a target of
P = out_h·out_w pixels; accumulators and pyramid levels ``(P, C + 1)`` (colour, weight).
"""

from __future__ import annotations

import numpy as np

MARGIN = 4.0  # kernels/splatting.py _MARGIN, _NONE
NONE = -8.0


def transform_pixels(mu, conf, m, weight, width: int, out_shape) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Target positions and inverse depths of every source pixel → u, v, z (N,) each.

    mu : (N,) μ; conf : (N,) or None; m : (3, 4) ``[A | b]``; weight : the view's weight;
    width : source width; out_shape : (out_h, out_w). Positions are clipped to MARGIN px
    outside the output; u = v = NONE (and z = 0) marks a pixel that takes no part: μ < 0
    or not finite, behind the virtual camera, zero confidence or view weight.
    """
    mu = np.asarray(mu, np.float64)
    n = np.arange(mu.size)
    X = np.stack([n % width, n // width, np.ones(mu.size), mu])  # (4, N)
    y = np.asarray(m, np.float64) @ X  # Eq. 29
    with np.errstate(divide="ignore", invalid="ignore"):
        x_t, y_t, z = y[0] / y[2], y[1] / y[2], mu / y[2]
    k = np.ones(mu.size) if conf is None or len(conf) == 0 else np.asarray(conf, np.float64)
    ok = (z >= 0) & (y[2] > 0) & (k > 0) & (weight > 0) & np.isfinite(x_t) & np.isfinite(y_t) & np.isfinite(z)
    h, w = out_shape
    u = np.where(ok, np.clip(x_t, -MARGIN, w + MARGIN), NONE)
    v = np.where(ok, np.clip(y_t, -MARGIN, h + MARGIN), NONE)
    return u, v, np.where(ok, z, 0.0)


def _corners(u, v, z, out_shape):
    """The 4 target pixels around each source: (index, in-bounds, distance x, distance y)
    for the corners (0, 0), (1, 0), (0, 1), (1, 1)."""
    h, w = out_shape
    x0, y0 = np.floor(u), np.floor(v)
    ax, ay = u - x0, v - y0
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    for dy in (0, 1):
        for dx in (0, 1):
            x, y = x0 + dx, y0 + dy
            inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
            yield np.where(inside, y * w + x, 0), inside, np.abs(ax - dx), np.abs(ay - dy)


def splat_depth(u, v, z, out_shape) -> np.ndarray:
    """Nearest inverse depth per target pixel over the sources that land in it (whose
    nearest target pixel it is) → (P,), 0 where none."""
    h, w = out_shape
    x, y = np.floor(np.asarray(u) + 0.5).astype(np.int64), np.floor(np.asarray(v) + 0.5).astype(np.int64)
    inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    zbuf = np.zeros(h * w)
    np.maximum.at(zbuf, (y * w + x)[inside], np.asarray(z, np.float64)[inside])
    return zbuf


def merge_depth(zbuf, other) -> np.ndarray:
    return np.maximum(zbuf, other)


def splat_colour(u, v, z, image, conf, weight, out_shape, tolerance: float, zbuf) -> np.ndarray:
    """Bilinear, weighted colour of the contributions within the soft z-buffer's tolerance
    → (P, C + 1): Σ q·colour and Σ q, q = bilinear weight × view weight × confidence.

    image : (N, C) source colours.
    """
    image = np.asarray(image, np.float64).reshape(len(z), -1)
    k = np.ones(len(z)) if conf is None or len(conf) == 0 else np.asarray(conf, np.float64)
    col = np.column_stack([image, np.ones(len(z))]) * (weight * k)[:, None]
    acc = np.zeros((out_shape[0] * out_shape[1], col.shape[1]))
    for i, inside, ex, ey in _corners(u, v, z, out_shape):
        bilinear = (1 - ex) * (1 - ey)
        keep = inside & (bilinear > 0) & (z * (1 + tolerance) >= zbuf[i])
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


def pull_accumulated(acc, shape) -> np.ndarray:
    """Level 1 of the pyramid from the (summed) accumulators of level ``shape`` (h0, w0):
    mean normalised colour of the reached children (weight 1 each)."""
    blocks, present = _children(np.asarray(acc, np.float64), shape)
    reached = present & (blocks[..., -1] > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        colour = np.where(reached[..., None], blocks[..., :-1] / blocks[..., -1:], 0.0)
    return _mean(colour, reached.astype(np.float64))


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


def resolve(acc, level1, level1_shape, fill: bool, out_shape, dtype) -> np.ndarray:
    """The output image (out_h, out_w, C): normalised colour where reached, else the filled
    level 1 sampled there (or 0 without fill); rounded and clipped to [0, 255] for uint8."""
    acc = np.asarray(acc, np.float64)
    reached = acc[:, -1] > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        colour = np.where(reached[:, None], acc[:, :-1] / acc[:, -1:], 0.0)
    if fill:
        colour[~reached] = _up(level1, level1_shape, out_shape)[~reached, :-1]
    if np.dtype(dtype) == np.uint8:
        colour = np.floor(np.clip(colour + 0.5, 0, 255))
    return colour.reshape(*out_shape, -1).astype(dtype)


def pyramid_shapes(shape) -> list[tuple[int, int]]:
    """Level shapes from ``shape`` (level 0) halving (rounded up) down to 1 × 1."""
    shapes = [tuple(shape)]
    while shapes[-1] != (1, 1):
        h, w = shapes[-1]
        shapes.append(((h + 1) // 2, (w + 1) // 2))
    return shapes


def fill_pyramid(acc, shape) -> np.ndarray:
    """Push–pull over the pyramid of accumulators ``acc`` (level 0 of ``shape``) → the
    filled level 1 (h1·w1, S), what :func:`resolve` samples."""
    shapes = pyramid_shapes(shape)
    if len(shapes) == 1:
        return np.zeros((1, np.asarray(acc).shape[1]))
    levels = [pull_accumulated(acc, shapes[0])]
    for k in range(1, len(shapes) - 1):
        levels.append(pull(levels[-1], shapes[k]))
    for k in range(len(levels) - 2, -1, -1):
        levels[k] = push(levels[k + 1], shapes[k + 2], levels[k], shapes[k + 1])
    return levels[0]


def render(sources, out_shape, tolerance: float, fill: bool, dtype) -> np.ndarray:
    """The whole frame from splat positions: ``sources`` a list of (u, v, z, image (N, C),
    conf or None, weight) per view, as :func:`transform_pixels` gives them → the image
    (out_h, out_w, C) of ``dtype`` (what ``RenderPlan`` computes, in float64)."""
    zbuf = np.zeros(out_shape[0] * out_shape[1])
    for u, v, z, *_ in sources:
        zbuf = merge_depth(zbuf, splat_depth(u, v, z, out_shape))
    acc = sum(splat_colour(u, v, z, img, conf, wt, out_shape, tolerance, zbuf) for u, v, z, img, conf, wt in sources)
    shapes = pyramid_shapes(out_shape)
    level1 = fill_pyramid(acc, out_shape) if fill else np.zeros((1, acc.shape[1]))
    return resolve(acc, level1, shapes[1] if len(shapes) > 1 else (1, 1), fill, out_shape, dtype)
