"""Correspondences moved onto the epipolar geometry: iterated Sampson correction.

For a measured pair ``z = (x_i, x_j)`` and the constraint ``c(z) = x_jᵀ F x_i``, each
iteration linearises c at the current estimate ẑ and moves to the point of that linearised
constraint nearest to the *measurement*: ``ẑ ← z − Jᵀ (c(ẑ) + J (z − ẑ)) / (J Jᵀ)``,
``J = ∂c/∂(u_i, v_i, u_j, v_j)`` at ẑ. One iteration is Sampson's first-order correction;
two or three converge to Hartley-Sturm's optimal triangulation for all but pathological
points. Float64 arithmetic whatever the storage dtype.

Bytes per point: reads x_i and x_j (4 scalars), writes the two corrected points (4 scalars) —
32 B in float32, 64 B in float64.
"""

from typing import Any

import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time


@wp.kernel
def sampson_correction(
    x_i: wp.array(dtype=Any),  # (N,) vec2f | vec2d, measured in view i
    x_j: wp.array(dtype=Any),  # (N,) same dtype, measured in view j
    F: wp.mat33d,  # x_jᵀ F x_i = 0
    iterations: int,
    y_i: wp.array(dtype=Any),  # (N,) corrected, out
    y_j: wp.array(dtype=Any),  # (N,) corrected, out
):
    n = wp.tid()
    a = x_i[n]
    b = x_j[n]
    ui = wp.float64(a[0])
    vi = wp.float64(a[1])
    uj = wp.float64(b[0])
    vj = wp.float64(b[1])
    ci = ui
    di = vi
    cj = uj
    dj = vj
    one = wp.float64(1.0)
    for _ in range(iterations):
        p = wp.vec3d(ci, di, one)
        q = wp.vec3d(cj, dj, one)
        Fp = F * p  # ∂c/∂x_j = (Fp)₁₂
        Ftq = wp.transpose(F) * q  # ∂c/∂x_i = (Fᵀq)₁₂
        c = wp.dot(q, Fp)
        lin = c + Ftq[0] * (ui - ci) + Ftq[1] * (vi - di) + Fp[0] * (uj - cj) + Fp[1] * (vj - dj)
        k = lin / (Ftq[0] * Ftq[0] + Ftq[1] * Ftq[1] + Fp[0] * Fp[0] + Fp[1] * Fp[1])
        ci = ui - k * Ftq[0]
        di = vi - k * Ftq[1]
        cj = uj - k * Fp[0]
        dj = vj - k * Fp[1]
    y_i[n] = y_i.dtype(a.dtype(ci), a.dtype(di))
    y_j[n] = y_j.dtype(a.dtype(cj), a.dtype(dj))
