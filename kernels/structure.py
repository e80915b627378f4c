"""Relative affine structure μ of N correspondences (paper Eq. 11).

Eq. 11 on the first two rows of the cross products, ``μ = aᵀb / aᵀa`` with
``a = e₃ x_j − e₁₂`` and ``b = y₁₂ − y₃ x_j``, ``y = A x_i`` (see vsynth.conventions).

Structure of arrays: each coordinate is its own 1-D array. Warp's CPU backend vectorises a
kernel only when its arrays are plain 1-D arrays (an interleaved vec2 or a 2-D array made
the same loop scalar and 5× slower, measured), and on a GPU separate columns coalesce as
well as interleaved points. Storage is float32 or float64; the arithmetic is float64 either
way, so a float32 μ is the correctly rounded value of the float32 inputs.

Bytes per point: reads x_i and x_j (4 scalars), writes μ (1 scalar) — 20 B in float32,
40 B in float64.
"""

from typing import Any

import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time


@wp.kernel
def relative_affine_structure(
    u_i: wp.array(dtype=Any),  # (N,) float32 | float64, pixels
    v_i: wp.array(dtype=Any),
    u_j: wp.array(dtype=Any),
    v_j: wp.array(dtype=Any),
    A: wp.mat33d,  # homography x_j ≅ A x_i (A∞)
    e: wp.vec3d,  # epipole in image j, scaled
    mu: wp.array(dtype=Any),  # (N,) out
):
    n = wp.tid()
    u = wp.float64(u_j[n])
    v = wp.float64(v_j[n])
    y = A * wp.vec3d(wp.float64(u_i[n]), wp.float64(v_i[n]), wp.float64(1.0))
    ax = e[2] * u - e[0]
    ay = e[2] * v - e[1]
    bx = y[0] - y[2] * u
    by = y[1] - y[2] * v
    mu[n] = mu.dtype((ax * bx + ay * by) / (ax * ax + ay * ay))  # Eq. 11
