"""Images in, point matches out: loading, SIFT, ratio test and mutual check (OpenCV).

* :func:`load_image` — a path (any format OpenCV or imageio reads) or an array, grey or
  colour, to an 8-bit grey image (what SIFT and the line-segment detector take) and the
  colour original for figures;
* :func:`match_points` — SIFT keypoints of both images (``cv2.SIFT_create``), RootSIFT
  descriptors, nearest neighbours both ways by a FLANN k-d forest, kept when the nearest is
  clearly nearer than the second (Lowe's ratio test) and the match is mutual;
* :func:`guided_matches` — the same test once F is known, among the keypoints near each
  keypoint's epipolar line only (guided matching, Hartley & Zisserman §11.6): a match whose
  look-alikes lie off the line is no longer ambiguous.

Positions are OpenCV's: the centre of the top-left pixel is (0, 0), u to the right, v down —
the convention of the VGG sets' corners too.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ._checks import check_grey, check_integer, check_matrix, check_positive, check_real, describe
from .errors import DegenerateConfiguration, InvalidInput
from .imagefile import read_image

#: Lowe's ratio: a match is kept when its nearest descriptor distance is below this fraction
#: of the second nearest (Lowe 2004 used 0.8; fewer, surer matches below).
RATIO = 0.8
#: Keypoints kept per image (the strongest by response); bounds the matching time on large
#: photographs (1024 × 768 gives ~9000 without a bound).
MAX_FEATURES = 6000
#: Whether the front end matches the keypoints a second time along the epipolar lines of the
#: first F (:func:`guided_matches`) and fits to those (``from_images(guided=...)``). On by
#: default since 2026-12-24: over the VGG pairs and 8 seeds it accepts 7 of the issue's 9 pairs
#: within their tolerance at every seed, with no fit accepted beyond its tolerance
#: (docs/guided-matching.md); the unguided pass, 6 at most seeds.
GUIDED = True


@dataclass(frozen=True)
class Image:
    """An input photograph: ``grey`` (H, W) uint8 for the detectors, ``rgb`` (H, W, 3) uint8
    for figures, and where it came from."""

    grey: np.ndarray
    rgb: np.ndarray
    source: str

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return self.grey.shape[1], self.grey.shape[0]


def _to_uint8(a: np.ndarray, name: str) -> np.ndarray:
    if a.dtype == np.uint8:
        return a
    if a.dtype == bool:
        return a.astype(np.uint8) * 255
    if a.dtype.kind in "iu":
        top = 65535 if a.max(initial=0) > 255 else 255
        return np.clip(a.astype(np.float64) * (255.0 / top), 0, 255).round().astype(np.uint8)
    if a.dtype.kind == "f":
        if not np.isfinite(a).all():
            raise InvalidInput(f"{name}: the image contains NaN or inf")
        scale = 255.0 if a.max(initial=0.0) <= 1.0 else 1.0  # floats in [0, 1], or already 0-255
        return np.clip(a * scale, 0, 255).round().astype(np.uint8)
    raise InvalidInput(f"{name}: expected a numeric image array, got dtype {a.dtype}")


def load_image(image, name: str = "image") -> Image:
    """A path or an array (H, W), (H, W, 1), (H, W, 3) RGB or (H, W, 4) RGBA, of any integer
    or float dtype (floats in [0, 1] or 0-255) → :class:`Image`."""
    import cv2

    if isinstance(image, Image):
        return image
    if isinstance(image, str | os.PathLike):
        source = os.fspath(image)
        a = read_image(source, name)  # untrusted files: the declared size checked before decoding
    else:
        source = "<array>"
        try:
            a = np.asarray(image)
        except Exception as exc:  # noqa: BLE001
            raise InvalidInput(f"{name}: expected a path or an image array, got {type(image).__name__}") from exc
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (3, 4)):
        raise InvalidInput(f"{name}: expected an image of shape (H, W), (H, W, 3) or (H, W, 4), got {a.shape}")
    if min(a.shape[:2]) < 32:
        raise InvalidInput(f"{name}: image of {a.shape[1]}×{a.shape[0]} pixels is too small (at least 32×32)")
    a = _to_uint8(a, name)
    if a.ndim == 3:
        rgb = np.ascontiguousarray(a[..., :3])
        grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    else:
        grey = np.ascontiguousarray(a)
        rgb = np.repeat(grey[..., None], 3, axis=2)
    return Image(grey, rgb, source)


def load_pair(image_i, image_j) -> tuple[Image, Image]:
    """Both images, checked to have one size (one camera: equal intrinsics)."""
    a, b = load_image(image_i, "image_i"), load_image(image_j, "image_j")
    if a.size != b.size:
        raise InvalidInput(
            f"image_j: {b.size[0]}×{b.size[1]} pixels, image_i {a.size[0]}×{a.size[1]}: the two views must come from "
            "one camera at one resolution (equal intrinsics)"
        )
    return a, b


def check_matching(ratio, max_features) -> tuple[float, int]:
    """The options of :func:`match_points`: ``ratio`` a number in (0, 1], ``max_features`` an
    integer >= 8; else InvalidInput naming the argument."""
    try:
        r = check_real(ratio, "ratio")
    except InvalidInput:
        r = np.nan
    if not 0 < r <= 1:
        raise InvalidInput(f"ratio: expected a number in (0, 1], got {describe(ratio)}")
    return r, check_integer(max_features, "max_features", low=8)


@dataclass(frozen=True)
class PointMatches:
    """Matched keypoints of two images.

    ``x_i``, ``x_j`` (N, 2) float64 pixel positions; ``scale_i``, ``scale_j`` (N,) keypoint
    sizes (pixels); ``ratio`` (N,) nearest / second-nearest descriptor distance (lower is
    surer); ``n_keypoints`` (keypoints in image i, in image j); ``n_candidates``: matches
    before the ratio test and mutual check; ``n_unguided``: for guided matches
    (:func:`guided_matches`), the matches of the first, unguided pass, else None."""

    x_i: np.ndarray
    x_j: np.ndarray
    scale_i: np.ndarray
    scale_j: np.ndarray
    ratio: np.ndarray
    n_keypoints: tuple[int, int]
    n_candidates: int
    n_unguided: int | None = None

    def __len__(self) -> int:
        return len(self.x_i)


def sift_features(grey: np.ndarray, max_features: int = MAX_FEATURES) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SIFT keypoints of a grey uint8 image → positions (K, 2), sizes (K,), RootSIFT
    descriptors (K, 128) float32 (L1-normalised, square-rooted: Arandjelović & Zisserman)."""
    import cv2

    sift = cv2.SIFT_create(nfeatures=max_features)
    keypoints, desc = sift.detectAndCompute(grey, None)
    if not keypoints:
        return np.zeros((0, 2)), np.zeros(0), np.zeros((0, 128), np.float32)
    xy = np.array([k.pt for k in keypoints], dtype=np.float64)
    size = np.array([k.size for k in keypoints], dtype=np.float64)
    desc = desc / np.maximum(desc.sum(axis=1, keepdims=True), 1e-12)
    return xy, size, np.sqrt(desc).astype(np.float32)


def _nearest_two(query: np.ndarray, train: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices and distances (Q, 2) of the two nearest train descriptors of each query."""
    import cv2

    if len(train) < 2 or len(query) == 0:
        return np.zeros((len(query), 2), int), np.full((len(query), 2), np.inf)
    if len(query) * len(train) <= 4e6:  # exact search is faster than building a forest
        matcher = cv2.BFMatcher(cv2.NORM_L2)
    else:
        cv2.setRNGSeed(0)  # the k-d forest is randomised: one seed, reproducible matches
        matcher = cv2.FlannBasedMatcher(dict(algorithm=1, trees=4), dict(checks=64))
    found = matcher.knnMatch(query, train, k=2)
    idx = np.array([[m[0].trainIdx, m[1].trainIdx] if len(m) == 2 else [m[0].trainIdx, -1] for m in found])
    dist = np.array([[m[0].distance, m[1].distance] if len(m) == 2 else [m[0].distance, np.inf] for m in found])
    return idx, dist


def match_points(grey_i: np.ndarray, grey_j: np.ndarray, *, ratio: float = RATIO,
                 max_features: int = MAX_FEATURES) -> PointMatches:  # fmt: skip
    """SIFT matches of two grey uint8 images with the ratio test and a mutual check.

    ``ratio``: Lowe's threshold (:data:`RATIO`); ``max_features``: keypoints kept per image.
    Raises InvalidInput for an image that is not 2-D uint8 (:func:`load_image` makes one) or
    a bad ``ratio`` / ``max_features``; DegenerateConfiguration when an image has fewer than
    8 keypoints."""
    ratio, max_features = check_matching(ratio, max_features)
    return _match_points(check_grey(grey_i, "grey_i"), check_grey(grey_j, "grey_j"), ratio, max_features)


def _match_points(grey_i: np.ndarray, grey_j: np.ndarray, ratio: float, max_features: int) -> PointMatches:
    """Worker of :func:`match_points` (arguments checked)."""
    return _match_features(_features(grey_i, "image_i", max_features), _features(grey_j, "image_j", max_features),
                           ratio)  # fmt: skip


def _features(grey: np.ndarray, name: str, max_features: int) -> tuple:
    """:func:`sift_features` of an image, refused below 8 keypoints."""
    features = sift_features(grey, max_features)
    if len(features[0]) < 8:
        raise DegenerateConfiguration(f"{name}: only {len(features[0])} SIFT keypoints (a blank or textureless image?)")
    return features


def _match_features(features_i: tuple, features_j: tuple, ratio: float) -> PointMatches:
    """Ratio test and mutual check over all keypoints of :func:`sift_features` ×2."""
    d_i, d_j = features_i[2], features_j[2]
    fwd, fwd_d = _nearest_two(d_i, d_j)
    bwd, _ = _nearest_two(d_j, d_i)
    r = fwd_d[:, 0] / np.maximum(fwd_d[:, 1], 1e-12)
    q = np.arange(len(d_i))
    keep = (r < ratio) & (bwd[fwd[:, 0], 0] == q)  # ratio test, mutual nearest neighbours
    return _one_per_place(features_i, features_j, q[keep], fwd[keep, 0], r[keep], len(d_i))


def _one_per_place(features_i, features_j, a, b, r, n_candidates: int, n_unguided=None) -> PointMatches:
    """Matches a ↔ b of keypoint indices; SIFT gives a keypoint one descriptor per dominant
    orientation: one match kept per place."""
    (p_i, s_i, _), (p_j, s_j, _) = features_i, features_j
    _, first = np.unique(np.round(np.column_stack([p_i[a], p_j[b]]), 2), axis=0, return_index=True)
    first = np.sort(first)
    a, b = a[first], b[first]
    return PointMatches(p_i[a], p_j[b], s_i[a], s_j[b], r[first], (len(p_i), len(p_j)), n_candidates, n_unguided)


#: Rows of the keypoint-pair tables guided matching computes at once (bounds its memory:
#: 512 × 6000 pairs in float64, 25 MB a table).
_GUIDED_ROWS = 512
#: Guided matching's ambiguity band (px): a candidate passes the ratio test against every
#: keypoint within this distance of the epipolar line, not only those within the inlier
#: threshold. On the textured room (tiles: look-alikes along every line) the second nearest
#: within the threshold alone passed 158 matches more than 3 px off, 18 % of them (0.30 px
#: threshold); within 3 px, 7 of 558 on the faces; within 10 px, 2 of 450.
GUIDED_BAND = 10.0


def guided_matches(features_i: tuple, features_j: tuple, F, threshold: float, *, ratio: float = RATIO,
                   band: float = GUIDED_BAND, n_unguided: int | None = None) -> PointMatches:  # fmt: skip
    """Matches of :func:`sift_features` ×2 under a known F (guided matching).

    For each keypoint of image i, the keypoints of image j within ``threshold`` px (Sampson
    distance) of its epipolar line are its candidates; the nearest descriptor among them is
    kept when it is nearer than ``ratio`` × the second nearest within ``band`` px of the
    line (Lowe's test, against the look-alikes near the line only: those far off it cannot
    be confused with it under F) or no other keypoint lies in the band, and when the match
    is mutual (the keypoint of image i is the nearest of its match's own candidates).

    Every match returned lies within ``threshold`` of F (its residuals are truncated there,
    as an inlier set's are); ``n_unguided`` is recorded on the result. Raises InvalidInput
    naming the argument for features not of :func:`sift_features`' layout, F not a finite
    (3, 3), or a bad ``threshold``, ``ratio`` or ``band``."""
    features_i, features_j = _check_features(features_i, "features_i"), _check_features(features_j, "features_j")
    F = check_matrix(F, "F", (3, 3))
    threshold, band = check_positive(threshold, "threshold", "pixels"), check_positive(band, "band", "pixels")
    ratio = check_matching(ratio, 8)[0]
    return _guided_matches(features_i, features_j, F, threshold, ratio, band, n_unguided)


def _check_features(features, name: str) -> tuple:
    """(K, 2) positions, (K,) sizes, (K, 128) unit descriptors, as :func:`sift_features` gives."""
    try:
        p, s, d = (np.asarray(a) for a in features)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"{name}: expected (positions, sizes, descriptors) of sift_features") from exc
    k = len(p)
    if p.shape != (k, 2) or s.shape != (k,) or d.ndim != 2 or len(d) != k or d.dtype.kind != "f":
        raise InvalidInput(f"{name}: expected positions (K, 2), sizes (K,), float descriptors (K, D); got shapes "
                           f"{p.shape}, {s.shape}, {d.shape}")  # fmt: skip
    return p.astype(np.float64), s, d


def _guided_matches(features_i, features_j, F, threshold: float, ratio: float, band: float, n_unguided) -> PointMatches:
    """Worker of :func:`guided_matches` (arguments checked)."""
    (p_i, _, d_i), (p_j, _, d_j) = features_i, features_j
    band = max(band, threshold)  # the candidates lie within the band
    q = np.column_stack([p_j, np.ones(len(p_j))])
    Ftq = q @ F  # (J, 3): Fᵀx_j, the epipolar lines of image j's keypoints in image i
    best, second = np.full(len(p_i), np.inf), np.full(len(p_i), np.inf)  # descriptor distances
    near = np.zeros(len(p_i), int)
    col_best, col_near = np.full(len(p_j), np.inf), np.full(len(p_j), -1)  # image j's nearest candidate
    columns = np.arange(len(p_j))
    for start in range(0, len(p_i), _GUIDED_ROWS):
        rows = slice(start, start + _GUIDED_ROWS)
        p = np.column_stack([p_i[rows], np.ones(len(p_i[rows]))])
        Fp = p @ F.T  # (R, 3): epipolar lines in image j
        c = Fp @ q.T  # (R, J): x_jᵀ F x_i
        d2 = c * c / ((Fp[:, :1] ** 2 + Fp[:, 1:2] ** 2) + (Ftq[:, 0] ** 2 + Ftq[:, 1] ** 2)[None])  # Sampson²
        r, k = np.nonzero(d2 < band * band)
        dot = np.einsum("ij,ij->i", d_i[start + r], d_j[k], dtype=np.float64)
        in_band = np.full(c.shape, np.inf)
        in_band[r, k] = np.sqrt(np.maximum(2.0 - 2.0 * dot, 0.0))  # unit descriptors: |a - b|² = 2 - 2 a·b
        candidate = np.where(d2 < threshold * threshold, in_band, np.inf)
        n = np.argmin(candidate, axis=1)
        best[rows], near[rows] = candidate[np.arange(len(n)), n], n
        in_band[np.arange(len(n)), n] = np.inf
        second[rows] = in_band.min(axis=1)
        m = np.argmin(candidate, axis=0)
        better = candidate[m, columns] < col_best
        col_best[better], col_near[better] = candidate[m[better], columns[better]], start + m[better]
    a = np.arange(len(p_i))
    keep = np.isfinite(best) & (best < ratio * second)  # a lone candidate has no look-alike: kept
    keep[keep] &= col_near[near[keep]] == a[keep]
    r = np.zeros(len(p_i))  # ratio 0: a lone candidate
    np.divide(best, second, out=r, where=keep & np.isfinite(second))
    return _one_per_place(features_i, features_j, a[keep], near[keep], r[keep], len(p_i), n_unguided)


__all__ = ["Image", "PointMatches", "check_matching", "guided_matches", "load_image", "load_pair",
           "match_points", "sift_features"]  # fmt: skip
