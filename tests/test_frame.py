"""The normalising frame: every kind of quantity moves in and back out unchanged."""

import numpy as np

from vsynth.conventions import apply_homography, homogeneous, normalizing_similarity
from vsynth.frame import Frame


def test_round_trips_and_equivariance(rng):
    x = rng.uniform(0, 1600, (50, 2))
    y = rng.uniform(0, 1200, (50, 2))
    f = Frame.of(x, y)
    assert np.array_equal(f.T, normalizing_similarity(x, y))
    p = f.points(x)
    both = np.vstack([p, f.points(y)])  # centroid at the origin, mean distance √2
    assert np.allclose(both.mean(axis=0), 0, atol=1e-12)
    assert abs(np.linalg.norm(both, axis=1).mean() - np.sqrt(2)) < 1e-12
    assert np.allclose(f.pixels(p), x, atol=1e-12)
    assert abs(f.scale - f.T[0, 0]) == 0
    A = np.eye(3) + rng.normal(0, 0.1, (3, 3)) * [[1, 1, 100], [1, 1, 100], [1e-4, 1e-4, 1]]
    # a homography in the frame maps frame points as the pixel one maps pixels
    assert np.allclose(f.pixels(apply_homography(f.homography(A), p)), apply_homography(A, x), rtol=1e-9)
    assert np.allclose(f.homography_to_pixels(f.homography(A)), A, rtol=1e-12, atol=1e-12)
    F = rng.normal(size=(3, 3))
    assert np.allclose(f.fundamental_to_pixels(f.fundamental(F)), F, atol=1e-12)
    q = homogeneous(x)
    assert np.allclose(np.einsum("ni,ij,nj->n", f.vectors(q), f.fundamental(F), f.vectors(q)),
                       np.einsum("ni,ij,nj->n", q, F, q), rtol=1e-9)  # fmt: skip
    assert np.allclose(f.vectors_to_pixels(f.vectors(q)), q)
    D = rng.normal(size=(4, 4))
    S = np.eye(4)
    S[:3, :3] = f.T
    assert np.allclose(f.motion_to_pixels(S @ D @ np.linalg.inv(S)), D, atol=1e-12)
    P = rng.normal(size=(3, 4))
    assert np.allclose(f.camera(P), f.T @ P)
