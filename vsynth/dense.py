"""Public wrappers of the Warp kernels: validate, allocate, launch, return.

NumPy inputs (N, 2) are copied to the device as structures of arrays; results come back as
NumPy ((N,) μ, (K, N, 2) views, (N, 2) corrected points) and are checked for non-finite
values. Other inputs — Warp arrays, PyTorch tensors, DLPack exporters, in any layout
:mod:`vsynth._layout` reads — are used in place; results stay on their device, returned as
Warp arrays (μ (N,), views (K, 2, N), points (2, N)) or, for PyTorch inputs, as tensors
aliasing them; their values are not inspected, so nothing synchronises the host.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ._checks import check_matrix, check_points, check_times
from ._layout import point_columns
from .errors import DegenerateConfiguration, InvalidInput
from .render import TransferPlan, launch_correction, launch_structure

_SCALAR = {np.dtype(np.float32): wp.float32, np.dtype(np.float64): wp.float64}


def _scalar(dtype):
    try:
        return _SCALAR[np.dtype(dtype)]
    except (KeyError, TypeError):
        raise InvalidInput(f"dtype: expected float32 or float64, got {dtype!r}") from None


def _device(device, first):
    """The device of array inputs (checked against ``device``), else ``device``, else Warp's default."""
    try:
        requested = wp.get_device(device) if device is not None else None
    except Exception as exc:  # Warp raises RuntimeError/ValueError for unknown devices
        raise InvalidInput(f"device: {device!r} is not available ({exc})") from None
    if first is not None:
        if requested is not None and requested != first.device:
            raise InvalidInput(f"device: {requested} requested, but the inputs live on {first.device}")
        return first.device
    return requested if requested is not None else wp.get_device()


def _is_host(value) -> bool:
    return isinstance(value, (np.ndarray, list, tuple))


def _upload(x: np.ndarray, dtype, device) -> wp.array:
    """(N, 2) host points → (2, N) device columns."""
    return wp.array(np.ascontiguousarray(x.T, dtype=dtype), device=device)


def _torch_out(template, result):
    """Results for PyTorch inputs as tensors aliasing them (zero-copy)."""
    if type(template).__module__.split(".")[0] == "torch":
        return wp.to_torch(result)
    return result


def _first_non_finite(a: np.ndarray):
    bad = ~np.isfinite(a)
    return tuple(int(i) for i in np.argwhere(bad)[0]) if bad.any() else None


def relative_affine_structure(A_inf, e_ji, x_i, x_j, device=None, *, dtype=np.float32, out=None):
    """Relative affine structure μ of every correspondence (Eq. 11), on a Warp device.

    Parameters
    ----------
    A_inf : (3, 3) infinite homography (or any plane homography), pixels.
    e_ji : (3,) epipole in image j, scaled (μ scales inversely with it).
    x_i, x_j : (N, 2) NumPy arrays, or device arrays of N points (see the module docstring).
    device : Warp device ("cpu", "cuda", "cuda:0"…); default: that of array inputs, else
        Warp's default device.
    dtype : storage precision for NumPy inputs, float32 (default) or float64; the kernel
        computes in float64 either way.
    out : preallocated (N,) array to write into (array inputs only).

    Returns
    -------
    (N,) NumPy array of ``dtype`` for NumPy inputs, else ``out`` (or a new array) on the device.
    """
    check_matrix(A_inf, "A_inf", (3, 3))
    check_matrix(e_ji, "e_ji", (3,))
    if not _is_host(x_i):
        u, _ = point_columns(x_i, "x_i")
        _device(device, u)
        if out is None:
            out = wp.empty(u.shape[0], dtype=u.dtype, device=u.device)
        launch_structure(A_inf, e_ji, x_i, x_j, out)
        return _torch_out(x_i, out)
    if out is not None:
        raise InvalidInput("out: only for device-array inputs")
    xi = check_points(x_i, "x_i")
    xj = check_points(x_j, "x_j", n=len(xi))
    device = _device(device, None)
    scalar = _scalar(dtype)
    mu = wp.empty(len(xi), dtype=scalar, device=device)
    launch_structure(A_inf, e_ji, _upload(xi, dtype, device), _upload(xj, dtype, device), mu)
    mu = mu.numpy()
    bad = _first_non_finite(mu)
    if bad is not None:
        raise DegenerateConfiguration(f"x_j[{bad[0]}]: the point coincides with the epipole, its μ is not defined")
    return mu


def transfer_points(M, x_i, mu, t, device=None, *, dtype=np.float32, out=None):
    """Transfer N points to K virtual views, ``x(t) ≅ [I|0] M^t [x_i; μ]`` (Eq. 29).

    The K matrices ``[A_t | b_t]`` are computed once on the host and uploaded once.

    Parameters
    ----------
    M : (4, 4) motion matrix ``V·D`` (pixels).
    x_i : (N, 2) NumPy array, or device points.
    mu : (N,) relative affine structure (NumPy, or a device array of the points' precision).
    t : scalar or (K,) values of t.
    device, dtype : as in :func:`relative_affine_structure`.
    out : preallocated views, (K, 2, N) or (K, N, 2) (array inputs only).

    Returns
    -------
    (K, N, 2) NumPy array of ``dtype`` for NumPy inputs, else ``out`` (or a new (K, 2, N)
    array) on the device.
    """
    check_matrix(M, "M", (4, 4))
    t = check_times(t)
    if not _is_host(x_i):
        u, _ = point_columns(x_i, "x_i")
        device = _device(device, u)
        plan = TransferPlan(M, t.size, device)
        plan.set_times(t)
        if out is None:
            out = wp.empty((t.size, 2, u.shape[0]), dtype=u.dtype, device=device)
        plan.launch(x_i, mu, out)  # the plan reads mu in any layout it reads points in
        return _torch_out(x_i, out)
    if out is not None:
        raise InvalidInput("out: only for device-array inputs")
    xi = check_points(x_i, "x_i")
    m = check_matrix(mu, "mu", (len(xi),))
    device = _device(device, None)
    plan = TransferPlan(M, t.size, device)
    plan.set_times(t)
    views = wp.empty((t.size, 2, len(xi)), dtype=_scalar(dtype), device=device)
    plan.launch(_upload(xi, dtype, device), wp.array(m.astype(dtype), device=device), views)
    x_t = np.ascontiguousarray(views.numpy().transpose(0, 2, 1))  # (K, N, 2)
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
    x_i, x_j : (N, 2) NumPy arrays, or device points.
    iterations : 1 is Sampson's first-order correction; 2-3 reach the optimal
        (Hartley-Sturm) correction to within rounding for all but pathological points.
    device, dtype : as in :func:`relative_affine_structure`.
    out : a pair of preallocated device point arrays (array inputs only).

    Returns
    -------
    (y_i, y_j): two (N, 2) NumPy arrays of ``dtype``, or two (2, N) device arrays.
    """
    check_matrix(F, "F", (3, 3))
    if not _is_host(x_i):
        u, _ = point_columns(x_i, "x_i")
        _device(device, u)
        if out is None:
            out = tuple(wp.empty((2, u.shape[0]), dtype=u.dtype, device=u.device) for _ in range(2))
        launch_correction(F, x_i, x_j, *out, iterations=iterations)
        return tuple(_torch_out(x_i, o) for o in out)
    if out is not None:
        raise InvalidInput("out: only for device-array inputs")
    xi = check_points(x_i, "x_i")
    xj = check_points(x_j, "x_j", n=len(xi))
    device = _device(device, None)
    y_i, y_j = (wp.empty((2, len(xi)), dtype=_scalar(dtype), device=device) for _ in range(2))
    launch_correction(F, _upload(xi, dtype, device), _upload(xj, dtype, device), y_i, y_j, iterations=iterations)
    y_i, y_j = y_i.numpy().T.copy(), y_j.numpy().T.copy()
    bad = _first_non_finite(y_i) or _first_non_finite(y_j)
    if bad is not None:
        raise DegenerateConfiguration(
            f"x_i[{bad[0]}]: the correspondence sits at both epipoles, it cannot be corrected"
        )
    return y_i, y_j
