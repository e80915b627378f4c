"""Ray-cast textured triangle scenes: exact depth, 3D points, face ids and images per pixel.

A :class:`TexturedScene` is a set of planar rectangles ("surfaces"), two triangles each,
every surface with its own procedural :class:`Material` (kernels/textures.py). It casts rays
in Warp (``wp.Mesh`` + ``wp.mesh_query_ray``, the hit refined in float64; see
kernels/raycast.py):

* :meth:`TexturedScene.render` — every pixel of a camera: a :class:`Rendering` (image,
  depth, world points, triangle and surface ids);
* :meth:`TexturedScene.cast` — rays through arbitrary image points: :class:`Hits`.

Cameras are 3×4 matrices ``P = K [R | t]`` (any scale and sign: they are normalised to
``det Q > 0``, unit third row of ``Q``, so depths are metric). Pixels follow
:mod:`vsynth.conventions`: pixel (r, c) has its centre at (u, v) = (c, r); sizes are
``(width, height)``.

:func:`raycast_points` is the float64 NumPy twin of the kernel of the same name: every ray
against every triangle (Möller–Trumbore), for small inputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from vsynth.kernels import raycast as _kernels
from vsynth.kernels import textures as _textures

from ._checks import check_matrix, check_points
from .errors import InvalidInput
from .render import run_chunks, split_points
from .workers import available

#: Texture kinds of :class:`Material` (kernels/textures.py documents each).
KINDS = {"noise": 0, "bricks": 1, "checker": 2, "tiles": 3, "marble": 4}
#: Rec. 601 luma weights of :meth:`Rendering.grey` (those of OpenCV's RGB2GRAY).
LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)


@dataclass(frozen=True, eq=False)  # arrays inside: identity, not value, equality
class Material:
    """A procedural texture: ``kind`` (a key of :data:`KINDS`), feature size ``scale``
    (metres: noise wavelength, brick length, square side), three RGB colours in [0, 1]
    ``(3, 3)``, and a ``seed``."""

    kind: str
    scale: float
    colours: np.ndarray
    seed: int = 0

    def __post_init__(self):
        if self.kind not in KINDS:
            raise InvalidInput(f"kind: expected one of {tuple(KINDS)}, got {self.kind!r}")
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise InvalidInput(f"scale: expected a positive feature size in metres, got {self.scale!r}")
        check_matrix(self.colours, "colours", (3, 3))


@dataclass(frozen=True, eq=False)
class Surface:
    """A planar rectangle ``origin + a·edge_a + b·edge_b``, (a, b) ∈ [0, 1]², with its
    material and a name; all (3,) float64 world vectors."""

    name: str
    origin: np.ndarray
    edge_a: np.ndarray
    edge_b: np.ndarray
    material: Material


@dataclass(frozen=True, eq=False)
class Hits:
    """Rays through N image points: ``depth`` (N,) float64 (+inf: no hit), ``points`` (N, 3)
    float64 world (NaN: no hit), ``face`` (N,) int32 triangle id (−1: no hit)."""

    depth: np.ndarray
    points: np.ndarray
    face: np.ndarray


@dataclass(frozen=True, eq=False)
class Rendering:
    """One camera's view of a scene, per pixel (row r, column c) — all from the ray through
    the pixel centre (u, v) = (c, r); ``image`` from it too, or, where the pixel's centre
    and corners do not all see one surface, the mean of ``supersample²`` rays.

    image (H, W, 3) float32 RGB in [0, 1]; depth (H, W) float32, depth in the camera
    (+inf: no hit); points (H, W, 3) float64 world points (NaN: no hit); face (H, W) int32
    triangle id (−1: no hit); surface (H, W) int32 surface id (−1: no hit); P (3, 4) the
    normalised camera; supersample the s used.
    """

    image: np.ndarray
    depth: np.ndarray
    points: np.ndarray
    face: np.ndarray
    surface: np.ndarray
    P: np.ndarray
    supersample: int

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)``."""
        return self.image.shape[1], self.image.shape[0]

    def grey(self) -> np.ndarray:
        """The image as (H, W) float32 grey levels in [0, 1] (Rec. 601 luma, as OpenCV)."""
        return self.image @ LUMA

    def uint8(self) -> np.ndarray:
        """The image as (H, W, 3) uint8 (rounded)."""
        return np.round(self.image * 255.0).astype(np.uint8)


def normalized_camera(P) -> np.ndarray:
    """``P`` scaled so that ``det Q > 0`` and the third row of ``Q`` has unit norm, ``P = [Q | q]``:
    then ``(P X)₃`` is the metric depth of X, positive in front. (3, 4) → (3, 4) float64."""
    P = check_matrix(P, "P", (3, 4))
    det = np.linalg.det(P[:, :3])
    if abs(det) <= 1e-12 * np.linalg.norm(P[:, :3]) ** 3:
        raise InvalidInput(f"P: the left 3×3 block is singular (det {det:.3g}); a finite camera is needed")
    return P * (np.sign(det) / np.linalg.norm(P[2, :3]))


def _camera(P):
    """Normalised P, its centre C and Q⁻¹ (rays ``C + λ Q⁻¹ x``)."""
    P = normalized_camera(P)
    Q_inv = np.linalg.inv(P[:, :3])
    return P, -Q_inv @ P[:, 3], Q_inv


def _check_size(size) -> tuple[int, int]:
    try:
        width, height = (int(s) for s in size)
        ok = (width, height) == tuple(size) and width > 0 and height > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InvalidInput(f"size: expected (width, height), two positive integers, got {size!r}")
    return width, height


class TexturedScene:
    """Textured planar surfaces as one triangle mesh (two triangles per surface).

    Attributes: ``surfaces`` (S,) tuple of :class:`Surface`; ``vertices`` (V, 3) float64;
    ``triangles`` (T, 3) int32; ``surface_of_triangle`` (T,) int32, so triangle t belongs to
    ``surfaces[surface_of_triangle[t]]``.
    """

    def __init__(self, surfaces):
        self.surfaces = tuple(surfaces)
        if not self.surfaces:
            raise InvalidInput("surfaces: expected at least one surface, got none")
        corners = []
        for s in self.surfaces:
            o, a, b = (check_matrix(v, f"{s.name}", (3,)) for v in (s.origin, s.edge_a, s.edge_b))
            if np.linalg.norm(np.cross(a, b)) <= 1e-12 * np.linalg.norm(a) * np.linalg.norm(b):
                raise InvalidInput(f"{s.name}: edge_a and edge_b are parallel; a surface needs two directions")
            corners.append([o, o + a, o + a + b, o + b])
        self.vertices = np.asarray(corners, dtype=np.float64).reshape(-1, 3)
        quad = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32)
        self.triangles = (4 * np.arange(len(self.surfaces), dtype=np.int32)[:, None, None] + quad).reshape(-1, 3)
        self.surface_of_triangle = np.repeat(np.arange(len(self.surfaces), dtype=np.int32), 2)
        self._device_data: dict = {}

    def __repr__(self) -> str:
        return f"TexturedScene({len(self.surfaces)} surfaces, {len(self.triangles)} triangles)"

    def surface_names(self) -> list[str]:
        return [s.name for s in self.surfaces]

    def _on(self, device):
        """The Warp mesh and buffers on ``device`` (built once per device)."""
        device = wp.get_device(device)
        if device.alias not in self._device_data:
            vertices = wp.array(self.vertices, dtype=wp.vec3d, device=device)
            indices = wp.array(self.triangles.ravel(), dtype=wp.int32, device=device)
            mesh = wp.Mesh(points=wp.array(self.vertices, dtype=wp.vec3, device=device), indices=indices)
            material = wp.array(self.surface_of_triangle, dtype=wp.int32, device=device)
            materials = wp.array([_material_struct(s) for s in self.surfaces], dtype=_textures.Material, device=device)
            self._device_data[device.alias] = (device, mesh, vertices, indices, material, materials)
        return self._device_data[device.alias]

    def cast(self, P, x, device=None) -> Hits:
        """Cast the rays of camera ``P`` (3, 4) through the image points ``x`` (N, 2) → :class:`Hits`."""
        _, C, Q_inv = _camera(P)
        x = check_points(x, "x")
        device, mesh, vertices, indices, _, _ = self._on(device)
        n = len(x)
        depth = wp.empty(n, dtype=wp.float64, device=device)
        points = wp.empty(n, dtype=wp.vec3d, device=device)
        face = wp.empty(n, dtype=wp.int32, device=device)
        u = wp.array(np.ascontiguousarray(x[:, 0]), dtype=wp.float64, device=device)
        v = wp.array(np.ascontiguousarray(x[:, 1]), dtype=wp.float64, device=device)
        wp.launch(
            _kernels.raycast_points,
            dim=n,
            inputs=[mesh.id, vertices, indices, wp.vec3d(*C), wp.mat33d(*Q_inv.ravel()), u, v],
            outputs=[depth, points, face],
            device=device,
        )
        return Hits(depth.numpy(), points.numpy().reshape(n, 3), face.numpy())

    def render(self, P, size, *, supersample: int = 3, device=None, threads: int | None = None) -> Rendering:
        """Ray-cast every pixel of camera ``P`` (3, 4) for an image of ``size`` (width, height).

        ``supersample``: s ≥ 1; where the centre and the four corners of a pixel do not all
        see one surface (silhouettes, creases), its colour is the mean of s × s rays on a
        regular sub-pixel grid; elsewhere the texture, band-limited to the pixel, is shaded
        once at the centre. Depth, points and ids always come from the centre ray.

        ``threads``: on the CPU, split the rows over that many concurrent launches (Warp runs
        a launch on one thread); default one per CPU core. Returns a :class:`Rendering`.
        """
        P, C, Q_inv = _camera(P)
        width, height = _check_size(size)
        if not isinstance(supersample, (int, np.integer)) or not 1 <= supersample <= 16:
            raise InvalidInput(f"supersample: expected an integer in [1, 16], got {supersample!r}")
        device, mesh, vertices, indices, material, materials = self._on(device)
        n = width * height
        depth = wp.empty(n, dtype=wp.float32, device=device)
        points = wp.empty(n, dtype=wp.vec3d, device=device)
        face = wp.empty(n, dtype=wp.int32, device=device)
        colour = wp.empty(n, dtype=wp.vec3, device=device)
        camera = [wp.vec3d(*C), wp.mat33d(*Q_inv.ravel())]
        threads = available() if threads is None else threads
        corners = wp.empty((height + 1) * (width + 1) if supersample > 1 else 1, dtype=wp.int32, device=device)

        def corner_work(a, b):
            inputs = [mesh.id, vertices, indices, material, *camera, width + 1, a]
            wp.launch(_kernels.cast_corners, dim=b - a, inputs=inputs, outputs=[corners], device=device)

        def work(a, b):
            inputs = [mesh.id, vertices, indices, material, materials, *camera, width, a, int(supersample), corners]
            wp.launch(
                _kernels.render_pixels, dim=b - a, inputs=inputs, outputs=[depth, points, face, colour], device=device
            )

        # whole rows per chunk keep each launch's memory contiguous
        if supersample > 1:
            run_chunks(
                [(a * (width + 1), b * (width + 1)) for a, b in split_points(height + 1, device, threads)], corner_work
            )
        run_chunks([(a * width, b * width) for a, b in split_points(height, device, threads)], work)
        face_ = face.numpy().reshape(height, width)
        surface = np.where(face_ >= 0, self.surface_of_triangle[np.maximum(face_, 0)], -1).astype(np.int32)
        return Rendering(
            image=colour.numpy().reshape(height, width, 3),
            depth=depth.numpy().reshape(height, width),
            points=points.numpy().reshape(height, width, 3),
            face=face_,
            surface=surface,
            P=P,
            supersample=int(supersample),
        )


def _material_struct(s: Surface):
    m = _textures.Material()
    mat = s.material
    m.kind = KINDS[mat.kind]
    m.seed = int(mat.seed)
    m.scale = float(mat.scale)
    m.origin = wp.vec3d(*s.origin)
    m.axis_a = wp.vec3d(*(s.edge_a / np.linalg.norm(s.edge_a)))
    b = s.edge_b - (s.edge_b @ s.edge_a) / (s.edge_a @ s.edge_a) * s.edge_a  # orthogonal in-plane axis
    m.axis_b = wp.vec3d(*(b / np.linalg.norm(b)))
    colours = np.asarray(mat.colours, dtype=np.float64)
    m.colour_a, m.colour_b, m.colour_c = (wp.vec3(*c) for c in colours)
    return m


def raycast_points(vertices, triangles, C, Q_inv, u, v) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Float64 twin of the ``raycast_points`` kernel: nearest hit of every ray ``C + λ Q⁻¹(u, v, 1)``
    (λ > 0) over every triangle, by Möller–Trumbore.

    vertices (V, 3), triangles (T, 3) int, C (3,), Q_inv (3, 3), u, v (N,) → depth (N,) (+inf:
    none), points (N, 3) (NaN: none), face (N,) int32 (−1: none). O(N·T) memory: small inputs.
    """
    V = np.asarray(vertices, dtype=np.float64)
    tri = np.asarray(triangles)
    C = np.asarray(C, dtype=np.float64)
    d = np.column_stack([u, v, np.ones(len(u))]) @ np.asarray(Q_inv, dtype=np.float64).T  # (N,3)
    p0, e1, e2 = V[tri[:, 0]], V[tri[:, 1]] - V[tri[:, 0]], V[tri[:, 2]] - V[tri[:, 0]]  # (T,3)
    pv = np.cross(d[:, None, :], e2[None])  # (N,T,3)
    det = np.einsum("tk,ntk->nt", e1, pv)
    tv = C - p0  # (T,3)
    qv = np.cross(tv, e1)  # (T,3)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.einsum("tk,ntk->nt", tv, pv) / det
        b = np.einsum("nk,tk->nt", d, qv) / det
        lam = np.einsum("tk,tk->t", e2, qv)[None] / det
    hit = (det != 0) & (a >= 0) & (b >= 0) & (a + b <= 1) & (lam > 0)
    lam = np.where(hit, lam, np.inf)
    face = np.argmin(lam, axis=1).astype(np.int32)
    depth = lam[np.arange(len(d)), face]
    face[~np.isfinite(depth)] = -1
    points = C + depth[:, None] * d
    points[face < 0] = np.nan
    return depth, points, face
