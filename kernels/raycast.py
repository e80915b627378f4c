"""Ray casting of a textured triangle mesh: depth, 3D point, face and colour per pixel.

A camera ``P = [Q | q]`` (3×4, scaled so that ``det Q > 0`` and the third row of ``Q`` has
unit norm, i.e. ``P = K [R | t]`` with ``K₃₃ = 1``) has its centre at ``C = −Q⁻¹ q``; the
ray through the image point ``x = (u, v, 1)`` is ``X(λ) = C + λ Q⁻¹ x``, and then
``P X(λ) = λ x``: the ray parameter **is** the depth in that camera, and every point of the
ray projects exactly to ``(u, v)``.

``wp.mesh_query_ray`` (float32 BVH, watertight ray–triangle test) finds the face; the hit is
then recomputed in float64 on that face (Möller–Trumbore), so depth and point carry float64
accuracy whatever the BVH's rounding: a hit point re-projects to its ray's image point to
~1e-10 px. The NumPy twin ``vsynth.raycast.raycast_points`` intersects every ray with every
triangle in float64.

* :func:`raycast_points` — rays through N arbitrary image points: depth, point, face.
* :func:`cast_corners` — the surface seen at every pixel corner, (H + 1) × (W + 1).
* :func:`render_pixels` — rays through every pixel centre (pixel (r, c) at (u, v) = (c, r)):
  depth, point and face from the centre ray; colour from the procedural texture of the
  surface hit (kernels/textures.py), band-limited to the pixel's footprint. Where the centre
  and the four corners of a pixel do not all see one surface (a silhouette or a crease),
  the colour is the mean of ``s × s`` rays on a regular sub-pixel grid instead (for odd s the
  centre ray is one of them): the textures need no supersampling, the edges of surfaces do.

No hit: face −1, depth +inf, point NaN, colour 0. Both kernels run one thread per ray (BVH
traversal is scalar code on the CPU backend).
"""

import warp as wp

from .textures import Material, shade

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time


@wp.func
def first_hit(
    mesh: wp.uint64,
    vertices: wp.array(dtype=wp.vec3d),
    indices: wp.array(dtype=wp.int32),
    C: wp.vec3d,
    d: wp.vec3d,
):
    """Nearest face hit by the ray ``C + λ d`` (λ > 0) and its λ in float64; (−1, inf) if none."""
    q = wp.mesh_query_ray(mesh, wp.vec3(C), wp.vec3(d), 1.0e30)
    if not q.result:
        return -1, wp.float64(wp.inf)
    f = q.face
    p0 = vertices[indices[3 * f]]
    e1 = vertices[indices[3 * f + 1]] - p0
    e2 = vertices[indices[3 * f + 2]] - p0
    pv = wp.cross(d, e2)
    qv = wp.cross(C - p0, e1)
    return f, wp.dot(e2, qv) / wp.dot(e1, pv)  # Möller–Trumbore's t on the BVH's face


@wp.kernel
def raycast_points(
    mesh: wp.uint64,
    vertices: wp.array(dtype=wp.vec3d),  # (V,) the mesh's points in float64
    indices: wp.array(dtype=wp.int32),  # (3T,)
    C: wp.vec3d,  # camera centre
    Q_inv: wp.mat33d,  # ray direction = Q_inv (u, v, 1)
    u: wp.array(dtype=wp.float64),  # (N,) image points
    v: wp.array(dtype=wp.float64),
    depth: wp.array(dtype=wp.float64),  # (N,) out
    points: wp.array(dtype=wp.vec3d),  # (N,) out
    face: wp.array(dtype=wp.int32),  # (N,) out
):
    n = wp.tid()
    d = Q_inv * wp.vec3d(u[n], v[n], wp.float64(1.0))
    f, lam = first_hit(mesh, vertices, indices, C, d)
    face[n] = wp.int32(f)
    depth[n] = lam
    if f >= 0:
        points[n] = C + lam * d
    else:
        points[n] = wp.vec3d(wp.float64(wp.nan))


@wp.func
def shade_ray(
    mesh: wp.uint64,
    vertices: wp.array(dtype=wp.vec3d),
    indices: wp.array(dtype=wp.int32),
    material: wp.array(dtype=wp.int32),
    materials: wp.array(dtype=Material),
    C: wp.vec3d,
    Q_inv: wp.mat33d,
    d: wp.vec3d,
    f: int,
    lam: wp.float64,
):
    """Colour seen along ray ``C + λ d`` hitting face ``f`` at ``lam``; black if f < 0.

    The pixel's footprint on the surface comes from ray differentials: moving one pixel in u
    moves the hit by ``X_u = λ (d_u − d (n·d_u)/(n·d))`` (d_u = Q⁻¹e₁, on the plane n), and
    likewise in v; its extents along the texture axes band-limit the texture (textures.py).
    """
    if f < 0:
        return wp.vec3(0.0)
    m = materials[material[f]]
    X = C + lam * d
    p0 = vertices[indices[3 * f]]
    n = wp.cross(vertices[indices[3 * f + 1]] - p0, vertices[indices[3 * f + 2]] - p0)
    nd = wp.dot(n, d)
    d_u = wp.vec3d(Q_inv[0, 0], Q_inv[1, 0], Q_inv[2, 0])
    d_v = wp.vec3d(Q_inv[0, 1], Q_inv[1, 1], Q_inv[2, 1])
    X_u = lam * (d_u - d * (wp.dot(n, d_u) / nd))
    X_v = lam * (d_v - d * (wp.dot(n, d_v) / nd))
    w_a = float(wp.length(wp.vec2d(wp.dot(m.axis_a, X_u), wp.dot(m.axis_a, X_v))))  # metres per pixel along a
    w_b = float(wp.length(wp.vec2d(wp.dot(m.axis_b, X_u), wp.dot(m.axis_b, X_v))))
    r = X - m.origin
    return shade(m, float(wp.dot(r, m.axis_a)), float(wp.dot(r, m.axis_b)), w_a, w_b)


@wp.kernel
def cast_corners(
    mesh: wp.uint64,
    vertices: wp.array(dtype=wp.vec3d),  # (V,)
    indices: wp.array(dtype=wp.int32),  # (3T,)
    material: wp.array(dtype=wp.int32),  # (T,) surface (material index) of each triangle
    C: wp.vec3d,
    Q_inv: wp.mat33d,
    width: int,  # W + 1 corners per row
    start: int,
    corners: wp.array(dtype=wp.int32),  # ((H+1)·(W+1),) out, surface at each pixel corner, −1: none
):
    """The surface seen at every pixel corner (u, v) = (c − ½, r − ½)."""
    n = wp.tid() + start
    u = wp.float64(n % width) - wp.float64(0.5)
    v = wp.float64(n / width) - wp.float64(0.5)
    f, lam = first_hit(mesh, vertices, indices, C, Q_inv * wp.vec3d(u, v, wp.float64(1.0)))
    if f >= 0:
        corners[n] = material[f]
    else:
        corners[n] = -1


@wp.kernel
def render_pixels(
    mesh: wp.uint64,
    vertices: wp.array(dtype=wp.vec3d),  # (V,)
    indices: wp.array(dtype=wp.int32),  # (3T,)
    material: wp.array(dtype=wp.int32),  # (T,) surface (material index) of each triangle
    materials: wp.array(dtype=Material),  # (M,)
    C: wp.vec3d,
    Q_inv: wp.mat33d,
    width: int,
    start: int,  # first pixel (row-major) of this launch
    supersample: int,  # s: s × s colour rays per pixel where the pixel is not on one surface
    corners: wp.array(dtype=wp.int32),  # ((H+1)·(W+1),) from cast_corners (unread if s = 1)
    depth: wp.array(dtype=wp.float32),  # (H·W,) out
    points: wp.array(dtype=wp.vec3d),  # (H·W,) out, world
    face: wp.array(dtype=wp.int32),  # (H·W,) out
    colour: wp.array(dtype=wp.vec3),  # (H·W,) out, RGB
):
    n = wp.tid() + start
    c = n % width
    r = n / width
    u = wp.float64(c)
    v = wp.float64(r)
    d = Q_inv * wp.vec3d(u, v, wp.float64(1.0))
    f, lam = first_hit(mesh, vertices, indices, C, d)
    face[n] = wp.int32(f)
    depth[n] = wp.float32(lam)
    if f >= 0:
        points[n] = C + lam * d
    else:
        points[n] = wp.vec3d(wp.float64(wp.nan))
    s = supersample
    if s > 1:
        surface = -1
        if f >= 0:
            surface = material[f]
        k0 = r * (width + 1) + c
        k1 = k0 + width + 1
        if (
            corners[k0] == surface
            and corners[k0 + 1] == surface
            and corners[k1] == surface
            and corners[k1 + 1] == surface
        ):
            s = 1  # one surface over the whole pixel: its texture is already band-limited to the pixel
    if s == 1:
        colour[n] = shade_ray(mesh, vertices, indices, material, materials, C, Q_inv, d, f, lam)
    else:
        total = wp.vec3(0.0)
        for k in range(s * s):
            du = (float(k % s) + 0.5) / float(s) - 0.5
            dv = (float(k / s) + 0.5) / float(s) - 0.5
            if du == 0.0 and dv == 0.0:
                total += shade_ray(mesh, vertices, indices, material, materials, C, Q_inv, d, f, lam)
            else:
                d_k = Q_inv * wp.vec3d(u + wp.float64(du), v + wp.float64(dv), wp.float64(1.0))
                f_k, lam_k = first_hit(mesh, vertices, indices, C, d_k)
                total += shade_ray(mesh, vertices, indices, material, materials, C, Q_inv, d_k, f_k, lam_k)
        colour[n] = total / float(s * s)
