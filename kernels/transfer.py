"""Transfer of N points to virtual views (paper Eq. 29).

``x(t_k) = dehom(A_k x_i + μ b_k)`` with ``[A_k | b_k]`` the top three rows of ``M^{t_k}``.
Float64 arithmetic whatever the storage dtype; structure of arrays (see ``structure.py``).

* :func:`transfer_points` — all K views in one launch: each thread reads its point once and
  writes it K times. The GPU path.
* :func:`transfer_view` — one view per launch into plain 1-D arrays: the form Warp's CPU
  backend vectorises (the K-loop kernel runs scalar there: 5× slower per view, measured).

Bytes per point and launch of all K views: reads x_i and μ (3 scalars), writes K × 2 —
(12 + 8K) B in float32, (24 + 16K) B in float64; the K 3×4 matrices (96 B each) are shared.
"""

from typing import Any

import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time

mat34d = wp.types.matrix(shape=(3, 4), dtype=wp.float64)


@wp.func
def _project(m: mat34d, X: wp.vec4d):
    """``dehom(m X)`` of one projective point, float64."""
    y = m * X
    w = wp.float64(1.0) / y[2]
    return wp.vec2d(y[0] * w, y[1] * w)


@wp.kernel
def transfer_points(
    u_i: wp.array(dtype=Any),  # (N,) float32 | float64, pixels in view i
    v_i: wp.array(dtype=Any),
    mu: wp.array(dtype=Any),  # (N,)
    mats: wp.array(dtype=mat34d),  # (K,) [A_t | b_t]
    u_t: wp.array2d(dtype=Any),  # (K, N) out
    v_t: wp.array2d(dtype=Any),  # (K, N) out
):
    n = wp.tid()
    X = wp.vec4d(wp.float64(u_i[n]), wp.float64(v_i[n]), wp.float64(1.0), wp.float64(mu[n]))  # X^P, Eq. 12
    for k in range(mats.shape[0]):
        x = _project(mats[k], X)
        u_t[k, n] = u_t.dtype(x[0])
        v_t[k, n] = v_t.dtype(x[1])


@wp.kernel
def transfer_view(
    u_i: wp.array(dtype=Any),  # (N,) float32 | float64, pixels in view i
    v_i: wp.array(dtype=Any),
    mu: wp.array(dtype=Any),  # (N,)
    m: mat34d,  # [A_t | b_t] of one t
    u_t: wp.array(dtype=Any),  # (N,) out
    v_t: wp.array(dtype=Any),  # (N,) out
):
    n = wp.tid()
    x = _project(m, wp.vec4d(wp.float64(u_i[n]), wp.float64(v_i[n]), wp.float64(1.0), wp.float64(mu[n])))
    u_t[n] = u_t.dtype(x[0])
    v_t[n] = v_t.dtype(x[1])
