"""Planes of a dense μ field: ``μ = vᵀx`` (homogeneous pixel x), found, merged, refined, extended.

A plane's homography is ``H = A∞ + e vᵀ`` (view a → view b), so every pixel of that plane has
``μ = vᵀx``. :mod:`vsynth.completion` fills the pixels that matching missed from these planes:

* :func:`fit_planes` — sequential RANSAC of μ = vᵀx on the confident pixels (residuals in px
  of transfer, ``|Δμ|·|dx_b/dμ|``), refitted on their inliers;
* :func:`merge_planes` — pieces of one surface found as two planes are made one: a window
  matcher's μ on a strongly slanted surface (a wall seen at a grazing angle) drifts by more
  than the RANSAC threshold across it, and the leftover of the first fit becomes a second,
  biased plane (Corridor 3.7°: the left wall as two planes, the second 3.8 % off in μ, which
  then filled 25 000 pixels of the unseen periphery);
* :func:`refine_planes` — each plane by direct photometric alignment of its labelled pixels
  with the other view (Gauss–Newton on v and a gain/offset of the grey levels, robust
  weights): the plane then no longer inherits the matcher's bias on slanted surfaces
  (Corridor 7.4°: the left wall 2.9 % off in μ from the matches, 0.29 % after);
* :func:`plane_regions` — the plane of every pixel's image region: a marker watershed
  (OpenCV) seeded with the confident pixels of each plane (connected pieces of at least
  ``region_min_pixels``), flooding the Gaussian-smoothed image. A region the other view does
  not see (the periphery under forward motion) continues the surfaces that reach it.

The refinement and the watershed are host work in OpenCV (a 5-parameter Gauss–Newton over
samples; a priority flood, sequential by nature), like the edge map of the fill: 0.1-0.4 s
at 512 × 384 here.
"""

from __future__ import annotations

import cv2
import numpy as np

from .images import grey
from .robust import MAD_SIGMA


def transfer_rate(A, e, x: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """``|dx_b/dμ|`` px per unit μ at pixels x (N, 2) with μ (N,): ``|e₁₂ − x_b e₃| / |w|``,
    x_b = dehom(q), q = A x + μ e, w = q₃ (the host side; the kernels' is
    ``kernels.completion.transfer_rate``)."""
    e = np.asarray(e, np.float64)
    q = np.column_stack([x, np.ones(len(x))]) @ np.asarray(A, np.float64).T + np.asarray(mu)[:, None] * e
    xb = q[:, :2] / q[:, 2:]
    return np.linalg.norm(e[:2] - xb * e[2], axis=1) / np.abs(q[:, 2])


def _fit(X, mu, w):
    """Weighted least squares of μ = vᵀx (weights: px per unit μ, so residuals are in px)."""
    return np.linalg.lstsq(X * w[:, None], mu * w, rcond=None)[0]


def fit_planes(x, mu, rate, params, diagonal: float, seeds=None) -> np.ndarray:
    """Sequential RANSAC of μ = vᵀx on confident pixels → (P, 3) v of each plane.

    x : (N, 2) float64 pixels; mu : (N,) their μ; rate : (N,) px of transfer per unit μ;
    params : :class:`~vsynth.completion.CompletionParameters`; diagonal : px of the image;
    seeds : (S, 3) extra hypotheses (e.g. the model's sparse planes)."""
    rng = np.random.default_rng(params.seed)
    n_all = len(x)
    if n_all > params.ransac_samples:
        keep = rng.choice(n_all, params.ransac_samples, replace=False)
        x, mu, rate = x[keep], mu[keep], rate[keep]
    X = np.column_stack([x, np.ones(len(x))])
    min_count = max(params.min_plane_pixels * len(x) / max(n_all, 1), params.min_plane_fraction * len(x), 3)
    radius2 = (params.neighbourhood * diagonal) ** 2
    seeds = np.zeros((0, 3)) if seeds is None else np.asarray(seeds, np.float64).reshape(-1, 3)
    left = np.arange(len(x))
    planes = []
    for _ in range(params.max_planes):
        if len(left) < min_count:
            break
        first = rng.choice(left, params.ransac_iterations)
        pool = rng.choice(left, (params.ransac_iterations, 64))  # neighbours of each first pixel
        near = np.sum((x[pool] - x[first][:, None]) ** 2, axis=2) <= radius2
        near[:, 0] |= ~near.any(axis=1)  # no neighbour: any pixel
        order = np.argsort(np.where(near, rng.random(near.shape), 2.0), axis=1)[:, :2]
        triple = np.column_stack([first, np.take_along_axis(pool, order, axis=1)])
        M = X[triple]  # (I,3,3)
        ok = np.abs(np.linalg.det(M)) > 1e-6 * diagonal**2
        V = np.linalg.solve(M[ok], mu[triple[ok]][..., None])[..., 0] if ok.any() else np.zeros((0, 3))
        V = np.vstack([V, seeds])
        if len(V) == 0:
            break
        residual = np.abs(X[left] @ V.T - mu[left, None]) * rate[left, None]  # (N_left, I) px
        score = (residual < params.ransac_threshold).sum(axis=0)
        v = V[int(np.argmax(score))]
        for shrink in (1.0, 0.5, 0.25):  # refit on the inliers, tightening: edge pixels drop out
            inl = left[np.abs(X[left] @ v - mu[left]) * rate[left] < shrink * params.ransac_threshold]
            if len(inl) < max(3, min_count / 2):
                break
            v = _fit(X[inl], mu[inl], rate[inl])
        inl = left[np.abs(X[left] @ v - mu[left]) * rate[left] < params.ransac_threshold]
        if len(inl) < min_count:
            break
        planes.append(v)
        left = np.setdiff1d(left, inl, assume_unique=True)
    return np.array(planes).reshape(-1, 3)


def nearest_plane(planes, x, mu, rate, threshold: float) -> np.ndarray:
    """Label of each pixel: the plane nearest in px of transfer if within ``threshold``, else −1 → (N,)."""
    if len(planes) == 0 or len(x) == 0:
        return np.full(len(x), -1, np.int64)
    residual = np.abs(np.column_stack([x, np.ones(len(x))]) @ np.asarray(planes).T - mu[:, None]) * rate[:, None]
    best = np.argmin(residual, axis=1)
    return np.where(residual[np.arange(len(x)), best] < threshold, best, -1)


#: Merging: the refit of two planes may leave each one's pixels at most this many times their
#: own median residual (plus :data:`MERGE_FLOOR` px) — within the noise of the match, not
#: two distinct planes (exact μ of two cards 0.3 px apart stay two).
MERGE_RATIO = 4.0
MERGE_FLOOR = 0.05


def merge_planes(planes, x, mu, rate, params) -> np.ndarray:
    """Merge pairs of planes while one least-squares plane explains the pixels labelled with
    either: the median residual of each set under the refit at most ``params.merge_px`` and
    at most :data:`MERGE_RATIO` × its median under its own plane + :data:`MERGE_FLOOR` px;
    the closest pair first → (P', 3). Corridor 3.7°: the left wall's two pieces, own medians
    0.20 / 0.23 px, 0.64 px under each other's plane, merge."""
    planes = np.asarray(planes, np.float64).reshape(-1, 3)
    if params.merge_px <= 0:
        return planes
    X = np.column_stack([x, np.ones(len(x))])
    while len(planes) > 1:
        label = nearest_plane(planes, x, mu, rate, params.label_threshold)
        own = [np.median(np.abs(X[label == k] @ v - mu[label == k]) * rate[label == k]) if (label == k).any() else 0.0
               for k, v in enumerate(planes)]  # fmt: skip
        best = None
        for a in range(len(planes)):
            for b in range(a + 1, len(planes)):
                both = (label == a) | (label == b)
                if not ((label == a).any() and (label == b).any()):
                    continue
                v = _fit(X[both], mu[both], rate[both])
                residual = np.abs(X @ v - mu) * rate
                ra, rb = np.median(residual[label == a]), np.median(residual[label == b])
                fits = max(ra - MERGE_RATIO * own[a], rb - MERGE_RATIO * own[b]) <= MERGE_FLOOR
                worst = max(ra, rb)
                if fits and worst <= params.merge_px and (best is None or worst < best[0]):
                    best = (worst, a, b, v)
        if best is None:
            break
        _, a, b, v = best
        planes = np.vstack([np.delete(planes, [a, b], axis=0), v])
    return planes


def _sample(image: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Bilinear values of a float32 image at points x (N, 2); NaN where any tap is outside."""
    m = np.ascontiguousarray(x, np.float32).reshape(-1, 1, 2)
    return cv2.remap(image, m[..., 0], m[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=np.nan).ravel()  # fmt: skip


def _photometric_fit(v, x, g_a, g_b, gx_b, gy_b, A, e, iterations: int):
    """v (and a grey-level gain, offset) minimising the robust photometric error of pixels x
    of view a against view b warped by ``A + e vᵀ`` → (v, cost before, cost after)."""
    X = np.column_stack([x, np.ones(len(x))])
    I_a = _sample(g_a, x)
    p = np.concatenate([v, [1.0, 0.0]])

    def residuals(p):
        q = X @ A.T + (X @ p[:3])[:, None] * e  # Eq. 11's transfer: x_b ≅ A x + μ e, μ = vᵀx
        xb = q[:, :2] / q[:, 2:]
        I_b = _sample(g_b, xb)
        return p[3] * I_b + p[4] - I_a, q, xb, I_b

    def robust_cost(r, scale):
        ok = np.isfinite(r)
        a = np.abs(r[ok])
        return float(np.mean(np.where(a <= scale, a * a, 2 * scale * a - scale * scale))) if ok.any() else np.inf

    r, q, xb, I_b = residuals(p)
    ok = np.isfinite(r)
    if ok.sum() < 20:
        return v, np.inf, np.inf
    scale = 2.0 * MAD_SIGMA * float(np.median(np.abs(r[ok]))) + 1e-4  # Huber scale, fixed from the start
    before = robust_cost(r, scale)
    for _ in range(iterations):
        ok = np.isfinite(r)
        rate_xy = (e[:2][None] - xb * e[2]) / q[:, 2:]  # dx_b/dμ
        dI = p[3] * (_sample(gx_b, xb) * rate_xy[:, 0] + _sample(gy_b, xb) * rate_xy[:, 1])
        ok &= np.isfinite(dI)
        if ok.sum() < 20:  # the warp left view b (e.g. a degenerate plane): keep what there is
            break
        J = np.column_stack([dI[:, None] * X, I_b, np.ones(len(x))])[ok]
        w = np.minimum(1.0, scale / np.maximum(np.abs(r[ok]), 1e-12))  # Huber weights
        H = (J * w[:, None]).T @ J
        H += 1e-3 * np.diag(np.diag(H)) + 1e-12 * np.eye(5)  # Levenberg–Marquardt damping
        step = -np.linalg.solve(H, (J * w[:, None]).T @ r[ok])
        p = p + step
        r, q, xb, I_b = residuals(p)
        if np.max(np.abs(X[ok] @ step[:3]) * np.linalg.norm(rate_xy[ok], axis=1)) < 1e-3:  # px
            break
    return p[:3], before, robust_cost(r, scale)


def refine_planes(planes, label, image, other, A, e, params) -> np.ndarray:
    """Each plane refined against the other view by :func:`_photometric_fit` on (up to 20 000
    of) its labelled pixels; kept when the robust photometric cost fell and the transfer of
    those pixels moved by less than ``params.label_threshold`` px (median) → (P, 3).

    planes : (P, 3); label : (H, W) int plane of each confident pixel (−1: none);
    image, other : this view and the other (uint8 or float in [0, 1]); A, e : x_b ≅ A x + μ e."""
    planes = np.asarray(planes, np.float64).reshape(-1, 3)
    if params.refine_iterations <= 0 or len(planes) == 0:
        return planes
    A, e = np.asarray(A, np.float64), np.asarray(e, np.float64)
    g_a, g_b = (cv2.GaussianBlur(grey(im), (0, 0), 1.0) for im in (image, other))
    gx_b = cv2.Sobel(g_b, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy_b = cv2.Sobel(g_b, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    rng = np.random.default_rng(params.seed)
    rows, cols = np.nonzero(label >= 0)
    which = label[rows, cols]
    out = planes.copy()
    for k, v in enumerate(planes):
        pick = np.flatnonzero(which == k)
        if len(pick) < 50:
            continue
        if len(pick) > 20000:
            pick = rng.choice(pick, 20000, replace=False)
        x = np.column_stack([cols[pick], rows[pick]]).astype(np.float64)
        refined, before, after = _photometric_fit(v, x, g_a, g_b, gx_b, gy_b, A, e, params.refine_iterations)
        X = np.column_stack([x, np.ones(len(x))])
        moved = float(np.median(np.abs(X @ (refined - v)) * transfer_rate(A, e, x, X @ v)))
        if after < before and moved < params.label_threshold:
            out[k] = refined
    return out


def plane_regions(label, image, params) -> np.ndarray:
    """The plane of every pixel's image region → (H, W) int (−1: none).

    label : (H, W) int plane of each confident pixel (−1: none); image : (H, W[, C]) the view.
    Markers: the connected pieces (8-neighbours) of one label with at least
    ``params.region_min_pixels`` pixels; flooded by OpenCV's watershed over the image
    smoothed by a Gaussian of ``params.region_sigma`` px (fine texture smoothed away, the
    steps between surfaces kept). Watershed lines take a neighbour's region."""
    H, W = label.shape
    seeds = np.zeros((H, W), np.int32)
    for k in range(int(label.max()) + 1 if label.size else 0):
        count, pieces, stats, _ = cv2.connectedComponentsWithStats((label == k).astype(np.uint8), connectivity=8)
        big = stats[:, cv2.CC_STAT_AREA] >= params.region_min_pixels
        big[0] = False  # the background of the component labelling
        seeds[big[pieces]] = k + 1
    if not seeds.any():
        return np.full((H, W), -1, np.int32)
    a = np.asarray(image)
    a = (np.clip(a, 0, 1) * 255).astype(np.uint8) if a.dtype != np.uint8 else a
    a = a[..., :3] if a.ndim == 3 and a.shape[2] >= 3 else np.repeat(a.reshape(H, W, 1)[..., :1], 3, axis=2)
    smooth = cv2.GaussianBlur(np.ascontiguousarray(a), (0, 0), params.region_sigma)
    cv2.watershed(smooth, seeds)
    pad = np.pad(seeds, 1, mode="edge")
    neighbours = np.max([pad[1 + dr : 1 + dr + H, 1 + dc : 1 + dc + W] for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0))],
                        axis=0)  # fmt: skip
    seeds = np.where(seeds < 0, neighbours, seeds)
    return np.where(seeds > 0, seeds - 1, -1).astype(np.int32)


def photometric_error(mu, image, other, A, e, window: int = 7) -> np.ndarray:
    """Mean |grey of this view − grey of the other at x_b ≅ A x + μ e| over a window of each
    pixel (greys smoothed by a 1 px Gaussian; bilinear) → (H, W) float32, NaN where x_b is
    outside the other view (or behind it): what the other view says about a μ field."""
    H, W = mu.shape
    g_a, g_b = (cv2.GaussianBlur(grey(im), (0, 0), 1.0) for im in (image, other))
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    q = np.stack([u, v, np.ones_like(u)], -1) @ np.asarray(A, np.float64).T + mu[..., None] * np.asarray(e, np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        xb = np.where(q[..., 2:] > 0, q[..., :2] / q[..., 2:], -1e6).astype(np.float32)
    warped = cv2.remap(g_b, xb[..., 0], xb[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                       borderValue=np.nan)  # fmt: skip
    diff = np.abs(warped - g_a)
    valid = np.isfinite(diff)
    total = cv2.boxFilter(np.where(valid, diff, 0).astype(np.float32), -1, (window, window), normalize=False)
    count = cv2.boxFilter(valid.astype(np.float32), -1, (window, window), normalize=False)
    return np.where(valid, total / np.maximum(count, 1), np.nan).astype(np.float32)


__all__ = [
    "fit_planes",
    "merge_planes",
    "nearest_plane",
    "photometric_error",
    "plane_regions",
    "refine_planes",
    "transfer_rate",
]
