"""Images in: validation at the edge and the grey float32 copy on a Warp device.

Pixel convention (fixed for all image work): an image is a NumPy array (H, W) grey or
(H, W, C) colour (C = 1, 3 or 4: R, G, B[, A]), float in [0, 1] or uint8; pixel (row r,
column c) has its centre at the point (u, v) = (c, r).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from vsynth.kernels import pyramid as pk

from .errors import InvalidInput


def check_image(image, name: str, shape: tuple[int, int] | None = None) -> np.ndarray:
    """An image array: (H, W) or (H, W, C), uint8 or finite float; (H, W) == ``shape`` if given."""
    a = np.asarray(image)
    if a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] not in (1, 3, 4)):
        raise InvalidInput(f"{name}: expected an (H, W) or (H, W, C) image with C in 1, 3, 4; got shape {a.shape}")
    if a.dtype != np.uint8 and a.dtype.kind != "f":
        raise InvalidInput(f"{name}: expected uint8 or float pixels, got {a.dtype}")
    if min(a.shape[:2]) < 2:
        raise InvalidInput(f"{name}: expected at least 2 × 2 pixels, got {a.shape[:2]}")
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        raise InvalidInput(f"{name}: contains NaN or inf")
    if shape is not None and a.shape[:2] != tuple(shape):
        raise InvalidInput(f"{name}: expected {tuple(shape)} pixels (H, W), got {a.shape[:2]}")
    return a


def check_image_pair(image_i, image_j, shape_i=None, shape_j=None) -> tuple[np.ndarray, np.ndarray]:
    return check_image(image_i, "image_i", shape_i), check_image(image_j, "image_j", shape_j)


def grey_on_device(image, device) -> wp.array:
    """The grey float32 (H*W,) copy of a checked image on ``device`` (luma of R, G, B; uint8 / 255)."""
    a = np.asarray(image)
    channels = 1 if a.ndim == 2 else a.shape[2]
    flat = np.ascontiguousarray(a if a.dtype == np.uint8 else a.astype(np.float32, copy=False)).ravel()
    src = wp.array(flat, device=device)
    grey = wp.empty(a.shape[0] * a.shape[1], dtype=wp.float32, device=device)
    scale = 1.0 / 255.0 if a.dtype == np.uint8 else 1.0
    wp.launch(pk.grey_from_channels, dim=grey.shape[0], inputs=[src, channels, scale], outputs=[grey], device=device)
    return grey


def grey(image) -> np.ndarray:
    """The grey float32 (H, W) of a checked image on the host (same weights as on the device)."""
    a = np.asarray(image)
    x = a.astype(np.float64) / (255.0 if a.dtype == np.uint8 else 1.0)
    if x.ndim == 3:
        x = x[..., 0] if x.shape[2] == 1 else x[..., :3] @ np.array([0.299, 0.587, 0.114])
    return x.astype(np.float32)
