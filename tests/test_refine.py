"""The maximum-likelihood refinements on their own: exact without noise, better than their
start with it, and their inputs checked."""

import numpy as np
import pytest
from conftest import true_fundamental

from vsynth import DegenerateConfiguration, InvalidInput
from vsynth.conventions import skew
from vsynth.fundamental import epipoles_from_fundamental
from vsynth.homography import homography_from_fundamental
from vsynth.infinite import infinite_homography_from_cameras
from vsynth.refine import (
    VanishingConstraint,
    compatible_vector,
    parallel_families,
    plane_vector,
    refine_fundamental,
    refine_infinite_homography,
)


def _planes(obs):
    return {k: (obs.x_i[obs.plane == k], obs.x_j[obs.plane == k]) for k in range(4)}


def test_refined_infinite_homography_is_exact_without_noise(paper):
    obs = paper.observe(0.0)
    F = true_fundamental(paper)
    _, e = epipoles_from_fundamental(F)
    A = infinite_homography_from_cameras(paper.P_i, paper.P_j)
    start = A + np.outer(e, [1e-4, -2e-4, 0.05])  # a compatible homography off A∞
    for pairs, vanishing in (
        ([(0, 1), (2, 3)], ()),
        ([(0, 1)], [VanishingConstraint(vp_i=obs.vp_i[0], vp_j=obs.vp_j[0])]),
    ):
        got = refine_infinite_homography(F, e, start, _planes(obs), pairs, vanishing)
        assert abs(np.linalg.det(got.A_inf) - 1) < 1e-12
        assert np.abs(got.A_inf - A).max() < 1e-8 * np.abs(A).max()
        assert all(rms < 1e-6 for rms in got.plane_rms.values())


def test_plane_and_compatible_vectors_agree(paper):
    obs = paper.observe(0.0)
    F = true_fundamental(paper)
    _, e = epipoles_from_fundamental(F)
    A0 = skew(e) @ F
    on = obs.plane == 2
    H = homography_from_fundamental(F, e, obs.x_i[on], obs.x_j[on])
    v = plane_vector(A0, e, obs.x_i[on], obs.x_j[on])
    w = compatible_vector(A0, e, H)
    B = A0 + np.outer(e, v)
    assert np.abs(B / np.linalg.norm(B) - np.sign(B.ravel() @ H.ravel()) * H).max() < 1e-9
    assert np.abs(v - w).max() < 1e-9 * np.abs(v).max()


def test_refine_fundamental_lowers_the_sampson_cost_and_keeps_rank_two(paper, rng):
    from vsynth.robust import sampson_distances

    obs = paper.observe(1.0, rng)
    F0 = true_fundamental(paper) + rng.normal(0, 1e-9, (3, 3))  # a start near the truth
    F = refine_fundamental(F0, obs.x_i, obs.x_j)
    p, q = (np.c_[x, np.ones(len(x))] for x in (obs.x_i, obs.x_j))
    cost = lambda G: (sampson_distances(G[None] / np.linalg.norm(G), p, q) ** 2).sum()  # noqa: E731
    assert cost(F) <= cost(F0) and np.linalg.matrix_rank(F, tol=1e-10) == 2


def test_ml_fundamental_jacobian_pieces_match_central_differences(rng):
    """The analytic derivatives behind refine_fundamental's Jacobian: of the signed Sampson
    distance by F's entries, and of Rodrigues' rotation by its vector (at zero too)."""
    from vsynth.refine import _rotation, _rotation_derivatives, _sampson_gradient, _signed_sampson
    from vsynth.robust import sampson_distances

    F = rng.normal(size=(3, 3))
    p, q = (np.c_[rng.normal(size=(20, 2)), np.ones(20)] for _ in range(2))
    assert np.allclose(np.abs(_signed_sampson(F, p, q)), sampson_distances(F[None], p, q)[0], rtol=1e-13)
    h = 1e-6
    numeric = np.stack([(_signed_sampson(F + h * E.reshape(3, 3), p, q) - _signed_sampson(F - h * E.reshape(3, 3), p, q))
                        / (2 * h) for E in np.eye(9)], axis=1)  # fmt: skip
    assert np.abs(_sampson_gradient(F, p, q) - numeric).max() < 1e-7 * np.abs(numeric).max()
    for w in (rng.normal(size=3), 1e-3 * rng.normal(size=3), np.zeros(3)):
        R = _rotation(w)
        assert np.abs(R @ R.T - np.eye(3)).max() < 1e-15 and abs(np.linalg.det(R) - 1) < 1e-15
        numeric = [(_rotation(w + h * e) - _rotation(w - h * e)) / (2 * h) for e in np.eye(3)]
        assert max(np.abs(a - b).max() for a, b in zip(_rotation_derivatives(w, R), numeric)) < 1e-8


def test_families_and_bad_input(paper):
    assert parallel_families([(0, 1), (1, 2), (3, 4)]) == [(0, 1, 2), (3, 4)]
    obs = paper.observe(0.0)
    F = true_fundamental(paper)
    _, e = epipoles_from_fundamental(F)
    A = infinite_homography_from_cameras(paper.P_i, paper.P_j)
    with pytest.raises(InvalidInput, match=r"pairs: \(0, 7\) is not two labels"):
        refine_infinite_homography(F, e, A, _planes(obs), [(0, 7)])
    with pytest.raises(InvalidInput, match=r"A_inf0: expected shape \(3, 3\)"):
        refine_infinite_homography(F, e, A[:2], _planes(obs), [(0, 1)])
    with pytest.raises(InvalidInput, match=r"vanishing\[0\].segments_i"):
        refine_infinite_homography(
            F, e, A, _planes(obs), [(0, 1)], [VanishingConstraint(np.zeros((1, 2, 2)), np.zeros((1, 2, 2)))]
        )
    with pytest.raises(InvalidInput, match="x_i: at least 8"):
        refine_fundamental(F, obs.x_i[:7], obs.x_j[:7])
    with pytest.raises(DegenerateConfiguration, match="fewer constraints"):
        refine_infinite_homography(F, e, A, {}, [])


def test_analytic_jacobian_of_the_a_inf_refinement_matches_finite_differences(paper, rng, monkeypatch):
    """Every least-squares call of the A∞ refinement gets a Jacobian that finite differences
    confirm (planes of a family, a vanishing point by its segments in both views, one by
    its two points), on noisy data away from the optimum."""
    from scipy.optimize import least_squares as real_least_squares

    import vsynth.refine as refine

    obs = paper.observe(0.5, rng=rng)
    F = true_fundamental(paper)
    _, e = epipoles_from_fundamental(F)
    A = infinite_homography_from_cameras(paper.P_i, paper.P_j)
    start = A + np.outer(e, [1e-4, -2e-4, 0.05])
    noisy = lambda s: s + rng.normal(0, 0.5, s.shape)  # noqa: E731
    vanishing = [
        VanishingConstraint(segments_i=noisy(obs.segments_i[0]), segments_j=noisy(obs.segments_j[0])),
        VanishingConstraint(vp_i=obs.vp_i[1], vp_j=obs.vp_j[1] + [3.0, -2.0, 0.0]),
    ]
    checked = []

    def checking(fun, x0, jac=None, **kw):
        x = x0 * (1 + rng.normal(0, 1e-4, x0.shape)) + rng.normal(0, 1e-6, x0.shape)  # off the start
        assert jac is not None
        analytic = jac(x)
        for c in range(len(x)):  # central differences, steps small for the curvature of the angles
            h = 1e-7 * max(1.0, abs(x[c]))
            step = np.zeros_like(x)
            step[c] = h
            numeric = (fun(x + step) - fun(x - step)) / (2 * h)
            assert np.abs(analytic[:, c] - numeric).max() <= 1e-5 * np.abs(numeric).max() + 1e-9, c
        checked.append(analytic.shape)
        return real_least_squares(fun, x0, jac=jac, **kw)

    monkeypatch.setattr(refine, "least_squares", checking)
    got = refine_infinite_homography(F, e, start, _planes(obs), [(0, 1), (2, 3)], vanishing)
    assert len(checked) == 3 and checked[0][1] == 3 + 2 * (2 + 2) + 2  # v∞, two families, one segment point
    assert np.abs(got.A_inf - A).max() < 0.05 * np.abs(A).max()
