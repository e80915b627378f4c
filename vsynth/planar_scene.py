"""A textured piecewise-planar scene seen by two cameras, with exact dense correspondences.

Planar rectangles ("cards") with procedural textures — sums of random sinusoids in the
card's own coordinates, so each view samples the same continuous texture — are ray-cast
(analytically, in NumPy) at the pixel centres of both cameras. Every pixel knows its 3D
point, hence its exact correspondence in the other view, its exact μ (Eq. 11) and whether
the other camera sees it. A card may carry a textureless patch (constant grey), where
matching cannot work but its plane still determines μ. For the tests and benchmarks of the
dense matcher; the project's reference scenes are the ray-cast ones of issue 10.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .conventions import dehomogenize, homogeneous
from .pipeline import ViewSynthesis
from .twins import relative_affine_structure


@dataclass(frozen=True)
class Card:
    """A rectangle ``origin + s·axis_s + t·axis_t``, 0 <= s <= size[0], 0 <= t <= size[1]."""

    origin: tuple
    axis_s: tuple  # unit vectors spanning the card
    axis_t: tuple
    size: tuple
    period: float = 6.0  # shortest texture period, in world units of the card
    flat: tuple | None = None  # (s0, t0, s1, t1) textureless patch


@dataclass
class PlanarPair:
    """Two rendered views, their cameras, exact per-pixel geometry and a fitted model."""

    image_i: np.ndarray  # (H, W) float32 in [0, 1]
    image_j: np.ndarray
    P_i: np.ndarray  # (3, 4)
    P_j: np.ndarray
    points_i: np.ndarray  # (H, W, 3) 3D point of each pixel of view i (NaN: background)
    points_j: np.ndarray
    card_i: np.ndarray  # (H, W) int card index, −1 for none
    card_j: np.ndarray
    flat_i: np.ndarray  # (H, W) bool, pixel on a textureless patch
    flat_j: np.ndarray
    model: ViewSynthesis
    mu_i: np.ndarray  # (H, W) exact μ (NaN where no card)
    mu_j: np.ndarray
    visible_i: np.ndarray  # (H, W) bool, the point of this pixel is seen by the other view
    visible_j: np.ndarray


def _look(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    a, b = np.radians(yaw_deg), np.radians(pitch_deg)
    Ry = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    Rx = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
    return Rx @ Ry


def _texture(rng, card: Card, n_waves: int = 24):
    """A random sum of sinusoids over the card's (s, t): returns f(s, t) in [0.05, 0.95]."""
    angle = rng.uniform(0, np.pi, n_waves)
    period = card.period * np.exp(rng.uniform(0, np.log(6.0), n_waves))
    k = np.stack([np.cos(angle), np.sin(angle)], axis=1) * (2 * np.pi / period)[:, None]
    phase = rng.uniform(0, 2 * np.pi, n_waves)
    amp = rng.uniform(0.5, 1.0, n_waves)
    amp *= 0.4 / amp.sum() * np.sqrt(n_waves) / 2
    base = rng.uniform(0.35, 0.65)

    def f(s, t):
        value = base + np.tensordot(
            np.sin(np.multiply.outer(s, k[:, 0]) + np.multiply.outer(t, k[:, 1]) + phase), amp, 1
        )
        if card.flat is not None:
            s0, t0, s1, t1 = card.flat
            inside = (s >= s0) & (s <= s1) & (t >= t0) & (t <= t1)
            value = np.where(inside, base, value)
        return np.clip(value, 0.05, 0.95)

    return f


def _cast(P: np.ndarray, cards, textures, shape):
    """Ray-cast the cards at every pixel centre → image, 3D points, card index, flat mask."""
    H, W = shape
    Q, q = P[:, :3], P[:, 3]
    C = -np.linalg.solve(Q, q)
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    d = np.stack([u, v, np.ones_like(u)], axis=-1) @ np.linalg.inv(Q).T  # (H,W,3) ray directions
    best = np.full((H, W), np.inf)
    card = np.full((H, W), -1)
    st = np.zeros((H, W, 2))
    for k, c in enumerate(cards):
        o, a, b = (np.asarray(x, np.float64) for x in (c.origin, c.axis_s, c.axis_t))
        n = np.cross(a, b)
        denom = d @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = (o - C) @ n / denom
        X = C + lam[..., None] * d
        s, t = (X - o) @ a, (X - o) @ b
        hit = (lam > 0) & (s >= 0) & (s <= c.size[0]) & (t >= 0) & (t <= c.size[1]) & (lam < best)
        best = np.where(hit, lam, best)
        card = np.where(hit, k, card)
        st[hit] = np.stack([s[hit], t[hit]], axis=1)
    image = np.zeros((H, W))
    flat = np.zeros((H, W), bool)
    for k, c in enumerate(cards):
        on = card == k
        image[on] = textures[k](st[on, 0], st[on, 1])
        if c.flat is not None:
            s0, t0, s1, t1 = c.flat
            flat[on] = (st[on, 0] >= s0) & (st[on, 0] <= s1) & (st[on, 1] >= t0) & (st[on, 1] <= t1)
    points = np.where((card >= 0)[..., None], C + best[..., None] * d, np.nan)
    return image.astype(np.float32), points, card, flat, C


def _seen(P_other, C_other, points, other_points_fn):
    """Whether each 3D point is the first surface on the other camera's ray through it."""
    ok = np.isfinite(points[..., 0])
    X = points[ok]
    y = homogeneous(X) @ P_other.T
    seen = np.zeros(points.shape[:2], bool)
    front = y[:, 2] > 0
    dist = np.linalg.norm(X - C_other, axis=1)
    first = other_points_fn(y[:, :2] / y[:, 2:])  # distance to the first surface along those rays
    seen[ok] = front & (first >= dist - 1e-6 * dist)
    return seen


def planar_pair(shape=(128, 160), *, seed: int = 0, flat: bool = True, baseline: float = 0.35) -> PlanarPair:
    """Three cards at depths ~4-12 (a slanted background, a middle card, a small near card in
    front of it: occlusions), camera j translated by ``baseline`` mostly sideways and turned by
    a degree or two. ``flat``: a textureless patch on the middle card."""
    rng = np.random.default_rng(seed)
    H, W = shape
    f = 1.1 * W
    K = np.array([[f, 0, (W - 1) / 2], [0, f, (H - 1) / 2], [0, 0, 1]])
    s = 12.0 * W / f  # world units of the image width at depth 12
    px = 3.5 / f  # world units per 3.5 px at depth 1: the shortest texture period
    cards = [
        Card((-0.7 * s, -0.7 * s * H / W, 11.0), (1.0, 0.0, 0.15), (0.0, 1.0, 0.0), (1.4 * s, 1.4 * s * H / W), 11 * px),
        Card((-0.27 * s, -0.22 * s, 7.0), tuple(_look(20, 0) @ [1, 0, 0]), (0.0, 1.0, 0.0), (0.3 * s, 0.4 * s),
             6.5 * px, (0.06 * s, 0.1 * s, 0.2 * s, 0.3 * s) if flat else None),
        Card((0.02 * s, -0.04 * s, 4.5), tuple(_look(-10, 10) @ [1, 0, 0]), tuple(_look(-10, 10) @ [0, 1, 0]),
             (0.09 * s, 0.09 * s), 4.5 * px),
    ]  # fmt: skip
    cards = [Card(c.origin, tuple(np.asarray(c.axis_s) / np.linalg.norm(c.axis_s)), c.axis_t, c.size, c.period, c.flat)
             for c in cards]  # fmt: skip
    textures = [_texture(rng, c) for c in cards]
    R_j = _look(rng.uniform(-2, 2), rng.uniform(-1, 1))
    t_j = -R_j @ np.array([baseline, 0.15 * baseline, 0.1 * baseline])
    P_i = K @ np.column_stack([np.eye(3), np.zeros(3)])
    P_j = K @ np.column_stack([R_j, t_j])
    img_i, X_i, card_i, flat_i, C_i = _cast(P_i, cards, textures, shape)
    img_j, X_j, card_j, flat_j, C_j = _cast(P_j, cards, textures, shape)

    def first_surface(P, C):
        def fn(x):
            Q = P[:, :3]
            d = homogeneous(x) @ np.linalg.inv(Q).T
            best = np.full(len(x), np.inf)
            for c in cards:
                o, a, b = (np.asarray(v, np.float64) for v in (c.origin, c.axis_s, c.axis_t))
                n = np.cross(a, b)
                with np.errstate(divide="ignore", invalid="ignore"):
                    lam = (o - C) @ n / (d @ n)
                X = C + lam[:, None] * d
                s_, t_ = (X - o) @ a, (X - o) @ b
                hit = (lam > 0) & (s_ >= 0) & (s_ <= c.size[0]) & (t_ >= 0) & (t_ <= c.size[1])
                best = np.where(hit, np.minimum(best, lam * np.linalg.norm(d, axis=1)), best)
            return best

        return fn

    vis_i = _seen(P_j, C_j, X_i, first_surface(P_j, C_j))
    vis_j = _seen(P_i, C_i, X_j, first_surface(P_i, C_i))
    # a model fitted from the cameras (ppm) on sparse exact correspondences
    pick = rng.choice(np.flatnonzero(vis_i.ravel()), size=min(300, int(vis_i.sum())), replace=False)
    X = X_i.reshape(-1, 3)[pick]
    x_i, x_j = dehomogenize(homogeneous(X) @ P_i.T), dehomogenize(homogeneous(X) @ P_j.T)
    model = ViewSynthesis.fit(x_i, x_j, method="ppm", P_i=P_i, P_j=P_j)
    mu_i, mu_j = _exact_mu(model, P_i, P_j, X_i, X_j)
    return PlanarPair(img_i, img_j, P_i, P_j, X_i, X_j, card_i, card_j, flat_i, flat_j, model, mu_i, mu_j, vis_i, vis_j)


def _exact_mu(model, P_i, P_j, X_i, X_j):
    """Exact μ of every pixel of both views from its 3D point (Eq. 11 on exact correspondences)."""
    A, e = model.A_inf, model.epipole
    A_inv = np.linalg.inv(A)
    out = []
    for X, (P_a, P_b), (A_, e_) in (
        (X_i, (P_i, P_j), (A, e)),
        (X_j, (P_j, P_i), (A_inv, -A_inv @ e)),
    ):
        ok = np.isfinite(X[..., 0])
        mu = np.full(X.shape[:2], np.nan)
        Y = X[ok]
        mu[ok] = relative_affine_structure(
            A_, e_, dehomogenize(homogeneous(Y) @ P_a.T), dehomogenize(homogeneous(Y) @ P_b.T)
        )
        out.append(mu)
    return out
