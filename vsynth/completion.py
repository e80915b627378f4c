"""A complete μ field from a dense match (issue 10, item 2).

Where matching failed, μ comes from the scene's planes or from the background side:

1. **Planes** (:mod:`vsynth.planefit`). On a plane with homography ``H = A∞ + e vᵀ``,
   ``μ = vᵀx`` is affine in the pixel (homogeneous x). Sequential RANSAC fits ``μ = vᵀx`` to
   the confident pixels (three pixels drawn near each other; residuals in px of transfer,
   ``|Δμ|·|dx/dμ|``), refits each plane by least squares on its inliers, merges planes that
   one refit explains (pieces of one slanted surface), labels every confident pixel with
   the plane it fits (or none) and, given the other view, refines each plane by photometric
   alignment of its pixels. Planes of the model's sparse correspondences (``plane_inliers``,
   refine mode) join the hypotheses when given.
2. **Edge-aware fill** (Warp, :mod:`vsynth.kernels.completion`): each unconfident pixel looks
   along 8 directions for the nearest confident pixel and the strongest image edge on the
   way (the gradient magnitude of the Gaussian-smoothed grey image, OpenCV). Among the
   records that cross no stronger edge than the weakest one plus ``slack``, a plane label
   held by most takes the pixel to that plane (μ = vᵀx exactly — a textureless wall gets
   its plane); otherwise the pixel takes the **background side**: the smallest μ (farther)
   among them, averaged with those within ``tolerance_px`` of it (occlusion holes belong
   to the surface behind).

Before the fill, matches that fewer than 2 of their confident 8-neighbours agree with (within
``speckle_px``) are dropped (an isolated wrong match would otherwise spread along the 8
directions); after it,
the background-side fill is smoothed by a 5×5 median.

3. **Plane regions.** A pixel the fill left to the background side, or farther than
``occlusion_px`` from every confident pixel (a region the other view does not see), takes
the plane of its image region when it has one (:func:`vsynth.planefit.plane_regions`: a
watershed from each plane's confident pixels over the smoothed image) — unless the other
view, given and seeing the pixel under both values, agrees better with the fill
(:func:`vsynth.planefit.photometric_error`, 7 × 7 mean absolute grey difference). On the
ray-cast corridor the 8 directions' vote left the periphery that view j does not see to the
background side or to a neighbouring surface's plane. The plane steps (merge, refinement,
regions) together, whole image at t = 0.5 (``docs/images.md``): 3.7° 30.2 → 33.5 dB, 7.4°
21.0 → 27.6 dB. On VGG Corridor 000–004 (A∞ from the cameras, t = 1 from 000, whole image)
the regions cost 0.7 dB with the arbitration (23.4 against 24.1 dB without regions), 1.3 dB
without it: its white walls and ceiling flood into each other.

4. **Visibility** (:func:`resolve_visibility`, once both views are complete): a filled pixel
whose μ puts it in front of the surface the other view sees where it lands — a matched pixel
there, matched back onto a farther matched pixel of this view — takes the background side
(the farthest μ of a 9 × 9 window), in two passes. Ray-cast corridor, whole image, t = 0.25 /
0.5 / 0.75: 3.7° 35.07 / 33.53 / 33.42 → 35.52 / 34.29 / 34.75 dB, 7.4° 28.64 / 27.66 / 28.97 →
29.47 / 28.62 / 29.37 dB (the wall strips beside the pillars, which the pillar's plane or its
fattened match had taken); VGG Corridor unchanged (23.65 → 23.64 dB).

Filled pixels carry low confidence
(``plane_confidence``, ``fill_confidence``); a pixel no record reaches gets the far end of
the matched μ and confidence 0.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
import warp as wp

from vsynth.kernels import completion as kc

from .errors import InvalidInput
from .images import check_image, grey
from .planefit import (
    fit_planes,
    merge_planes,
    nearest_plane,
    photometric_error,
    plane_regions,
    refine_planes,
    transfer_rate,
)


@dataclass(frozen=True)
class CompletionParameters:
    min_confidence: float = 0.05  # pixels at or above keep their matched μ
    ransac_threshold: float = 0.5  # px of transfer (matched μ: ~0.03 px median, ~0.1 px p90 on texture)
    label_threshold: float = 1.0  # px: a confident pixel this close to a fitted plane is labelled with it
    ransac_iterations: int = 200  # hypotheses per plane
    ransac_samples: int = 6000  # confident pixels (a random subset) the planes are fitted to
    max_planes: int = 16  # the ray-cast corridor at 7.4° (8 paths) has 10 planes of at least 2 % of its
    # confident pixels; at 8 its near left wall found none and took a wrong one: 20.4 dB at t = 0.5, 27.3 at 16
    min_plane_fraction: float = 0.02  # of the confident pixels
    min_plane_pixels: int = 100
    neighbourhood: float = 0.08  # radius (fraction of the image diagonal) of a hypothesis' 3 pixels
    edge_sigma: float = 1.5  # px, smoothing of the edge map
    slack: float = 0.02  # edge strength (grey levels per px, in [0, 1]) above the weakest still reachable
    tolerance_px: float = 1.0  # background side: records within this transfer of the farthest are averaged
    occlusion_px: int = 16  # a pixel farther than this from every confident one is not in an occlusion strip
    # (a region the other view misses): it takes all reachable records, not the farthest
    jump_px: float = 2.0  # a jump of μ at a confident pixel larger than this (px of transfer) …
    jump_band: int = 0  # … takes the pixels within this many px of it out of the confident set (0: off;
    # 3 refilled 65 % of the synthetic occlusion strips right instead of 48 %, but lost 3.5 % of the visible
    # pixels within 1 px: off by default)
    max_steps: int | None = None  # farthest record, px (default: the image's larger side)
    speckle_px: float = 1.0  # a match fewer than 2 of whose confident 8-neighbours lie within this (px of
    # transfer) is not kept (0: off)
    smooth_fill: bool = True  # 5×5 median over the background-side fill
    plane_confidence: float = 0.2
    fill_confidence: float = 0.05
    seed: int = 0
    merge_px: float = 1.0  # two planes one refit explains within this (median px) are one (0: off)
    refine_iterations: int = 15  # Gauss–Newton steps of the photometric plane refinement (0: off; needs
    # the other view)
    region_sigma: float = 6.0  # px, smoothing of the image the plane regions are flooded over (0: no regions;
    # ray-cast corridor 7.4°, t = 0.5, measured while developing the step: 2 px 21 dB, the texture splits the
    # walls; 3, 4, 6, 8 px 27.9-28.2 dB)
    region_min_pixels: int = 200  # smallest connected piece of a plane's confident pixels that seeds a region
    visibility_px: float = 1.0  # px of transfer a filled pixel may sit in front of what the other view sees
    # there (:func:`resolve_visibility`; 0: off)
    visibility_gap: float = 2.0  # px: … when that surface lies farther than this from the pixel in its own view
    visibility_window: int = 9  # px: a violating pixel takes the smallest μ (farthest) of this window
    visibility_rounds: int = 2  # passes (a replaced pixel can still violate: 7.4° 778 → 36 → 7 in view i)


@dataclass
class Completion:
    """A complete μ field and where each value came from."""

    mu: np.ndarray  # (H, W) float32
    confidence: np.ndarray  # (H, W) float32 in [0, 1]
    source: np.ndarray  # (H, W) uint8: 0 matched, 1 plane, 2 background side, 3 none
    planes: np.ndarray  # (P, 3) v of each plane, μ = vᵀ(u, v, 1)
    label: np.ndarray  # (H, W) int32 plane of each confident pixel, −1 none


def _flat(a, dtype, device) -> wp.array:
    """A C-contiguous (H*W,) copy of an (H, W) field on ``device``, as the kernels take it."""
    return wp.array(np.ascontiguousarray(a, dtype=dtype).ravel(), device=device)


def sparse_planes(model, view: int = 0) -> np.ndarray:
    """v of each plane of the model's sparse correspondences (``plane_inliers``), for view i
    (μ) or view j (μ_j) → (P, 3); empty where the model has none."""
    from .matching import sparse_structure_j  # noqa: PLC0415 (matching imports this module's users)

    inliers = getattr(model, "plane_inliers", None) or {}
    if not inliers:
        return np.zeros((0, 3))
    if view == 0:
        x, mu = model.x_i, model.mu
    else:
        x, mu = model.x_j, np.full(len(model.x_i), np.nan)
        mu[model.inliers] = sparse_structure_j(model)
    out = []
    for mask in inliers.values():
        use = mask & np.isfinite(mu)
        if use.sum() >= 3:
            X = np.column_stack([x[use], np.ones(int(use.sum()))])
            out.append(np.linalg.lstsq(X, mu[use], rcond=None)[0])
    return np.array(out).reshape(-1, 3)


def edge_map(image, sigma: float) -> np.ndarray:
    """Gradient magnitude (grey levels per px, grey in [0, 1]) of the smoothed grey image."""
    g = cv2.GaussianBlur(grey(image), (0, 0), sigma)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    return np.sqrt(gx * gx + gy * gy)


def complete_structure(mu, confidence, image, A, e, *, planes=None, params=None, device=None,
                       other=None) -> Completion:  # fmt: skip
    """Complete a dense μ field of one view.

    Parameters
    ----------
    mu, confidence : (H, W) float μ and confidence of the match (0 = no information).
    image : (H, W) or (H, W, C) the view's image (uint8 or float in [0, 1]).
    A, e : this view's direction, ``x_other ≅ A x + μ e`` (A∞, epipole for view i; A∞⁻¹,
        −A∞⁻¹ e for view j): residuals and tolerances are measured in px of transfer.
    planes : (P, 3) extra plane hypotheses (e.g. :func:`sparse_planes`).
    params : :class:`CompletionParameters`.
    device : Warp device of the fill.
    other : the other view's image (uint8 or float in [0, 1], any size), or None: the planes
        are then refined against it (:func:`vsynth.planefit.refine_planes`).
    """
    params = params or CompletionParameters()
    mu = np.asarray(mu, np.float32)
    conf = np.asarray(confidence, np.float32)
    if mu.ndim != 2 or conf.shape != mu.shape:
        raise InvalidInput(f"mu, confidence: expected two (H, W) arrays of one shape, got {mu.shape} and {conf.shape}")
    image = check_image(image, "image", mu.shape)
    if other is not None:
        other = check_image(other, "other")
    H, W = mu.shape
    good = (conf >= params.min_confidence) & np.isfinite(mu)
    dev = wp.get_device(device)
    n = H * W
    flat = lambda a, dt: _flat(a, dt, dev)  # noqa: E731
    geometry = [wp.mat33d(*np.asarray(A, np.float64).ravel()), wp.vec3d(*np.asarray(e, np.float64))]
    d_mu = flat(np.nan_to_num(mu), np.float32)
    if params.speckle_px > 0:  # matches that fewer than 2 confident neighbours agree with
        isolated = wp.empty(n, dtype=wp.int32, device=dev)
        inputs = [d_mu, flat(good, np.int32), W, H, *geometry, float(params.speckle_px), 2]
        wp.launch(kc.isolated_matches, dim=n, inputs=inputs, outputs=[isolated], device=dev)
        good &= isolated.numpy().reshape(H, W) == 0
    rr, cc = np.nonzero(good)
    x = np.column_stack([cc, rr]).astype(np.float64)
    m = mu[good].astype(np.float64)
    rate = transfer_rate(A, e, x, m)
    diagonal = float(np.hypot(H, W))
    found = fit_planes(x, m, rate, params, diagonal, planes) if len(x) >= 3 else np.zeros((0, 3))
    found = merge_planes(found, x, m, rate, params)
    label = np.full((H, W), -1, np.int32)
    label[good] = nearest_plane(found, x, m, rate, params.label_threshold)
    if other is not None:  # the labels stay those of the matched μ
        found = refine_planes(found, label, image, other, A, e, params)
    tol_mu = params.tolerance_px / float(np.median(rate)) if len(rate) else 0.0
    fallback = float(np.percentile(m, 2)) if len(m) else 0.0
    d_conf, d_good = flat(conf, np.float32), flat(good, np.int32)
    if params.jump_band > 0:
        jump = wp.empty(n, dtype=wp.int32, device=dev)
        inputs = [d_mu, d_good, W, H, *geometry, float(params.jump_px)]
        wp.launch(kc.structure_jumps, dim=n, inputs=inputs, outputs=[jump], device=dev)
        size = 2 * params.jump_band + 1
        band = cv2.dilate(jump.numpy().reshape(H, W).astype(np.uint8), np.ones((size, size), np.uint8)) > 0
        good &= ~band
        d_good = flat(good, np.int32)
    d_label, d_edge = flat(label, np.int32), flat(edge_map(image, params.edge_sigma), np.float32)
    hits = [wp.empty(8 * n, dtype=dt, device=dev) for dt in (wp.float32, wp.int32, wp.int32, wp.float32)]
    steps = int(params.max_steps or max(H, W))
    for k, (dr, dc) in enumerate(kc.SCAN_DIRECTIONS):
        lines = H if dr == 0 else W if dc == 0 else H + W - 1
        wp.launch(kc.fill_scan, dim=lines, inputs=[d_mu, d_good, d_label, d_edge, W, H, dr, dc, steps, k * n],
                  outputs=hits, device=dev)  # fmt: skip
    d_planes = wp.array(found if len(found) else np.zeros((1, 3)), dtype=wp.vec3d, device=dev)
    outs = [wp.empty(n, dtype=wp.float32, device=dev), wp.empty(n, dtype=wp.float32, device=dev),
            wp.empty(n, dtype=wp.int32, device=dev)]  # fmt: skip
    inputs = [d_mu, d_conf, d_good, *hits, d_planes, W, float(params.slack), float(tol_mu), int(params.occlusion_px),
              fallback,
              float(params.plane_confidence), float(params.fill_confidence)]  # fmt: skip
    wp.launch(kc.fill_combine, dim=n, inputs=inputs, outputs=outs, device=dev)
    out_mu, out_conf, source = (o.numpy().reshape(H, W) for o in outs)
    if params.smooth_fill:  # the 8 directions leave streaks in large fills: a 5×5 median there (OpenCV)
        smooth = cv2.medianBlur(out_mu.astype(np.float32), 5)
        out_mu = np.where(source == 2, smooth, out_mu).astype(np.float32)
    if params.region_sigma > 0 and len(found):
        nearest = hits[2].numpy().reshape(8, H, W)
        nearest = np.where(nearest >= 0, nearest, np.iinfo(np.int32).max).min(axis=0)
        region = plane_regions(label, image, params)
        take = (~good) & (region >= 0) & ((source == 2) | (nearest > params.occlusion_px))
        rows, cols = np.mgrid[0:H, 0:W]
        v = found[np.maximum(region, 0)]
        region_mu = np.where(take, v[..., 0] * cols + v[..., 1] * rows + v[..., 2], out_mu).astype(
            np.float32
        )  # μ = vᵀx
        if other is not None:  # where the other view sees both, it decides between the region's plane and the fill
            e_region, e_fill = (photometric_error(m_, image, other, A, e) for m_ in (region_mu, out_mu))
            take &= ~(np.isfinite(e_region) & np.isfinite(e_fill) & (e_region >= e_fill))
        out_mu = np.where(take, region_mu, out_mu).astype(np.float32)
        out_conf[take] = params.plane_confidence
        source[take] = 1
    return Completion(out_mu, out_conf, source.astype(np.uint8), found, label)


def resolve_visibility(a: Completion, b: Completion, A, e, params=None, device=None) -> tuple[Completion, Completion]:
    """Refill the pixels of two completed views that the other view's matches contradict.

    A filled pixel of view a whose μ sends it (x_b ≅ A x + μ e) onto a matched pixel of view b,
    whose own μ sends it back onto a matched pixel of view a more than ``visibility_gap`` px away
    and farther (smaller μ) by more than ``visibility_px`` px of transfer, would hide that
    pixel's surface from view b: the fill put it in front of what b sees. Typical: a plane or
    a fattened match carried across an occlusion strip beside a pillar (the strip is the wall
    behind it). Such a pixel takes the farthest μ of a ``visibility_window``² window (the
    background side), source 2 and ``fill_confidence``; ``visibility_rounds`` passes, both
    views against the state at the start of each. Returns the two completions, updated.

    A, e : view a → view b (A∞, epipole); view b → a is A⁻¹, −A⁻¹e.
    """
    params = params or CompletionParameters()
    if params.visibility_px <= 0:
        return a, b
    dev = wp.get_device(device)
    A = np.asarray(A, np.float64)
    e = np.asarray(e, np.float64)
    A_inv = np.linalg.inv(A)
    maps = [(wp.mat33d(*A.ravel()), wp.vec3d(*e)), (wp.mat33d(*A_inv.ravel()), wp.vec3d(*(-A_inv @ e)))]
    views = [a, b]
    window = np.ones((params.visibility_window, params.visibility_window), np.uint8)
    for _ in range(params.visibility_rounds):
        fields = [(_flat(v.mu, np.float32, dev), _flat(v.source == 0, np.int32, dev), v.mu.shape) for v in views]
        changed = False
        updated = []
        for k in (0, 1):
            (d_mu, d_ok, (H, W)), (d_mu_b, d_ok_b, (Hb, Wb)) = fields[k], fields[1 - k]
            out = wp.empty(H * W, dtype=wp.int32, device=dev)
            inputs = [d_mu, d_ok, W, H, d_mu_b, d_ok_b, Wb, Hb, *maps[k], *maps[1 - k], float(params.visibility_px),
                      float(params.visibility_gap)]  # fmt: skip
            wp.launch(kc.visibility_violations, dim=H * W, inputs=inputs, outputs=[out], device=dev)
            bad = out.numpy().reshape(H, W) != 0
            v = views[k]
            if bad.any():
                changed = True
                farthest = cv2.erode(v.mu.astype(np.float32), window)  # μ ∝ inverse depth: the minimum is farthest
                v = replace(v, mu=np.where(bad, farthest, v.mu).astype(np.float32),
                            confidence=np.where(bad, np.float32(params.fill_confidence), v.confidence).astype(np.float32),
                            source=np.where(bad, np.uint8(2), v.source).astype(np.uint8))  # fmt: skip
            updated.append(v)
        views = updated
        if not changed:
            break
    return views[0], views[1]


__all__ = [
    "Completion",
    "CompletionParameters",
    "complete_structure",
    "resolve_visibility",
    "edge_map",
    "fit_planes",
    "sparse_planes",
]  # fmt: skip  (fit_planes: re-exported from vsynth.planefit)
