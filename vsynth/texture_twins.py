"""Float64 NumPy twins of the edge filter of ``kernels/textures.py`` (the unit that decides
every mortar, checker and grout edge of the ray-cast textures): :func:`octave_weight`,
:func:`pulse_second_integral`, :func:`filtered_pulse`, elementwise on arrays, the same
formulas as the ``@wp.func`` of the same names (``tests/test_raycast.py`` compares them)."""

from __future__ import annotations

import numpy as np

from vsynth.kernels import textures as tk

EDGE, BAND_PASS, BAND_STOP = float(tk.EDGE), float(tk.BAND_PASS), float(tk.BAND_STOP)


def octave_weight(frequency, w) -> np.ndarray:
    """Weight of detail at ``frequency`` (cycles/m) for a footprint ``w`` (m)."""
    q = np.asarray(frequency, np.float64) * w
    return np.clip((BAND_STOP - q) / (BAND_STOP - BAND_PASS), 0.0, 1.0)


def pulse_second_integral(x, period, width) -> np.ndarray:
    """∫₀ˣ∫₀ˢ of the pulse train that is 1 on ``[0, width)`` of every ``period``."""
    x, period, width = (np.asarray(a, np.float64) for a in (x, period, width))
    c = np.floor(x / period)
    r = x - c * period
    G_r = np.where(r <= width, 0.5 * r * r, width * r - 0.5 * width * width)
    G_p = width * period - 0.5 * width * width
    return width * period * 0.5 * c * (c - 1.0) + c * G_p + c * width * r + G_r


def filtered_pulse(x, period, width, w) -> np.ndarray:
    """The pulse train filtered by a tent of half-width ``EDGE · w``, faded to its mean
    ``width / period`` as the period nears ``1 / BAND_STOP`` footprints."""
    x, period, width, w = (np.asarray(a, np.float64) for a in (x, period, width, w))
    x0 = x - np.floor(x / period) * period
    h = np.maximum(EDGE * w, 1.0e-4 * period)
    tent = (
        pulse_second_integral(x0 + h, period, width)
        - 2.0 * pulse_second_integral(x0, period, width)
        + pulse_second_integral(x0 - h, period, width)
    ) / (h * h)
    mean = width / period
    return mean + (np.clip(tent, 0.0, 1.0) - mean) * octave_weight(1.0 / period, w)


__all__ = ["filtered_pulse", "octave_weight", "pulse_second_integral"]
