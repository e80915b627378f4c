"""Dense μ fields of whole images: the one entry point, :func:`dense_structure`.

For a fitted :class:`~vsynth.pipeline.ViewSynthesis` and its two images it returns, for
each view, a μ field (H, W) float32 — view i: ``x_j ≅ A∞ x_i + μ_i e``; view j:
``x_i ≅ A∞⁻¹ x_j + μ_j e'``, e' = −A∞⁻¹ e, so that ``[x_j; μ_j] ≅ M [x_i; μ_i]`` — and a
confidence (H, W) float32 in [0, 1] (0 = no information, filled pixels low). Methods:

* ``"sweep"`` — the matcher along the epipolar lines (:mod:`vsynth.matching`);
* ``"dis"`` — OpenCV's DIS optical flow both ways, μ by Eq. 11, forward–backward check;
* ``"flow"`` — a user-supplied flow (.npy or array, (H, W, 2) of x_j − x_i), with or
  without the backward one.

``complete=True`` (default) fills the pixels that failed with :mod:`vsynth.completion`.
The completed μ comes out >= 0 (what the renderer takes): negative values are set to 0,
their count in ``info["negative_i"]``, ``info["negative_j"]``; ``complete=False`` returns the
raw fields as matched.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ._checks import check_positive
from .completion import CompletionParameters, complete_structure, resolve_visibility, sparse_planes
from .errors import InvalidInput
from .flowstructure import dis_flow, flow_structures, load_flow
from .images import check_image_pair
from .matching import SweepMatcher, SweepParameters
from .render import check_threads

METHODS = ("sweep", "dis", "flow")


@dataclass
class DenseStructure:
    """μ fields and confidences of both views (see the module docstring)."""

    mu_i: np.ndarray  # (H_i, W_i) float32
    conf_i: np.ndarray  # (H_i, W_i) float32 in [0, 1]
    mu_j: np.ndarray  # (H_j, W_j) float32
    conf_j: np.ndarray
    matched_i: np.ndarray  # (H_i, W_i) bool: μ from the matcher, checks passed
    matched_j: np.ndarray
    source_i: np.ndarray | None = None  # (H, W) uint8: 0 matched, 1 plane, 2 background side, 3 none
    source_j: np.ndarray | None = None
    method: str = "sweep"
    info: dict = field(default_factory=dict)


def _flows(flow, shape_i, shape_j):
    if flow is None:
        raise InvalidInput('flow: method "flow" needs a flow (array or .npy path), or a pair (forward, backward)')
    if isinstance(flow, (tuple, list)):
        if len(flow) != 2:
            raise InvalidInput(f"flow: expected a flow or a pair (forward, backward), got {len(flow)} items")
        return load_flow(flow[0], "flow[0]", shape_i), load_flow(flow[1], "flow[1]", shape_j)
    return load_flow(flow, "flow", shape_i), None


def dense_structure(
    model,
    image_i,
    image_j,
    *,
    method: str = "sweep",
    flow=None,
    complete: bool = True,
    sweep: SweepParameters | None = None,
    completion: CompletionParameters | None = None,
    tolerance: float = 1.0,
    max_epipolar: float = 2.0,
    device=None,
    threads: int | None = None,
) -> DenseStructure:
    """μ field and confidence of both views of a fitted model.

    Parameters
    ----------
    model : fitted :class:`~vsynth.pipeline.ViewSynthesis` (pixels).
    image_i, image_j : (H, W) grey or (H, W, C) colour, uint8 or float in [0, 1].
    method : ``"sweep"`` | ``"dis"`` | ``"flow"``.
    flow : method ``"flow"``: (H_i, W_i, 2) displacements x_j − x_i (array or .npy path), or
        a pair (forward, backward (H_j, W_j, 2) x_i − x_j).
    complete : fill the pixels that failed (planes, background side).
    sweep : :class:`~vsynth.matching.SweepParameters` of method ``"sweep"``.
    completion : :class:`~vsynth.completion.CompletionParameters`.
    tolerance : px, forward–backward check of the flow methods.
    max_epipolar : px, flow methods: largest distance of x_j from the epipolar line of x_i.
    device : Warp device; threads : CPU threads of the sweep (default 2 on the CPU).
    """
    if method not in METHODS:
        raise InvalidInput(f"method: expected one of {METHODS}, got {method!r}")
    if not (hasattr(model, "A_inf") and hasattr(model, "epipole")):
        raise InvalidInput(
            f"model: expected a fitted ViewSynthesis (its A_inf and epipole), got {type(model).__name__}"
        )
    tolerance = check_positive(tolerance, "tolerance", "px")
    max_epipolar = check_positive(max_epipolar, "max_epipolar", "px")
    check_threads(threads)
    image_i, image_j = check_image_pair(image_i, image_j)
    shape_i, shape_j = image_i.shape[:2], image_j.shape[:2]
    A, e = np.asarray(model.A_inf, np.float64), np.asarray(model.epipole, np.float64)
    A_inv = np.linalg.inv(A)
    info: dict = {}
    t0 = time.perf_counter()
    if method == "sweep":
        matcher = SweepMatcher(model, shape_i, shape_j, sweep, device)
        res = matcher.match(image_i, image_j, threads=threads)
        mu_i, conf_i, mu_j, conf_j = res.mu_i, res.conf_i, res.mu_j, res.conf_j
        info.update(res.info, lr_error_i=res.lr_error_i, lr_error_j=res.lr_error_j)
    else:
        if method == "dis":
            if flow is not None:
                raise InvalidInput('flow: given with method "dis"; use method "flow" for a supplied flow')
            forward, backward = dis_flow(image_i, image_j), dis_flow(image_j, image_i)
        else:
            forward, backward = _flows(flow, shape_i, shape_j)
        mu_i, conf_i, mu_j, conf_j, err_i, err_j = flow_structures(
            model, forward, backward, shape_i, shape_j, tolerance=tolerance, max_epipolar=max_epipolar, device=device
        )
        info.update(fb_error_i=err_i, fb_error_j=err_j)
    info.update(match_seconds=time.perf_counter() - t0, match_confidence_i=conf_i, match_confidence_j=conf_j)
    matched_i, matched_j = conf_i > 0, conf_j > 0
    out = DenseStructure(mu_i, conf_i, mu_j, conf_j, matched_i, matched_j, method=method, info=info)
    if complete:
        t1 = time.perf_counter()
        params = completion or CompletionParameters()
        ci = complete_structure(mu_i, conf_i, image_i, A, e, planes=sparse_planes(model, 0), params=params,
                                device=device, other=image_j)  # fmt: skip
        cj = complete_structure(mu_j, conf_j, image_j, A_inv, -A_inv @ e, planes=sparse_planes(model, 1),
                                params=params, device=device, other=image_i)  # fmt: skip
        ci, cj = resolve_visibility(ci, cj, A, e, params, device)
        out.mu_i, out.conf_i, out.source_i = ci.mu, ci.confidence, ci.source
        out.mu_j, out.conf_j, out.source_j = cj.mu, cj.confidence, cj.source
        out.matched_i, out.matched_j = ci.source == 0, cj.source == 0
        info.update(planes_i=ci.planes, planes_j=cj.planes, complete_seconds=time.perf_counter() - t1)
        # μ >= 0 for the renderer: a point in front of view i has μ > 0; a sweep range widened below 0 or a
        # plane extrapolated past its vanishing line can leave μ < 0, which is set to 0 (the plane at infinity)
        info.update(negative_i=int((out.mu_i < 0).sum()), negative_j=int((out.mu_j < 0).sum()))
        out.mu_i, out.mu_j = np.maximum(out.mu_i, 0), np.maximum(out.mu_j, 0)
    return out


__all__ = ["METHODS", "DenseStructure", "dense_structure"]
