"""The normalising frame: one image similarity shared by both views, written once.

Estimation runs in coordinates where the correspondences of both views have their centroid
at the origin and mean distance √2 from it (Hartley). One similarity ``T`` for both views
keeps every quantity meaningful across them (see :mod:`vsynth.conventions`, "Numerical
frame"): a point ``x ↦ T x``, a homography of view i to view j ``A ↦ T A T⁻¹``, a
fundamental matrix ``F ↦ T⁻ᵀ F T⁻¹``, a camera ``P ↦ T P``, a 4×4 motion of ``[x; μ]``
``D ↦ S D S⁻¹`` with ``S = diag(T, 1)``; μ and ``det A∞`` do not change.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .conventions import lift_similarity, normalizing_similarity


@dataclass(frozen=True, eq=False)
class Frame:
    """A similarity ``T = [[s, 0, c_u], [0, s, c_v], [0, 0, 1]]`` (s: frame units per pixel)."""

    T: np.ndarray  # (3, 3)

    @classmethod
    def of(cls, *point_sets: np.ndarray) -> Frame:
        """The frame of the union of ``(N, 2)`` pixel point sets (Hartley's similarity)."""
        return cls(normalizing_similarity(*point_sets))

    @classmethod
    def identity(cls) -> Frame:
        return cls(np.eye(3))

    @property
    def scale(self) -> float:
        """Frame units per pixel."""
        return float(self.T[0, 0])

    @cached_property
    def T_inv(self) -> np.ndarray:
        return np.linalg.inv(self.T)

    # points and homogeneous vectors -------------------------------------------------

    def points(self, x: np.ndarray) -> np.ndarray:
        """Pixel points ``(..., 2)`` → frame coordinates."""
        return x @ self.T[:2, :2].T + self.T[:2, 2]

    def pixels(self, p: np.ndarray) -> np.ndarray:
        """Frame points ``(..., 2)`` → pixels."""
        return (p - self.T[:2, 2]) / self.T[0, 0]

    def vectors(self, v: np.ndarray) -> np.ndarray:
        """Homogeneous pixel points ``(..., 3)`` (vanishing points, epipoles) → frame."""
        return v @ self.T.T

    def vectors_to_pixels(self, v: np.ndarray) -> np.ndarray:
        """Homogeneous frame points ``(..., 3)`` → pixels (scale unchanged, not normalised)."""
        return v @ self.T_inv.T

    # matrices ------------------------------------------------------------------------

    def homography(self, A: np.ndarray) -> np.ndarray:
        """A pixel homography of view i to view j → frame, ``T A T⁻¹``."""
        return self.T @ A @ self.T_inv

    def homography_to_pixels(self, A: np.ndarray) -> np.ndarray:
        """``T⁻¹ A T``."""
        return self.T_inv @ A @ self.T

    def fundamental_to_pixels(self, F: np.ndarray) -> np.ndarray:
        """A frame fundamental matrix → pixels, ``Tᵀ F T`` (not normalised)."""
        return self.T.T @ F @ self.T

    def fundamental(self, F: np.ndarray) -> np.ndarray:
        """A pixel fundamental matrix → frame, ``T⁻ᵀ F T⁻¹`` (not normalised)."""
        return self.T_inv.T @ F @ self.T_inv

    def camera(self, P: np.ndarray) -> np.ndarray:
        """A (3, 4) pixel camera → frame, ``T P``."""
        return self.T @ P

    def motion_to_pixels(self, D: np.ndarray) -> np.ndarray:
        """A 4×4 map of ``[x; μ]`` rows in the frame → pixels, ``S⁻¹ D S``, ``S = diag(T, 1)``."""
        S = lift_similarity(self.T)
        return np.linalg.inv(S) @ D @ S
