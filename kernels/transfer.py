"""Transfer of N points to virtual views (paper Eq. 29).

``x(t_k) = dehom(A_k x_i + μ b_k)`` with ``[A_k | b_k]`` the top three rows of ``M^{t_k}``.
Float64 arithmetic whatever the storage dtype (:func:`project`). Layouts as in
``structure.py``: columns (one 1-D array per coordinate, any strides) or rows (the flat
``(2N,)`` view of contiguous ``(N, 2)`` points; views ``(K, 2N)``, the flat rows of
``(K, N, 2)``).

* :func:`transfer_points` / :func:`transfer_points_rows` — all K views in one launch: each
  thread reads its point once and writes it K times. The GPU path.
* :func:`transfer_view` / :func:`transfer_view_rows` — one view per launch into plain 1-D
  arrays: the form Warp's CPU backend vectorises (the K-loop kernel runs scalar there: 5×
  slower per view, measured; so does a compile-time loop into a 2-D output);
  :func:`transfer_view_pair` / :func:`transfer_view_pair_rows` — two views per launch, each
  into its own 1-D arrays: the inputs are read once per pair (14 B per view instead of 20 in
  float32; 1.3-1.4× faster per view than single views, measured at N = 4·10⁶).

Bytes per point and launch of all K views: reads x_i and μ (3 scalars), writes K × 2 —
(12 + 8K) B in float32, (24 + 16K) B in float64; the K 3×4 matrices (96 B each) are shared.
"""

from typing import Any

import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time

mat34d = wp.types.matrix(shape=(3, 4), dtype=wp.float64)


@wp.func
def project(m: mat34d, u: wp.float64, v: wp.float64, mu: wp.float64):
    """``dehom(m [u, v, 1, μ])`` of one point, float64 (Eq. 29; ``[x; μ]`` is X^P of Eq. 12)."""
    y = m * wp.vec4d(u, v, wp.float64(1.0), mu)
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
    u = wp.float64(u_i[n])
    v = wp.float64(v_i[n])
    m = wp.float64(mu[n])
    for k in range(mats.shape[0]):
        x = project(mats[k], u, v, m)
        u_t[k, n] = u_t.dtype(x[0])
        v_t[k, n] = v_t.dtype(x[1])


@wp.kernel
def transfer_points_rows(
    x_i: wp.array(dtype=Any),  # (2N,) float32 | float64: (N, 2) points, flat
    mu: wp.array(dtype=Any),  # (N,)
    mats: wp.array(dtype=mat34d),  # (K,) [A_t | b_t]
    x_t: wp.array2d(dtype=Any),  # (K, 2N) out: (K, N, 2) views, flat rows
):
    n = wp.tid()
    u = wp.float64(x_i[2 * n])
    v = wp.float64(x_i[2 * n + 1])
    m = wp.float64(mu[n])
    for k in range(mats.shape[0]):
        x = project(mats[k], u, v, m)
        x_t[k, 2 * n] = x_t.dtype(x[0])
        x_t[k, 2 * n + 1] = x_t.dtype(x[1])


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
    x = project(m, wp.float64(u_i[n]), wp.float64(v_i[n]), wp.float64(mu[n]))
    u_t[n] = u_t.dtype(x[0])
    v_t[n] = v_t.dtype(x[1])


@wp.kernel
def transfer_view_rows(
    x_i: wp.array(dtype=Any),  # (2N,) float32 | float64: (N, 2) points, flat
    mu: wp.array(dtype=Any),  # (N,)
    m: mat34d,  # [A_t | b_t] of one t
    x_t: wp.array(dtype=Any),  # (2N,) out: (N, 2) points, flat
):
    n = wp.tid()
    x = project(m, wp.float64(x_i[2 * n]), wp.float64(x_i[2 * n + 1]), wp.float64(mu[n]))
    x_t[2 * n] = x_t.dtype(x[0])
    x_t[2 * n + 1] = x_t.dtype(x[1])


@wp.kernel
def transfer_view_pair(
    u_i: wp.array(dtype=Any),  # (N,) float32 | float64, pixels in view i
    v_i: wp.array(dtype=Any),
    mu: wp.array(dtype=Any),  # (N,)
    m0: mat34d,  # [A_t | b_t] of the first t
    m1: mat34d,  # and of the second
    u0: wp.array(dtype=Any),  # (N,) out, first view
    v0: wp.array(dtype=Any),
    u1: wp.array(dtype=Any),  # (N,) out, second view
    v1: wp.array(dtype=Any),
):
    n = wp.tid()
    u = wp.float64(u_i[n])
    v = wp.float64(v_i[n])
    m = wp.float64(mu[n])
    x = project(m0, u, v, m)
    u0[n] = u0.dtype(x[0])
    v0[n] = v0.dtype(x[1])
    y = project(m1, u, v, m)
    u1[n] = u1.dtype(y[0])
    v1[n] = v1.dtype(y[1])


@wp.kernel
def transfer_view_pair_rows(
    x_i: wp.array(dtype=Any),  # (2N,) float32 | float64: (N, 2) points, flat
    mu: wp.array(dtype=Any),  # (N,)
    m0: mat34d,  # [A_t | b_t] of the first t
    m1: mat34d,  # and of the second
    x0: wp.array(dtype=Any),  # (2N,) out, first view
    x1: wp.array(dtype=Any),  # (2N,) out, second view
):
    n = wp.tid()
    u = wp.float64(x_i[2 * n])
    v = wp.float64(x_i[2 * n + 1])
    m = wp.float64(mu[n])
    x = project(m0, u, v, m)
    x0[2 * n] = x0.dtype(x[0])
    x0[2 * n + 1] = x0.dtype(x[1])
    y = project(m1, u, v, m)
    x1[2 * n] = x1.dtype(y[0])
    x1[2 * n + 1] = x1.dtype(y[1])
