"""Relative affine structure μ of N correspondences (paper Eq. 11).

Eq. 11 on the first two rows of the cross products, ``μ = aᵀb / aᵀa`` with
``a = e₃ x_j − e₁₂`` and ``b = y₁₂ − y₃ x_j``, ``y = A x_i`` (see vsynth.conventions).
Storage is float32 or float64; the arithmetic is float64 either way, so a float32 μ is the
correctly rounded value of its inputs.

Two layouts of the same arithmetic (:func:`structure`), each a plain loop over 1-D arrays,
the only form Warp's CPU backend vectorises (an interleaved vec2, a 2-D array or a strided
view made the same loop scalar and 3-5× slower, measured):

* :func:`relative_affine_structure` — columns: one 1-D array per coordinate (any strides;
  unit strides vectorise on the CPU);
* :func:`relative_affine_structure_rows` — rows: the flat ``(2N,)`` view of contiguous
  ``(N, 2)`` points (u at 2n, v at 2n+1), the layout users hold, read in place.

Bytes per point: reads x_i and x_j (4 scalars), writes μ (1 scalar) — 20 B in float32,
40 B in float64.
"""

from typing import Any

import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time


@wp.func
def structure(ui: wp.float64, vi: wp.float64, uj: wp.float64, vj: wp.float64, A: wp.mat33d, e: wp.vec3d):
    """μ of one correspondence, float64 (Eq. 11)."""
    y = A * wp.vec3d(ui, vi, wp.float64(1.0))
    ax = e[2] * uj - e[0]
    ay = e[2] * vj - e[1]
    bx = y[0] - y[2] * uj
    by = y[1] - y[2] * vj
    return (ax * bx + ay * by) / (ax * ax + ay * ay)  # Eq. 11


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
    m = structure(wp.float64(u_i[n]), wp.float64(v_i[n]), wp.float64(u_j[n]), wp.float64(v_j[n]), A, e)
    mu[n] = mu.dtype(m)


@wp.kernel
def relative_affine_structure_rows(
    x_i: wp.array(dtype=Any),  # (2N,) float32 | float64: (N, 2) points, flat
    x_j: wp.array(dtype=Any),  # (2N,)
    A: wp.mat33d,
    e: wp.vec3d,
    mu: wp.array(dtype=Any),  # (N,) out
):
    n = wp.tid()
    m = structure(
        wp.float64(x_i[2 * n]), wp.float64(x_i[2 * n + 1]), wp.float64(x_j[2 * n]), wp.float64(x_j[2 * n + 1]), A, e
    )
    mu[n] = mu.dtype(m)
