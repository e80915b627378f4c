"""Float64 NumPy twins of the dense-matching kernels (``kernels/matching.py``), same names.

They take and return the kernels' flat arrays (padded grid ``Hp*Wp``, row-padded grid
``H*Wp``, cost volumes ``H*Wp*Dp`` with d fastest; see the kernel module) and define what the
kernels compute; ``tests/test_matching.py`` compares the two on random inputs.
:func:`sgm_aggregate` is the twin of the whole aggregation that :mod:`vsynth.matching`
orchestrates front by front.
"""

from __future__ import annotations

import numpy as np

from vsynth.kernels.matching import BIG, BLOCK, COST_SCALE  # noqa: F401 (BLOCK: see pack_block)


def sweep_origin(prior, width: int, height: int, pad: int, A, e):
    """``A x + μ₀ e`` at the clamped pixel of each padded-grid position → 3 × (Hp*Wp,)."""
    wpad, hpad = width + 2 * pad, height + 2 * pad
    r, c = np.divmod(np.arange(wpad * hpad), wpad)
    u, v = np.clip(c - pad, 0, width - 1), np.clip(r - pad, 0, height - 1)
    x = np.stack([u, v, np.ones_like(u)], axis=1).astype(np.float64)  # (Np,3)
    y = x @ np.asarray(A, np.float64).T + np.asarray(prior, np.float64)[v * width + u, None] * np.asarray(e)
    return y[:, 0], y[:, 1], y[:, 2]  # Eq. 11


def pack_block(block, count: int, first: int, planes: int, cost):
    """``cost[n·Dp + first + t] ← block[t·N + n]`` for the BLOCK planes of a block → cost (copy)."""
    cost = np.array(cost, copy=True)
    cost.reshape(count, planes)[:, first : first + BLOCK] = np.asarray(block).reshape(BLOCK, count).T
    return cost


def bilinear(image, width: int, height: int, u, v):
    """Bilinear sample of a flat (Hb*Wb,) image at (u, v), clamped inside."""
    image = np.asarray(image, np.float64)
    uc, vc = np.clip(u, 0, width - 1), np.clip(v, 0, height - 1)
    c0, r0 = np.floor(uc).astype(np.int64), np.floor(vc).astype(np.int64)
    c1, r1 = np.minimum(c0 + 1, width - 1), np.minimum(r0 + 1, height - 1)
    fu, fv = uc - c0, vc - r0
    top = image[r0 * width + c0] * (1 - fu) + image[r0 * width + c1] * fu
    bottom = image[r1 * width + c0] * (1 - fu) + image[r1 * width + c1] * fu
    return top * (1 - fv) + bottom * fv


def sweep_sample(y_u, y_v, y_w, e, delta: float, image, width: int, height: int, margin: float):
    """View b at the candidates ``dehom(y + δ e)`` (its border up to ``margin`` px outside),
    −1 beyond that or behind its camera → (Np,)."""
    qw = np.asarray(y_w, np.float64) + delta * e[2]
    ok = qw > 0
    s = np.where(ok, 1.0 / np.where(ok, qw, 1.0), 0.0)
    u = (np.asarray(y_u, np.float64) + delta * e[0]) * s
    v = (np.asarray(y_v, np.float64) + delta * e[1]) * s
    inside = ok & (u >= -margin) & (u <= width - 1 + margin) & (v >= -margin) & (v <= height - 1 + margin)
    return np.where(inside, bilinear(image, width, height, u, v), -1.0)


def box_rows(radius: int, warped, image):
    """Horizontal window sums of w, w², w·I and of the taps outside view b → 4 × (Np,).

    The first and last R entries are 0 (the kernel leaves them untouched)."""
    w = np.asarray(warped, np.float64)
    i = np.asarray(image, np.float64)
    kernel = np.ones(2 * radius + 1)
    out = []
    for x in (w, w * w, w * i, (w < 0).astype(np.float64)):
        s = np.zeros_like(x)
        s[radius : len(x) - radius] = np.convolve(x, kernel, mode="valid")
        out.append(s)
    return tuple(out)


def _vertical(radius: int, s, wpad: int, rows: int):
    """Vertical window sums at the row-padded positions n (padded index n + R·Wp) → (H*Wp,)."""
    s = np.asarray(s, np.float64)
    n = np.arange(rows * wpad) + radius * wpad
    return sum(s[n + t * wpad] for t in range(-radius, radius + 1))


def window_stats(radius: int, s_w, s_ww, wpad: int, rows: int):
    """Window mean and variance from the horizontal sums of I and I² → 2 × (H*Wp,)."""
    inv_n = 1.0 / (2 * radius + 1) ** 2
    mean = _vertical(radius, s_w, wpad, rows) * inv_n
    return mean, np.maximum(_vertical(radius, s_ww, wpad, rows) * inv_n - mean**2, 0.0)


def zncc_cost(radius: int, s_w, s_ww, s_wi, s_bad, mean_a, var_a, wpad: int, eps2: float):
    """The quantised cost ``round(COST_SCALE · min(1 − ZNCC, 1))`` of one plane → (H*Wp,) int.

    ``ZNCC = cov / sqrt((var_a + ε²)(var_w + ε²))``; COST_SCALE where a tap is outside view b."""
    rows = len(mean_a) // wpad
    inv_n = 1.0 / (2 * radius + 1) ** 2
    mw = _vertical(radius, s_w, wpad, rows) * inv_n
    vw = np.maximum(_vertical(radius, s_ww, wpad, rows) * inv_n - mw**2, 0.0)
    cov = _vertical(radius, s_wi, wpad, rows) * inv_n - np.asarray(mean_a, np.float64) * mw
    rho = cov / np.sqrt((np.asarray(var_a, np.float64) + eps2) * (vw + eps2))
    value = COST_SCALE * np.minimum(1.0 - rho, 1.0)
    value = np.where(_vertical(radius, s_bad, wpad, rows) > 0, COST_SCALE, value)
    return np.floor(value + 0.5).astype(np.int64)


def sgm_step(cost, base, pixel_stride, slot_shift, planes, p1, L_prev, m_prev, jumps):
    """One front of one path → L of slots 1…K as (K, Dp); K = len(m_prev) − 2, L buffers of
    K + 2 slots of Dp entries, ``jumps`` (K,) the P2 of the front's pixels."""
    K = len(m_prev) - 2
    k = np.arange(K)
    p = base + k * pixel_stride  # (K,)
    slot = k + 1 + slot_shift
    prev = np.asarray(L_prev, np.int64).reshape(K + 2, planes)[slot]  # (K,Dp)
    big = np.full((K, 1), BIG)
    lo = np.concatenate([big, prev[:, :-1]], axis=1)
    hi = np.concatenate([prev[:, 1:], big], axis=1)
    m = np.asarray(m_prev, np.int64)[slot][:, None]
    jump = np.asarray(jumps, np.float64).astype(np.int64)[:, None]
    best = np.minimum(np.minimum(prev, np.minimum(lo, hi) + p1), m + jump)
    C = np.asarray(cost, np.int64)[p[:, None] * planes + np.arange(planes)[None, :]]
    return C + best - m


def sgm_front_min(L, planes, K, base, pixel_stride, next_base, prev_offset, pad_offset, image, p1, p2, tau, S):
    """Close a front: (its minima (K,), S with the front added, the next front's P2 (K,))."""
    front = np.asarray(L, np.int64).reshape(-1, planes)[1 : K + 1]  # (K,Dp)
    p = base + np.arange(K) * pixel_stride
    S = np.asarray(S, np.int64).copy()
    index = (p[:, None] * planes + np.arange(planes)[None, :]).ravel()
    S[index] = (S[index] + front.ravel()) % 65536  # uint16 storage
    image = np.asarray(image, np.float64)
    q = next_base + np.arange(K) * pixel_stride + pad_offset
    g = np.abs(image[q] - image[q + prev_offset])
    jumps = p1 + np.trunc((p2 - p1) / (1.0 + g / tau))  # P2 adapted to the gradient
    return front.min(axis=1), S, jumps


def sgm_scanline(cost, image, dr: int, dc: int, p1: int, p2: int, tau: float):
    """One aggregation path, the plain way: ``cost`` (H, W, D) int, ``image`` (H, W) float →
    L (H, W, D) int, ``L(p, d) = C(p, d) + min(L(p', d), L(p', d ± 1) + P1, min L(p') + P2(p))
    − min L(p')``, p' = p − (dr, dc), L = C where p' is outside the image,
    ``P2(p) = P1 + (P2 − P1) / (1 + |I(p) − I(p')| / τ)`` (truncated)."""
    C = np.asarray(cost, np.int64)
    H, W, D = C.shape
    image = np.asarray(image, np.float64)
    L = np.zeros_like(C)
    for r in range(H) if dr >= 0 else range(H - 1, -1, -1):
        for c in range(W) if dc >= 0 else range(W - 1, -1, -1):
            pr, pc = r - dr, c - dc
            if not (0 <= pr < H and 0 <= pc < W):
                L[r, c] = C[r, c]
                continue
            prev = L[pr, pc]
            m = prev.min()
            jump = p1 + int(np.trunc((p2 - p1) / (1.0 + abs(image[r, c] - image[pr, pc]) / tau)))
            up = np.concatenate([prev[1:], [BIG]])
            down = np.concatenate([[BIG], prev[:-1]])
            L[r, c] = C[r, c] + np.minimum(np.minimum(prev, np.minimum(up, down) + p1), m + jump) - m
    return L


def sgm_aggregate(cost, image, directions, p1: int, p2: int, tau: float):
    """Semi-global aggregation: S (H, W, D) = the sum over the paths ``directions`` ((dr, dc)
    pairs) of :func:`sgm_scanline`."""
    return sum(sgm_scanline(cost, image, dr, dc, p1, p2, tau) for dr, dc in directions)


def select_winner(S, cost, planes: int):
    """Integer winner, parabola refinement, best and second-best S → 4 × (N,)."""
    S = np.asarray(S, np.float64).reshape(-1, planes)
    cost = np.asarray(cost, np.float64).reshape(-1, planes)
    n = np.arange(len(S))
    kb = np.argmin(S, axis=1)
    best = S[n, kb]
    far = np.abs(np.arange(planes)[None, :] - kb[:, None]) > 2
    second = np.where(far, S, BIG).min(axis=1)
    lo = cost[n, np.maximum(kb - 1, 0)]  # parabola on the raw cost curve
    hi = cost[n, np.minimum(kb + 1, planes - 1)]
    curvature = lo - 2 * cost[n, kb] + hi
    inner = (kb > 0) & (kb < planes - 1) & (curvature > 0)
    shift = np.where(inner, (lo - hi) / (2 * np.where(inner, curvature, 1.0)), 0.0)
    return kb + np.clip(shift, -0.5, 0.5), best, second, cost[n, kb]


def winner_structure(k_best, s_best, s_second, var_a, prior, width, pad, delta_mu, planes, texture2, distinct_full):
    """μ = μ₀ + k̂ Δμ and the confidence of the match (distinctiveness × texture) → 2 × (H*W,)."""
    prior = np.asarray(prior, np.float64)
    r, c = np.divmod(np.arange(len(prior)), width)
    q = r * (width + 2 * pad) + c + pad
    kb = np.asarray(k_best, np.float64)[q]
    mu = prior + kb * delta_mu
    distinct = 1.0 - np.asarray(s_best, np.float64)[q] / np.maximum(np.asarray(s_second, np.float64)[q], 1.0)
    var = np.asarray(var_a, np.float64)[q]
    value = np.clip(distinct / distinct_full, 0.0, 1.0) * var / (var + texture2)
    inside = (kb > 0.5) & (kb < planes - 1.5)
    return mu, np.where(inside, value, 0.0)


def lr_check(mu_a, width_a, A, e, mu_b, width_b, height_b, A_back, e_back, tolerance, confidence):
    """Left–right consistency: x_a → x_b with μ_a, μ_b read at the nearest pixel of x_b, back
    to view a → (confidence, 0 where the distance exceeds ``tolerance``; the distance, −1
    where x_b is outside view b)."""
    mu_a = np.asarray(mu_a, np.float64)
    r, c = np.divmod(np.arange(len(mu_a)), width_a)
    x = np.stack([c, r, np.ones_like(c)], axis=1).astype(np.float64)
    q = x @ np.asarray(A).T + mu_a[:, None] * np.asarray(e)  # Eq. 11
    ok = q[:, 2] > 0
    s = np.where(ok, 1.0 / np.where(ok, q[:, 2], 1.0), 0.0)
    u, v = q[:, 0] * s, q[:, 1] * s
    cu = np.floor(np.clip(u, -1, width_b) + 0.5).astype(np.int64)
    rv = np.floor(np.clip(v, -1, height_b) + 0.5).astype(np.int64)
    inside = ok & (cu >= 0) & (cu < width_b) & (rv >= 0) & (rv < height_b)
    mb = np.asarray(mu_b, np.float64)[np.clip(rv, 0, height_b - 1) * width_b + np.clip(cu, 0, width_b - 1)]
    back = np.stack([u, v, np.ones_like(u)], axis=1) @ np.asarray(A_back).T + mb[:, None] * np.asarray(e_back)
    okb = back[:, 2] > 0
    sb = np.where(okb, 1.0 / np.where(okb, back[:, 2], 1.0), 0.0)
    err = np.hypot(back[:, 0] * sb - c, back[:, 1] * sb - r)
    valid = inside & okb
    conf = np.where(valid & (err <= tolerance), np.asarray(confidence, np.float64), 0.0)
    return conf, np.where(valid, err, -1.0)


# ---------------------------------------------------------------- kernels/pyramid.py


def grey_from_channels(image, channels: int, scale: float):
    """Grey (luma weights 0.299, 0.587, 0.114 on the first three channels) → (H*W,)."""
    x = np.asarray(image, np.float64).reshape(-1, channels)
    grey = x[:, 0] if channels == 1 else x[:, :3] @ np.array([0.299, 0.587, 0.114])
    return grey * scale


def pad_replicate(image, width: int, height: int, pad: int):
    """Borders replicated by ``pad`` pixels → ((H+2R)*(W+2R),)."""
    return np.pad(np.asarray(image, np.float64).reshape(height, width), pad, mode="edge").ravel()


def downsample2(image, width: int, coarse_width: int):
    """2×2 block means → ((H//2)*(W//2),)."""
    x = np.asarray(image, np.float64).reshape(-1, width)
    h = x.shape[0] // 2
    x = x[: 2 * h, : 2 * coarse_width]
    return (0.25 * (x[0::2, 0::2] + x[0::2, 1::2] + x[1::2, 0::2] + x[1::2, 1::2])).ravel()


def upsample_prior(coarse, coarse_width: int, coarse_height: int, width: int, height: int, offset: float):
    """Bilinear at the coarse point ((c − 0.5)/2, (r − 0.5)/2) of each pixel, plus offset → (H*W,)."""
    r, c = np.divmod(np.arange(width * height), width)
    u = np.clip((c - 0.5) * 0.5, 0, coarse_width - 1)
    v = np.clip((r - 0.5) * 0.5, 0, coarse_height - 1)
    return bilinear(coarse, coarse_width, coarse_height, u, v) + offset


def to_float64(image):
    """The float32 image as float64 → (N,)."""
    return np.asarray(image, np.float32).astype(np.float64)
