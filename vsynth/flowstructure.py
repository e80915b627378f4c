"""Dense μ from an optical flow: OpenCV's DIS flow, or a flow the user supplies.

A flow of view a is an (H, W, 2) float array of displacements ``x_b − x_a`` (u then v, as
OpenCV writes it). Every pixel x_a and its x_b = x_a + flow give μ by Eq. 11 (the
structure kernel, :func:`vsynth.dense.relative_affine_structure`); a pixel is consistent
(confidence 1, else 0) when x_b lies in view b, within ``max_epipolar`` px of the epipolar
line of x_a, and — where the backward flow is known — the backward flow at x_b returns
within ``tolerance`` px of x_a. Without a backward flow, view j's μ_j is the splat of view
i's: each x_i sends μ_j = μ_i / w to the nearest pixel of x_j, the largest (nearest) wins.
"""

from __future__ import annotations

import os

import cv2
import numpy as np
import warp as wp

from vsynth.kernels import flow as kf

from . import dense
from .errors import InvalidInput
from .images import grey


def load_flow(flow, name: str, shape) -> np.ndarray:
    """A flow given as an array or a .npy path, checked to be (H, W, 2) finite → float32."""
    if isinstance(flow, (str, os.PathLike)):
        try:
            flow = np.load(flow, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InvalidInput(f"{name}: cannot read {os.fspath(flow)!r} as a .npy array ({exc})") from None
    a = np.asarray(flow)
    if a.shape != (*tuple(shape), 2):
        raise InvalidInput(
            f"{name}: expected a flow of shape {(*tuple(shape), 2)} (x_j − x_i per pixel), got {a.shape}"
        )
    if a.dtype.kind not in "fiu":  # (whole-pixel flows as integers too)
        raise InvalidInput(f"{name}: expected real displacements (float or integer), got dtype {a.dtype}")
    if not np.isfinite(a).all():
        where = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise InvalidInput(f"{name}: expected finite displacements, got {a[where]} at index {where}")
    return np.ascontiguousarray(a, dtype=np.float32)


def dis_flow(image_a, image_b, preset: int = cv2.DISOPTICAL_FLOW_PRESET_MEDIUM) -> np.ndarray:
    """OpenCV's DIS optical flow a → b on the grey images → (H, W, 2) float32."""
    a = np.clip(grey(image_a) * 255 + 0.5, 0, 255).astype(np.uint8)
    b = np.clip(grey(image_b) * 255 + 0.5, 0, 255).astype(np.uint8)
    if a.shape != b.shape:
        raise InvalidInput(f"image_j: DIS needs images of one size, got {a.shape} and {b.shape}")
    return cv2.DISOpticalFlow_create(preset).calc(a, b, None)


def _pixels(shape) -> np.ndarray:
    v, u = np.mgrid[0 : shape[0], 0 : shape[1]]
    return np.column_stack([u.ravel(), v.ravel()]).astype(np.float64)


def structure_from_flow(A, e, flow: np.ndarray, device=None) -> np.ndarray:
    """μ of every pixel x_a with x_b = x_a + flow (Eq. 11, Warp kernel) → (H, W) float32."""
    x_a = _pixels(flow.shape[:2])
    x_b = x_a + flow.reshape(-1, 2)
    return dense.relative_affine_structure(A, e, x_a, x_b, device).reshape(flow.shape[:2])


def flow_confidence(F, flow, back, shape_b, tolerance: float, max_epipolar: float, device=None):
    """Consistency of a flow (see the module docstring) → (confidence, forward–backward error)."""
    dev = wp.get_device(device)
    H, W = flow.shape[:2]
    cols = lambda f: [wp.array(np.ascontiguousarray(f[..., k]).ravel(), device=dev) for k in (0, 1)]  # noqa: E731
    du, dv = cols(flow)
    bu, bv = cols(back) if back is not None else (du, dv)
    conf, err = wp.empty(H * W, dtype=wp.float32, device=dev), wp.empty(H * W, dtype=wp.float32, device=dev)
    inputs = [du, dv, W, bu, bv, shape_b[1], shape_b[0], int(back is not None), wp.mat33d(*np.asarray(F).ravel()),
              float(tolerance), float(max_epipolar)]  # fmt: skip
    wp.launch(kf.flow_confidence, dim=H * W, inputs=inputs, outputs=[conf, err], device=dev)
    return conf.numpy().reshape(H, W), err.numpy().reshape(H, W)


def splat_structure(A, e, mu, confidence, flow, shape_b, device=None):
    """View b's μ_b = μ / w and confidence splatted from view a along its flow (nearest wins)
    → two (Hb, Wb) float32; μ_b NaN, confidence 0 where nothing lands."""
    dev = wp.get_device(device)
    H, W = mu.shape
    Hb, Wb = shape_b
    du, dv = (wp.array(np.ascontiguousarray(flow[..., k]).ravel(), device=dev) for k in (0, 1))
    d_mu = wp.array(np.ascontiguousarray(mu, np.float32).ravel(), device=dev)
    d_conf = wp.array(np.ascontiguousarray(confidence, np.float32).ravel(), device=dev)
    mu_b = wp.full(Hb * Wb, -np.inf, dtype=wp.float32, device=dev)
    conf_b = wp.zeros(Hb * Wb, dtype=wp.float32, device=dev)
    geo = [W, wp.mat33d(*np.asarray(A, np.float64).ravel()), wp.vec3d(*np.asarray(e, np.float64)), Wb, Hb]
    wp.launch(kf.splat_nearest, dim=H * W, inputs=[d_mu, du, dv, *geo], outputs=[mu_b], device=dev)
    wp.launch(kf.splat_confidence, dim=H * W, inputs=[d_mu, d_conf, du, dv, *geo, mu_b], outputs=[conf_b], device=dev)
    m = mu_b.numpy().reshape(Hb, Wb)
    return np.where(np.isfinite(m), m, np.nan).astype(np.float32), conf_b.numpy().reshape(Hb, Wb)


def flow_structures(model, flow_ij, flow_ji, shape_i, shape_j, *, tolerance=1.0, max_epipolar=2.0, device=None):
    """μ and confidence of both views from a forward flow and, if given, a backward one.

    Returns (mu_i, conf_i, mu_j, conf_j, fb_error_i, fb_error_j), (H, W) float32 each
    (fb_error_j is None without a backward flow)."""
    A, e = np.asarray(model.A_inf), np.asarray(model.epipole)
    A_inv = np.linalg.inv(A)
    mu_i = structure_from_flow(A, e, flow_ij, device)
    conf_i, err_i = flow_confidence(model.F, flow_ij, flow_ji, shape_j, tolerance, max_epipolar, device)
    if flow_ji is not None:
        mu_j = structure_from_flow(A_inv, -A_inv @ e, flow_ji, device)
        conf_j, err_j = flow_confidence(model.F.T, flow_ji, flow_ij, shape_i, tolerance, max_epipolar, device)
    else:
        mu_j, conf_j = splat_structure(A, e, mu_i, conf_i, flow_ij, shape_j, device)
        err_j = None
    return mu_i, conf_i, mu_j, conf_j, err_i, err_j


__all__ = ["dis_flow", "flow_confidence", "flow_structures", "load_flow", "splat_structure", "structure_from_flow"]
