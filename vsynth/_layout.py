"""Array layouts at the Warp edge: user arrays in, zero-copy views for the kernels out.

The kernels read points in one of two layouts (see ``kernels/structure.py``):

* **rows** — the flat ``(2N,)`` view of C-contiguous ``(N, 2)`` points (or N ``vec2``): the
  layout users hold, read in place;
* **columns** — one 1-D array per coordinate, of any strides: ``(2, N)`` columns (the
  structure of arrays render loops may keep) or a strided view of anything else.

On the CPU both vectorise when their arrays have unit strides (contiguous rows, or
contiguous ``(2, N)`` columns); anything strided runs, scalar and slower. Views of K virtual
views likewise: rows are the flat ``(K, 2N)`` view of contiguous ``(K, N, 2)``; columns are
``(K, N)`` views of ``(K, 2, N)`` or of a strided ``(K, N, 2)``.

:func:`points` and :func:`views` wrap any Warp array, PyTorch tensor or DLPack exporter
(NumPy on the CPU included) without copying and say which layouts they can offer.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import warp as wp

from .errors import InvalidInput

SCALARS = (wp.float32, wp.float64)
VECTORS = {wp.vec2f: wp.float32, wp.vec2d: wp.float64}


def as_warp(value, name: str) -> wp.array:
    """A Warp array aliasing a Warp array, a PyTorch tensor or any DLPack exporter."""
    if isinstance(value, wp.array):
        return value
    if type(value).__module__.split(".")[0] == "torch":
        return wp.from_torch(value)
    if hasattr(value, "__dlpack__"):  # NumPy (CPU), CuPy, JAX…
        return wp.from_dlpack(value)
    raise InvalidInput(
        f"{name}: expected a Warp array, a PyTorch tensor or a DLPack exporter, got {type(value).__name__}"
    )


def host_alias(a, dtype) -> wp.array:
    """A Warp CPU array of ``dtype`` over the C-contiguous NumPy array ``a`` itself (no copy:
    a kernel on the CPU, or a copy from a device, writes into ``a``'s buffer)."""
    return wp.array(ptr=a.ctypes.data, dtype=dtype, shape=a.shape, device="cpu")


def _scalar_view(a: wp.array) -> wp.array:
    """A vec2 array seen as scalars with one more trailing axis of length 2."""
    scalar = VECTORS[a.dtype]
    size = wp.types.type_size_in_bytes(scalar)
    return wp.array(
        ptr=a.ptr, dtype=scalar, shape=(*a.shape, 2), strides=(*a.strides, size), device=a.device, copy=False
    )


def _flat(a: wp.array, shape: tuple[int, ...]) -> wp.array:
    """The C-contiguous array ``a`` seen with another shape of the same size (no copy)."""
    return wp.array(ptr=a.ptr, dtype=a.dtype, shape=shape, device=a.device, copy=False)


@dataclass(frozen=True)
class Points:
    """N points on one device: the flat rows when contiguous, column views on demand."""

    scalars: wp.array  # (N, 2) or (2, N) scalars, as given
    rows: wp.array | None  # (2N,) when the points are C-contiguous (N, 2) rows
    n: int

    @property
    def dtype(self):
        return self.scalars.dtype

    @property
    def device(self):
        return self.scalars.device

    @functools.cached_property
    def u(self) -> wp.array:  # (N,)
        a = self.scalars
        return a[:, 0] if a.shape[1] == 2 else a[0]

    @functools.cached_property
    def v(self) -> wp.array:  # (N,)
        a = self.scalars
        return a[:, 1] if a.shape[1] == 2 else a[1]


def points(value, name: str, *, columns: bool = True) -> Points:
    """N points given as N vec2 or (N, 2) scalars — or, with ``columns``, (2, N) scalars.

    A (2, 2) array is read as two rows (N = 2)."""
    a = as_warp(value, name)
    if a.dtype in VECTORS and a.ndim == 1:
        a = _scalar_view(a)
    expected = "(N, 2) or (2, N)" if columns else "(N, 2)"
    if a.dtype not in SCALARS or a.ndim != 2 or a.shape[1] != 2 and not (columns and a.shape[0] == 2):
        raise InvalidInput(
            f"{name}: expected N points as {expected} float32/float64, or N vec2; got shape {a.shape} {a.dtype}"
        )
    n = a.shape[0] if a.shape[1] == 2 else a.shape[1]
    rows = _flat(a, (2 * n,)) if a.shape[1] == 2 and a.is_contiguous else None
    return Points(a, rows, n)


def part(a: wp.array, start: int, stop: int, n: int, per: int = 1) -> wp.array:
    """``a[per·start : per·stop]``, or ``a`` itself for the whole range (no new view)."""
    return a if (start, stop) == (0, n) else a[per * start : per * stop]


def scalar_column(value, name: str, n: int) -> wp.array:
    """(N,) float32 or float64 (the kernels read and write either, whatever the points' type)."""
    a = as_warp(value, name)
    if a.ndim != 1 or a.shape[0] != n or a.dtype not in SCALARS:
        raise InvalidInput(f"{name}: expected ({n},) float32/float64, got {a.shape} {a.dtype.__name__}")
    return a


@dataclass(frozen=True)
class Views:
    """K' >= K views of N points: flat rows when contiguous, (K', N) column views on demand."""

    scalars: wp.array  # (K', N, 2) or (K', 2, N) scalars, as given
    rows: wp.array | None  # (K', 2N) when the views are C-contiguous (K', N, 2)

    @functools.cached_property
    def u(self) -> wp.array:  # (K', N)
        a = self.scalars
        return a[:, :, 0] if a.shape[2] == 2 else a[:, 0, :]

    @functools.cached_property
    def v(self) -> wp.array:  # (K', N)
        a = self.scalars
        return a[:, :, 1] if a.shape[2] == 2 else a[:, 1, :]

    @property
    def device(self):
        return self.scalars.device


def views(value, name: str, k: int, n: int, *, columns: bool = True) -> Views:
    """Views given as float32/float64 (K', N, 2) scalars or (K', N) vec2 — or, with
    ``columns``, (K', 2, N) scalars — with K' >= k. With N = 2, (K', 2, 2) is read as rows."""
    a = as_warp(value, name)
    if a.dtype in VECTORS and a.ndim == 2:
        a = _scalar_view(a)
    if a.ndim == 3 and a.dtype in SCALARS and a.shape[0] >= k:
        if a.shape[1:] == (n, 2):
            return Views(a, _flat(a, (a.shape[0], 2 * n)) if a.is_contiguous else None)
        if columns and a.shape[1:] == (2, n):
            return Views(a, None)
    expected = f"(>= {k}, {n}, 2)" + (f" or (>= {k}, 2, {n})" if columns else "")
    raise InvalidInput(f"{name}: expected {expected} float32/float64 views, got {a.shape} {a.dtype.__name__}")


def same_device(*arrays) -> wp.context.Device:
    device = arrays[0].device
    for a in arrays[1:]:
        if a.device != device:
            raise InvalidInput(f"arrays: on {device} and {a.device}; all must share one device")
    return device
