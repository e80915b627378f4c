"""Images in: the one place where image arrays are checked and turned into device buffers.

Pixel convention (fixed for all image work): an image is (H, W) grey or (H, W, C) colour;
pixel (row r, column c) has its centre at the point (u, v) = (c, r) (see
:mod:`vsynth.conventions`). Two edges take images:

* **the matcher and the completion** (host NumPy): :func:`check_image` — C = 1, 3 or 4 (R, G,
  B[, A]), uint8 or float in [0, 1], at least 2 × 2 — then :func:`grey_on_device` (the grey
  float32 copy on a Warp device) or :func:`grey` (the same on the host); the matcher also
  takes device images (:func:`check_matcher_image`: aliased, shape and dtype checked);
* **the renderer** (:mod:`vsynth.splat`, any array type): :func:`image_input` — C ≤ 16,
  uint8 or float32 — and :func:`field_input` for a field (μ, confidence: (H, W) float32).
  Host NumPy arrays are checked value by value (finite; μ ≥ 0; confidence in [0, 1]) and
  uploaded (aliased on the CPU when already contiguous); Warp arrays, PyTorch tensors and
  DLPack exporters on the device are aliased, shape and dtype checked, their values not
  inspected (that would synchronise the host). Everything comes out as a flat (row-major,
  channels interleaved) 1-D Warp view of the same memory; :func:`output_array` checks a
  caller's output buffer.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from vsynth.kernels import pyramid as pk

from . import staging
from ._layout import as_warp
from .errors import InvalidInput

# ------------------------------------------------------------------ the matcher's edge (host NumPy)


def _check_channels(shape: tuple, name: str) -> None:
    if len(shape) not in (2, 3) or (len(shape) == 3 and shape[2] not in (1, 3, 4)):
        raise InvalidInput(f"{name}: expected an (H, W) or (H, W, C) image with C in 1, 3, 4; got shape {tuple(shape)}")


def _check_size(shape: tuple, name: str, expected: tuple[int, int] | None) -> None:
    if expected is not None and tuple(shape[:2]) != tuple(expected):
        raise InvalidInput(f"{name}: expected {tuple(expected)} pixels (H, W), got {tuple(shape[:2])}")


def check_image(image, name: str, shape: tuple[int, int] | None = None) -> np.ndarray:
    """An image array: (H, W) or (H, W, C), uint8 or float in [0, 1]; (H, W) == ``shape`` if given."""
    a = np.asarray(image)
    _check_channels(a.shape, name)
    if a.dtype != np.uint8 and a.dtype.kind != "f":
        raise InvalidInput(f"{name}: expected uint8 or float pixels, got {a.dtype}")
    if min(a.shape[:2]) < 2:
        raise InvalidInput(f"{name}: expected at least 2 × 2 pixels, got {a.shape[:2]}")
    if a.dtype.kind == "f":
        lo, hi = float(a.min()), float(a.max())  # (NaN propagates into both; two passes, no mask)
        if not (np.isfinite(lo) and np.isfinite(hi)):
            raise InvalidInput(f"{name}: contains NaN or inf")
        if lo < 0.0 or hi > 1.0:  # (a negative grey is the sweep's "outside view b" marker)
            raise InvalidInput(f"{name}: expected float pixels in [0, 1], got values in [{lo:g}, {hi:g}]")
    _check_size(a.shape, name, shape)
    return a


def check_image_pair(image_i, image_j, shape_i=None, shape_j=None) -> tuple[np.ndarray, np.ndarray]:
    return check_image(image_i, "image_i", shape_i), check_image(image_j, "image_j", shape_j)


def check_matcher_image(value, name: str, shape: tuple[int, int], device):
    """The matcher's image: a host array checked by :func:`check_image` (→ the array), or a
    Warp array, PyTorch tensor or DLPack exporter on ``device`` — (H, W) or (H, W, C), C in
    1, 3, 4, uint8 or float32, contiguous — its shape and dtype checked, its values not
    (that would synchronise the host: float pixels must lie in [0, 1]) → ``(flat view, C)``."""
    host = _host(value)
    if host is not None:
        return check_image(host, name, shape)
    a = as_warp(value, name)
    _check_channels(a.shape, name)
    if a.dtype not in (wp.uint8, wp.float32):
        raise InvalidInput(f"{name}: expected uint8 or float32 pixels on the device, got {a.dtype.__name__}")
    _check_size(a.shape, name, shape)
    return _flat(a, name, device), 1 if a.ndim == 2 else int(a.shape[2])


def grey_on_device(image, device) -> wp.array:
    """The grey float32 (H*W,) copy on ``device`` of an image :func:`check_matcher_image` (or
    :func:`check_image`) returned (luma of R, G, B; uint8 / 255): a host array is uploaded
    first, a device one read where it is."""
    if isinstance(image, tuple):
        src, channels = image
    else:
        a = np.asarray(image)
        channels = 1 if a.ndim == 2 else a.shape[2]
        flat = np.ascontiguousarray(a if a.dtype == np.uint8 else a.astype(np.float32, copy=False)).ravel()
        src = staging.to_device(flat, wp.dtype_from_numpy(flat.dtype), device)
    grey = wp.empty(src.shape[0] // channels, dtype=wp.float32, device=device)
    scale = 1.0 / 255.0 if src.dtype == wp.uint8 else 1.0
    wp.launch(pk.grey_from_channels, dim=grey.shape[0], inputs=[src, channels, scale], outputs=[grey], device=device)
    return grey


def grey(image) -> np.ndarray:
    """The grey float32 (H, W) of a checked image on the host (same weights as on the device)."""
    a = np.asarray(image)
    x = a.astype(np.float64) / (255.0 if a.dtype == np.uint8 else 1.0)
    if x.ndim == 3:
        x = x[..., 0] if x.shape[2] == 1 else x[..., :3] @ np.array([0.299, 0.587, 0.114])
    return x.astype(np.float32)


# ------------------------------------------------------------------ the renderer's edge (any array type)

IMAGE_DTYPES = {np.dtype(np.uint8): wp.uint8, np.dtype(np.float32): wp.float32}


def device_of(requested, *values):
    """The Warp device: ``requested`` if given, else that of the first non-NumPy array
    among ``values``, else Warp's default."""
    if requested is not None:
        try:
            return wp.get_device(requested)
        except Exception as exc:  # Warp raises RuntimeError/ValueError for unknown devices
            raise InvalidInput(f"device: {requested!r} is not available ({exc})") from None
    for v in values:
        if v is not None and not isinstance(v, (np.ndarray, list, tuple)):
            return as_warp(v, "image").device
    return wp.get_device()


def _flat(a: wp.array, name: str, device) -> wp.array:
    if a.device != device:
        raise InvalidInput(f"{name}: on {a.device}, expected {device}, the device it is used on")
    if not a.is_contiguous:
        raise InvalidInput(f"{name}: expected a contiguous array, got strides {a.strides}")
    flat = wp.array(ptr=a.ptr, dtype=a.dtype, shape=(a.size,), device=device, copy=False, deleter=None)
    flat._ref = a  # keeps the caller's memory (Warp array, tensor…) alive as long as the view
    return flat


def _host(value) -> np.ndarray | None:
    if isinstance(value, (np.ndarray, list, tuple)):
        return np.asarray(value)
    return None


def _to_device(a: np.ndarray, device) -> wp.array:
    a = np.ascontiguousarray(a).ravel()
    return wp.array(a, device=device, copy=not device.is_cpu)


def image_input(value, name: str, device) -> tuple[wp.array, tuple[int, int], int, np.dtype, int]:
    """→ (flat array, (H, W), C, dtype, ndim) — ndim 2 for (H, W), 3 for (H, W, C)."""
    if value is None:
        raise InvalidInput(f"{name}: expected an image, got None")
    host = _host(value)
    if host is not None:
        shape, dtype = host.shape, host.dtype
    else:
        a = as_warp(value, name)
        shape = a.shape
        dtype = next((np_t for np_t, wp_t in IMAGE_DTYPES.items() if wp_t == a.dtype), a.dtype.__name__)
    if len(shape) not in (2, 3) or min(shape) < 1 or (len(shape) == 3 and shape[2] > 16):
        raise InvalidInput(f"{name}: expected an (H, W) or (H, W, C) image with C <= 16, got shape {tuple(shape)}")
    if dtype not in IMAGE_DTYPES:
        raise InvalidInput(f"{name}: expected uint8 or float32 pixels, got {dtype}")
    channels = 1 if len(shape) == 2 else int(shape[2])
    if host is not None:
        if dtype == np.float32 and not np.isfinite(host).all():
            where = np.argwhere(~np.isfinite(host))[0]
            raise InvalidInput(f"{name}: contains NaN or inf (first at index {tuple(int(i) for i in where)})")
        return _to_device(host, device), (int(shape[0]), int(shape[1])), channels, dtype, len(shape)
    return _flat(a, name, device), (int(shape[0]), int(shape[1])), channels, dtype, len(shape)


def field_input(value, name: str, shape: tuple[int, int], device, kind: str) -> wp.array:
    """μ (``kind="mu"``: finite, >= 0) or a confidence (``"conf"``: in [0, 1]) of ``shape``
    → flat float32 array."""
    host = _host(value)
    a = None if host is not None else as_warp(value, name)
    got_shape, dtype = (host.shape, host.dtype) if host is not None else (a.shape, a.dtype)
    if tuple(got_shape) != tuple(shape):
        raise InvalidInput(
            f"{name}: expected shape {tuple(shape)} (the image's rows and columns), got {tuple(got_shape)}"
        )
    if host is None:
        if dtype != wp.float32:
            raise InvalidInput(f"{name}: expected float32, got {dtype.__name__}")
        return _flat(a, name, device)
    try:
        host = host.astype(np.float32, copy=False)
    except (TypeError, ValueError):
        raise InvalidInput(f"{name}: expected a numeric (H, W) field, got {dtype}") from None
    bad = ~np.isfinite(host) | (host < 0) | ((host > 1) if kind == "conf" else False)
    if bad.any():
        what = "in [0, 1]" if kind == "conf" else "finite and >= 0 (μ of a point in front of the camera)"
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InvalidInput(f"{name}: expected values {what}, got {host[where]} at index {where}")
    return _to_device(host, device)


def output_array(value, name: str, shape: tuple[int, int], channels: int, dtype, device):
    """A user's output array of exactly the output's shape and dtype → (flat view, value); a grey
    output may also be (H, W, 1)."""
    expected = tuple(shape) if channels == 1 else (*shape, channels)
    accepted = (expected, (*shape, 1)) if channels == 1 else (expected,)
    a = as_warp(value, name)
    a_shape = tuple(a.shape)
    if a_shape not in accepted or a.dtype != IMAGE_DTYPES[np.dtype(dtype)]:
        raise InvalidInput(f"{name}: expected {expected} {np.dtype(dtype)}, got {a_shape} {a.dtype.__name__}")
    return _flat(a, name, device)
