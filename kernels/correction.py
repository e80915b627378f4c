"""Correspondences moved onto the epipolar geometry: iterated Sampson correction.

For a measured pair ``z = (x_i, x_j)`` and the constraint ``c(z) = x_jᵀ F x_i``, each
iteration linearises c at the current estimate ẑ and moves to the point of that linearised
constraint nearest to the *measurement*: ``ẑ ← z − Jᵀ (c(ẑ) + J (z − ẑ)) / (J Jᵀ)``,
``J = ∂c/∂(u_i, v_i, u_j, v_j)`` at ẑ. One iteration is Sampson's first-order correction;
two or three converge to Hartley-Sturm's optimal triangulation for all but pathological
points. Float64 arithmetic whatever the storage dtype; structure of arrays.

Bytes per point: reads x_i and x_j (4 scalars), writes the two corrected points (4 scalars) —
32 B in float32, 64 B in float64.
"""

from typing import Any

import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time


@wp.kernel
def sampson_correction(
    u_i: wp.array(dtype=Any),  # (N,) measured in view i
    v_i: wp.array(dtype=Any),
    u_j: wp.array(dtype=Any),  # (N,) measured in view j
    v_j: wp.array(dtype=Any),
    F: wp.mat33d,  # x_jᵀ F x_i = 0
    iterations: int,
    cu_i: wp.array(dtype=Any),  # (N,) corrected, out
    cv_i: wp.array(dtype=Any),
    cu_j: wp.array(dtype=Any),
    cv_j: wp.array(dtype=Any),
):
    n = wp.tid()
    ui = wp.float64(u_i[n])
    vi = wp.float64(v_i[n])
    uj = wp.float64(u_j[n])
    vj = wp.float64(v_j[n])
    ci = ui
    di = vi
    cj = uj
    dj = vj
    one = wp.float64(1.0)
    for _ in range(iterations):
        Fp = F * wp.vec3d(ci, di, one)  # ∂c/∂x_j = (F p)₁₂
        q = wp.vec3d(cj, dj, one)
        Ftq = wp.transpose(F) * q  # ∂c/∂x_i = (Fᵀ q)₁₂
        lin = wp.dot(q, Fp) + Ftq[0] * (ui - ci) + Ftq[1] * (vi - di) + Fp[0] * (uj - cj) + Fp[1] * (vj - dj)
        k = lin / (Ftq[0] * Ftq[0] + Ftq[1] * Ftq[1] + Fp[0] * Fp[0] + Fp[1] * Fp[1])
        ci = ui - k * Ftq[0]
        di = vi - k * Ftq[1]
        cj = uj - k * Fp[0]
        dj = vj - k * Fp[1]
    cu_i[n] = cu_i.dtype(ci)
    cv_i[n] = cv_i.dtype(di)
    cu_j[n] = cu_j.dtype(cj)
    cv_j[n] = cv_j.dtype(dj)
