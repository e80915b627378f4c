"""Array layouts at the Warp edge: user arrays in, 1-D coordinate columns out (zero-copy).

The kernels take structures of arrays — one 1-D array per coordinate (see
``kernels/structure.py`` for why). Users hold points as ``(N, 2)`` rows (NumPy, PyTorch), as
Warp ``vec2`` arrays, or already as ``(2, N)`` columns; views of K virtual views as
``(K, 2, N)`` (the layout the kernels write contiguously) or ``(K, N, 2)``. These helpers
turn any of them into strided Warp views without copying.
"""

from __future__ import annotations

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


def _scalar_view(a: wp.array) -> wp.array:
    """A vec2 array seen as scalars with one more trailing axis of length 2."""
    scalar = VECTORS[a.dtype]
    size = wp.types.type_size_in_bytes(scalar)
    return wp.array(
        ptr=a.ptr, dtype=scalar, shape=(*a.shape, 2), strides=(*a.strides, size), device=a.device, copy=False
    )


def point_columns(value, name: str) -> tuple[wp.array, wp.array]:
    """(u, v) 1-D views of N points given as N vec2, (N, 2) or (2, N) scalars."""
    a = as_warp(value, name)
    if a.dtype in VECTORS and a.ndim == 1:
        a = _scalar_view(a)
    if a.dtype not in SCALARS or a.ndim != 2 or 2 not in a.shape:
        raise InvalidInput(
            f"{name}: expected N points as (N, 2) or (2, N) float32/float64, or N vec2; got shape {a.shape} {a.dtype}"
        )
    if a.shape[1] == 2:
        return a[:, 0], a[:, 1]
    return a[0], a[1]


def scalar_column(value, name: str, n: int, dtype) -> wp.array:
    a = as_warp(value, name)
    if a.ndim != 1 or a.shape[0] != n or a.dtype != dtype:
        raise InvalidInput(f"{name}: expected ({n},) {dtype.__name__}, got {a.shape} {a.dtype}")
    return a


def view_columns(value, name: str, k: int, n: int, dtype) -> tuple[wp.array, wp.array]:
    """(u_t, v_t) (K', N) views, K' >= k, of views given as (K', 2, N) or (K', N, 2) scalars
    or (K', N) vec2."""
    a = as_warp(value, name)
    if a.dtype in VECTORS and a.ndim == 2:
        a = _scalar_view(a)
    if a.ndim == 3 and a.dtype == dtype and a.shape[0] >= k:
        if a.shape[1:] == (2, n):
            return a[:, 0, :], a[:, 1, :]
        if a.shape[1:] == (n, 2):
            return a[:, :, 0], a[:, :, 1]
    raise InvalidInput(
        f"{name}: expected (>= {k}, 2, {n}) or (>= {k}, {n}, 2) {dtype.__name__} views, got {a.shape} {a.dtype}"
    )


def same_device(*arrays) -> wp.context.Device:
    device = arrays[0].device
    for a in arrays[1:]:
        if a.device != device:
            raise InvalidInput(f"arrays: on {device} and {a.device}; all must share one device")
    return device
