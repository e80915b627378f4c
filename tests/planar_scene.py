"""Exact images of scenes made of textured rectangles, ray-cast in NumPy (tests and the
splatting quality benchmark; the project's Warp ray caster is separate work).

A rectangle is a centre and two half-edge vectors; its colour is a smooth procedural
texture of its own coordinates. ``raycast(P, shape)`` returns the (super-sampled) colour
image, and the 3D point of every pixel centre, which gives exact μ fields.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import vsynth
from vsynth.motion import matrix_power
from vsynth.synthetic import camera_matrix, look_at


@dataclass(frozen=True)
class Rect:
    centre: np.ndarray  # (3,)
    half_u: np.ndarray  # (3,) half-edge vectors
    half_v: np.ndarray
    seed: int  # texture
    scale: float = 1.0  # of the texture's periods

    def colour(self, s: np.ndarray, t: np.ndarray) -> np.ndarray:
        """(N, 3) in [0, 1] at rectangle coordinates s, t ∈ [−1, 1] (scaled by the edges)."""
        rng = np.random.default_rng(self.seed)
        lu, lv = np.linalg.norm(self.half_u), np.linalg.norm(self.half_v)
        out = np.empty((s.size, 3))
        for k in range(3):
            value = 0.5 * np.ones(s.size)
            for _ in range(3):
                period = self.scale * rng.uniform(0.15, 0.6)  # scene units
                a, b = rng.normal(size=2)
                phase = rng.uniform(0, 2 * np.pi)
                value += rng.uniform(0.08, 0.15) * np.sin(2 * np.pi * (a * s * lu + b * t * lv) / period + phase)
            out[:, k] = value
        return np.clip(out, 0, 1)


def box(centre, half, seed, faces=range(6), scale=1.0) -> list[Rect]:
    """Faces of an axis-aligned box (half sizes ``half``)."""
    c, h = np.asarray(centre, float), np.asarray(half, float)
    e = np.eye(3) * h
    rects = []
    for f in faces:
        axis, sign = divmod(f, 2)
        others = [a for a in range(3) if a != axis]
        rects.append(Rect(c + (1 - 2 * sign) * e[axis], e[others[0]], e[others[1]], seed + f, scale))
    return rects


def raycast(P, shape, rects, supersample: int = 1):
    """Colour (H, W, 3) float32 (mean of supersample² rays per pixel) and the 3D point
    (H, W, 3) hit by the ray through each pixel centre (NaN where none)."""
    h, w = shape
    Q, q = P[:, :3], P[:, 3]
    centre = -np.linalg.solve(Q, q)
    Qinv = np.linalg.inv(Q)

    def cast(u, v):
        d = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], 1) @ Qinv.T  # (N,3)
        best = np.full(u.size, np.inf)
        colour = np.zeros((u.size, 3))
        for rect in rects:
            normal = np.cross(rect.half_u, rect.half_v)
            denom = d @ normal
            with np.errstate(divide="ignore", invalid="ignore"):
                lam = ((rect.centre - centre) @ normal) / denom
            X = centre + lam[:, None] * d
            s = (X - rect.centre) @ rect.half_u / (rect.half_u @ rect.half_u)
            t = (X - rect.centre) @ rect.half_v / (rect.half_v @ rect.half_v)
            hit = (lam > 1e-9) & (lam < best) & (np.abs(s) <= 1) & (np.abs(t) <= 1)
            best[hit] = lam[hit]
            colour[hit] = rect.colour(s[hit], t[hit])
        X = centre + np.where(np.isfinite(best), best, np.nan)[:, None] * d
        return colour, X

    c, r = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    colour = np.zeros((h * w, 3))
    for oy in offsets:
        for ox in offsets:
            colour += cast(c + ox, r + oy)[0]
    _, X = cast(c, r)
    return (colour / supersample**2).reshape(h, w, 3).astype(np.float32), X.reshape(h, w, 3)


def project(P, X):
    y = np.concatenate([X.reshape(-1, 3), np.ones((X.size // 3, 1))], 1) @ P.T
    return y[:, :2] / y[:, 2:]


@dataclass
class PlanarScene:
    rects: list
    K: np.ndarray
    P_i: np.ndarray
    P_j: np.ndarray
    shape: tuple

    def camera(self, t: float) -> np.ndarray:
        """P(t) = [I|0] T_ij^t T_i (Eq. 22), the ground-truth camera of the path."""
        T_i, T_j = (np.vstack([P, [0, 0, 0, 1.0]]) for P in (self.P_i, self.P_j))
        return (matrix_power(T_j @ np.linalg.inv(T_i), t)[0] @ T_i)[:3]

    def fit(self, rng) -> vsynth.ViewSynthesis:
        """The model from the exact cameras (method ppm) and points on the scene."""
        X = np.concatenate(
            [
                r.centre + rng.uniform(-1, 1, (8, 1)) * r.half_u + rng.uniform(-1, 1, (8, 1)) * r.half_v
                for r in self.rects
            ]
        )
        x_i, x_j = project(self.P_i, X), project(self.P_j, X)
        return vsynth.ViewSynthesis.fit(x_i, x_j, method="ppm", P_i=self.P_i, P_j=self.P_j)

    def mu(self, model, X, view: str) -> np.ndarray:
        """Exact μ (H, W) float32 of the view's pixels (their 3D points X): μ_i by Eq. 11,
        μ_j = μ_i / w_ij for view j's own structure."""
        h, w = X.shape[:2]
        c, r = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        x = np.stack([c.ravel(), r.ravel()], 1)
        if view == "i":
            x_i, x_j = x, project(self.P_j, X)
        else:
            x_i, x_j = project(self.P_i, X), x
        mu = vsynth.twins.relative_affine_structure(model.A_inf, model.epipole, x_i, x_j)
        if view == "j":
            w_ij = np.concatenate([x_i, np.ones((len(x_i), 1))], 1) @ model.A_inf[2] + mu * model.epipole[2]
            mu = mu / w_ij
        return mu.reshape(h, w).astype(np.float32)


def corridor(
    shape=(384, 512), degrees: float = 3.7, forward: float = 0.35, roll: float = 0.0, texture: float = 1.0
) -> PlanarScene:
    """A corridor (floor, ceiling, walls, end wall) with two pillars; view j stepped forward
    and sideways, turned by ``degrees`` and rolled by ``roll`` degrees about its axis;
    texture periods scaled by ``texture``."""
    h, w = shape
    f = 0.8 * w
    K = np.array([[f, 0, w / 2 - 0.5], [0, f, h / 2 - 0.5], [0, 0, 1.0]])
    rects = box((0, 0, 4.5), (1.0, 0.8, 4.5), 10, [0, 1, 2, 3, 4], texture)  # open at z = 0
    rects += box((-0.45, 0, 3.0), (0.12, 0.8, 0.12), 30, [0, 1, 4, 5], texture)
    rects += box((0.5, 0, 5.0), (0.15, 0.8, 0.15), 40, [0, 1, 4, 5], texture)
    a = np.deg2rad(degrees)
    c_j = np.array([0.25 * forward, 0.05 * forward, forward])
    target_j = c_j + np.array([np.sin(a), 0, np.cos(a)]) * 9.0
    P_i = camera_matrix(K, *look_at((0, 0, 0), (0, 0, 9.0)))
    R_j, _ = look_at(c_j, target_j)
    b = np.deg2rad(roll)
    R_j = np.array([[np.cos(b), -np.sin(b), 0], [np.sin(b), np.cos(b), 0], [0, 0, 1.0]]) @ R_j
    P_j = camera_matrix(K, R_j, -R_j @ c_j)
    return PlanarScene(rects, K, P_i, P_j, shape)
