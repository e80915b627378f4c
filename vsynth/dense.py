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
kernel's float64 arithmetic), so a check of the outputs — each CPU chunk's part on its own
thread right after its launch, while it is in cache — or, for the transfer of ``K >= 2``
views, a bound over the box of the inputs that proves every output finite — finds it. Only then are the inputs scanned, to raise :class:`~vsynth.errors.InvalidInput`
naming the argument and the first bad index, or
:class:`~vsynth.errors.DegenerateConfiguration` for a point with no finite result. Below
:data:`SMALL_N` (per function) on the CPU the float64 NumPy twins (:mod:`vsynth.twins`) run
instead of a launch, which costs more there (measured crossovers in bench/RESULTS.md).

**Device inputs** — Warp arrays, PyTorch tensors, DLPack exporters — are used in place;
results stay on their device (Warp arrays; PyTorch tensors aliasing them for PyTorch
inputs), optionally written into ``out=``; their values are not inspected, so nothing
synchronises the host. NumPy and device arrays cannot be mixed in one call.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from . import kernels, staging, twins
from ._checks import as_array, check_matrix, check_times, require_finite
from ._layout import host_alias, points, same_device, scalar_column, views
from .errors import DegenerateConfiguration, InvalidInput
from .motion import transfer_matrices
from .render import (
    check_iterations,
    check_threads,
    enqueue_correction,
    enqueue_structure,
    enqueue_transfer,
    launch_correction,
    launch_structure,
)

#: Per function, the size from which the CPU device launches a kernel — points for μ and the
#: correction, points × views for the transfer; below it the float64 NumPy twins run, the
#: launches' fixed cost (~60 µs each) exceeding their work (crossovers in bench/RESULTS.md).
#: The transfer of several views keeps the twins up to ``transfer_views`` points × views
#: while the points are at most ``transfer_points`` (a launch per two views costs more; past
#: ~8·10³ points the twins' float64 temporaries stop fitting and they fall off a cliff).
SMALL_N = {"structure": 8192, "transfer": 16384, "transfer_views": 40960, "transfer_points": 4096, "correction": 512}


def _small_transfer(n: int, k: int) -> bool:
    """Whether the transfer of n points to k views takes the twins' host path on the CPU."""
    return n * k < SMALL_N["transfer"] or (n <= SMALL_N["transfer_points"] and n * k < SMALL_N["transfer_views"])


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
    a = as_array(value, name)  # real numbers only; ragged or odd sequences refused by name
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
        return host_alias(a, _SCALAR[a.dtype])
    return staging.to_device(a, _SCALAR[a.dtype], device)


def _result(shape: tuple, storage: np.dtype, out, name: str = "out", inputs: dict | None = None) -> np.ndarray:
    """The NumPy result: ``out`` if given (then its dtype is the storage; it may not share
    memory with any of ``inputs``, name → array), else a new array."""
    if out is None:
        return np.empty(shape, storage)
    if not isinstance(out, np.ndarray) or out.shape != shape or out.dtype not in _SCALAR:
        got = f"{out.shape} {out.dtype}" if isinstance(out, np.ndarray) else type(out).__name__
        raise InvalidInput(f"{name}: expected a NumPy float32/float64 array of shape {shape}, got {got}")
    if not (out.flags.c_contiguous and out.flags.writeable):
        raise InvalidInput(f"{name}: expected a writeable C-contiguous array")
    for other, a in (inputs or {}).items():
        if np.may_share_memory(out, a):
            raise InvalidInput(f"{name}: shares memory with {other}; the result may not overwrite an input")
    return out


def _out_pair(out) -> tuple:
    """``out`` of :func:`sampson_correction`: None, or a pair of arrays (y_i, y_j)."""
    if out is None:
        return None, None
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise InvalidInput(f"out: expected a pair (y_i, y_j) of arrays, got {type(out).__name__}"
                           + (f" of length {len(out)}" if isinstance(out, (tuple, list)) else ""))  # fmt: skip
    return tuple(out)


def _target(host: np.ndarray, device) -> wp.array:
    """The Warp array the kernel writes the result ``host`` into: the same buffer on the CPU."""
    if device.is_cpu:
        return _wrap(host, device)
    return wp.empty(host.shape, dtype=_SCALAR[host.dtype], device=device)


def _download(host: np.ndarray, target: wp.array) -> np.ndarray:
    """The result in ``host``: already there on the CPU, else copied from the device."""
    if not target.device.is_cpu:
        staging.download(host, target)  # through pinned memory; done when it returns
    return host


def _all_finite(*arrays: np.ndarray) -> bool:
    """Whether every value is finite: a NaN or ±inf makes the sum non-finite (one vectorised
    read-only pass, 1.5 ms for 8·10⁶ float32 against 2.2 ms for min and max; no BLAS: its
    spinning threads halved the kernels' own threads on a 2-core machine, measured); a sum
    that overflows from finite values is settled by min and max, which are exact."""
    return all(f.size == 0 or bool(np.isfinite(f.sum()) or (np.isfinite(f.min()) and np.isfinite(f.max())))
               for f in arrays)  # fmt: skip


def _checker(device, *results: np.ndarray, axis: int = 0):
    """``after(start, stop)`` for the CPU launches: each chunk's part of the host results
    checked on the chunk's own thread, right after its launch, while it is in cache (NumPy
    releases the GIL in min/max); None on a GPU, whose result is checked once downloaded."""
    if not device.is_cpu:
        return None
    cut = (lambda r, a, b: r[a:b]) if axis == 0 else (lambda r, a, b: r[:, a:b])
    return lambda a, b: _all_finite(*(cut(r, a, b) for r in results))


def _finite_result(parts: list, *results: np.ndarray) -> bool:
    """The chunks' verdicts, or (none given: a GPU launch) a check of the downloaded results."""
    return all(parts) if parts and parts[0] is not None else _all_finite(*results)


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
    out : preallocated (N,) array to write into: NumPy (of float32 or float64; it sets the
        storage precision) for NumPy inputs, a device array for device inputs; it may not
        share memory with an input.
    threads : CPU launches: the number of cores to split over (default: all, from
        :data:`vsynth.render.THREADS_MIN_N` points).

    Returns
    -------
    (N,): ``out``, or a new NumPy array of ``dtype`` for NumPy inputs, a new array on the
    inputs' device otherwise.
    """
    A = check_matrix(A_inf, "A_inf", (3, 3))
    sv = np.linalg.svd(A, compute_uv=False)
    if not sv[2] > 1e-14 * sv[0]:  # a homography is invertible (its smallest singular value, relative)
        raise InvalidInput(f"A_inf: expected an invertible homography, got singular values {sv[0]:.3g} … {sv[2]:.3g}")
    e = check_matrix(e_ji, "e_ji", (3,))
    check_threads(threads)
    if not _same_kind({"x_i": x_i, "x_j": x_j, **({} if out is None else {"out": out})}):
        p = points(x_i, "x_i", columns=False)
        points(x_j, "x_j", columns=False)
        _device(device, p)
        result = wp.empty(p.n, dtype=p.dtype, device=p.device) if out is None else out
        launch_structure(A, e, x_i, x_j, result, threads=threads)
        return out if out is not None else _torch_out(x_i, result)
    xi, xj = _host(x_i, "x_i", (-1, 2)), _host(x_j, "x_j", (-1, 2))
    if len(xj) != len(xi):
        raise InvalidInput(f"x_j: expected {len(xi)} points to match x_i, got {len(xj)}")
    device, storage = _device(device), _storage(dtype)
    mu = _result((len(xi),), storage, out, inputs={"x_i": xi, "x_j": xj})
    if device.is_cpu and len(xi) < SMALL_N["structure"]:
        with np.errstate(all="ignore"):  # a non-finite result is reported below
            mu[:] = twins.relative_affine_structure(A, e, xi, xj)
        finite = _all_finite(mu)
    else:
        target = _target(mu, device)
        parts = enqueue_structure(A, e, points(_wrap(xi, device), "x_i"), points(_wrap(xj, device), "x_j"), target,
                                  threads=threads, after=_checker(device, mu))  # fmt: skip
        finite = _finite_result(parts, _download(mu, target))
    if not finite:
        require_finite(xi, "x_i"), require_finite(xj, "x_j")  # names the first non-finite input
        raise DegenerateConfiguration(
            f"x_j[{_first_non_finite(mu)[0]}]: the point coincides with the epipole, its μ is not defined"
        )
    return mu


def _bounded(mats: np.ndarray, xi: np.ndarray, mu: np.ndarray, x_t: np.ndarray) -> bool:
    """Whether every transferred point is provably finite from a bound over the inputs — the
    cheaper test where the outputs are many (K >= 2 views, 2¹⁶ outputs or more); else False
    (the outputs are then checked themselves, which is exact).

    min and max over the flat x_i and over μ bound (u, v, μ) to a box; w = c·(u, v, 1, μ) is
    affine, so its extremes over the box lie at its corners; if w keeps one sign there with a
    margin over float64 rounding, and |y|/|w| stays in range, every output is finite. Inputs
    with a NaN or inf give a non-finite bound, so False."""
    if len(mats) < 2 or x_t.size < 1 << 16:
        return False
    with np.errstate(all="ignore"):
        f = xi.reshape(-1)
        lo, hi = np.array([f.min(), mu.min()], np.float64), np.array([f.max(), mu.max()], np.float64)
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
            return False
        corners = np.array(np.meshgrid([lo[0], hi[0]], [lo[0], hi[0]], [1.0], [lo[1], hi[1]])).reshape(4, -1)
        y = mats @ corners  # (K, 3, 8): affine in X, so extreme at the corners
        w = y[:, 2]
        scale = np.abs(mats[:, 2]) @ np.abs(corners).max(axis=1)  # (K,) rounding scale of w
        one_sign = (np.abs(w).min(axis=1) > 1e-9 * scale) & ((w > 0).all(axis=1) | (w < 0).all(axis=1))
        limit = np.finfo(x_t.dtype).max / 4
        return bool(one_sign.all() and (np.abs(y[:, :2]).max(axis=(1, 2)) < limit * np.abs(w).min(axis=1)).all())


def transfer_points(M, x_i, mu, t, device=None, *, dtype=np.float32, out=None, threads=None):
    """Transfer N points to K virtual views, ``x(t) ≅ [I|0] M^t [x_i; μ]`` (Eq. 29).

    The K matrices ``[A_t | b_t]`` are computed once on the host and uploaded once.

    Parameters
    ----------
    M : (4, 4) motion matrix ``V·D`` (pixels).
    x_i : (N, 2) points; mu : (N,) their relative affine structure — both NumPy, or both
        device arrays (float32 or float64, each its own).
    t : scalar or (K,) values of t.
    device, dtype, threads : as in :func:`relative_affine_structure`.
    out : preallocated (K, N, 2) views: NumPy for NumPy inputs (its dtype sets the storage
        precision), a device array for device inputs; it may not share memory with an input.

    Returns
    -------
    (K, N, 2): ``out``, or a new NumPy array of ``dtype`` for NumPy inputs, a new array on the
    inputs' device otherwise.
    """
    check_matrix(M, "M", (4, 4))
    t = check_times(t)
    check_threads(threads)
    if not _same_kind({"x_i": x_i, "mu": mu, **({} if out is None else {"out": out})}):
        p = points(x_i, "x_i", columns=False)
        device = _device(device, p)
        m = scalar_column(mu, "mu", p.n)
        result = wp.empty((t.size, p.n, 2), dtype=p.dtype, device=device) if out is None else out
        target = views(result, "out", t.size, p.n, columns=False)  # the public layout only
        if target.scalars.shape[0] != t.size:
            raise InvalidInput(f"out: expected ({t.size}, {p.n}, 2) views, got {tuple(target.scalars.shape)}")
        same_device(p, m, target.scalars)
        mats = transfer_matrices(M, t)  # (K, 3, 4) on the host, raises NoPrincipalLogarithm
        matrices = None if device.is_cpu else wp.array(mats, dtype=kernels.transfer.mat34d, device=device)
        enqueue_transfer(mats, matrices, p, m, target, t.size, threads=threads)  # an asynchronous upload, a launch
        return out if out is not None else _torch_out(x_i, result)
    xi, m = _host(x_i, "x_i", (-1, 2)), _host(mu, "mu", (-1,))
    if len(m) != len(xi):
        raise InvalidInput(f"mu: expected ({len(xi)},) to match x_i, got {m.shape}")
    device, storage = _device(device), _storage(dtype)
    mats = transfer_matrices(M, t)  # (K, 3, 4), raises NoPrincipalLogarithm
    x_t = _result((t.size, len(xi), 2), storage, out, inputs={"x_i": xi, "mu": m})
    if device.is_cpu and _small_transfer(len(xi), t.size):
        with np.errstate(all="ignore"):  # a non-finite result is reported below
            x_t[:] = twins.transfer_points(mats, xi, m)
        finite = _all_finite(x_t)
    else:
        bounded = _bounded(mats, xi, m, x_t)  # every output provably finite: nothing to check after
        target = _target(x_t, device)
        matrices = None if device.is_cpu else wp.array(mats, dtype=kernels.transfer.mat34d, device=device)
        p, views_t = points(_wrap(xi, device), "x_i"), views(target, "out", t.size, len(xi))
        after = None if bounded else _checker(device, x_t, axis=1)
        parts = enqueue_transfer(mats, matrices, p, _wrap(m, device), views_t, t.size, threads=threads, after=after)
        _download(x_t, target)
        finite = bounded or _finite_result(parts, x_t)
    if not finite:
        require_finite(xi, "x_i"), require_finite(m, "mu")  # names the first non-finite input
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
    device, dtype : as in :func:`relative_affine_structure`.
    threads : CPU launches: the number of cores to split over (default: all, from
        :data:`vsynth.render.CORRECTION_THREADS_MIN_N` points).
    out : a pair of preallocated (N, 2) arrays: NumPy for NumPy inputs, device arrays for
        device inputs; neither may share memory with an input or with the other.

    Returns
    -------
    (y_i, y_j): two (N, 2) arrays — NumPy of ``dtype`` for NumPy inputs, else on the device.
    """
    F = check_matrix(F, "F", (3, 3))
    iterations = check_iterations(iterations)
    check_threads(threads)
    out_i, out_j = _out_pair(out)
    pair = {} if out is None else {"out[0]": out_i, "out[1]": out_j}
    if not _same_kind({"x_i": x_i, "x_j": x_j, **pair}):
        p = points(x_i, "x_i", columns=False)
        points(x_j, "x_j", columns=False)
        _device(device, p)
        if out is not None:
            for o, name in zip((out_i, out_j), ("out[0]", "out[1]")):
                points(o, name, columns=False)  # the public layout only
        result = tuple(wp.empty((p.n, 2), dtype=p.dtype, device=p.device) for _ in range(2)) if out is None else out
        launch_correction(F, x_i, x_j, *result, iterations=iterations, threads=threads)
        return (out_i, out_j) if out is not None else tuple(_torch_out(x_i, o) for o in result)
    xi, xj = _host(x_i, "x_i", (-1, 2)), _host(x_j, "x_j", (-1, 2))
    if len(xj) != len(xi):
        raise InvalidInput(f"x_j: expected {len(xi)} points to match x_i, got {len(xj)}")
    device, storage = _device(device), _storage(dtype)
    y_i = _result(xi.shape, storage, out_i, "out[0]", inputs={"x_i": xi, "x_j": xj})
    y_j = _result(xi.shape, storage, out_j, "out[1]", inputs={"x_i": xi, "x_j": xj, "out[0]": y_i})
    if device.is_cpu and len(xi) < SMALL_N["correction"]:
        with np.errstate(all="ignore"):  # a non-finite result is reported below
            y_i[:], y_j[:] = twins.sampson_correction(F, xi, xj, iterations)
        finite = _all_finite(y_i) and _all_finite(y_j)
    else:
        t_i, t_j = _target(y_i, device), _target(y_j, device)
        p_i, p_j, q_i, q_j = (points(a, "x") for a in (_wrap(xi, device), _wrap(xj, device), t_i, t_j))
        parts = enqueue_correction(F, p_i, p_j, q_i, q_j, iterations, threads=threads, after=_checker(device, y_i, y_j))
        y_i, y_j = _download(y_i, t_i), _download(y_j, t_j)
        finite = _finite_result(parts, y_i, y_j)
    if not finite:
        require_finite(xi, "x_i"), require_finite(xj, "x_j")  # names the first non-finite input
        bad = _first_non_finite(y_i if not _all_finite(y_i) else y_j)
        raise DegenerateConfiguration(
            f"x_i[{bad[0]}]: the correspondence sits at both epipoles, it cannot be corrected"
        )
    return y_i, y_j
