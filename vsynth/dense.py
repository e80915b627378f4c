"""Public wrappers of the Warp kernels: validate, allocate, launch, return.

Both accept NumPy arrays (copied to the device; results copied back and checked for
non-finite values) or Warp arrays (used in place; results returned as Warp arrays on the
same device without a host copy and without inspecting their values, so nothing
synchronises the host).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from vsynth import kernels

from ._checks import check_matrix, check_points, check_times
from .errors import DegenerateConfiguration, InvalidInput
from .motion import transfer_matrices

# Storage precisions: NumPy dtype → (Warp scalar, Warp vec2).
_STORAGE = {
    np.dtype(np.float32): (wp.float32, wp.vec2f),
    np.dtype(np.float64): (wp.float64, wp.vec2d),
}


def _storage(dtype):
    try:
        return _STORAGE[np.dtype(dtype)]
    except (KeyError, TypeError):
        raise InvalidInput(f"dtype: expected float32 or float64, got {dtype!r}") from None


def _storage_of(a: wp.array, name: str):
    for scalar, vec2 in _STORAGE.values():
        if a.dtype in (scalar, vec2):
            return scalar, vec2
    raise InvalidInput(f"{name}: expected a Warp array of vec2f/vec2d or float32/float64, got dtype {a.dtype}")


def _resolve_device(device, *arrays):
    """The device of the Warp inputs (checked against ``device``), else ``device``, else Warp's default."""
    found = []
    for a in arrays:
        if isinstance(a, wp.array) and a.device not in found:
            found.append(a.device)
    if len(found) > 1:
        raise InvalidInput(f"inputs: Warp arrays live on different devices {[str(d) for d in found]}")
    try:
        requested = wp.get_device(device) if device is not None else None
    except Exception as exc:  # Warp raises RuntimeError/ValueError for unknown devices
        raise InvalidInput(f"device: {device!r} is not available ({exc})") from None
    if found:
        (on,) = found
        if requested is not None and requested != on:
            raise InvalidInput(f"device: {requested} requested, but the Warp inputs live on {on}")
        return on
    return requested if requested is not None else wp.get_device()


def _check_warp(a, name: str, dtype, shape: tuple[int, ...]) -> None:
    if not isinstance(a, wp.array):
        raise InvalidInput(f"{name}: expected a Warp array like the other inputs, got {type(a).__name__}")
    if a.dtype != dtype:
        raise InvalidInput(f"{name}: expected dtype {dtype.__name__}, got {getattr(a.dtype, '__name__', a.dtype)}")
    if a.shape != shape:
        raise InvalidInput(f"{name}: expected shape {shape}, got {a.shape}")


def _first_non_finite(a: np.ndarray):
    bad = ~np.isfinite(a)
    return tuple(int(i) for i in np.argwhere(bad)[0]) if bad.any() else None


def relative_affine_structure(A_inf, e_ji, x_i, x_j, device=None, *, dtype=np.float32, out=None):
    """Relative affine structure μ of every correspondence (Eq. 11), on a Warp device.

    Parameters
    ----------
    A_inf : (3, 3) infinite homography (or any plane homography), pixels.
    e_ji : (3,) epipole in image j, scaled (μ scales inversely with it).
    x_i, x_j : (N, 2) NumPy arrays, or Warp arrays of N vec2f / vec2d (pixels).
    device : Warp device ("cpu", "cuda", "cuda:0"…); default: that of Warp inputs, else
        Warp's default device.
    dtype : storage precision for NumPy inputs, float32 (default) or float64; the kernel
        computes in float64 either way.
    out : Warp array of N scalars to write into (Warp inputs only; allocated if None).

    Returns
    -------
    (N,) NumPy array of ``dtype`` for NumPy inputs, else the Warp array ``out``.
    """
    A = wp.mat33d(*check_matrix(A_inf, "A_inf", (3, 3)).ravel())
    e = wp.vec3d(*check_matrix(e_ji, "e_ji", (3,)))
    device = _resolve_device(device, x_i, x_j)
    if isinstance(x_i, wp.array):
        scalar, vec2 = _storage_of(x_i, "x_i")
        n = x_i.shape[0]
        _check_warp(x_i, "x_i", vec2, (n,))
        _check_warp(x_j, "x_j", vec2, (n,))
        if out is None:
            out = wp.empty(n, dtype=scalar, device=device)
        _check_warp(out, "out", scalar, (n,))
        wp.launch(kernels.relative_affine_structure, dim=n, inputs=[x_i, x_j, A, e], outputs=[out], device=device)
        return out
    if out is not None:
        raise InvalidInput("out: only for Warp-array inputs")
    xi = check_points(x_i, "x_i")
    xj = check_points(x_j, "x_j", n=len(xi))
    scalar, vec2 = _storage(dtype)
    wi = wp.array(xi.astype(dtype), dtype=vec2, device=device)
    wj = wp.array(xj.astype(dtype), dtype=vec2, device=device)
    mu = wp.empty(len(xi), dtype=scalar, device=device)
    wp.launch(kernels.relative_affine_structure, dim=len(xi), inputs=[wi, wj, A, e], outputs=[mu], device=device)
    mu = mu.numpy()
    bad = _first_non_finite(mu)
    if bad is not None:
        raise DegenerateConfiguration(f"x_j[{bad[0]}]: the point coincides with the epipole, its μ is not defined")
    return mu


def transfer_points(M, x_i, mu, t, device=None, *, dtype=np.float32, out=None):
    """Transfer N points to K virtual views, ``x(t) ≅ [I|0] M^t [x_i; μ]`` (Eq. 29).

    The K matrices ``[A_t | b_t]`` are computed once on the host and uploaded once; one
    launch writes all K views.

    Parameters
    ----------
    M : (4, 4) motion matrix ``V·D`` (pixels).
    x_i : (N, 2) NumPy array, or Warp array of N vec2f / vec2d (pixels in view i).
    mu : (N,) relative affine structure: NumPy, or a Warp array of the matching scalar.
    t : scalar or (K,) values of t.
    device, dtype : as in :func:`relative_affine_structure`.
    out : Warp array of shape (K, N), vec2, to write into (Warp inputs only).

    Returns
    -------
    (K, N, 2) NumPy array of ``dtype`` for NumPy inputs, else the Warp array ``out``.
    """
    M = check_matrix(M, "M", (4, 4))
    t = check_times(t)
    device = _resolve_device(device, x_i, mu)
    mats = wp.array(transfer_matrices(M, t), dtype=kernels.transfer.mat34d, device=device)  # (K,) uploaded once
    if isinstance(x_i, wp.array):
        scalar, vec2 = _storage_of(x_i, "x_i")
        n = x_i.shape[0]
        _check_warp(x_i, "x_i", vec2, (n,))
        _check_warp(mu, "mu", scalar, (n,))
        if out is None:
            out = wp.empty((t.size, n), dtype=vec2, device=device)
        _check_warp(out, "out", vec2, (t.size, n))
        wp.launch(kernels.transfer_points, dim=n, inputs=[x_i, mu, mats], outputs=[out], device=device)
        return out
    if out is not None:
        raise InvalidInput("out: only for Warp-array inputs")
    xi = check_points(x_i, "x_i")
    m = check_matrix(mu, "mu", (len(xi),))
    scalar, vec2 = _storage(dtype)
    wi = wp.array(xi.astype(dtype), dtype=vec2, device=device)
    wmu = wp.array(m.astype(dtype), dtype=scalar, device=device)
    x_t = wp.empty((t.size, len(xi)), dtype=vec2, device=device)
    wp.launch(kernels.transfer_points, dim=len(xi), inputs=[wi, wmu, mats], outputs=[x_t], device=device)
    x_t = x_t.numpy()
    bad = _first_non_finite(x_t)
    if bad is not None:
        raise DegenerateConfiguration(
            f"x_i[{bad[1]}]: the point maps to infinity in the virtual view at t = {t[bad[0]]:g}"
        )
    return x_t


def sampson_correction(F, x_i, x_j, iterations: int = 3, device=None, *, dtype=np.float32, out=None):
    """Move correspondences onto the epipolar geometry of F (iterated Sampson correction).

    Parameters
    ----------
    F : (3, 3) fundamental matrix, ``x_jᵀ F x_i = 0``.
    x_i, x_j : (N, 2) NumPy arrays, or Warp arrays of N vec2f / vec2d (pixels).
    iterations : 1 is Sampson's first-order correction; 2-3 reach the optimal
        (Hartley-Sturm) correction to within rounding for all but pathological points.
    device, dtype : as in :func:`relative_affine_structure`.
    out : a pair of Warp arrays of N vec2 to write into (Warp inputs only).

    Returns
    -------
    (y_i, y_j): two (N, 2) NumPy arrays of ``dtype``, or two Warp arrays for Warp inputs.
    """
    F64 = wp.mat33d(*check_matrix(F, "F", (3, 3)).ravel())
    if not isinstance(iterations, (int, np.integer)) or iterations < 1:
        raise InvalidInput(f"iterations: expected a positive integer, got {iterations!r}")
    device = _resolve_device(device, x_i, x_j)
    if isinstance(x_i, wp.array):
        _, vec2 = _storage_of(x_i, "x_i")
        n = x_i.shape[0]
        _check_warp(x_i, "x_i", vec2, (n,))
        _check_warp(x_j, "x_j", vec2, (n,))
        if out is None:
            out = (wp.empty(n, dtype=vec2, device=device), wp.empty(n, dtype=vec2, device=device))
        for k, o in enumerate(out):
            _check_warp(o, f"out[{k}]", vec2, (n,))
        inputs = [x_i, x_j, F64, int(iterations)]
        wp.launch(kernels.sampson_correction, dim=n, inputs=inputs, outputs=list(out), device=device)
        return out
    if out is not None:
        raise InvalidInput("out: only for Warp-array inputs")
    xi = check_points(x_i, "x_i")
    xj = check_points(x_j, "x_j", n=len(xi))
    _, vec2 = _storage(dtype)
    wi = wp.array(xi.astype(dtype), dtype=vec2, device=device)
    wj = wp.array(xj.astype(dtype), dtype=vec2, device=device)
    y_i, y_j = wp.empty_like(wi), wp.empty_like(wj)
    wp.launch(
        kernels.sampson_correction,
        dim=len(xi),
        inputs=[wi, wj, F64, int(iterations)],
        outputs=[y_i, y_j],
        device=device,
    )
    y_i, y_j = y_i.numpy(), y_j.numpy()
    bad = _first_non_finite(y_i) or _first_non_finite(y_j)
    if bad is not None:
        raise DegenerateConfiguration(
            f"x_i[{bad[0]}]: the correspondence sits at both epipoles, it cannot be corrected"
        )
    return y_i, y_j
