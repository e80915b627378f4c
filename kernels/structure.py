"""Relative affine structure μ of N correspondences (paper Eq. 11).

Eq. 11 on the first two rows of the cross products, ``μ = aᵀb / aᵀa`` with
``a = e₃ x_j − e₁₂`` and ``b = y₁₂ − y₃ x_j``, ``y = A x_i`` (see vsynth.conventions).

Storage is float32 or float64 (the arrays' dtype); the arithmetic is float64 either way, so
a float32 μ is the correctly rounded value of the float32 inputs. That costs nothing on the
CPU backend and little on GPUs with full-rate FP64 (H100/H200): the kernel is bound by
memory traffic. Bytes per point: reads x_i and x_j (4 scalars), writes μ (1 scalar) —
20 B in float32, 40 B in float64.
"""

from typing import Any

import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time


@wp.kernel
def relative_affine_structure(
    x_i: wp.array(dtype=Any),  # (N,) vec2f | vec2d, pixels
    x_j: wp.array(dtype=Any),  # (N,) same dtype
    A: wp.mat33d,  # homography x_j ≅ A x_i (A∞)
    e: wp.vec3d,  # epipole in image j, scaled
    mu: wp.array(dtype=Any),  # (N,) float32 | float64, out
):
    n = wp.tid()
    p = x_i[n]
    q = x_j[n]
    u = wp.float64(q[0])
    v = wp.float64(q[1])
    y = A * wp.vec3d(wp.float64(p[0]), wp.float64(p[1]), wp.float64(1.0))
    ax = e[2] * u - e[0]
    ay = e[2] * v - e[1]
    bx = y[0] - y[2] * u
    by = y[1] - y[2] * v
    mu[n] = mu.dtype((ax * bx + ay * by) / (ax * ax + ay * ay))  # Eq. 11
