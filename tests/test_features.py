"""Images in, SIFT matches out (vsynth.features)."""

import numpy as np
import pytest
from conftest import true_fundamental

from vsynth import DegenerateConfiguration, InvalidInput
from vsynth.features import load_image, load_pair, match_points
from vsynth.texscene import render_room


@pytest.fixture(scope="module")
def room():
    return render_room()


def _true_match(room, x_i):
    """The exact correspondent in image j of pixels of image i on the room's faces (by the
    face's homography), and which face each is on (-1: elsewhere)."""
    sc = room.scene
    r = np.clip(np.round(x_i).astype(int), 0, (sc.image_size[0] - 1, sc.image_size[1] - 1))
    face = room.labels_i[r[:, 1], r[:, 0]]
    from vsynth.texscene import _faces

    x_j = np.full_like(x_i, np.nan)
    for label, origin, u, v, _, _ in _faces():
        on = face == label
        basis = np.column_stack([np.r_[u, 0.0], np.r_[v, 0.0], np.r_[origin, 1.0]])
        H = (sc.P_j @ basis) @ np.linalg.inv(sc.P_i @ basis)  # plane homography i → j
        y = np.column_stack([x_i[on], np.ones(on.sum())]) @ H.T
        x_j[on] = y[:, :2] / y[:, 2:]
    return x_j, face


def test_load_image_reads_paths_and_arrays(tmp_path, room):
    import imageio.v3 as iio

    rgb = room.image_i
    for name in ("a.png", "a.jpg", "a.pgm"):
        data = rgb if name != "a.pgm" else rgb.mean(axis=2).astype(np.uint8)
        iio.imwrite(tmp_path / name, data)
        img = load_image(tmp_path / name)
        assert img.grey.shape == rgb.shape[:2] and img.grey.dtype == np.uint8 and img.rgb.shape == rgb.shape
        assert img.size == (rgb.shape[1], rgb.shape[0]) and img.source.endswith(name)
    grey = load_image(rgb[..., 0])
    assert np.array_equal(grey.grey, rgb[..., 0]) and grey.rgb.shape == rgb.shape
    as_float = load_image(rgb.astype(np.float64) / 255.0)  # floats in [0, 1]
    assert np.abs(as_float.rgb.astype(int) - rgb).max() <= 1
    rgba = np.concatenate([rgb, np.full(rgb.shape[:2] + (1,), 255, np.uint8)], axis=2)
    assert np.array_equal(load_image(rgba).rgb, rgb)
    sixteen = load_image(rgb[..., 1].astype(np.uint16) * 257)  # 16-bit scaled down
    assert np.abs(sixteen.grey.astype(int) - rgb[..., 1]).max() <= 1


def test_load_image_refuses_bad_input(tmp_path):
    (tmp_path / "junk.png").write_bytes(b"not an image at all")
    cases = [
        (tmp_path / "missing.png", "no such file"),
        (tmp_path, "is a directory"),
        (tmp_path / "junk.png", "not a readable image"),
        (np.zeros((40, 40, 2)), r"shape \(H, W\)"),
        (np.zeros((10, 10)), "too small"),
        (np.full((40, 40), np.nan), "NaN"),
    ]
    for value, message in cases:
        with pytest.raises(InvalidInput, match=message):
            load_image(value, "image_i")
    with pytest.raises(InvalidInput, match="image_j: 64×48 pixels, image_i 48×64"):
        load_pair(np.zeros((64, 48)), np.zeros((48, 64)))


def test_match_points_finds_true_correspondences(room):
    m = match_points(load_image(room.image_i).grey, load_image(room.image_j).grey)
    assert len(m) > 250 and m.n_candidates >= len(m)
    assert np.all(m.ratio < 0.8) and len(np.unique(np.column_stack([m.x_i, m.x_j]), axis=0)) == len(m)
    x_j, face = _true_match(room, m.x_i)
    on = (face >= 0) & (face < 100)  # on the room's faces
    err = np.linalg.norm(m.x_j[on] - x_j[on], axis=1)
    # exactly warped textures, no noise. Measured: 80 % of the matches within 1 px of the
    # truth, median error of those 0.17 px (SIFT's own localisation under perspective); the others pair look-alike grout crossings of
    # different tiles (repeated structure passing the ratio test), which F's MSAC removes
    good = err < 1.0
    assert good.mean() > 0.7 and np.median(err[good]) < 0.25


def test_blank_images_have_too_few_keypoints():
    with pytest.raises(DegenerateConfiguration, match="image_i: only 0 SIFT keypoints"):
        match_points(np.full((64, 64), 128, np.uint8), np.full((64, 64), 128, np.uint8))
    with pytest.raises(InvalidInput, match="ratio"):
        match_points(np.zeros((64, 64), np.uint8), np.zeros((64, 64), np.uint8), ratio=1.5)


def test_match_points_refuses_images_that_are_not_grey_uint8():
    """A float or colour image is refused naming the argument (it used to reach cv2.error)."""
    grey = np.zeros((64, 64), np.uint8)
    with pytest.raises(InvalidInput, match=r"grey_i: expected a grey uint8 image \(H, W\).*float64"):
        match_points(np.zeros((64, 64)), grey)
    with pytest.raises(InvalidInput, match=r"grey_j: expected a grey uint8 image \(H, W\).*\(64, 64, 3\)"):
        match_points(grey, np.zeros((64, 64, 3), np.uint8))
    with pytest.raises(InvalidInput, match=r"ratio: expected a number in \(0, 1\], got '0.8'"):
        match_points(grey, grey, ratio="0.8")


def _guided_by_definition(features_i, features_j, F, threshold, ratio, band):
    """guided_matches' rule, keypoint by keypoint (the twin of its chunked tables)."""
    from vsynth.robust import sampson_distances

    (p_i, _, d_i), (p_j, _, d_j) = features_i, features_j
    hom = lambda x: np.column_stack([x, np.ones(len(x))])  # noqa: E731
    pairs = {}
    for a in range(len(p_i)):
        d = sampson_distances(F[None], hom(np.repeat(p_i[a : a + 1], len(p_j), 0)), hom(p_j))[0]
        dist = np.linalg.norm(d_j.astype(np.float64) - d_i[a], axis=1)
        cand = np.flatnonzero(d < threshold)
        if len(cand) == 0:
            continue
        b = cand[np.argmin(dist[cand])]
        others = np.flatnonzero((d < band) & (np.arange(len(p_j)) != b))
        if len(others) and not dist[b] < ratio * dist[others].min():
            continue
        pairs[a] = b
    kept = []
    for a, b in pairs.items():  # mutual: a is the nearest of b's own candidates
        d = sampson_distances(F[None], hom(p_i), hom(np.repeat(p_j[b : b + 1], len(p_i), 0)))[0]
        cand = np.flatnonzero(d < threshold)
        dist = np.linalg.norm(d_i[cand].astype(np.float64) - d_j[b], axis=1)
        if cand[np.argmin(dist)] == a:
            kept.append((a, b))
    return kept


def test_guided_matches_follow_their_definition(monkeypatch):
    """Random keypoints and descriptors, a random F: the chunked tables give the matches of
    the rule applied keypoint by keypoint (chunks of 7 rows, so chunk edges are crossed)."""
    import vsynth.features as features

    rng = np.random.default_rng(5)
    monkeypatch.setattr(features, "_GUIDED_ROWS", 7)
    for trial in range(3):
        n_i, n_j = 40 + trial, 50
        desc = lambda n: np.sqrt(rng.dirichlet(np.ones(128), n)).astype(np.float32)  # noqa: E731 (RootSIFT: unit L2)
        f_i = (rng.uniform(0, 100, (n_i, 2)), np.ones(n_i), desc(n_i))
        d_j = desc(n_j)
        noise = np.geomspace(0.002, 0.06, 20)[:, None] * rng.normal(size=(20, 128))  # copies, near to far
        d_j[:20] = f_i[2][:20] + noise.astype(np.float32)
        d_j[20:26] = d_j[:6] + rng.normal(0, 0.01, (6, 128)).astype(np.float32)  # look-alikes of six of them
        d_j /= np.linalg.norm(d_j, axis=1, keepdims=True)  # unit vectors, as RootSIFT's
        F = rng.normal(size=(3, 3))
        U, S, Vt = np.linalg.svd(F)
        F = U @ np.diag([S[0], S[1], 0.0]) @ Vt
        p_j = rng.uniform(0, 100, (n_j, 2))
        for k in range(26):  # the copies on (or near) their keypoint's epipolar line
            line = F @ np.r_[f_i[0][k % 20], 1.0]
            u = rng.uniform(0, 100)
            p_j[k] = u, -(line[0] * u + line[2]) / line[1] + rng.normal(0, 3)
        f_j = (p_j, np.ones(n_j), d_j)
        m = features.guided_matches(f_i, f_j, F, 4.0, ratio=0.9, band=12.0)
        got = sorted(zip(np.flatnonzero(np.isin(f_i[0][:, 0], m.x_i[:, 0])).tolist(),
                         [int(np.flatnonzero(f_j[0][:, 0] == x)[0]) for x in m.x_j[:, 0]]))  # fmt: skip
        assert got == sorted(_guided_by_definition(f_i, f_j, F, 4.0, 0.9, 12.0)) and len(got) > 0


def test_guided_matches_add_true_matches_under_a_known_f(room):
    """On the textured room (tiles: look-alikes along every epipolar line) matching along the
    true F keeps far more matches than the unguided pass has inliers, nearly all of them
    true. Measured: 485 guided matches, 450 on the faces, 96 % of those within 1 px of the
    truth and 2 more than 3 px off (the unguided pass: 442 matches, 327 within 0.3 px of F)."""
    from vsynth.features import guided_matches, sift_features
    from vsynth.robust import sampson_distances

    f_i, f_j = (sift_features(load_image(im).grey) for im in (room.image_i, room.image_j))
    F = true_fundamental(room.scene)
    m = guided_matches(f_i, f_j, F, 0.3, n_unguided=327)
    assert m.n_unguided == 327 and len(m) > 400 and m.n_keypoints == (len(f_i[0]), len(f_j[0]))
    hom = lambda x: np.column_stack([x, np.ones(len(x))])  # noqa: E731
    assert sampson_distances(F[None], hom(m.x_i), hom(m.x_j))[0].max() < 0.3
    x_j, face = _true_match(room, m.x_i)
    on = (face >= 0) & (face < 100)
    err = np.linalg.norm(m.x_j[on] - x_j[on], axis=1)
    assert (err < 1.0).mean() > 0.93 and (err > 3.0).sum() <= 0.02 * on.sum()


def test_guided_matches_refuse_bad_arguments():
    from vsynth.features import guided_matches

    f = (np.zeros((5, 2)), np.ones(5), np.ones((5, 128), np.float32))
    F = np.eye(3)
    cases = [
        (dict(features_i=(np.zeros((5, 3)), np.ones(5), f[2])), r"features_i: expected positions \(K, 2\)"),
        (dict(features_j=42), "features_j: expected"),
        (dict(F=np.ones((2, 3))), "F"),
        (dict(threshold=-1.0), "threshold"),
        (dict(ratio=0.0), "ratio"),
        (dict(band=np.nan), "band"),
    ]
    for change, message in cases:
        args = dict(features_i=f, features_j=f, F=F, threshold=1.0) | change
        kw = {k: args.pop(k) for k in ("ratio", "band") if k in args}
        with pytest.raises(InvalidInput, match=message):
            guided_matches(args["features_i"], args["features_j"], args["F"], args["threshold"], **kw)
