"""A textured room as two photographs, where every cue is known: the front end's noise-free
test scene (a stand-in for the ray-cast scenes of the dense-synthesis work).

A box room — floor and ceiling, left and right walls (two parallel pairs), the far wall
(the third orientation) — tiled: squares of smooth random texture (for SIFT) separated by
dark grout lines (for the line-segment detector: the room's three directions), and a few
textured squares floating inside (points off the planes). Each quad is warped into the view
by its exact homography (``cv2.warpPerspective``), farthest first. Two cameras with one K
walk and turn inside it.

Why not the paper's cube: its points are seen through the cube, but opaque faces are not —
each view sees two of its four vertical faces, and a face seen from behind is mirrored, which
SIFT does not match; a room seen from inside shows all its faces to both views.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import check_integer, check_matrix
from .errors import InvalidInput
from .synthetic import Scene, camera_matrix, look_at

#: The room: walls x = ±HALF_WIDTH, floor y = −HALF_HEIGHT, ceiling y = +HALF_HEIGHT, from
#: z = NEAR (open: the cameras stand before it) to the far wall z = DEPTH (y up, z ahead).
HALF_WIDTH, HALF_HEIGHT, NEAR, DEPTH = 1.6, 1.1, 2.8, 9.0
#: Tile size (scene units) and grout width (fraction of the tile).
TILE, GROUT = 0.55, 0.1
#: Face labels: 0 floor, 1 ceiling, 2 the wall x = −HALF_WIDTH (on the right of the images:
#: the cameras' x axis is the world's −x), 3 the wall x = +HALF_WIDTH, 4 far wall; parallel pairs.
FACES = ("floor", "ceiling", "right wall", "left wall", "far wall")
PARALLEL = np.array([[0, 1], [2, 3]])


@dataclass(frozen=True)
class RenderedPair:
    """Two rendered views: ``image_i``, ``image_j`` (H, W, 3) uint8; ``labels_i``,
    ``labels_j`` (H, W) int, the face (0-4) or floating square (100 + k) seen at each pixel;
    ``scene`` a :class:`~vsynth.synthetic.Scene` with the cameras and, as ``points``, a grid
    of points on the faces (``plane`` their face) and the centres of the floating squares
    (plane −1), all seen by both cameras; ``directions`` (3, 3) the room's axes x, y, z."""

    scene: Scene
    image_i: np.ndarray
    image_j: np.ndarray
    labels_i: np.ndarray
    labels_j: np.ndarray
    directions: np.ndarray

    def vanishing_points(self, view: str) -> np.ndarray:
        """(3, 3) the exact vanishing points of the room's axes in view ``'i'`` or ``'j'``."""
        P = self.scene.P_i if view == "i" else self.scene.P_j
        v = self.directions @ P[:, :3].T
        return v / np.linalg.norm(v, axis=1, keepdims=True)


def _faces():
    """(label, origin, u, v, extent_u, extent_v): face = origin + a u + b v, a ∈ [0, extent_u]."""
    W, H, Z, D = HALF_WIDTH, HALF_HEIGHT, NEAR, DEPTH
    ex, ey, ez = np.eye(3)
    return [
        (0, np.array([-W, -H, Z]), ex, ez, 2 * W, D - Z),
        (1, np.array([-W, H, Z]), ex, ez, 2 * W, D - Z),
        (2, np.array([-W, -H, Z]), ez, ey, D - Z, 2 * H),
        (3, np.array([W, -H, Z]), ez, ey, D - Z, 2 * H),
        (4, np.array([-W, -H, D]), ex, ey, 2 * W, 2 * H),
    ]


def _tile_texture(rng, n_u: int, n_v: int, tile_px: int) -> np.ndarray:
    """(n_v · tile_px, n_u · tile_px, 3) float: textured tiles with dark grout lines."""
    from scipy.ndimage import gaussian_filter

    h, w = n_v * tile_px, n_u * tile_px
    t = sum(gaussian_filter(rng.random((h, w)), sigma=tile_px / k) for k in (12, 30))  # blobs at two scales
    t = (t - np.percentile(t, 1)) / max(np.percentile(t, 99) - np.percentile(t, 1), 1e-9)
    t = np.clip(t, 0, 1)
    tint = 0.55 + 0.45 * rng.random((n_v, n_u, 3))
    tex = (40 + 200 * t)[..., None] * np.kron(tint, np.ones((tile_px, tile_px, 1)))
    g = max(1, int(round(GROUT * tile_px)))
    mask = np.zeros((h, w), bool)
    for k in range(n_u + 1):
        mask[:, max(0, k * tile_px - g // 2) : k * tile_px + (g + 1) // 2] = True
    for k in range(n_v + 1):
        mask[max(0, k * tile_px - g // 2) : k * tile_px + (g + 1) // 2, :] = True
    tex[mask] = 18.0
    return tex


def _warp(img, labels, P, tex, origin, u, v, ext_u, ext_v, label, camera: str = "camera"):
    """Composite one textured quad into img/labels (in place); InvalidInput naming ``poses``
    if the quad crosses the camera plane of ``camera``."""
    import cv2

    h, w = labels.shape
    n_v, n_u = tex.shape[:2]
    # texel (s, t) ↦ scene origin + (s / n_u) ext_u u + (t / n_v) ext_v v ↦ image
    G = P @ np.column_stack([np.r_[u * ext_u / n_u, 0.0], np.r_[v * ext_v / n_v, 0.0], np.r_[origin, 1.0]])
    corners = np.array([[0, 0, 1], [n_u, 0, 1], [0, n_v, 1], [n_u, n_v, 1]], float) @ G.T
    if np.any(corners[:, 2] <= 0):
        what = FACES[label] if label < len(FACES) else f"floating square {label - 100}"
        raise InvalidInput(f"poses: the {what} crosses the plane of {camera}; keep the cameras inside the room")
    corners = corners[:, :2] / corners[:, 2:]
    x0, y0 = np.maximum(np.floor(corners.min(axis=0)).astype(int) - 1, 0)
    x1, y1 = np.minimum(np.ceil(corners.max(axis=0)).astype(int) + 2, (w, h))
    if x1 <= x0 or y1 <= y0:
        return
    H = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]]) @ G
    box = (int(x1 - x0), int(y1 - y0))
    flags = dict(flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    warped = cv2.warpPerspective(tex.astype(np.float32), H, box, **flags)
    alpha = cv2.warpPerspective(np.ones((n_v, n_u), np.float32), H, box, **flags)[..., None]
    img[y0:y1, x0:x1] = img[y0:y1, x0:x1] * (1.0 - alpha) + warped * alpha
    labels[y0:y1, x0:x1][alpha[..., 0] > 0.5] = label


def _floating_squares(rng, n: int, tilted: bool) -> list:
    """(centre, u, v) of n squares floating in the room (half-side 0.18), facing its far wall,
    or each turned at random (``tilted``: no two parallel, no common directions)."""
    centres = np.column_stack([rng.uniform(-1.0, 1.0, n), rng.uniform(-0.6, 0.6, n), rng.uniform(4.5, 7.0, n)])
    out = []
    for c in centres:
        u, v = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
        if tilted:
            from scipy.spatial.transform import Rotation

            R = Rotation.from_rotvec(rng.normal(0.0, 0.6, 3)).as_matrix()
            u, v = R @ u, R @ v
        out.append((c, 0.18 * u, 0.18 * v))
    return out


#: The two cameras (centre, target): a step forward and sideways, turning by ~10°.
POSES = (((-0.45, 0.15, 0.6), (0.35, -0.05, 8.0)), ((0.55, -0.25, 1.2), (-0.4, 0.15, 8.5)))


def render_room(*, size=(640, 480), focal: float = 420.0, seed: int = 0, objects: int = 6, tile_px: int = 96,
                poses=POSES, room: bool = True) -> RenderedPair:  # fmt: skip
    """The room seen by two cameras (module docstring), rendered without noise.

    size : (width, height) of both images. focal : pixels (principal point at the centre).
    seed : of the textures and floating squares. objects : floating squares.
    tile_px : texels per tile. poses : ((centre, target) of camera i, of camera j).
    room : False renders the floating squares alone, each turned at random (a scene of no
    parallel planes and no common directions).

    Raises InvalidInput for ``objects`` < 1 and for poses that are not (2, 2, 3), look
    straight up or down (or at their own centre), or see a quad cross their camera plane."""
    objects = check_integer(objects, "objects", low=1)
    poses = check_matrix(poses, "poses", (2, 2, 3))
    for k, (c, target) in enumerate(poses):
        ahead = target - c
        if np.linalg.norm(np.cross(ahead, (0.0, 1.0, 0.0))) <= 1e-9 * max(np.linalg.norm(ahead), 1.0):
            raise InvalidInput(f"poses: camera {'ij'[k]} looks along the up axis (or at its own centre)")
    rng = np.random.default_rng(seed)
    w, h = size
    K = np.array([[focal, 0.0, w / 2], [0.0, focal, h / 2], [0.0, 0.0, 1.0]])
    P_i, P_j = (camera_matrix(K, *look_at(c, target)) for c, target in poses)
    quads = []
    for label, origin, u, v, eu, ev in _faces() if room else []:
        n_u, n_v = max(1, int(round(eu / TILE))), max(1, int(round(ev / TILE)))
        quads.append((label, origin, u, v, eu, ev, _tile_texture(rng, n_u, n_v, tile_px)))
    floating = _floating_squares(rng, objects, tilted=not room)
    for k, (c, u, v) in enumerate(floating):
        tex = _tile_texture(rng, 1, 1, tile_px)[2:-2, 2:-2]  # one tile, no grout
        quads.append((100 + k, c - u - v, u / np.linalg.norm(u), v / np.linalg.norm(v), 2 * np.linalg.norm(u),
                      2 * np.linalg.norm(v), tex))  # fmt: skip
    images, label_maps = [], []
    for camera, P in (("camera i", P_i), ("camera j", P_j)):
        img = np.full((h, w, 3), 90.0)
        labels = np.full((h, w), -1, dtype=np.int64)
        centre = -np.linalg.solve(P[:, :3], P[:, 3])
        far_first = sorted(quads, key=lambda q: -np.linalg.norm(q[1] + q[2] * q[4] / 2 + q[3] * q[5] / 2 - centre))
        for label, origin, u, v, eu, ev, tex in far_first:
            _warp(img, labels, P, tex, origin, u, v, eu, ev, label, camera)
        images.append(np.clip(np.round(img), 0, 255).astype(np.uint8))
        label_maps.append(labels)
    points, plane = _visible_points(P_i, P_j, label_maps, size, floating, room)
    obj = np.flatnonzero(plane == -1)
    scene = Scene(K, P_i, P_j, points, plane, np.zeros((8, 3)), obj, int(obj[0]), (w, h), PARALLEL.copy())
    return RenderedPair(scene, images[0], images[1], label_maps[0], label_maps[1], np.eye(3))


def _visible_points(P_i, P_j, label_maps, size, floating, room=True):
    """A grid of points on each face, and the floating squares' centres, kept where both
    views see that very surface (the label maps agree), for scoring transfers."""
    pts, lab = [], []
    for label, origin, u, v, eu, ev in _faces() if room else []:
        a, b = np.meshgrid(np.linspace(0.05, 0.95, 24) * eu, np.linspace(0.05, 0.95, 24) * ev)
        X = origin + a.reshape(-1, 1) * u + b.reshape(-1, 1) * v
        pts.append(X)
        lab.append(np.full(len(X), label))
    for k, (c, _, _) in enumerate(floating):
        pts.append(c[None])
        lab.append(np.array([-1 - 100 - k]))  # marks the square, mapped to −1 below
    X, lab = np.vstack(pts), np.concatenate(lab)
    keep = np.ones(len(X), bool)
    for P, labels in zip((P_i, P_j), label_maps):
        x = np.column_stack([X, np.ones(len(X))]) @ P.T
        front = x[:, 2] > 0
        x = x[:, :2] / x[:, 2:]
        inside = front & (x[:, 0] >= 1) & (x[:, 1] >= 1) & (x[:, 0] < size[0] - 1) & (x[:, 1] < size[1] - 1)
        r = np.clip(np.round(x).astype(int), 0, (size[0] - 1, size[1] - 1))
        seen = labels[r[:, 1], r[:, 0]]
        expected = np.where(lab >= 0, lab, -lab - 1)
        keep &= inside & (seen == expected)
    return X[keep], np.where(lab[keep] >= 0, lab[keep], -1)


__all__ = ["FACES", "PARALLEL", "POSES", "RenderedPair", "render_room"]
