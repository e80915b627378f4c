"""The exposure of two photographs: view j ≈ gain · view i + offset, per channel.

Two photographs of one scene rarely share their exposure (auto exposure, white balance,
light through a window): VGG Corridor's image 004 is about 4 grey levels darker than 000
where they see the same points (fitted: 0.981 × 000 − 0.97). :class:`vsynth.RenderPlan` takes ``exposure=(gain, offset)`` and
moves the virtual view's exposure from view i's (t = 0) to view j's (t = 1); this module
estimates it from a dense match: the colours of matched pixels of view i against view j's
(bilinear) at their transfer ``x_j ≅ A∞ x + μ e``, a robust line per channel (SciPy's
``least_squares``, soft-L1 loss with a scale of 2 % of the range), leaving out pixels that
are clipped (within 2 % of either end of the range) in either view.

On VGG Corridor 000–004 (pln), t = 1 from image 000 alone against the real 004
(``python docs/images_report.py``): 23.64 → 24.13 dB over the whole image, 27.31 → 28.16 dB
over the co-visible pixels (see ``docs/images.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares

from .errors import InvalidInput
from .images import check_image

#: At least this many matched, unclipped pixels, else the exposure is left equal.
MIN_SAMPLES = 200
#: A gain outside this range is no exposure change but a failed match: left equal.
GAIN_RANGE = (0.25, 4.0)


@dataclass(frozen=True)
class Exposure:
    """view j ≈ gain · view i + offset (per channel, in the images' units: 0–255 for uint8)."""

    gain: np.ndarray  # (C,)
    offset: np.ndarray  # (C,)
    samples: int  # the matched pixels it was fitted to
    residual: float  # root of the median squared residual, worst channel (images' units)
    note: str  # what was done, one line

    def pair(self) -> tuple[np.ndarray, np.ndarray]:
        """(gain, offset), as :class:`vsynth.RenderPlan` takes it."""
        return self.gain, self.offset


def _equal(channels: int, samples: int, note: str) -> Exposure:
    return Exposure(np.ones(channels), np.zeros(channels), samples, float("nan"), note)


def estimate_exposure(model, image_i, image_j, mu_i, matched_i, *, max_samples: int = 20000, seed: int = 0) -> Exposure:
    """The exposure of view j against view i from the matched pixels of view i.

    model : a fitted :class:`vsynth.ViewSynthesis` (its ``A_inf``, ``epipole``).
    image_i, image_j : (H, W) or (H, W, C) uint8 or float in [0, 1], the same channels (a
        fourth is alpha: gain 1, offset 0).
    mu_i : (H, W) μ of view i; matched_i : (H, W) bool, the pixels whose μ was matched (e.g.
        ``DenseStructure.matched_i``).
    max_samples : a random subset of the matched pixels this large (``seed``).

    Too few usable pixels, or a gain outside :data:`GAIN_RANGE`, leave the exposure equal
    (gain 1, offset 0), said in ``note``.
    """
    mu_i = np.asarray(mu_i, np.float64)
    matched_i = np.asarray(matched_i)
    if mu_i.ndim != 2 or matched_i.shape != mu_i.shape:
        raise InvalidInput(f"mu_i, matched_i: expected two (H, W) arrays of one shape, got {mu_i.shape} and "
                           f"{matched_i.shape}")  # fmt: skip
    image_i = check_image(image_i, "image_i", mu_i.shape)
    image_j = check_image(image_j, "image_j")
    a, b = (np.asarray(x, np.float32).reshape(*x.shape[:2], -1) for x in (image_i, image_j))
    C = a.shape[2]
    if b.shape[2] != C:
        raise InvalidInput(f"image_j: {b.shape[2]} channel(s), expected {C} like image_i")
    top = 255.0 if np.asarray(image_i).dtype == np.uint8 else 1.0
    rr, cc = np.nonzero(matched_i.astype(bool) & np.isfinite(mu_i))
    if len(rr) > max_samples:
        pick = np.random.default_rng(seed).choice(len(rr), max_samples, replace=False)
        rr, cc = rr[pick], cc[pick]
    q = np.column_stack([cc, rr, np.ones(len(rr))]) @ np.asarray(model.A_inf, np.float64).T
    q += mu_i[rr, cc, None] * np.asarray(model.epipole, np.float64)  # x_j ≅ A∞ x + μ e (Eq. 11)
    with np.errstate(divide="ignore", invalid="ignore"):
        xj = np.where(q[:, 2:] > 0, q[:, :2] / q[:, 2:], -1e6).astype(np.float32)
    Hj, Wj = b.shape[:2]
    inside = (xj[:, 0] >= 0) & (xj[:, 0] <= Wj - 1) & (xj[:, 1] >= 0) & (xj[:, 1] <= Hj - 1)
    rr, cc, xj = rr[inside], cc[inside], xj[inside]
    if len(rr) < MIN_SAMPLES:
        return _equal(C, len(rr), f"exposure left equal: {len(rr)} matched pixels land in view j (< {MIN_SAMPLES})")
    colour = min(C, 3)  # a fourth channel is alpha: left as it is
    c_i = a[rr, cc][:, :colour]  # (N, colour)
    c_j = cv2.remap(b, xj[:, :1], xj[:, 1:], cv2.INTER_LINEAR).reshape(len(rr), C)[:, :colour]
    lo, hi = 0.02 * top, 0.98 * top
    use = np.all((c_i > lo) & (c_i < hi) & (c_j > lo) & (c_j < hi), axis=1)
    if use.sum() < MIN_SAMPLES:
        return _equal(
            C, int(use.sum()), f"exposure left equal: {int(use.sum())} unclipped matched pixels (< {MIN_SAMPLES})"
        )
    x, y = c_i[use].astype(np.float64), c_j[use].astype(np.float64)
    gain, offset, residual = np.ones(C), np.zeros(C), np.zeros(C)
    for k in range(colour):
        fit = least_squares(lambda p, k=k: p[0] * x[:, k] + p[1] - y[:, k], [1.0, 0.0], loss="soft_l1",
                            f_scale=0.02 * top)  # fmt: skip
        gain[k], offset[k] = fit.x
        residual[k] = np.sqrt(np.median(fit.fun**2))
    if not np.all((gain >= GAIN_RANGE[0]) & (gain <= GAIN_RANGE[1])):
        return _equal(
            C, int(use.sum()), f"exposure left equal: fitted gain {np.round(gain, 3).tolist()} outside {GAIN_RANGE}"
        )
    unit = "grey levels" if top == 255 else "(of 1)"
    note = (f"exposure: view j ≈ {' / '.join(f'{g:.3f}' for g in gain[:colour])} × view i "
            f"{' / '.join(f'{o:+.2f}' for o in offset[:colour])} {unit} ({int(use.sum())} matched pixels)")  # fmt: skip
    return Exposure(gain, offset, int(use.sum()), float(np.max(residual)), note)


__all__ = ["GAIN_RANGE", "MIN_SAMPLES", "Exposure", "estimate_exposure"]
