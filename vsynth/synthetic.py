"""Synthetic scenes: the paper's cube (Sec. 6.1) and random boxes, with exact ground truth.

A scene is a set of 3D points — grids on the four vertical faces of a box, plus an object
inside it — seen by two cameras with one intrinsic matrix K. The box's eight vertices give
the vanishing points. Ground truth for the virtual view is Eq. 22: the camera moving along
the SE(3) geodesic between the two real ones, ``x_gt(t) = dehom([I|0] T_ij^t T_i X)``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from .conventions import dehomogenize, homogeneous
from .motion import matrix_power
from .vanishing import intersect_segments

# Faces of the box [-1, 1]³ (before its scaling and pose): label → (axis, side).
# Labels 0/1 are the faces x = ±1, 2/3 the faces z = ±1; y is the box's vertical axis.
_FACES = ((0, 1.0), (0, -1.0), (2, 1.0), (2, -1.0))
PARALLEL_PAIRS = np.array([[0, 1], [2, 3]])


def _vertex(sx: int, sy: int, sz: int) -> int:
    """Index of the box vertex with signs (sx, sy, sz) ∈ {0, 1}³ (0: −1, 1: +1)."""
    return 4 * sx + 2 * sy + sz


# Edges (vertex index pairs) whose images meet in the vanishing point of each box axis:
# x and z from two bottom edges each (paper Fig. 5), y from the four vertical edges.
_VP_EDGES = (
    ((_vertex(0, 0, 0), _vertex(1, 0, 0)), (_vertex(0, 0, 1), _vertex(1, 0, 1))),  # along x
    tuple((_vertex(sx, 0, sz), _vertex(sx, 1, sz)) for sx in (0, 1) for sz in (0, 1)),  # along y
    ((_vertex(0, 0, 0), _vertex(0, 0, 1)), (_vertex(1, 0, 0), _vertex(1, 0, 1))),  # along z
)

# The paper's object: "a complex object defined by 11 points" inside the cube (ours: a
# three-storey irregular tower); coordinates in the cube frame [-1, 1]³.
_PAPER_OBJECT = np.array(
    [
        [-0.45, -0.80, -0.35], [0.40, -0.80, -0.45], [0.50, -0.80, 0.35], [-0.35, -0.80, 0.50],
        [-0.30, 0.00, -0.20], [0.25, 0.05, -0.30], [0.30, -0.05, 0.25], [-0.20, 0.00, 0.30],
        [0.00, 0.60, 0.00], [0.15, 0.75, -0.10], [-0.10, 0.70, 0.15],
    ]
)  # fmt: skip


def look_at(center, target, up=(0.0, 1.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R and translation t of a camera at ``center`` looking at ``target``.

    Camera axes: x right, y down (opposite to ``up``), z forward; ``det R = +1``.
    """
    center, target, up = (np.asarray(v, dtype=np.float64) for v in (center, target, up))
    z = target - center
    z /= np.linalg.norm(z)
    y = -(up - (up @ z) * z)
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    R = np.vstack([x, y, z])
    return R, -R @ center


def camera_matrix(K, R, t) -> np.ndarray:
    """``P = K [R | t]``."""
    return np.asarray(K) @ np.column_stack([R, t])


def box_points(grid: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Regular ``grid × grid`` points on each vertical face of [-1, 1]³ → (points, labels)."""
    c = (np.arange(grid) + 0.5) / grid * 2.0 - 1.0
    a, b = np.meshgrid(c, c, indexing="ij")
    points, labels = [], []
    for label, (axis, side) in enumerate(_FACES):
        face = np.empty((grid * grid, 3))
        face[:, axis] = side
        face[:, 1] = a.ravel()  # vertical coordinate
        face[:, 2 - axis] = b.ravel()  # the other horizontal one (z for x-faces, x for z-faces)
        points.append(face)
        labels.append(np.full(grid * grid, label))
    return np.vstack(points), np.concatenate(labels)


def box_vertices() -> np.ndarray:
    """The eight vertices of [-1, 1]³, indexed by :func:`_vertex`."""
    s = np.array([-1.0, 1.0])
    return np.array([[x, y, z] for x in s for y in s for z in s])


@dataclass(frozen=True)
class Observation:
    """What a user would measure in the two images: the inputs of ``ViewSynthesis.fit``."""

    x_i: np.ndarray  # (N, 2)
    x_j: np.ndarray  # (N, 2)
    plane: np.ndarray  # (N,) int, -1 off the planes
    parallel: np.ndarray  # (2, 2) int
    vp_i: np.ndarray  # (3, 3) homogeneous vanishing points of the box axes x, y, z
    vp_j: np.ndarray  # (3, 3)
    reference: int
    P_i: np.ndarray  # (3, 4)
    P_j: np.ndarray  # (3, 4)
    segments_i: tuple  # per vanishing point, (L, 2, 2) image segments of box edges
    segments_j: tuple

    def fit_arguments(self) -> dict:
        """Keyword arguments for :meth:`vsynth.ViewSynthesis.fit`."""
        return dict(
            plane=self.plane, parallel=self.parallel, vp_i=self.vp_i, vp_j=self.vp_j,
            vp_segments_i=self.segments_i, vp_segments_j=self.segments_j,
            reference=self.reference, P_i=self.P_i, P_j=self.P_j,
        )  # fmt: skip


@dataclass(frozen=True)
class Scene:
    """A box with gridded vertical faces and an object inside, seen by two cameras.

    Attributes
    ----------
    K : (3, 3) common intrinsic matrix.
    P_i, P_j : (3, 4) exact camera matrices ``K [R | t]``.
    points : (N, 3) world points: the face grids, then the object.
    plane : (N,) face label of each point (0-3), -1 for the object.
    vertices : (8, 3) world coordinates of the box vertices.
    object_index : (M,) indices of the object points (the evaluation points).
    reference : index of the reference correspondence (an object point).
    image_size : (width, height) in pixels.
    """

    K: np.ndarray
    P_i: np.ndarray
    P_j: np.ndarray
    points: np.ndarray
    plane: np.ndarray
    vertices: np.ndarray
    object_index: np.ndarray
    reference: int
    image_size: tuple[int, int] = (1600, 1200)
    parallel: np.ndarray = field(default_factory=lambda: PARALLEL_PAIRS.copy())

    def project(self, X: np.ndarray, P: np.ndarray) -> np.ndarray:
        """Pixel projections ``dehom(P X)`` of (N, 3) world points."""
        return dehomogenize(homogeneous(X) @ P.T)

    def segments(self, v: np.ndarray) -> tuple:
        """The edge segments (L, 2, 2) meeting in each axis's vanishing point, from the image
        ``v`` (8, 2) of the vertices."""
        return tuple(v[np.array(edges)] for edges in _VP_EDGES)

    def observe(
        self, sigma: float = 0.0, rng: np.random.Generator | None = None, *, sigma_3d: float = 0.0
    ) -> Observation:
        """Noisy image measurements of the scene.

        ``sigma`` (pixels): i.i.d. Gaussian noise on every image coordinate — the
        correspondences and the vertex images the vanishing points come from (Sec. 6.2).
        ``sigma_3d`` (scene units): Gaussian noise on the 3D points of the planes and on the
        vertices before projection (the Fig. 7b experiment); object points stay exact.
        """
        rng = np.random.default_rng() if rng is None else rng
        X, V = self.points, self.vertices
        if sigma_3d > 0:
            on_plane = self.plane >= 0
            X = X.copy()
            X[on_plane] += rng.normal(0.0, sigma_3d, (int(on_plane.sum()), 3))
            V = V + rng.normal(0.0, sigma_3d, V.shape)
        measured = []
        for P in (self.P_i, self.P_j):
            x, v = self.project(X, P), self.project(V, P)
            if sigma > 0:
                x = x + rng.normal(0.0, sigma, x.shape)
                v = v + rng.normal(0.0, sigma, v.shape)
            measured.append((x, v))
        (x_i, v_i), (x_j, v_j) = measured
        s_i, s_j = self.segments(v_i), self.segments(v_j)
        vp_i = np.array([intersect_segments(s) for s in s_i])
        vp_j = np.array([intersect_segments(s) for s in s_j])
        plane, parallel = self.plane.copy(), self.parallel.copy()
        return Observation(x_i, x_j, plane, parallel, vp_i, vp_j, self.reference, self.P_i, self.P_j, s_i, s_j)

    def motion(self) -> np.ndarray:
        """``T_ij = T_j T_i⁻¹`` with ``T_k = [[P_k], [0 0 0 1]]`` (Sec. 5)."""
        return rigid_motion(self.P_i, self.P_j)

    def ground_truth(self, t, X: np.ndarray | None = None) -> np.ndarray:
        """Eq. 22, ``x_gt(t) = dehom([I|0] T_ij^t T_i X)`` → (K, N, 2); default X: all points."""
        return ground_truth(self.P_i, self.P_j, self.points if X is None else X, t)


def rigid_motion(P_i: np.ndarray, P_j: np.ndarray) -> np.ndarray:
    """``T_ij = T_j T_i⁻¹`` with ``T_k = [[P_k], [0 0 0 1]]`` (Sec. 5) for metric cameras
    ``K [R | t]`` (3, 4)."""
    T_i, T_j = (np.vstack([P, [0.0, 0.0, 0.0, 1.0]]) for P in (P_i, P_j))
    return T_j @ np.linalg.inv(T_i)


def ground_truth(P_i: np.ndarray, P_j: np.ndarray, X: np.ndarray, t) -> np.ndarray:
    """Eq. 22, ``x_gt(t) = dehom([I|0] T_ij^t T_i X)`` → (K, N, 2): the points X (N, 3) seen by
    the camera moving along the SE(3) geodesic between the metric cameras ``K [R | t]`` P_i
    and P_j (its rotation the SLERP, its centre a screw)."""
    T_i = np.vstack([P_i, [0.0, 0.0, 0.0, 1.0]])
    X_i = homogeneous(X) @ T_i.T  # (N,4) = [z_i x_i; 1]
    y = np.einsum("kab,nb->kna", matrix_power(rigid_motion(P_i, P_j), t)[:, :3, :], X_i)  # Eq. 22
    return y[..., :2] / y[..., 2:]


def _scene(K, pose_i, pose_j, box_scale, box_rotation, box_center, object_points, reference, grid, image_size) -> Scene:
    face_points, labels = box_points(grid)
    local = np.vstack([face_points, object_points])
    to_world = lambda p: (p * box_scale) @ box_rotation.T + box_center  # noqa: E731
    points = to_world(local)
    n_obj = len(object_points)
    plane = np.concatenate([labels, np.full(n_obj, -1)])
    object_index = np.arange(len(face_points), len(points))
    P_i, P_j = (camera_matrix(K, *look_at(*pose)) for pose in (pose_i, pose_j))
    return Scene(
        K, P_i, P_j, points, plane, to_world(box_vertices()), object_index, int(object_index[reference]), image_size
    )


def paper_scene() -> Scene:
    """The setup of the paper's Sec. 6.1 — our reconstruction; its exact scene is unpublished.

    * a cube of side 2 centred at the origin, y vertical; its four vertical faces
      (x = ±1: planes 0, 1; z = ±1: planes 2, 3) carry 10 × 10 grids at ±0.1, ±0.3 … ±0.9,
      400 points; the pairs (0, 1) and (2, 3) are parallel;
    * an 11-point object inside (a three-storey irregular tower, ``_PAPER_OBJECT``);
      reference correspondence: object point 8, the top of the tower;
    * two 1600 × 1200 views with ``K = [[900, 0, 800], [0, 900, 600], [0, 0, 1]]`` from
      cameras at (−2, 1.6, −3.4) and (1.8, 0.9, −3.3) looking at the cube's centre with
      the world's y axis up (60° of rotation between them);
    * vanishing points: x and z from two bottom edges of the cube each, y from its four
      vertical edges.
    """
    K = np.array([[900.0, 0.0, 800.0], [0.0, 900.0, 600.0], [0.0, 0.0, 1.0]])
    pose_i = ((-2.0, 1.6, -3.4), (0.0, 0.0, 0.0))
    pose_j = ((1.8, 0.9, -3.3), (0.0, 0.0, 0.0))
    return _scene(K, pose_i, pose_j, 1.0, np.eye(3), np.zeros(3), _PAPER_OBJECT, 8, 10, (1600, 1200))


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def random_scene(rng: np.random.Generator, *, grid: int = 6, n_object: int = 11) -> Scene:
    """A random box (sizes, pose) with gridded faces and random object points, two random
    cameras with one random K, all points in front of both and inside both images, no face
    seen edge-on, and less than 100° of rotation between the views."""
    width, height = 1600, 1200
    while True:
        f = rng.uniform(900.0, 2500.0)
        K = np.array(
            [
                [f, rng.uniform(-3, 3), width / 2 + rng.uniform(-60, 60)],
                [0.0, f * rng.uniform(0.97, 1.03), height / 2 + rng.uniform(-60, 60)],
                [0, 0, 1.0],
            ]
        )
        box_scale = rng.uniform(0.6, 1.6, 3)
        box_rotation = _random_rotation(rng)
        object_points = rng.uniform(-0.7, 0.7, (n_object, 3))
        target = rng.normal(0.0, 0.3, 3)
        poses = []
        for _ in range(2):
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            poses.append(
                (
                    target + direction * rng.uniform(6.0, 12.0),
                    target + rng.normal(0.0, 0.3, 3),
                    rng.normal(0.0, 0.2, 3) + (0, 1, 0),
                )
            )
        try:
            scene = _scene(
                K, poses[0], poses[1], box_scale, box_rotation, np.zeros(3), object_points, 0, grid, (width, height)
            )
        except (ValueError, np.linalg.LinAlgError):
            continue
        if _acceptable(scene):
            return scene


def _acceptable(scene: Scene) -> bool:
    width, height = scene.image_size
    T = scene.motion()
    R_ij = np.linalg.solve(scene.K, T[:3, :3] @ scene.K)
    if np.degrees(np.arccos(np.clip((np.trace(R_ij) - 1) / 2, -1, 1))) > 100:
        return False
    for P in (scene.P_i, scene.P_j):
        depth = (homogeneous(np.vstack([scene.points, scene.vertices])) @ P.T)[:, 2]
        if np.any(depth <= 0.5):
            return False
        x = scene.project(scene.points, P)
        if np.any((x < 0) | (x > (width, height))):
            return False
        for label in range(4):
            face = x[scene.plane == label]
            s = np.linalg.svd(face - face.mean(axis=0), compute_uv=False)
            if s[1] < 0.15 * s[0]:  # the face is seen nearly edge-on
                return False
    return True


def with_outliers(obs: Observation, fraction: float, rng: np.random.Generator, image_size=(1600, 1200)) -> Observation:
    """The observation with ``round(fraction · P)`` of its P plane correspondences made gross
    outliers: their x_j replaced by points uniform over image j (labels kept, so they are
    outliers to F and to their plane's homography). Object points stay genuine."""
    on_planes = np.flatnonzero(obs.plane >= 0)
    bad = rng.choice(on_planes, size=int(round(fraction * len(on_planes))), replace=False)
    x_j = obs.x_j.copy()
    x_j[bad] = rng.uniform((0.0, 0.0), image_size, (len(bad), 2))
    return dataclasses.replace(obs, x_j=x_j)
