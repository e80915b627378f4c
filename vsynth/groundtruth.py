"""Two ray-cast views with equal intrinsics, their exact dense correspondences, the camera
path between them and the ground-truth image anywhere on it.

A :class:`TexturedPair` holds a :class:`~vsynth.raycast.TexturedScene`, two cameras
``P_i = K [R_i | t_i]`` and ``P_j = K [R_j | t_j]`` (one K: the paper's assumption), both
renderings, and for every pixel of each view the exact image of its 3D point in the other
view with a visibility mask. The camera of the path at t is Eq. 22's, :func:`path_camera`;
:meth:`TexturedPair.render_at` ray-casts it. :meth:`TexturedPair.view_synthesis` fits
:class:`vsynth.ViewSynthesis` (``method="ppm"``) on exact sparse correspondences and gives
the exact per-pixel μ of each view under that fit.

Set-ups: :func:`corridor_pair` (walking down the corridor: a step forward with a turn of
``motion_deg``) and :func:`cube_pair` (the cameras of :func:`vsynth.synthetic.paper_scene`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.spatial.transform import Rotation

from ._checks import check_times
from .conventions import homogeneous
from .errors import InvalidInput
from .motion import matrix_power
from .pipeline import ViewSynthesis
from .raycast import Rendering, TexturedScene, _check_size, normalized_camera
from .scenes import corridor_scene, cube_scene
from .synthetic import camera_matrix, look_at, paper_scene
from .twins import relative_affine_structure

#: Relative depth tolerance of the visibility test (both depths are float64 ray–plane hits
#: of one point, equal to ~1e-12; an occluder is millimetres nearer at least).
VISIBILITY_RTOL = 1e-6


def rigid_motion(P_i, P_j) -> np.ndarray:
    """``T_ij = T_j T_i⁻¹`` with ``T_k = [[P_k], [0 0 0 1]]`` (Sec. 5), P_k normalised → (4, 4)."""
    T_i, T_j = (np.vstack([normalized_camera(P), [0.0, 0.0, 0.0, 1.0]]) for P in (P_i, P_j))
    return T_j @ np.linalg.inv(T_i)


def path_camera(P_i, P_j, t) -> np.ndarray:
    """The camera of the path at each t (Eq. 22): ``P(t) = [I|0] T_ij^t T_i`` → (K, 3, 4).

    ``T_k = [[P_k], [0 0 0 1]]``, ``T_ij = T_j T_i⁻¹``; the power is the matrix power of
    :func:`vsynth.motion.matrix_power` (principal logarithm), the path of
    :meth:`vsynth.synthetic.Scene.ground_truth`: rotation by SLERP, centre along a screw.
    P_i, P_j (3, 4) with equal intrinsics; t scalar or (K,).
    """
    T_i = np.vstack([normalized_camera(P_i), [0.0, 0.0, 0.0, 1.0]])
    return (matrix_power(rigid_motion(P_i, P_j), check_times(t)) @ T_i)[:, :3, :]  # Eq. 22


def intrinsics(P) -> np.ndarray:
    """K of a finite camera ``P = K [R | t]`` (RQ decomposition; positive diagonal, K₃₃ = 1) → (3, 3)."""
    upper, _ = scipy.linalg.rq(normalized_camera(P)[:, :3])
    K = upper * np.sign(np.diag(upper))  # flip columns of K (rows of R) to a positive diagonal
    return K / K[2, 2]


def pixel_grid(size) -> np.ndarray:
    """Pixel centres (u, v) = (c, r) of an image of ``size`` (width, height) → (H, W, 2) float64."""
    width, height = size
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    return np.stack([u, v], axis=-1)


@dataclass(frozen=True, eq=False)
class ExactFit:
    """A ppm :class:`~vsynth.ViewSynthesis` fitted on exact correspondences, and exact μ fields.

    fit: the ViewSynthesis (its ``x_i``, ``x_j`` are the sparse correspondences used);
    mu_i (H, W) float64: Eq. 11 at every pixel x of view i with its exact x_j (visible in j
    or not), ``x_j ≅ A∞ x + μ_i e``; mu_j (H, W) float64: at every pixel of view j with its
    exact x_i, ``x_i ≅ A∞⁻¹ x + μ_j e'``, ``e' = −A∞⁻¹ e``. NaN only at pixels without a hit
    (none in the closed scenes here).
    """

    fit: ViewSynthesis
    mu_i: np.ndarray
    mu_j: np.ndarray


class TexturedPair:
    """Two ray-cast views of a scene and their exact dense correspondences.

    ``TexturedPair(scene, P_i, P_j, size, supersample=3, threads=None)`` renders both views
    at ``size`` (width, height) and matches them; P_i, P_j (3, 4) must share one K (else
    ``InvalidInput``). ``supersample`` and ``threads`` as in :meth:`TexturedScene.render`.

    Attributes
    ----------
    scene : TexturedScene.
    K : (3, 3) the common intrinsic matrix; P_i, P_j : (3, 4) normalised cameras.
    size : (width, height); supersample : s of the renderings.
    view_i, view_j : Rendering of each camera.
    x_i2j : (H, W, 2) float64, for every pixel of view i the image in view j of its 3D point.
    visible_i2j : (H, W) bool, that point is seen in view j: inside the image (u, v within
        [−0.5, W − 0.5) × [−0.5, H − 0.5)), in front, and not occluded (the ray of view j
        through x_i2j hits at its depth, relative tolerance :data:`VISIBILITY_RTOL`).
    x_j2i, visible_j2i : the same from view j to view i.
    """

    def __init__(self, scene: TexturedScene, P_i, P_j, size, *, supersample: int = 3, threads=None):
        self.scene, self.size, self.supersample, self.threads = scene, _check_size(size), supersample, threads
        self.P_i, self.P_j = normalized_camera(P_i), normalized_camera(P_j)
        self.K = intrinsics(self.P_i)
        K_j = intrinsics(self.P_j)
        if not np.allclose(K_j, self.K, rtol=1e-9, atol=1e-9 * np.abs(self.K).max()):
            raise InvalidInput(
                f"P_j: expected the intrinsics of P_i (equal K), got K_i = {self.K.tolist()}, K_j = {K_j.tolist()}"
            )
        self.view_i = self.render(self.P_i)
        self.view_j = self.render(self.P_j)
        self.x_i2j, self.visible_i2j = self.correspondences(self.view_i, self.P_j)
        self.x_j2i, self.visible_j2i = self.correspondences(self.view_j, self.P_i)

    def __repr__(self) -> str:
        return f"TexturedPair({self.scene!r}, size={self.size}, rotation={self.rotation_deg():.2f}°)"

    def render(self, P, supersample: int | None = None) -> Rendering:
        """Ray-cast camera ``P`` (3, 4) at this pair's size (and supersampling by default)."""
        s = self.supersample if supersample is None else supersample
        return self.scene.render(P, self.size, supersample=s, threads=self.threads)

    def correspondences(self, view: Rendering, P_other) -> tuple[np.ndarray, np.ndarray]:
        """Where the pixels of ``view`` (a Rendering at this size) are seen by camera ``P_other``
        (3, 4): their points' images (H, W, 2) float64 and whether P_other sees them (H, W) bool
        (inside its image, in front, not occluded; see the class docstring)."""
        P_other = normalized_camera(P_other)
        X = view.points.reshape(-1, 3)  # (N,3)
        y = homogeneous(X) @ P_other.T  # (N,3) = depth in the other view × (u, v, 1)
        x = y[:, :2] / y[:, 2:]
        width, height = self.size
        inside = (y[:, 2] > 0) & np.all((x >= -0.5) & (x < (width - 0.5, height - 0.5)), axis=1)
        visible = np.zeros(len(X), dtype=bool)
        idx = np.flatnonzero(inside)
        if idx.size:
            hits = self.scene.cast(P_other, x[idx])
            visible[idx] = np.abs(hits.depth - y[idx, 2]) <= VISIBILITY_RTOL * y[idx, 2]
        return x.reshape(height, width, 2), visible.reshape(height, width)

    @property
    def flow_i2j(self) -> np.ndarray:
        """``x_i2j`` minus the pixel centres of view i → (H, W, 2)."""
        return self.x_i2j - pixel_grid(self.size)

    @property
    def flow_j2i(self) -> np.ndarray:
        """``x_j2i`` minus the pixel centres of view j → (H, W, 2)."""
        return self.x_j2i - pixel_grid(self.size)

    def motion(self) -> np.ndarray:
        """``T_ij`` of the two cameras (:func:`rigid_motion`) → (4, 4)."""
        return rigid_motion(self.P_i, self.P_j)

    def rotation_deg(self) -> float:
        """The rotation angle between the two cameras, degrees."""
        R_ij = np.linalg.solve(self.K, self.motion()[:3, :3] @ self.K)
        return float(np.degrees(Rotation.from_matrix(R_ij).magnitude()))

    def camera(self, t: float) -> np.ndarray:
        """The camera of the path at one t (Eq. 22), (3, 4); t = 0: P_i, t = 1: P_j."""
        return path_camera(self.P_i, self.P_j, float(t))[0]

    def render_at(self, t: float, supersample: int | None = None) -> Rendering:
        """The ground-truth image (and depth, points…) of the camera of the path at t."""
        return self.render(self.camera(t), supersample)

    def view_synthesis(self, n: int = 300, seed: int = 0) -> ExactFit:
        """:class:`~vsynth.ViewSynthesis` ``method="ppm"`` fitted on n exact correspondences
        (pixel centres of view i seen in view j, drawn at random with ``seed``), with the exact
        μ field of each view under it (see :class:`ExactFit`)."""
        if not isinstance(n, (int, np.integer)) or n < 8:
            raise InvalidInput(f"n: expected an integer >= 8 correspondences, got {n!r}")
        grid = pixel_grid(self.size).reshape(-1, 2)
        seen = np.flatnonzero(self.visible_i2j.ravel())
        if seen.size < n:
            raise InvalidInput(f"n: only {seen.size} pixels of view i are seen in view j, asked for {n}")
        pick = np.random.default_rng(seed).choice(seen, size=n, replace=False)
        x_i, x_j = grid[pick], self.x_i2j.reshape(-1, 2)[pick]
        fit = ViewSynthesis.fit(x_i, x_j, method="ppm", P_i=self.P_i, P_j=self.P_j)
        A, e = fit.A_inf, fit.epipole
        A_inv = np.linalg.inv(A)
        shape = self.size[::-1]
        with np.errstate(invalid="ignore"):  # NaN rows: pixels without a hit
            mu_i = relative_affine_structure(A, e, grid, self.x_i2j.reshape(-1, 2))  # Eq. 11
            mu_j = relative_affine_structure(A_inv, -A_inv @ e, grid, self.x_j2i.reshape(-1, 2))  # Eq. 11, j → i
        return ExactFit(fit, mu_i.reshape(shape), mu_j.reshape(shape))


def corridor_intrinsics(size) -> np.ndarray:
    """K of the corridor views: focal length 0.8 × width (64° across), principal point at the
    image centre ((W − 1)/2, (H − 1)/2)."""
    width, height = size
    f = 0.8 * width
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


def corridor_cameras(motion_deg: float = 3.7, size=(512, 384)) -> tuple[np.ndarray, np.ndarray]:
    """(P_i, P_j) of :func:`corridor_pair`, each (3, 4)."""
    if not (np.isfinite(motion_deg) and 0 < abs(motion_deg) < 90):
        raise InvalidInput(f"motion_deg: expected a turn in (0, 90) degrees, got {motion_deg!r}")
    K = corridor_intrinsics(_check_size(size))
    C_i = np.array([0.2, 1.55, 0.3])
    R_i, _ = look_at(C_i, (-0.1, 1.4, 10.0))
    axis = np.array([0.12, -1.0, 0.06])  # camera axes: −y is up, so this turns to the left
    R_j = Rotation.from_rotvec(np.radians(motion_deg) * axis / np.linalg.norm(axis)).as_matrix() @ R_i
    C_j = C_i + (motion_deg / 3.7) * (R_i.T @ np.array([0.08, 0.02, 0.42]))  # a step forward
    return camera_matrix(K, R_i, -R_i @ C_i), camera_matrix(K, R_j, -R_j @ C_j)


def corridor_pair(motion_deg: float = 3.7, size=(512, 384), *, supersample: int = 3, threads=None) -> TexturedPair:
    """Walking down :func:`~vsynth.scenes.corridor_scene`: view i at (0.2, 1.55, 0.3) looking
    ahead and slightly down and left; view j turned by ``motion_deg`` (mostly yaw, some pitch
    and roll) and stepped (motion_deg / 3.7) × (0.08 m right, 0.02 m down, 0.42 m forward)
    in view i's axes. Equal intrinsics :func:`corridor_intrinsics`."""
    P_i, P_j = corridor_cameras(motion_deg, size)
    return TexturedPair(corridor_scene(), P_i, P_j, size, supersample=supersample, threads=threads)


def cube_cameras(size=(512, 384)) -> tuple[np.ndarray, np.ndarray]:
    """(P_i, P_j) of :func:`cube_pair`, each (3, 4): at size (1600, 1200) those of
    :func:`vsynth.synthetic.paper_scene`; another size rescales the image by
    ``s = min(W/1600, H/1200)`` about the pixel grid (pixel centres, so
    ``u' = s (u + ½) − ½``) and centres it: ``P' = S P``."""
    width, height = _check_size(size)
    ref = paper_scene()
    s = min(width / ref.image_size[0], height / ref.image_size[1])
    offset = 0.5 * s - 0.5 + 0.5 * (np.array([width, height]) - s * np.array(ref.image_size))
    S = np.array([[s, 0.0, offset[0]], [0.0, s, offset[1]], [0.0, 0.0, 1.0]])
    return S @ ref.P_i, S @ ref.P_j


def cube_pair(size=(512, 384), *, supersample: int = 3, threads=None) -> TexturedPair:
    """:func:`~vsynth.scenes.cube_scene` seen by the cameras of
    :func:`vsynth.synthetic.paper_scene` (60° apart), rescaled to ``size``: :func:`cube_cameras`."""
    P_i, P_j = cube_cameras(size)
    return TexturedPair(cube_scene(), P_i, P_j, size, supersample=supersample, threads=threads)
