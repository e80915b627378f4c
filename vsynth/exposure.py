"""The exposure of two photographs: view j ≈ gain · view i + offset, per channel, and the
vignetting of the lens they share.

Two photographs of one scene rarely share their exposure (auto exposure, white balance,
light through a window): VGG Corridor's image 004 is about 4 grey levels darker than 000
where they see the same points (fitted: 0.981 × 000 − 0.97). :class:`vsynth.RenderPlan` takes
``exposure=(gain, offset)`` and moves the virtual view's exposure from view i's (t = 0) to
view j's (t = 1) (:func:`exposure_at`); this module estimates it from a dense match: the
colours of matched pixels of view i against view j's (bilinear) at their transfer
``x_j ≅ A∞ x + μ e``, a robust line per channel (SciPy's ``least_squares``, soft-L1 loss with
a scale of 2 % of the range), leaving out pixels that are clipped (within 2 % of either end
of the range) in either view.

Vignetting: one camera darkens the corners of both photographs alike, ``V = 1 + k₁ρ² + k₂ρ⁴``
(:func:`vignetting`; ρ the distance from the image centre in half diagonals), so a point that
moves outwards between the views darkens, one that moves inwards brightens: on VGG Corridor
000 → 004 (forward motion) the frame at t = 1 from 000 was 2 grey levels too bright at 250 px
from the centre, 7 at 300, 14 at 350. The model is then ``c_j / V(ρ_j) = gain · c_i / V(ρ_i) +
offset``, fitted jointly (k₁, k₂ shared by the channels) after the lines; left out (k = 0)
where the matched pixels barely change their radius or V leaves :data:`VIGNETTING_RANGE` on
the image. Fitted on the Corridor pairs 000-002, 002-004, 000-004, 004-006, 006-008, 004-008:
V = 0.78-0.86 at ρ = 1, the co-visible PSNR at t = 1 from one view +0.2 to +0.9 dB.

On VGG Corridor 000–004 (pln), t = 1 from image 000 alone against the real 004
(``python docs/images_report.py``): 23.58 → 24.12 dB over the whole image with the exposure,
24.57 dB with the vignetting too; 27.99 → 29.11 → 29.83 dB over the co-visible pixels (see
``docs/images.md``; ±0.3 dB with the seed of the completion).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares

from ._checks import check_integer, check_seed
from .errors import InvalidInput
from .images import check_image

#: At least this many matched, unclipped pixels, else the exposure is left equal.
MIN_SAMPLES = 200
#: A gain outside this range is no exposure change but a failed match: left equal.
GAIN_RANGE = (0.25, 4.0)
#: A fitted vignetting V outside this range anywhere on the image (ρ ≤ 1) is no lens: left out.
VIGNETTING_RANGE = (0.4, 1.1)
#: Vignetting is fitted only if the matched pixels' ρ² changes by at least this much (mean).
MIN_RADIAL_CHANGE = 0.01


def lens_frame(shape) -> tuple[float, float, float]:
    """(c_x, c_y, 1/s²) of an image of ``shape`` (H, W, …): its centre ((W − 1)/2, (H − 1)/2)
    and s half its diagonal, √(W² + H²)/2 — where ρ of :func:`vignetting` is measured from."""
    h, w = shape[:2]
    return (w - 1) / 2, (h - 1) / 2, 4.0 / (w * w + h * h)


def _rho2(shape, x, y) -> np.ndarray:
    """ρ² at pixels (x, y) of an image of ``shape`` (see :func:`vignetting`)."""
    cx, cy, inv_s2 = lens_frame(shape)
    dx, dy = np.asarray(x, np.float64) - cx, np.asarray(y, np.float64) - cy
    return (dx * dx + dy * dy) * inv_s2


def _falloff(k, rho2):
    return 1.0 + rho2 * (k[0] + k[1] * rho2)


def vignetting(k, shape, x, y) -> np.ndarray:
    """``V = 1 + k₁ρ² + k₂ρ⁴`` at pixels (x, y) (arrays) of an image of ``shape`` (H, W, …):
    ρ = |(x, y) − c| / s, centre c = ((W − 1)/2, (H − 1)/2), s half the diagonal, √(W² + H²)/2
    (``kernels.splatting.vignetting_at``)."""
    return _falloff(k, _rho2(shape, x, y))


def _extremes(k) -> tuple[float, float]:
    """The least and largest V over ρ ∈ [0, 1] (the image lies within ρ < 1)."""
    v = _falloff(k, np.linspace(0.0, 1.0, 257))
    return float(v.min()), float(v.max())


def check_vignetting(k, name: str = "vignetting") -> tuple[float, float]:
    """(k₁, k₂) as two floats, finite, with V > 0 on the image; else :class:`InvalidInput`."""
    try:
        k1, k2 = (float(x) for x in np.asarray(k, np.float64).reshape(2))
    except (TypeError, ValueError):
        raise InvalidInput(f"{name}: expected (k1, k2), two numbers, got {k!r}") from None
    if not (np.isfinite(k1) and np.isfinite(k2)) or _extremes((k1, k2))[0] <= 0:
        raise InvalidInput(f"{name}: expected finite (k1, k2) with 1 + k1·ρ² + k2·ρ⁴ > 0 for ρ ≤ 1, got {k!r}")
    return k1, k2


def exposure_at(gain, offset, t: float):
    """Gain and offset of view i and of view j at t → ((g_i, o_i), (g_j, o_j)), each (C,).

    The exposure of the virtual view moves linearly from view i's (t = 0) to view j's (t = 1),
    where view j ≈ gain · view i + offset: a colour c_i of view i is shown as
    (1 + t(gain − 1)) c_i + t·offset, a colour c_j of view j as that of c_i = (c_j − offset)/gain.
    """
    a, b = np.asarray(gain, np.float64), np.asarray(offset, np.float64)
    g_i, o_i = 1 + t * (a - 1), t * b
    return (g_i, o_i), (g_i / a, o_i - g_i * b / a)


@dataclass(frozen=True)
class Exposure:
    """view j ≈ gain · view i + offset (per channel, in the images' units: 0–255 for uint8)."""

    gain: np.ndarray  # (C,)
    offset: np.ndarray  # (C,)
    samples: int  # the matched pixels it was fitted to
    residual: float | None  # root of the median squared residual, worst channel (images' units); None if left equal
    note: str  # what was done, one line
    vignetting: tuple[float, float] = (0.0, 0.0)  # (k₁, k₂) of :func:`vignetting`; the gain and
    # offset then relate the images without it

    def pair(self) -> tuple[np.ndarray, np.ndarray]:
        """(gain, offset), as :class:`vsynth.RenderPlan` takes it."""
        return self.gain, self.offset

    def options(self) -> dict:
        """The keyword arguments of :class:`vsynth.RenderPlan` (and ``render_view``) that apply
        it: ``exposure`` and ``vignetting``."""
        return dict(exposure=self.pair(), vignetting=self.vignetting)


def _equal(channels: int, samples: int, note: str) -> Exposure:
    return Exposure(np.ones(channels), np.zeros(channels), samples, None, note)


def estimate_exposure(model, image_i, image_j, mu_i, matched_i, *, max_samples: int = 20000, seed: int = 0,
                      fit_vignetting: bool = True) -> Exposure:  # fmt: skip
    """The exposure of view j against view i from the matched pixels of view i, and (with
    ``fit_vignetting``) the vignetting of their lens.

    model : a fitted :class:`vsynth.ViewSynthesis` (its ``A_inf``, ``epipole``).
    image_i, image_j : (H, W) or (H, W, C) uint8 or float in [0, 1], the same channels (a
        fourth is alpha: gain 1, offset 0).
    mu_i : (H, W) μ of view i; matched_i : (H, W) bool, the pixels whose μ was matched (e.g.
        ``DenseStructure.matched_i``).
    max_samples : a random subset of the matched pixels this large (``seed``), a positive
        integer (``seed`` a non-negative one).

    Too few usable pixels, or a gain outside :data:`GAIN_RANGE`, leave the exposure equal
    (gain 1, offset 0), said in ``note``; so does a vignetting left out.
    """
    max_samples = check_integer(max_samples, "max_samples", low=1)
    seed = check_seed(seed)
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
    k, lens_note = (0.0, 0.0), ""
    if fit_vignetting:
        radii = (image_i.shape, cc[use], rr[use]), (image_j.shape, xj[use, 0], xj[use, 1])
        k, gain, offset, residual, lens_note = _fit_vignetting(x, y, radii, gain, offset, residual, top)
    unit = "grey levels" if top == 255 else "(of 1)"
    note = (f"exposure: view j ≈ {' / '.join(f'{g:.3f}' for g in gain[:colour])} × view i "
            f"{' / '.join(f'{o:+.2f}' for o in offset[:colour])} {unit} ({int(use.sum())} matched pixels)"
            f"{lens_note}")  # fmt: skip
    return Exposure(gain, offset, int(use.sum()), float(np.max(residual)), note, k)


def _fit_vignetting(x, y, radii, gain, offset, residual, top):
    """The joint fit of ``y / V_j = gain · x / V_i + offset`` (x, y: (N, colour) colours of view i
    and j; radii: (shape, columns, rows) of the samples in each view) from the lines' gain
    and offset → (k, gain, offset, residual, note); k = (0, 0) and the lines kept if left out."""
    (shape_i, u_i, v_i), (shape_j, u_j, v_j) = radii
    r2_i, r2_j = _rho2(shape_i, u_i, v_i), _rho2(shape_j, u_j, v_j)
    change = float(np.mean(np.abs(r2_j - r2_i)))
    if change < MIN_RADIAL_CHANGE:
        note = f"; vignetting left out: ρ² changes by {change:.3f} (< {MIN_RADIAL_CHANGE})"
        return (0.0, 0.0), gain, offset, residual, note
    colour = x.shape[1]

    def residuals(p):
        V_i, V_j = _falloff(p, r2_i), _falloff(p, r2_j)
        g, o = p[2 : 2 + colour], p[2 + colour :]
        return (V_j[:, None] * (g * x / V_i[:, None] + o) - y).ravel()

    start = np.concatenate([[0.0, 0.0], gain[:colour], offset[:colour]])
    fit = least_squares(residuals, start, loss="soft_l1", f_scale=0.02 * top)
    k = (float(fit.x[0]), float(fit.x[1]))
    lo, hi = _extremes(k)
    if not (VIGNETTING_RANGE[0] <= lo and hi <= VIGNETTING_RANGE[1]):
        note = f"; vignetting left out: fitted V from {lo:.3f} to {hi:.3f} on the image, outside {VIGNETTING_RANGE}"
        return (0.0, 0.0), gain, offset, residual, note
    gain, offset, residual = gain.copy(), offset.copy(), residual.copy()
    gain[:colour], offset[:colour] = fit.x[2 : 2 + colour], fit.x[2 + colour :]
    residual[:colour] = np.sqrt(np.median(fit.fun.reshape(-1, colour) ** 2, axis=0))
    return k, gain, offset, residual, f"; vignetting V = {1 + k[0] + k[1]:.3f} at ρ = 1 (the corners)"


__all__ = [
    "GAIN_RANGE",
    "MIN_RADIAL_CHANGE",
    "MIN_SAMPLES",
    "VIGNETTING_RANGE",
    "Exposure",
    "check_vignetting",
    "estimate_exposure",
    "exposure_at",
    "lens_frame",
    "vignetting",
]
