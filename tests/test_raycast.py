"""Ray-cast ground truth: kernels against their float64 twin, agreement with vsynth.synthetic,
the camera path, exact correspondences and μ fields (vsynth.raycast, scenes, groundtruth)."""

import numpy as np
import pytest
import warp as wp
from vsynth.kernels import textures as tk

from vsynth import InvalidInput
from vsynth import texture_twins as tt
from vsynth.conventions import dehomogenize, homogeneous
from vsynth.groundtruth import (
    TexturedPair,
    corridor_cameras,
    corridor_pair,
    cube_cameras,
    intrinsics,
    path_camera,
    pixel_grid,
)
from vsynth.motion import transfer_matrices
from vsynth.raycast import Material, Surface, TexturedScene, _camera, normalized_camera, raycast_points
from vsynth.scenes import corridor_scene, cube_scene
from vsynth.synthetic import Scene, camera_matrix, look_at, paper_scene
from vsynth.twins import relative_affine_structure, transfer_points

SIZE = (160, 120)  # small views keep the file fast; the maths does not depend on the size


@pytest.fixture(scope="module")
def corridor():
    return corridor_pair(3.7, SIZE, supersample=2)


def _random_scene(rng, n=12) -> TexturedScene:
    colours = np.full((3, 3), 0.5)
    surfaces = [
        Surface(f"s{k}", rng.uniform(-2, 2, 3) + (0, 0, 6), rng.normal(0, 1.5, 3), rng.normal(0, 1.5, 3),
                Material("noise", 0.3, colours, k))
        for k in range(n)
    ]  # fmt: skip
    return TexturedScene(surfaces)


def _reprojection(P, points):
    return dehomogenize(homogeneous(points.reshape(-1, 3)) @ P.T)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kernels_match_the_float64_twin(seed):
    rng = np.random.default_rng(seed)
    scene = _random_scene(rng)
    K = np.array([[60.0, 0.0, 23.5], [0.0, 60.0, 17.5], [0.0, 0.0, 1.0]])
    P = camera_matrix(K, *look_at(rng.normal(0, 0.5, 3), rng.normal(0, 0.5, 3) + (0, 0, 6)))
    _, C, Q_inv = _camera(P)
    x = np.vstack([pixel_grid((48, 36)).reshape(-1, 2), rng.uniform((-0.5, -0.5), (47.5, 35.5), (500, 2))])
    depth, points, face = raycast_points(scene.vertices, scene.triangles, C, Q_inv, x[:, 0], x[:, 1])
    hits = scene.cast(P, x)
    view = scene.render(P, (48, 36), supersample=1)
    n_grid = 48 * 36
    assert (face >= 0).mean() > 0.3  # the random surfaces cover a good part of the view
    for got_face, got_depth in ((hits.face, hits.depth), (view.face.ravel(), view.depth.ravel())):
        same = got_face == face[: len(got_face)]
        # The float32 BVH may pick another face only where two faces are hit at (nearly) the
        # same depth: a shared edge or where two random surfaces cross.
        d_ref = depth[: len(got_face)]
        near = np.isfinite(d_ref) & np.isfinite(got_depth)
        near[near] = np.abs(got_depth[near] - d_ref[near]) <= 1e-5 * d_ref[near]
        assert np.all(same | near), "a different face at a different depth"
        assert same.mean() > 0.995  # measured 1.0 (no shared edge or crossing hit so far)
    ok = hits.face == face
    hit = ok & (face >= 0)
    np.testing.assert_allclose(hits.depth[hit], depth[hit], rtol=1e-12)  # float64 on one face
    np.testing.assert_allclose(hits.points[hit], points[hit], rtol=0, atol=1e-12)
    assert np.all(np.isinf(hits.depth[face < 0])) and np.all(np.isnan(hits.points[face < 0]))
    g = ok[:n_grid] & (face[:n_grid] >= 0)
    np.testing.assert_allclose(view.depth.ravel()[g], depth[:n_grid][g], rtol=1e-7)  # float32 storage
    np.testing.assert_allclose(view.points.reshape(-1, 3)[g], points[:n_grid][g], rtol=0, atol=1e-12)


@wp.kernel
def _edge_filter(x: wp.array(dtype=float), period: wp.array(dtype=float), width: wp.array(dtype=float),
                 w: wp.array(dtype=float), psi: wp.array(dtype=float), pulse: wp.array(dtype=float),
                 weight: wp.array(dtype=float)):  # fmt: skip
    i = wp.tid()
    psi[i] = tk.pulse_second_integral(x[i], period[i], width[i])
    pulse[i] = tk.filtered_pulse(x[i], period[i], width[i], w[i])
    weight[i] = tk.octave_weight(1.0 / period[i], w[i])


def test_texture_edge_filter_matches_the_float64_twin():
    """The edge filter that decides the textures' mortar, checker and grout (kernels/textures.py)
    against vsynth.texture_twins, on random pulse trains and footprints from 1 % of the period
    (edges sharp) to a whole period (faded to the mean)."""
    rng = np.random.default_rng(11)
    n = 20_000
    period = rng.uniform(0.05, 2.0, n)
    width = period * rng.uniform(0.05, 0.95, n)
    x = rng.uniform(-5.0, 5.0, n)
    w = period * 10.0 ** rng.uniform(-2.0, 0.0, n)
    inputs = [wp.array(a.astype(np.float32), device="cpu") for a in (x, period, width, w)]
    outputs = [wp.empty(n, dtype=float, device="cpu") for _ in range(3)]
    wp.launch(_edge_filter, dim=n, inputs=inputs, outputs=outputs, device="cpu")
    psi, pulse, weight = (o.numpy() for o in outputs)
    x, period, width, w = (a.numpy().astype(np.float64) for a in inputs)  # the kernel's inputs, exactly
    np.testing.assert_allclose(psi, tt.pulse_second_integral(x, period, width), rtol=2e-5, atol=1e-6)
    twin = tt.filtered_pulse(x, period, width, w)
    np.testing.assert_allclose(pulse, twin, atol=2e-3)  # float32 second differences over h >= 1.5 % of the period
    np.testing.assert_allclose(weight, tt.octave_weight(1.0 / period, w), atol=1e-6)
    # the twin's values: sharp (weight 1) well inside a pulse → 1, well outside → 0; faded → the mean
    x0 = x - np.floor(x / period) * period
    h = tt.EDGE * w
    sharp = w / period < tt.BAND_PASS
    np.testing.assert_allclose(twin[sharp & (x0 > h) & (x0 < width - h)], 1.0, atol=1e-9)
    np.testing.assert_allclose(twin[sharp & (x0 > width + h) & (x0 < period - h)], 0.0, atol=1e-9)
    gone = w / period >= tt.BAND_STOP
    np.testing.assert_allclose(twin[gone], (width / period)[gone])
    assert sharp.sum() > 1000 and gone.sum() > 1000


def test_corner_kernel_matches_the_twin():
    import warp as wp
    from vsynth.kernels import raycast as kernels

    rng = np.random.default_rng(4)
    scene = _random_scene(rng)
    K = np.array([[50.0, 0.0, 19.5], [0.0, 50.0, 14.5], [0.0, 0.0, 1.0]])
    P = camera_matrix(K, *look_at((0.2, -0.1, 0.0), (0.0, 0.0, 6.0)))
    _, C, Q_inv = _camera(P)
    w, h = 40, 30
    device, mesh, vertices, indices, material, _ = scene._on("cpu")
    corners = wp.empty((w + 1) * (h + 1), dtype=wp.int32, device=device)
    inputs = [mesh.id, vertices, indices, material, wp.vec3d(*C), wp.mat33d(*Q_inv.ravel()), w + 1, 0]
    wp.launch(kernels.cast_corners, dim=(w + 1) * (h + 1), inputs=inputs, outputs=[corners], device=device)
    x = pixel_grid((w + 1, h + 1)).reshape(-1, 2) - 0.5  # corners at (c − ½, r − ½)
    _, _, face = raycast_points(scene.vertices, scene.triangles, C, Q_inv, x[:, 0], x[:, 1])
    expected = np.where(face >= 0, scene.surface_of_triangle[np.maximum(face, 0)], -1)
    assert (expected >= 0).mean() > 0.3
    assert np.mean(corners.numpy() == expected) > 0.995  # shared edges may tip; measured all equal


def test_supersampling_only_where_a_pixel_spans_two_surfaces():
    import cv2

    scene = corridor_scene()
    P, _ = corridor_cameras(3.7, SIZE)
    one, three = scene.render(P, SIZE, supersample=1), scene.render(P, SIZE, supersample=3)
    assert np.array_equal(one.face, three.face) and np.array_equal(one.depth, three.depth)
    s = one.surface
    edge = np.zeros(s.shape, dtype=np.uint8)
    edge[:, 1:] |= s[:, 1:] != s[:, :-1]
    edge[1:] |= s[1:] != s[:-1]
    near_edge = cv2.dilate(edge, np.ones((3, 3), np.uint8)).astype(bool)  # within a pixel of a surface change
    changed = np.any(one.image != three.image, axis=-1)
    assert 0 < changed.mean() < 0.1  # measured 5.4 % at 160×120, 1.8 % at 512×384
    assert np.all(near_edge[changed])


def test_hit_points_reproject_to_their_pixel_centres(corridor):
    view = corridor.view_i
    assert (view.face >= 0).all()  # the corridor is closed: every ray hits
    err = np.abs(_reprojection(view.P, view.points) - pixel_grid(SIZE).reshape(-1, 2)).max()
    assert err < 1e-4  # the bound; measured 2e-13 px
    depth = homogeneous(view.points.reshape(-1, 3)) @ view.P[2]
    np.testing.assert_allclose(view.depth.ravel(), depth, rtol=1e-7)  # float32 storage


def test_cube_agrees_with_the_point_projection_of_synthetic():
    ref = paper_scene()
    P_i, P_j = cube_cameras(ref.image_size)
    np.testing.assert_allclose(P_i, normalized_camera(ref.P_i), rtol=0, atol=1e-12)
    np.testing.assert_allclose(P_j, normalized_camera(ref.P_j), rtol=0, atol=1e-12)
    scene = cube_scene()
    on_faces = ref.plane >= 0
    X, label = ref.points[on_faces], ref.plane[on_faces]
    normals = np.array([(1, 0, 0), (-1, 0, 0), (0, 0, 1), (0, 0, -1)], dtype=float)[label]
    for P in (ref.P_i, ref.P_j):
        for points in (X, ref.vertices):
            x = ref.project(points, P)  # vsynth.synthetic's projection
            hits = scene.cast(P, x)
            assert np.abs(_reprojection(P, hits.points) - x).max() < 1e-4  # the bound; measured 5e-13 px
        depth = homogeneous(X) @ normalized_camera(P)[2]
        # Face points on a face turned to the camera are hit exactly there, on that face;
        # the others are hidden behind the cube's front faces: hit nearer.
        hits = scene.cast(P, ref.project(X, P))
        centre = -np.linalg.solve(P[:, :3], P[:, 3])
        front = np.einsum("nk,nk->n", centre - X, normals) > 0
        assert front.sum() >= 200  # two faces of 100 points
        np.testing.assert_allclose(hits.points[front], X[front], rtol=0, atol=1e-12)
        assert np.all(scene.surface_of_triangle[hits.face[front]] == label[front])
        assert np.all(hits.depth[~front] < depth[~front] - 1e-3)
        # A vertex is hit where it is (on the cube or the floor it stands on), or hidden.
        hits = scene.cast(P, ref.project(ref.vertices, P))
        at_vertex = np.linalg.norm(hits.points - ref.vertices, axis=1) < 1e-12
        hidden = hits.depth < homogeneous(ref.vertices) @ normalized_camera(P)[2] - 1e-3
        assert np.all(at_vertex | hidden) and at_vertex.sum() >= 6  # measured 7 (view i), 6 (view j)


@pytest.mark.parametrize("cameras", [cube_cameras(), corridor_cameras(7.4)], ids=["cube", "corridor"])
def test_path_camera_is_the_ground_truth_path_of_synthetic(cameras):
    P_i, P_j = cameras
    P = path_camera(P_i, P_j, [0.0, 1.0, 0.5])
    np.testing.assert_allclose(P[0], normalized_camera(P_i), rtol=0, atol=1e-9 * np.abs(P_i).max())
    np.testing.assert_allclose(P[1], normalized_camera(P_j), rtol=0, atol=1e-9 * np.abs(P_j).max())
    np.testing.assert_allclose(intrinsics(P[2]), intrinsics(P_i), rtol=1e-10, atol=1e-9)  # a camera with the same K
    X = np.random.default_rng(3).uniform(-1, 1, (50, 3)) + (0, 1, 4)
    scene = Scene(intrinsics(P_i), P_i, P_j, X, np.full(50, -1), np.zeros((8, 3)), np.arange(50), 0)
    np.testing.assert_allclose(_reprojection(P[2], X), scene.ground_truth(0.5)[0], rtol=0, atol=1e-9)


def test_exact_correspondences_hit_the_same_point(corridor):
    for view, other, x, visible in (
        (corridor.view_i, corridor.P_j, corridor.x_i2j, corridor.visible_i2j),
        (corridor.view_j, corridor.P_i, corridor.x_j2i, corridor.visible_j2i),
    ):
        assert 0.5 < visible.mean() < 1  # forward motion: some leave the frame, some are occluded
        hits = corridor.scene.cast(other, x[visible])
        X = view.points[visible]
        np.testing.assert_allclose(hits.points, X, rtol=0, atol=1e-9)
        assert np.abs(_reprojection(other, hits.points) - x[visible]).max() < 1e-3  # measured 1e-12 px
        assert np.all(corridor.scene.surface_of_triangle[hits.face] == view.surface[visible])
        # inside the frame but not visible: something else is hit first, nearer
        w, h = SIZE
        inside = np.all((x >= -0.5) & (x < (w - 0.5, h - 0.5)), axis=-1) & ~visible
        assert inside.sum() > 20  # the pillars occlude
        hidden = corridor.scene.cast(other, x[inside])
        assert np.all(hidden.depth < (homogeneous(view.points[inside]) @ other[2]) * (1 - 1e-6))


def test_structure_is_positive_inverse_depth_and_transfers_exactly(corridor):
    exact = corridor.view_synthesis(n=200, seed=1)
    fit = exact.fit
    assert fit.method == "ppm"
    for mu, view in ((exact.mu_i, corridor.view_i), (exact.mu_j, corridor.view_j)):
        z = homogeneous(view.points.reshape(-1, 3)) @ view.P[2]  # float64 depth
        assert np.all(mu > 0)
        assert np.corrcoef(mu.ravel(), 1 / z)[0, 1] > 0.99
        k = mu.ravel() * z
        assert np.ptp(k) < 1e-9 * k.mean()  # exactly ∝ 1/z: measured 2e-13
    # μ_j = μ_i / w, w the third coordinate of A∞ x_i + μ_i e (COMMON.md), at view j's pixels
    grid = pixel_grid(SIZE).reshape(-1, 2)
    x_i = corridor.x_j2i.reshape(-1, 2)
    mu_i = relative_affine_structure(fit.A_inf, fit.epipole, x_i, grid)
    w = (homogeneous(x_i) @ fit.A_inf.T + mu_i[:, None] * fit.epipole)[:, 2]
    np.testing.assert_allclose(exact.mu_j.ravel(), mu_i / w, rtol=1e-9)
    # The fit's x(t) with the exact μ is the projection by the camera of the path.
    X = corridor.view_i.points.reshape(-1, 3)
    for t in (0.5, 1.0):
        x_t = transfer_points(transfer_matrices(fit.M, t), grid, exact.mu_i.ravel())[0]
        err = np.abs(x_t - _reprojection(corridor.camera(t), X)).max()
        assert err < 1e-6  # float64 throughout; measured 3e-10 px


def test_t0_and_t1_render_the_two_views(corridor):
    for t, view in ((0.0, corridor.view_i), (1.0, corridor.view_j)):
        r = corridor.render_at(t)
        np.testing.assert_allclose(r.P, view.P, rtol=0, atol=1e-12 * np.abs(view.P).max())
        assert np.mean(r.face == view.face) > 0.999  # a ray could tip over a shared edge; measured all equal
        same = r.face == view.face
        assert np.abs(r.image[same] - view.image[same]).max() < 1e-5  # measured 0
        np.testing.assert_allclose(r.depth, view.depth, rtol=1e-6)  # measured equal


@pytest.mark.parametrize("cameras, scene", [(corridor_cameras, corridor_scene), (cube_cameras, cube_scene)])
def test_textures_have_contrast_almost_everywhere(cameras, scene):
    import cv2

    size = (512, 384)  # the default size: texture density in pixels depends on it
    view = scene().render(cameras(size=size)[0], size)
    grey = view.grey()
    mean = cv2.blur(grey, (7, 7))
    std = np.sqrt(np.maximum(cv2.blur(grey * grey, (7, 7)) - mean * mean, 0))
    # A 7×7 patch has a grey-level standard deviation above 0.02 (5 of 255) at 96.6 %
    # (corridor) / 97.3 % (cube) of the pixels, measured.
    assert np.mean(std > 0.02) > 0.95
    assert view.image.dtype == np.float32 and 0 <= view.image.min() and view.image.max() <= 1


def test_bad_inputs():
    scene = corridor_scene()
    P_i, P_j = corridor_cameras()
    with pytest.raises(InvalidInput, match="size"):
        scene.render(P_i, (0, 10))
    with pytest.raises(InvalidInput, match="supersample"):
        scene.render(P_i, (8, 8), supersample=0)
    with pytest.raises(InvalidInput, match="P"):
        scene.render(np.zeros((3, 4)), (8, 8))
    with pytest.raises(InvalidInput, match="x"):
        scene.cast(P_i, np.full((3, 2), np.nan))
    K2 = np.diag([2.0, 2.0, 1.0]) @ intrinsics(P_j)
    with pytest.raises(InvalidInput, match="P_j"):
        TexturedPair(scene, P_i, K2 @ np.linalg.solve(intrinsics(P_j), P_j), (8, 8))
    with pytest.raises(InvalidInput, match="motion_deg"):
        corridor_cameras(180.0)
    with pytest.raises(InvalidInput, match="kind"):
        Material("wood", 0.1, np.zeros((3, 3)))
