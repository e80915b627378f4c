"""Float64 NumPy twins of the completion and flow kernels (``kernels/completion.py``,
``kernels/flow.py``), same names; ``tests/test_completion.py`` and ``tests/test_fields.py``
compare the two on random inputs. Flat (H*W,) arrays as the kernels take them."""

from __future__ import annotations

import numpy as np

from vsynth.kernels.completion import SCAN_DIRECTIONS
from vsynth.planefit import transfer_rate


def _field_rate(mu, A, e) -> np.ndarray:
    """|dx_b/dμ| at every pixel of an (H, W) field of μ (:func:`vsynth.planefit.transfer_rate`)."""
    height, width = mu.shape
    r, c = np.divmod(np.arange(height * width), width)
    return transfer_rate(A, e, np.column_stack([c, r]).astype(np.float64), mu.ravel()).reshape(height, width)


def structure_jumps(mu, confident, width: int, height: int, A, e, threshold: float):
    """1 at a confident pixel whose 4-neighbour's μ differs by more than ``threshold`` px of
    transfer (|Δμ|·|dx_b/dμ| at the pixel) → (H*W,) int."""
    mu = np.asarray(mu, np.float64).reshape(height, width)
    rate = _field_rate(mu, A, e)
    big = np.zeros((height, width))
    pad = np.pad(mu, 1, mode="edge")
    for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        big = np.maximum(big, np.abs(pad[1 + dr : 1 + dr + height, 1 + dc : 1 + dc + width] - mu))
    return ((np.asarray(confident).reshape(height, width) != 0) & (big * rate > threshold)).astype(np.int64).ravel()


def isolated_matches(mu, confident, width: int, height: int, A, e, threshold: float, min_agree: int):
    """1 at a confident pixel with fewer than ``min_agree`` confident 8-neighbours within
    ``threshold`` px of transfer → (H*W,) int."""
    mu = np.asarray(mu, np.float64).reshape(height, width)
    ok = np.asarray(confident).reshape(height, width) != 0
    rate = _field_rate(mu, A, e)
    pm, pk = np.pad(mu, 1), np.pad(ok, 1)
    agree = np.zeros((height, width), np.int64)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr or dc:
                om = pm[1 + dr : 1 + dr + height, 1 + dc : 1 + dc + width]
                ok_n = pk[1 + dr : 1 + dr + height, 1 + dc : 1 + dc + width]
                agree += ok_n & (np.abs(om - mu) * rate <= threshold)
    return (ok & (agree < min_agree)).astype(np.int64).ravel()


def _nearest_pixel(q, width: int, height: int):
    """(c, r) nearest q ≅ (u, v, 1) and whether it is in the image and in front (halves round up)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.floor(q[..., 0] / q[..., 2] + 0.5)
        r = np.floor(q[..., 1] / q[..., 2] + 0.5)
    ok = (q[..., 2] > 0) & (c >= 0) & (c < width) & (r >= 0) & (r < height)
    return np.where(ok, c, 0).astype(np.int64), np.where(ok, r, 0).astype(np.int64), ok


def visibility_violations(mu, matched, width: int, height: int, mu_b, matched_b, width_b: int, height_b: int, A, e,
                          A_b, e_b, tolerance: float, gap: float):  # fmt: skip
    """1 at a filled pixel whose μ puts it in front of the surface the other view sees where it
    lands → (H*W,) int."""
    mu = np.asarray(mu, np.float64)
    ok_a, ok_b = np.asarray(matched) != 0, np.asarray(matched_b) != 0
    A, e, A_b, e_b = (np.asarray(a, np.float64) for a in (A, e, A_b, e_b))
    r, c = np.divmod(np.arange(width * height), width)
    x = np.stack([c, r, np.ones_like(c)], -1).astype(np.float64)
    cb, rb, inside_b = _nearest_pixel(x @ A.T + mu[:, None] * e, width_b, height_b)
    nb = rb * width_b + cb
    xb = np.stack([cb, rb, np.ones_like(cb)], -1).astype(np.float64)
    ca, ra, inside_a = _nearest_pixel(xb @ A_b.T + np.asarray(mu_b, np.float64)[nb][:, None] * e_b, width, height)
    na = ra * width + ca
    with np.errstate(divide="ignore", invalid="ignore"):  # behind view b: masked by inside_b
        rate = transfer_rate(A, e, x[:, :2], mu)
    far = np.hypot(ca - c, ra - r) > gap
    v = ~ok_a & inside_b & ok_b[nb] & inside_a & ok_a[na] & far & ((mu - mu[na]) * rate > tolerance)
    return v.astype(np.int64)


def fill_scan(mu, confident, label, edge, width: int, height: int, dr: int, dc: int, max_steps: int):
    """Records of one direction at every pixel → (hit_mu, hit_label, hit_dist, hit_edge), (H*W,) each."""
    mu, confident, label, edge = (np.asarray(a).reshape(height, width) for a in (mu, confident, label, edge))
    hit_mu, hit_edge = np.zeros((height, width)), np.zeros((height, width))
    hit_label, hit_dist = np.full((height, width), -1), np.full((height, width), -1)
    starts = []
    if dr == 0:
        starts = [(r, 0 if dc > 0 else width - 1) for r in range(height)]
    elif dc == 0:
        starts = [(0 if dr > 0 else height - 1, c) for c in range(width)]
    else:
        starts = [(0 if dr > 0 else height - 1, c) for c in range(width)]
        starts += [(r, 0 if dc > 0 else width - 1) for r in (range(1, height) if dr > 0 else range(height - 2, -1, -1))]
    for r, c in starts:
        m, lab, dist, strongest = 0.0, -1, -1, 0.0
        while 0 <= r < height and 0 <= c < width:
            if confident[r, c]:
                m, lab, dist, strongest = float(mu[r, c]), int(label[r, c]), 0, 0.0
            elif dist >= 0:
                dist += 1
                strongest = max(strongest, float(edge[r, c]))
                if dist > max_steps:
                    dist = -1
            hit_mu[r, c], hit_label[r, c], hit_dist[r, c], hit_edge[r, c] = m, lab, dist, strongest
            r, c = r + dr, c + dc
    return hit_mu.ravel(), hit_label.ravel(), hit_dist.ravel(), hit_edge.ravel()


def fill_combine(mu, confidence, confident, hit_mu, hit_label, hit_dist, hit_edge, planes, width, slack, tolerance,
                 occlusion_steps, fallback, plane_confidence, fill_confidence):  # fmt: skip
    """The fill rule of ``kernels/completion.py`` → (μ, confidence, source), (H*W,) each."""
    n = len(mu)
    hm, hl, hd, he = (np.asarray(a).reshape(len(SCAN_DIRECTIONS), n) for a in (hit_mu, hit_label, hit_dist, hit_edge))
    out_mu, out_conf = np.asarray(mu, np.float64).copy(), np.asarray(confidence, np.float64).copy()
    source = np.zeros(n, np.int64)
    planes = np.asarray(planes, np.float64)
    for p in np.flatnonzero(~np.asarray(confident, bool)):
        has = hd[:, p] >= 0
        if not has.any():
            out_mu[p], out_conf[p], source[p] = fallback, 0.0, 3
            continue
        near = has & (hd[:, p] <= 2 * hd[has, p].min() + 4)
        reach = near & (he[:, p] <= he[near, p].min() + slack)
        far = reach & (hm[:, p] <= hm[reach, p].min() + tolerance)
        if hd[has, p].min() > occlusion_steps:  # no occlusion strip: all reachable records
            far = reach
        labels = hl[far, p]
        votes = {int(lab): int(np.sum(labels == lab)) for lab in labels if lab >= 0}
        best = max(votes, key=lambda lab: (votes[lab], -list(labels).index(lab))) if votes else -1
        r, c = divmod(p, width)
        if best >= 0 and 2 * votes[best] >= far.sum() and votes[best] >= min(2, far.sum()):
            out_mu[p], out_conf[p], source[p] = planes[best] @ (c, r, 1.0), plane_confidence, 1
            continue
        out_mu[p], out_conf[p], source[p] = hm[far, p].mean(), fill_confidence, 2
    return out_mu, out_conf, source


def _bilinear(field, width, height, u, v):
    uc, vc = np.clip(u, 0, width - 1), np.clip(v, 0, height - 1)
    c0, r0 = np.floor(uc).astype(int), np.floor(vc).astype(int)
    c1, r1 = np.minimum(c0 + 1, width - 1), np.minimum(r0 + 1, height - 1)
    fu, fv = uc - c0, vc - r0
    f = np.asarray(field, np.float64)
    top = f[r0 * width + c0] * (1 - fu) + f[r0 * width + c1] * fu
    return top * (1 - fv) + (f[r1 * width + c0] * (1 - fu) + f[r1 * width + c1] * fu) * fv


def flow_confidence(du, dv, width, back_u, back_v, width_b, height_b, has_back, F, tolerance, max_epipolar):
    """Inside view b, near the epipolar line, forward–backward consistent → (confidence, error)."""
    du, dv = np.asarray(du, np.float64), np.asarray(dv, np.float64)
    r, c = np.divmod(np.arange(len(du)), width)
    ub, vb = c + du, r + dv
    inside = (ub >= 0) & (ub <= width_b - 1) & (vb >= 0) & (vb <= height_b - 1)
    line = np.stack([c, r, np.ones_like(c)], axis=1) @ np.asarray(F).T
    epi = np.abs(line[:, 0] * ub + line[:, 1] * vb + line[:, 2]) / np.hypot(line[:, 0], line[:, 1])
    fb = np.zeros_like(du)
    if has_back:
        fb = np.hypot(ub + _bilinear(back_u, width_b, height_b, ub, vb) - c,
                      vb + _bilinear(back_v, width_b, height_b, ub, vb) - r)  # fmt: skip
    ok = inside & (fb <= tolerance) & (epi <= max_epipolar)
    return ok.astype(np.float64), np.where(inside, fb, -1.0)


def splat_nearest(mu, du, dv, width, A, e, width_b, height_b):
    """Largest μ_b = μ/w landing on each pixel of view b (−inf where none) → (Hb*Wb,)."""
    mu = np.asarray(mu, np.float64)
    r, c = np.divmod(np.arange(len(mu)), width)
    cu = np.floor(c + np.asarray(du, np.float64) + 0.5).astype(int)
    rv = np.floor(r + np.asarray(dv, np.float64) + 0.5).astype(int)
    q = np.stack([c, r, np.ones_like(c)], axis=1) @ np.asarray(A).T + mu[:, None] * np.asarray(e)
    ok = (cu >= 0) & (cu < width_b) & (rv >= 0) & (rv < height_b) & (q[:, 2] > 0)
    out = np.full(width_b * height_b, -np.inf)
    np.maximum.at(out, rv[ok] * width_b + cu[ok], mu[ok] / q[ok, 2])
    return out


def splat_confidence(mu, confidence, du, dv, width, A, e, width_b, height_b, mu_b):
    """Confidence of the winner of each pixel of view b (ties: the largest) → (Hb*Wb,)."""
    mu = np.asarray(mu, np.float64)
    r, c = np.divmod(np.arange(len(mu)), width)
    cu = np.floor(c + np.asarray(du, np.float64) + 0.5).astype(int)
    rv = np.floor(r + np.asarray(dv, np.float64) + 0.5).astype(int)
    q = np.stack([c, r, np.ones_like(c)], axis=1) @ np.asarray(A).T + mu[:, None] * np.asarray(e)
    ok = (cu >= 0) & (cu < width_b) & (rv >= 0) & (rv < height_b) & (q[:, 2] > 0)
    t = rv * width_b + cu
    win = ok & (np.float32(mu / np.where(ok, q[:, 2], 1.0)) == np.asarray(mu_b, np.float32)[np.where(ok, t, 0)])
    out = np.zeros(width_b * height_b)
    np.maximum.at(out, t[win], np.asarray(confidence, np.float64)[win])
    return out
