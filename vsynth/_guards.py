"""Degeneracy guards: well-formed data that cannot determine the answer.

Each test is written once here and raises :class:`~vsynth.errors.DegenerateConfiguration`
with the caller's message. They run inside the workers (a refit may meet them too), unlike
the input checks of :mod:`vsynth._checks`, which run once at the public edge.
"""

from __future__ import annotations

import numpy as np

from .errors import DegenerateConfiguration

#: |det A| below this fraction of ‖A‖³ (Frobenius) counts as singular (scale-free).
SINGULAR_DETERMINANT = 1e-12


def nonsingular_determinant(A: np.ndarray, message: str) -> float:
    """``det A`` of a square matrix, or ``DegenerateConfiguration(message)`` where it is not
    finite or below :data:`SINGULAR_DETERMINANT` · ‖A‖³."""
    det = np.linalg.det(A)
    if not np.isfinite(det) or abs(det) <= SINGULAR_DETERMINANT * np.linalg.norm(A) ** 3:
        raise DegenerateConfiguration(message)
    return float(det)


def require_off_epipole(mu: np.ndarray, points: str, epipole: str) -> np.ndarray:
    """``mu`` (N,) if every value is finite; a non-finite μ (Eq. 11 divides by ‖[x]× e‖²)
    means that point coincides with the epipole."""
    bad = ~np.isfinite(mu)
    if bad.any():
        raise DegenerateConfiguration(
            f"{points}[{int(np.argmax(bad))}]: the point coincides with the epipole {epipole}"
        )
    return mu


def sine(p: np.ndarray, q: np.ndarray) -> float:
    """Sine of the angle between two 3-vectors (homogeneous points or lines: scale-free)."""
    return float(np.linalg.norm(np.cross(p, q)) / (np.linalg.norm(p) * np.linalg.norm(q)))
