"""Line segments of two images and their matches under the epipolar geometry.

* :func:`detect_segments` — OpenCV's line-segment detector (LSD), segments shorter than a
  minimum length dropped, each oriented so that the image is brighter on its left (the
  gradient's polarity), which a match must keep.
* :func:`match_segments` — Schmid & Zisserman's idea: F fixes the correspondence of the
  points along two matched lines (a point p of line l_i maps to ``l_j × F p``), so a
  candidate pair can be compared pixel for pixel. Candidates: segments of image j whose
  stretch between the epipolar lines of the ends of a segment of image i is long enough,
  neither line running along the epipolar lines (where the correspondence is undefined), the
  transferred points at a parallax within the range of the point matches near the segment.
  Score: the zero-mean normalised cross-correlation of the two strips of image along the
  lines (±:data:`STRIP_HALF_WIDTH` pixels across), the better of the whole strip and either
  half (a segment on an occluding edge keeps only one side). Kept: mutual best matches above
  :data:`MIN_SCORE` whose score beats the runner-up by :data:`MIN_MARGIN`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import map_coordinates

from ._checks import check_correspondences, check_grey, check_integer, check_matrix, check_positive, check_segments
from .conventions import homogeneous, skew
from .twins import relative_affine_structure

#: Shortest segment kept, as a fraction of the image diagonal (~11 px at 512 × 512).
MIN_LENGTH_FRACTION = 0.015
#: Most segments kept per image, the longest (matching compares every pair: time ~ L²).
MAX_SEGMENTS = 600
#: Half-width of the image strip compared along a matched pair of lines, pixels.
STRIP_HALF_WIDTH = 6
#: Samples along the shared stretch of a candidate pair.
STRIP_SAMPLES = 24
#: Smallest ZNCC of the strips for a match.
MIN_SCORE = 0.7
#: A match's ZNCC must exceed the next candidate's (either way) by this much.
MIN_MARGIN = 0.05
#: Point matches nearest to a segment whose parallax range bounds where its match may lie.
NEIGHBOURS = 12
#: Smallest angle (degrees) between a segment and the epipolar lines through it.
MIN_EPIPOLAR_ANGLE_DEG = 4.0
#: Shortest shared stretch of a candidate pair, pixels (and at least this fraction of the
#: shorter segment).
MIN_OVERLAP_PX, MIN_OVERLAP_FRACTION = 8.0, 0.3


def detect_segments(
    grey: np.ndarray, *, min_length: float | None = None, max_segments: int = MAX_SEGMENTS
) -> np.ndarray:
    """LSD segments of a grey uint8 image → (L, 2, 2) float64 endpoints, brighter on the
    left of each (from endpoint 0 to endpoint 1, image axes u right, v down), longest first.

    ``min_length`` (pixels): default :data:`MIN_LENGTH_FRACTION` of the image diagonal;
    ``max_segments``: the longest kept. Raises InvalidInput for an image that is not 2-D
    uint8 (:func:`vsynth.features.load_image` makes one) or a bad option."""
    grey = check_grey(grey, "grey")
    max_segments = check_integer(max_segments, "max_segments", low=1)
    if min_length is not None:
        min_length = check_positive(min_length, "min_length", "pixels")
    return _detect_segments(grey, min_length, max_segments)


def _detect_segments(grey: np.ndarray, min_length: float | None, max_segments: int) -> np.ndarray:
    """Worker of :func:`detect_segments` (arguments checked)."""
    import cv2

    if min_length is None:
        min_length = MIN_LENGTH_FRACTION * float(np.hypot(*grey.shape))
    lsd = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD)
    found = lsd.detect(grey)[0]
    if found is None:
        return np.zeros((0, 2, 2))
    seg = found.reshape(-1, 2, 2).astype(np.float64)
    length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    seg = seg[length >= min_length]
    seg = seg[np.argsort(-np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1), kind="stable")][:max_segments]
    # polarity: sample 2 px either side of the middle third; flip so the left side is brighter
    img = grey.astype(np.float32)
    d = seg[:, 1] - seg[:, 0]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    left = np.stack([d[:, 1], -d[:, 0]], axis=1)  # left of the direction in an image with v down
    s = np.linspace(1 / 3, 2 / 3, 5)
    pts = seg[:, None, 0] + s[None, :, None] * (seg[:, None, 1] - seg[:, None, 0])  # (L,5,2)
    side = [_sample(img, pts + k * 2.0 * left[:, None]).mean(axis=1) for k in (1, -1)]
    flip = side[0] < side[1]
    seg[flip] = seg[flip][:, ::-1]
    return seg


def _sample(img: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Bilinear samples of an image at (..., 2) pixel positions (u, v); NaN outside (so a
    segment whose side leaves the image compares False: not flipped)."""
    flat = xy.reshape(-1, 2)
    out = map_coordinates(img, [flat[:, 1], flat[:, 0]], order=1, mode="constant", cval=np.nan)
    return out.reshape(xy.shape[:-1])


@dataclass(frozen=True)
class SegmentMatches:
    """Matched segments of two images.

    ``pairs`` (M, 2) int indices into the segments of image i and image j; ``score`` (M,)
    the ZNCC of their strips; ``seg_i``, ``seg_j`` (M, 2, 2) the matched segments (their
    endpoints as detected; the ends need not correspond, the lines do); ``n_candidates``:
    pairs scored; ``rejected``: reason → count of segments of image i left unmatched."""

    pairs: np.ndarray
    score: np.ndarray
    seg_i: np.ndarray
    seg_j: np.ndarray
    n_candidates: int
    rejected: dict

    def __len__(self) -> int:
        return len(self.pairs)


def _lines(seg: np.ndarray) -> np.ndarray:
    """Unit-normal homogeneous lines (L, 3) of segments (L, 2, 2)."""
    line = np.cross(homogeneous(seg[:, 0]), homogeneous(seg[:, 1]))
    return line / np.linalg.norm(line[:, :2], axis=1, keepdims=True)


def _epipolar_angle(seg: np.ndarray, epipole: np.ndarray) -> np.ndarray:
    """Angle (degrees) between each segment and the epipolar line through its midpoint."""
    mid = seg.mean(axis=1)
    d = seg[:, 1] - seg[:, 0]
    to_e = epipole[:2][None, :] - epipole[2] * mid  # towards the epipole (also at infinity)
    cross = np.abs(d[:, 0] * to_e[:, 1] - d[:, 1] * to_e[:, 0])
    dot = np.abs((d * to_e).sum(axis=1))
    return np.degrees(np.arctan2(cross, dot))


def match_segments(grey_i, grey_j, seg_i, seg_j, F, x_i=None, x_j=None, *, min_score: float = MIN_SCORE,
                   min_margin: float = MIN_MARGIN, neighbours: int = NEIGHBOURS) -> SegmentMatches:  # fmt: skip
    """Match segments (L_i, 2, 2) of image i to segments (L_j, 2, 2) of image j under F.

    grey_i, grey_j : (H, W) uint8 images. F : (3, 3), ``x_jᵀ F x_i = 0``.
    x_i, x_j : (N, 2) inlier point matches (optional): the parallax range of the ``neighbours``
        nearest to a segment bounds where its match may lie (a wide margin is added).

    Raises InvalidInput naming the argument for an image that is not 2-D uint8, segments
    that are not (L, 2, 2), or F not a finite (3, 3).
    """
    grey_i, grey_j = check_grey(grey_i, "grey_i"), check_grey(grey_j, "grey_j")
    seg_i, seg_j = check_segments(seg_i, "seg_i", min_n=0), check_segments(seg_j, "seg_j", min_n=0)
    F = check_matrix(F, "F", (3, 3))
    if x_i is not None and x_j is not None:
        x_i, x_j = check_correspondences(x_i, x_j)
    return _match_segments(grey_i, grey_j, seg_i, seg_j, F, x_i, x_j, min_score, min_margin, neighbours)


def _match_segments(grey_i, grey_j, seg_i, seg_j, F, x_i, x_j, min_score, min_margin, neighbours) -> SegmentMatches:
    """Worker of :func:`match_segments` (arguments checked)."""
    img_i, img_j = grey_i.astype(np.float32), grey_j.astype(np.float32)
    e_ij = np.linalg.svd(F)[2][-1]
    e_ji = np.linalg.svd(F.T)[2][-1]
    rejected: dict = {}
    usable_i = _epipolar_angle(seg_i, e_ij) >= MIN_EPIPOLAR_ANGLE_DEG
    usable_j = _epipolar_angle(seg_j, e_ji) >= MIN_EPIPOLAR_ANGLE_DEG
    rejected["along the epipolar lines (no point-to-point correspondence)"] = int((~usable_i).sum())
    ii, jj = np.flatnonzero(usable_i), np.flatnonzero(usable_j)
    empty = SegmentMatches(np.zeros((0, 2), int), np.zeros(0), np.zeros((0, 2, 2)), np.zeros((0, 2, 2)), 0, rejected)
    if len(ii) == 0 or len(jj) == 0:
        return empty
    # ends of each segment of image i transferred onto every line of image j: l_j × F p
    lines_j = _lines(seg_j[jj])  # (J,3)
    ends = homogeneous(seg_i[ii])  # (I,2,3)
    epi = ends @ F.T  # (I,2,3) epipolar lines in image j
    hit = np.cross(epi[:, None, :, :], lines_j[None, :, None, :])  # (I,J,2,3)
    with np.errstate(divide="ignore", invalid="ignore"):
        hit = hit[..., :2] / hit[..., 2:]
    # position along each segment j (0 at its first end, its length at the second)
    a_j = seg_j[jj, 0]
    d_j = seg_j[jj, 1] - a_j
    len_j = np.linalg.norm(d_j, axis=1)
    u_j = d_j / len_j[:, None]
    s = np.einsum("ijek,jk->ije", hit - a_j[None, :, None, :], u_j)  # (I,J,2)
    lo, hi = np.minimum(s[..., 0], s[..., 1]), np.maximum(s[..., 0], s[..., 1])
    overlap = np.minimum(hi, len_j[None, :]) - np.maximum(lo, 0.0)
    len_i = np.linalg.norm(seg_i[ii, 1] - seg_i[ii, 0], axis=1)
    need = np.maximum(MIN_OVERLAP_PX, MIN_OVERLAP_FRACTION * np.minimum(len_i[:, None], len_j[None, :]))
    ok = np.isfinite(overlap) & (overlap >= need) & np.isfinite(s).all(axis=-1)
    if x_i is not None and len(x_i) >= 4:
        ok &= _parallax_plausible(F, e_ji, seg_i[ii], hit, np.asarray(x_i), np.asarray(x_j), neighbours)
    ci, cj = np.nonzero(ok)
    if len(ci) == 0:
        rejected["no candidate in image j"] = len(ii)
        return empty
    # shared stretch: sample it along segment j, map each sample back to line i through F
    t0 = np.maximum(lo[ci, cj], 0.0)
    t1 = np.minimum(hi[ci, cj], len_j[cj])
    frac = (np.arange(STRIP_SAMPLES) + 0.5) / STRIP_SAMPLES
    q = a_j[cj, None, :] + (t0[:, None] + frac[None, :] * (t1 - t0)[:, None])[..., None] * u_j[cj, None, :]  # (P,S,2)
    lines_i = _lines(seg_i[ii[ci]])  # (P,3)
    back = np.cross(homogeneous(q) @ F, lines_i[:, None, :])  # (P,S,3): l_i × Fᵀ q
    with np.errstate(divide="ignore", invalid="ignore"):
        p = back[..., :2] / back[..., 2:]
    score = _strip_score(img_i, img_j, p, q, seg_i[ii[ci]], seg_j[jj[cj]])
    score = np.where(np.isfinite(score), score, -1.0)
    return _select(ii, jj, ci, cj, score, seg_i, seg_j, min_score, min_margin, rejected, len(ii))


def _parallax_plausible(F, e_ji, seg, hit, x_i, x_j, k) -> np.ndarray:
    """(I, J) bool: the transferred ends of segment i on line j have a parallax (μ₀ with
    respect to ``[e]× F``) within the range of the k nearest point matches, widened by a
    quarter of that range and 2 % of the global span. (Wider gates let more wrong lines in and
    more true matches fail the ambiguity test: a quarter of the range and a quarter of the
    span matched 66 segments of corridor 000-004, this 132, 37 of 39 checked right.)"""
    A0 = skew(e_ji) @ F
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = relative_affine_structure(A0, e_ji, x_i, x_j)
    good = np.isfinite(mu)
    x_i, mu = x_i[good], mu[good]
    if len(mu) < 4:
        return np.ones(hit.shape[:2], bool)
    span = np.percentile(mu, 98) - np.percentile(mu, 2)
    mid = seg.mean(axis=1)
    near = np.argsort(np.linalg.norm(mid[:, None] - x_i[None], axis=2), axis=1)[:, :k]  # (I,k)
    lo, hi = mu[near].min(axis=1), mu[near].max(axis=1)
    margin = 0.25 * (hi - lo) + 0.02 * span
    n_i, n_j = hit.shape[:2]
    ends = np.broadcast_to(seg[:, None], (n_i, n_j, 2, 2)).reshape(-1, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        m = relative_affine_structure(A0, e_ji, ends, hit.reshape(-1, 2)).reshape(n_i, n_j, 2)
    inside = (m >= (lo - margin)[:, None, None]) & (m <= (hi + margin)[:, None, None])
    return inside.all(axis=-1)


def _strip_score(img_i, img_j, p, q, seg_i, seg_j) -> np.ndarray:
    """ZNCC of the strips across corresponding points p (P, S, 2) of image i and q of image j,
    the better of the whole strip and of either half; NaN where a strip leaves the image."""
    offsets = np.arange(-STRIP_HALF_WIDTH, STRIP_HALF_WIDTH + 1, dtype=np.float64)
    strips = []
    for img, pts, seg in ((img_i, p, seg_i), (img_j, q, seg_j)):
        d = seg[:, 1] - seg[:, 0]
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        left = np.stack([d[:, 1], -d[:, 0]], axis=1)  # (P,2), the brighter side
        xy = pts[:, :, None, :] + offsets[None, None, :, None] * left[:, None, None, :]  # (P,S,W,2)
        strips.append(_sample(img, xy))
    a, b = strips
    half = STRIP_HALF_WIDTH
    parts = [(slice(None),), (slice(0, half + 1),), (slice(half, None),)]
    best = np.full(len(p), -np.inf)
    for (cols,) in parts:
        best = np.fmax(best, _zncc(a[:, :, cols], b[:, :, cols]))
    return best


def _zncc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a.reshape(len(a), -1)
    b = b.reshape(len(b), -1)
    a = a - a.mean(axis=1, keepdims=True)
    b = b - b.mean(axis=1, keepdims=True)
    denom = np.sqrt((a * a).sum(axis=1) * (b * b).sum(axis=1))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(denom > 1e-6, (a * b).sum(axis=1) / denom, np.nan)


def _collinear(seg: np.ndarray, tol_px: float = 1.5, tol_deg: float = 2.0) -> np.ndarray:
    """(L, L) bool: segments on one line (fragments the detector split), within tol."""
    line = _lines(seg)
    ends = homogeneous(seg)  # (L,2,3)
    dist = np.abs(np.einsum("ak,bek->abe", line, ends)).max(axis=-1)  # ends of b to the line of a
    d = seg[:, 1] - seg[:, 0]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    cos = np.abs(d @ d.T)
    return (np.maximum(dist, dist.T) < tol_px) & (cos > np.cos(np.radians(tol_deg)))


def _select(ii, jj, ci, cj, score, seg_i, seg_j, min_score, min_margin, rejected, n_usable) -> SegmentMatches:
    """Best matches above min_score, mutual and clear: the best candidate of segment i beats
    every candidate on another line by min_margin, and no segment on another line than i's
    is a better match of it (fragments of one line, as the detector splits it, are not rivals)."""
    n_i, n_j = len(ii), len(jj)
    table = np.full((n_i, n_j), -np.inf)
    table[ci, cj] = score
    same_j, same_i = _collinear(seg_j[jj]), _collinear(seg_i[ii])
    best_j = np.argmax(table, axis=1)
    top = table[np.arange(n_i), best_j]
    rival = np.where(same_j[best_j], -np.inf, table).max(axis=1)  # best on another line of image j
    column = table[:, best_j]  # (I', I): column of each i's best
    col_rival = np.where(same_i, -np.inf, column).max(axis=0)  # best other-line segment of image i for it
    has = np.isfinite(top)
    strong = has & (top >= min_score)
    with np.errstate(invalid="ignore"):  # −inf − (−inf) where a segment has no candidate
        mutual = top > col_rival
        clear = (top - rival >= min_margin) & (top - col_rival >= min_margin)
    keep = strong & mutual & clear
    rejected["no candidate in image j"] = rejected.get("no candidate in image j", 0) + int((~has).sum())
    rejected[f"strips unlike (ZNCC < {min_score})"] = int((has & ~strong).sum())
    rejected["a segment of another line matches better"] = int((strong & ~mutual).sum())
    rejected[f"ambiguous (a rival within {min_margin} ZNCC)"] = int((strong & mutual & ~clear).sum())
    a = ii[np.flatnonzero(keep)]
    b = jj[best_j[keep]]
    pairs = np.column_stack([a, b]).astype(int) if len(a) else np.zeros((0, 2), int)
    return SegmentMatches(pairs, top[keep], seg_i[a], seg_j[b], len(ci), rejected)


__all__ = ["SegmentMatches", "detect_segments", "match_segments"]
