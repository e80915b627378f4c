"""How :func:`vsynth.confidence.assess` draws its bootstrap replicates from the data a fit
was made with.

Each plane's correspondences are drawn in compact spatial blocks (:func:`spatial_blocks`),
so that errors alike in a neighbourhood — a "plane" that is two surfaces, lens distortion —
are resampled together; the points off the planes one by one (:func:`resample`); the
segments of each vanishing point with replacement, or their endpoints perturbed by the
measured noise when there are too few of them (:func:`resample_segments`).
:func:`replicate_arguments` makes one replicate's fit arguments; :func:`replicate_seed` its
fitting seed.
"""

from __future__ import annotations

import numpy as np

from ._checks import MAX_SEED

#: Points per spatial block of the block bootstrap (and at most BLOCKS blocks per plane).
BLOCK_POINTS, BLOCKS = 8, 8


def spatial_blocks(x: np.ndarray, labels: np.ndarray, seed: int = 0) -> np.ndarray:
    """(N,) block id of each point: each plane's points (label >= 0) split into compact
    spatial blocks by k-means on their image positions (x (N, 2)); points off the planes
    (-1) are blocks of their own. Errors that are alike in a neighbourhood — a plane that is
    two surfaces, lens distortion — then stay together in the resampling."""
    from scipy.cluster.vq import kmeans2

    block = np.full(len(x), -1, dtype=np.int64)
    next_id = 0
    for lab in np.unique(labels):
        idx = np.flatnonzero(labels == lab)
        k = 1 if lab < 0 else int(np.clip(len(idx) // BLOCK_POINTS, 2, BLOCKS))
        if lab < 0 or len(idx) < 2 * k:
            ids = np.arange(len(idx)) if lab < 0 else np.zeros(len(idx), int)
        else:
            _, ids = kmeans2(x[idx], k, minit="++", seed=int(seed) % 2**32)  # SciPy seeds a RandomState: < 2³²
        block[idx] = next_id + ids
        next_id += int(ids.max()) + 1
    return block


def resample(rng, labels: np.ndarray, blocks: np.ndarray | None = None) -> np.ndarray:
    """Indices drawn with replacement within each label, each label keeping its size: whole
    spatial ``blocks`` drawn until it is full (truncated), or single points without blocks."""
    out = np.empty(len(labels), dtype=np.int64)
    for lab in np.unique(labels):
        idx = np.flatnonzero(labels == lab)
        if blocks is None or lab < 0:
            out[idx] = rng.choice(idx, len(idx), replace=True)
            continue
        groups = [idx[blocks[idx] == b] for b in np.unique(blocks[idx])]
        drawn = []
        while sum(len(g) for g in drawn) < len(idx):
            drawn.append(groups[rng.integers(len(groups))])
        out[idx] = np.concatenate(drawn)[: len(idx)]
    return out


#: A vanishing point's segments are resampled when it has at least this many; fewer (two
#: edges of a box) cannot be (a repeated segment leaves one line), and their endpoints are
#: perturbed by the measured noise instead (a parametric bootstrap).
MIN_RESAMPLED_SEGMENTS = 8


def resample_segments(rng, segments, sigma: float) -> np.ndarray:
    s = np.asarray(segments, dtype=np.float64)
    if len(s) >= MIN_RESAMPLED_SEGMENTS:
        return s[rng.choice(len(s), len(s), replace=True)]
    return s + rng.normal(0.0, sigma, s.shape)


def replicate_arguments(rng, n, cues: dict, sigma: float, blocks=None) -> tuple[np.ndarray, dict]:
    labels = cues.get("plane")
    idx = resample(rng, np.zeros(n, int) if labels is None else np.asarray(labels), blocks)
    out = {k: v for k, v in cues.items() if k != "reference"}
    if labels is not None:
        out["plane"] = np.asarray(labels)[idx]
    for key in ("vp_segments_i", "vp_segments_j"):
        if cues.get(key) is not None:
            out[key] = [resample_segments(rng, s, sigma) for s in cues[key]]
    return idx, out


def replicate_seed(seed: int, b: int) -> int:
    """The fitting seed of replicate ``b`` of a fit made with ``seed``: ``1000 seed + b + 1``,
    modulo 2⁶⁴ (every seed up to :data:`vsynth._checks.MAX_SEED` gives valid ones)."""
    return (int(seed) * 1000 + b + 1) % (MAX_SEED + 1)


__all__ = ["BLOCKS", "BLOCK_POINTS", "MIN_RESAMPLED_SEGMENTS", "replicate_arguments", "replicate_seed", "resample",
           "resample_segments", "spatial_blocks"]  # fmt: skip
