"""Correspondences moved onto the epipolar geometry: iterated Sampson correction.

For a measured pair ``z = (x_i, x_j)`` and the constraint ``c(z) = x_jᵀ F x_i``, each
iteration linearises c at the current estimate ẑ and moves to the point of that linearised
constraint nearest to the *measurement*: ``ẑ ← z − Jᵀ (c(ẑ) + J (z − ẑ)) / (J Jᵀ)``,
``J = ∂c/∂(u_i, v_i, u_j, v_j)`` at ẑ. One iteration is Sampson's first-order correction;
two or three converge to Hartley-Sturm's optimal triangulation for all but pathological
points. Float64 arithmetic whatever the storage dtype. Layouts as in ``structure.py``:
columns or flat rows of contiguous ``(N, 2)`` points.

The iteration count is compiled in (:func:`sampson_correction_kernels`, one module per
count, unrolled): with a run-time count the loop inside the kernel kept Warp's CPU loop
over the points scalar (2.8 ms at N = 10⁵, 1.5× NumPy float32, measured).

Bytes per point: reads x_i and x_j (4 scalars), writes the two corrected points (4 scalars) —
32 B in float32, 64 B in float64.
"""

import functools
from typing import Any

import warp as wp


@functools.cache
def sampson_correction_kernels(iterations: int) -> tuple[wp.Kernel, wp.Kernel]:
    """The (columns, rows) correction kernels with ``iterations`` unrolled iterations."""

    @wp.func
    def correct(ui: wp.float64, vi: wp.float64, uj: wp.float64, vj: wp.float64, F: wp.mat33d):
        """The corrected ``(u_i, v_i, u_j, v_j)`` of one correspondence, float64."""
        ci = ui
        di = vi
        cj = uj
        dj = vj
        one = wp.float64(1.0)
        for _ in range(wp.static(iterations)):
            Fp = F * wp.vec3d(ci, di, one)  # ∂c/∂x_j = (F p)₁₂
            q = wp.vec3d(cj, dj, one)
            Ftq = wp.transpose(F) * q  # ∂c/∂x_i = (Fᵀ q)₁₂
            lin = wp.dot(q, Fp) + Ftq[0] * (ui - ci) + Ftq[1] * (vi - di) + Fp[0] * (uj - cj) + Fp[1] * (vj - dj)
            k = lin / (Ftq[0] * Ftq[0] + Ftq[1] * Ftq[1] + Fp[0] * Fp[0] + Fp[1] * Fp[1])
            ci = ui - k * Ftq[0]
            di = vi - k * Ftq[1]
            cj = uj - k * Fp[0]
            dj = vj - k * Fp[1]
        return wp.vec4d(ci, di, cj, dj)

    @wp.kernel(enable_backward=False, module="unique")
    def sampson_correction(
        u_i: wp.array(dtype=Any),  # (N,) measured in view i
        v_i: wp.array(dtype=Any),
        u_j: wp.array(dtype=Any),  # (N,) measured in view j
        v_j: wp.array(dtype=Any),
        F: wp.mat33d,  # x_jᵀ F x_i = 0
        cu_i: wp.array(dtype=Any),  # (N,) corrected, out
        cv_i: wp.array(dtype=Any),
        cu_j: wp.array(dtype=Any),
        cv_j: wp.array(dtype=Any),
    ):
        n = wp.tid()
        c = correct(wp.float64(u_i[n]), wp.float64(v_i[n]), wp.float64(u_j[n]), wp.float64(v_j[n]), F)
        cu_i[n] = cu_i.dtype(c[0])
        cv_i[n] = cv_i.dtype(c[1])
        cu_j[n] = cu_j.dtype(c[2])
        cv_j[n] = cv_j.dtype(c[3])

    @wp.kernel(enable_backward=False, module="unique")
    def sampson_correction_rows(
        x_i: wp.array(dtype=Any),  # (2N,) measured in view i: (N, 2) points, flat
        x_j: wp.array(dtype=Any),  # (2N,) measured in view j
        F: wp.mat33d,
        y_i: wp.array(dtype=Any),  # (2N,) corrected, out
        y_j: wp.array(dtype=Any),
    ):
        n = wp.tid()
        c = correct(
            wp.float64(x_i[2 * n]), wp.float64(x_i[2 * n + 1]), wp.float64(x_j[2 * n]), wp.float64(x_j[2 * n + 1]), F
        )
        y_i[2 * n] = y_i.dtype(c[0])
        y_i[2 * n + 1] = y_i.dtype(c[1])
        y_j[2 * n] = y_j.dtype(c[2])
        y_j[2 * n + 1] = y_j.dtype(c[3])

    return sampson_correction, sampson_correction_rows
