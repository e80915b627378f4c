"""Public wrappers of the Warp kernels: NumPy or device arrays in, one layout out.

One layout per function, whatever the array type: points ``(N, 2)`` (Warp arrays may also
be N ``vec2``), μ ``(N,)``, views ``(K, N, 2)`` — in and out. The structure-of-arrays
columns of render loops live in :mod:`vsynth.render`.

**NumPy inputs** are read in place: on the CPU device the kernel reads the caller's
C-contiguous float32 or float64 ``(N, 2)`` buffer itself (other dtypes or strides are
converted once), and writes straight into the NumPy array it returns, of ``dtype``
(float32 by default; the arithmetic is float64 either way). On a CUDA device they are
uploaded once and the result is downloaded once. Validation costs no pass over the inputs:
a NaN or inf in any input makes its outputs non-finite (IEEE propagation through the
kernel's float64 arithmetic), so a check of the outputs — or, for the transfer of
``K >= 3`` views, a bound over the box of the inputs that proves every output finite —
finds it. Only then are the inputs scanned, to raise :class:`~vsynth.errors.InvalidInput`
naming the argument and the first bad index, or
:class:`~vsynth.errors.DegenerateConfiguration` for a point with no finite result. Below
:data:`SMALL_N` points on the CPU the float64 NumPy twins (:mod:`vsynth.twins`) run instead
of a launch, which costs more there (measured crossover in bench/RESULTS.md).

**Device inputs** — Warp arrays, PyTorch tensors, DLPack exporters — are used in place;
results stay on their device (Warp arrays; PyTorch tensors aliasing them for PyTorch
inputs), optionally written into ``out=``; their values are not inspected, so nothing
synchronises the host. NumPy and device arrays cannot be mixed in one call.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from . import twins
from ._checks import check_matrix, check_points, check_times
from ._layout import points, views
from .errors import DegenerateConfiguration, InvalidInput
from .motion import transfer_matrices
from .render import TransferPlan, check_iterations, launch_correction, launch_structure

#: Fewest points for which the CPU device launches a kernel; fewer run the float64 NumPy
#: twins (bench/RESULTS.md: below it the launch's fixed cost exceeds the twin's work).
SMALL_N = 2048

_SCALAR = {np.dtype(np.float32): wp.float32, np.dtype(np.float64): wp.float64}


def _storage(dtype) -> np.dtype:
    try:
        d = np.dtype(dtype)
    except TypeError:
        d = None
    if d not in _SCALAR:
        raise InvalidInput(f"dtype: expected float32 or float64, got {dtype!r}")
    return d


def _device(device, first=None):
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
    return isinstance(value, (np.ndarray, list, tuple)) or np.isscalar(value)


def _same_kind(named: dict) -> bool:
    """True when every array is a host array, False when every one is a device array."""
    kinds = {name: _is_host(value) for name, value in named.items()}
    if len(set(kinds.values())) > 1:
        host = [n for n, k in kinds.items() if k]
        other = [n for n, k in kinds.items() if not k]
        raise InvalidInput(
            f"{', '.join(host)}: NumPy arrays beside device arrays ({', '.join(other)}); pass all as NumPy or all "
            "on one device"
        )
    return next(iter(kinds.values()))


def _host(value, name: str, shape: tuple) -> np.ndarray:
    """``value`` as a C-contiguous float32/float64 NumPy array of ``shape`` (-1: any size),
    without a copy when it already is one. Values are not inspected here."""
    a = np.asarray(value)
    if a.dtype.kind not in "iuf":
        raise InvalidInput(f"{name}: expected real numbers (integer or floating), got dtype {a.dtype}")
    if a.ndim != len(shape) or any(s not in (-1, d) for s, d in zip(shape, a.shape)):
        want = "(" + ", ".join("N" if s == -1 else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise InvalidInput(f"{name}: expected shape {want}, got {a.shape}")
    if a.dtype not in _SCALAR:
        a = a.astype(np.float64)
    return np.ascontiguousarray(a)


def _wrap(a: np.ndarray, device) -> wp.array:
    """A C-contiguous host array as a Warp array on ``device``: aliasing it on the CPU (the
    kernel reads and writes the NumPy buffer itself), else an upload of it."""
    if device.is_cpu:
        return wp.array(ptr=a.ctypes.data, dtype=_SCALAR[a.dtype], shape=a.shape, device=device)
    return wp.array(a, dtype=_SCALAR[a.dtype], device=device)


def _target(shape: tuple, storage: np.dtype, device) -> tuple[np.ndarray, wp.array]:
    """The NumPy result and the Warp array the kernel writes: the same buffer on the CPU."""
    host = np.empty(shape, storage)
    if device.is_cpu:
        return host, _wrap(host, device)
    return host, wp.empty(shape, dtype=_SCALAR[storage], device=device)


def _download(host: np.ndarray, target: wp.array) -> np.ndarray:
    return host if target.device.is_cpu else target.numpy()


def _finite(a: np.ndarray) -> bool:
    """Whether every value is finite, in one vectorised pass: NaN and inf propagate through
    a dot product; an overflowing (finite) dot falls back to the exact test."""
    f = a.reshape(-1)
    return bool(np.isfinite(np.dot(f, f))) or bool(np.isfinite(f).all())


def _first_non_finite(a: np.ndarray) -> tuple:
    return tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])


def _torch_out(template, result):
    """Results for PyTorch inputs as tensors aliasing them (zero-copy)."""
    if type(template).__module__.split(".")[0] == "torch":
        return wp.to_torch(result)
    return result


def relative_affine_structure(A_inf, e_ji, x_i, x_j, device=None, *, dtype=np.float32, out=None, threads=None):
    """Relative affine structure μ of every correspondence (Eq. 11), on a Warp device.

    Parameters
    ----------
    A_inf : (3, 3) infinite homography (or any plane homography), pixels.
    e_ji : (3,) epipole in image j, scaled (μ scales inversely with it).
    x_i, x_j : (N, 2) points, both NumPy or both device arrays (see the module docstring).
    device : Warp device ("cpu", "cuda", "cuda:0"…); default: that of device inputs, else
        Warp's default device.
    dtype : storage precision of the NumPy result, float32 (default) or float64; the kernel
        computes in float64 from the inputs as given either way.
    out : preallocated (N,) array to write into (device inputs only).
    threads : CPU launches: the number of cores to split over (default: all, from
        :data:`vsynth.render.THREADS_MIN_N` points).

    Returns
    -------
    (N,) NumPy array of ``dtype`` for NumPy inputs, else ``out`` (or a new array) on the device.
    """
    A = check_matrix(A_inf, "A_inf", (3, 3))
    e = check_matrix(e_ji, "e_ji", (3,))
    if not _same_kind({"x_i": x_i, "x_j": x_j}):
        p = points(x_i, "x_i", columns=False)
        points(x_j, "x_j", columns=False)
        _device(device, p)
        result = wp.empty(p.n, dtype=p.dtype, device=p.device) if out is None else out
        launch_structure(A, e, x_i, x_j, result, threads=threads)
        return out if out is not None else _torch_out(x_i, result)
    if out is not None:
        raise InvalidInput("out: only for device-array inputs")
    xi, xj = _host(x_i, "x_i", (-1, 2)), _host(x_j, "x_j", (-1, 2))
    if len(xj) != len(xi):
        raise InvalidInput(f"x_j: expected {len(xi)} points to match x_i, got {len(xj)}")
    device, storage = _device(device), _storage(dtype)
    if device.is_cpu and len(xi) < SMALL_N:
        with np.errstate(all="ignore"):  # a non-finite result is reported below
            mu = twins.relative_affine_structure(A, e, xi, xj).astype(storage)
    else:
        mu, target = _target((len(xi),), storage, device)
        launch_structure(A, e, _wrap(xi, device), _wrap(xj, device), target, threads=threads)
        mu = _download(mu, target)
    if not _finite(mu):
        check_points(xi, "x_i"), check_points(xj, "x_j")  # names the first non-finite input
        raise DegenerateConfiguration(
            f"x_j[{_first_non_finite(mu)[0]}]: the point coincides with the epipole, its μ is not defined"
        )
    return mu


def _transfer_finite(mats: np.ndarray, xi: np.ndarray, mu: np.ndarray, x_t: np.ndarray) -> bool:
    """Whether every transferred point is finite, by the cheaper of two sufficient tests.

    Outputs: one pass over the K·N points. Inputs (for K >= 3, where they are fewer bytes):
    min and max over the flat x_i and over μ bound (u, v, μ) to a box; w = c·(u, v, 1, μ) is
    affine, so its extremes over the box lie at its corners; if w keeps one sign there with a
    margin over float64 rounding, and |y|/|w| stays in range, every output is finite. Inputs
    with a NaN or inf give a non-finite bound. Inconclusive bounds fall back to the outputs."""
    k = len(mats)
    if k >= 3:
        with np.errstate(all="ignore"):
            f = xi.reshape(-1)
            lo, hi = np.array([f.min(), mu.min()], np.float64), np.array([f.max(), mu.max()], np.float64)
            if np.isfinite(lo).all() and np.isfinite(hi).all():
                corners = np.array(np.meshgrid([lo[0], hi[0]], [lo[0], hi[0]], [1.0], [lo[1], hi[1]])).reshape(4, -1)
                y = mats @ corners  # (K, 3, 8): affine in X, so extreme at the corners
                w = y[:, 2]
                scale = np.abs(mats[:, 2]) @ np.abs(corners).max(axis=1)  # (K,) rounding scale of w
                one_sign = (np.abs(w).min(axis=1) > 1e-9 * scale) & ((w > 0).all(axis=1) | (w < 0).all(axis=1))
                limit = np.finfo(x_t.dtype).max / 4
                if one_sign.all() and (np.abs(y[:, :2]).max(axis=(1, 2)) < limit * np.abs(w).min(axis=1)).all():
                    return True
    return _finite(x_t)


def transfer_points(M, x_i, mu, t, device=None, *, dtype=np.float32, out=None, threads=None):
    """Transfer N points to K virtual views, ``x(t) ≅ [I|0] M^t [x_i; μ]`` (Eq. 29).

    The K matrices ``[A_t | b_t]`` are computed once on the host and uploaded once.

    Parameters
    ----------
    M : (4, 4) motion matrix ``V·D`` (pixels).
    x_i : (N, 2) points; mu : (N,) their relative affine structure — both NumPy, or both
        device arrays of one precision.
    t : scalar or (K,) values of t.
    device, dtype, threads : as in :func:`relative_affine_structure`.
    out : preallocated (K, N, 2) views (device inputs only).

    Returns
    -------
    (K, N, 2): a NumPy array of ``dtype`` for NumPy inputs, else ``out`` (or a new array) on
    the device.
    """
    check_matrix(M, "M", (4, 4))
    t = check_times(t)
    if not _same_kind({"x_i": x_i, "mu": mu}):
        p = points(x_i, "x_i", columns=False)
        device = _device(device, p)
        plan = TransferPlan(M, t.size, device)
        plan.set_times(t)
        result = wp.empty((t.size, p.n, 2), dtype=p.dtype, device=device) if out is None else out
        views(result, "out", t.size, p.n, columns=False)  # the public layout only
        plan.launch(x_i, mu, result, threads=threads)
        return out if out is not None else _torch_out(x_i, result)
    if out is not None:
        raise InvalidInput("out: only for device-array inputs")
    xi, m = _host(x_i, "x_i", (-1, 2)), _host(mu, "mu", (-1,))
    if len(m) != len(xi):
        raise InvalidInput(f"mu: expected ({len(xi)},) to match x_i, got {m.shape}")
    device, storage = _device(device), _storage(dtype)
    mats = transfer_matrices(M, t)  # (K, 3, 4), raises NoPrincipalLogarithm
    if device.is_cpu and len(xi) < SMALL_N:
        with np.errstate(all="ignore"):  # a non-finite result is reported below
            x_t = twins.transfer_points(mats, xi, m).astype(storage)
    else:
        plan = TransferPlan(M, t.size, device)
        plan.set_times(t)
        x_t, target = _target((t.size, len(xi), 2), storage, device)
        plan.launch(_wrap(xi, device), _wrap(m, device), target, threads=threads)
        x_t = _download(x_t, target)
    if not _transfer_finite(mats, xi, m, x_t):
        check_points(xi, "x_i"), check_matrix(m, "mu", m.shape)  # names the first non-finite input
        k, n, _ = _first_non_finite(x_t)
        raise DegenerateConfiguration(f"x_i[{n}]: the point maps to infinity in the virtual view at t = {t[k]:g}")
    return x_t


def sampson_correction(F, x_i, x_j, iterations: int = 3, device=None, *, dtype=np.float32, out=None, threads=None):
    """Move correspondences onto the epipolar geometry of F (iterated Sampson correction).

    Parameters
    ----------
    F : (3, 3) fundamental matrix, ``x_jᵀ F x_i = 0``.
    x_i, x_j : (N, 2) points, both NumPy or both device arrays.
    iterations : 1 to 10; 1 is Sampson's first-order correction; 2-3 reach the optimal
        (Hartley-Sturm) correction to within rounding for all but pathological points.
    device, dtype, threads : as in :func:`relative_affine_structure`.
    out : a pair of preallocated (N, 2) device arrays (device inputs only).

    Returns
    -------
    (y_i, y_j): two (N, 2) arrays — NumPy of ``dtype`` for NumPy inputs, else on the device.
    """
    F = check_matrix(F, "F", (3, 3))
    iterations = check_iterations(iterations)
    if not _same_kind({"x_i": x_i, "x_j": x_j}):
        p = points(x_i, "x_i", columns=False)
        points(x_j, "x_j", columns=False)
        _device(device, p)
        if out is not None:
            for o, name in zip(out, ("out[0]", "out[1]")):
                points(o, name, columns=False)  # the public layout only
        result = tuple(wp.empty((p.n, 2), dtype=p.dtype, device=p.device) for _ in range(2)) if out is None else out
        launch_correction(F, x_i, x_j, *result, iterations=iterations, threads=threads)
        return tuple(out) if out is not None else tuple(_torch_out(x_i, o) for o in result)
    if out is not None:
        raise InvalidInput("out: only for device-array inputs")
    xi, xj = _host(x_i, "x_i", (-1, 2)), _host(x_j, "x_j", (-1, 2))
    if len(xj) != len(xi):
        raise InvalidInput(f"x_j: expected {len(xi)} points to match x_i, got {len(xj)}")
    device, storage = _device(device), _storage(dtype)
    if device.is_cpu and len(xi) < SMALL_N:
        with np.errstate(all="ignore"):  # a non-finite result is reported below
            y_i, y_j = (y.astype(storage) for y in twins.sampson_correction(F, xi, xj, iterations))
    else:
        (y_i, t_i), (y_j, t_j) = _target(xi.shape, storage, device), _target(xi.shape, storage, device)
        launch_correction(F, _wrap(xi, device), _wrap(xj, device), t_i, t_j, iterations=iterations, threads=threads)
        y_i, y_j = _download(y_i, t_i), _download(y_j, t_j)
    if not (_finite(y_i) and _finite(y_j)):
        check_points(xi, "x_i"), check_points(xj, "x_j")  # names the first non-finite input
        bad = _first_non_finite(y_i if not _finite(y_i) else y_j)
        raise DegenerateConfiguration(
            f"x_i[{bad[0]}]: the correspondence sits at both epipoles, it cannot be corrected"
        )
    return y_i, y_j
