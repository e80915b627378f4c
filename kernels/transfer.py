"""Transfer of N points to K virtual views in one launch (paper Eq. 29).

``x(t_k) = dehom(A_k x_i + μ b_k)`` with ``[A_k | b_k]`` the top three rows of ``M^{t_k}``.
Each thread reads its point once and writes it K times. Float64 arithmetic whatever the
storage dtype (see ``structure.py``).

Bytes per point: reads x_i and μ (3 scalars), writes K × 2 scalars — (12 + 8K) B in float32,
(24 + 16K) B in float64; the K 3×4 matrices (96 B each) are shared by all threads.
"""

from typing import Any

import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time

mat34d = wp.types.matrix(shape=(3, 4), dtype=wp.float64)


@wp.kernel
def transfer_points(
    x_i: wp.array(dtype=Any),  # (N,) vec2f | vec2d, pixels
    mu: wp.array(dtype=Any),  # (N,) float32 | float64
    mats: wp.array(dtype=mat34d),  # (K,) [A_t | b_t]
    x_t: wp.array2d(dtype=Any),  # (K, N) vec2, pixels, out
):
    n = wp.tid()
    a = x_i[n]
    X = wp.vec4d(wp.float64(a[0]), wp.float64(a[1]), wp.float64(1.0), wp.float64(mu[n]))  # X^P, Eq. 12
    for k in range(mats.shape[0]):
        y = mats[k] * X
        w = wp.float64(1.0) / y[2]
        x_t[k, n] = x_t.dtype(mu.dtype(y[0] * w), mu.dtype(y[1] * w))
