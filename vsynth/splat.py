"""Dense view synthesis of whole images: one or two views splatted to x(t), then gathered.

:func:`render_view` is the one-call form (NumPy in, NumPy out); :class:`RenderPlan` the
render loop: images and μ fields uploaded (or aliased) once, every buffer preallocated, one
:meth:`RenderPlan.launch` per frame that allocates nothing and, on a GPU, does not
synchronise the host, so a frame can be captured in a CUDA graph and replayed for any t
(:meth:`RenderPlan.set_time` writes the frame's matrices between replays).

Method (``kernels/splatting.py``): every pixel x of view i goes to ``x(t) ≅ [I|0] M^t [x; μ]``
and every pixel of view j to ``[I|0] M^(t−1) [x_j; μ_j]`` (Eq. 29) and lands as a bilinear
footprint on the 4 target pixels around it. One z-buffer over both views keeps, per target
pixel, the nearest inverse depth μ/w in the virtual view of the sources that land in it
(w the third coordinate of M^t [x; μ]; larger = nearer); a second pass accumulates colour ×
bilinear weight × view weight (1 − t, t) × confidence of the contributions within a
relative tolerance of it (the soft z-buffer), and normalises. Pixels no source reached are
filled by a push–pull pyramid; reached pixels keep their normalised colour exactly.

That is ``resample="splat"``. By default (``resample="gather"``, ``kernels/gathering.py``)
the second pass accumulates the inverse depths instead, and each output pixel, at their
mean, goes back into each view through the inverse of its M (Eq. 29 backwards) and takes the
view's colour there by Keys's cubic convolution where the view's own μ agrees within
:data:`VISIBILITY` (it sees the point); elsewhere a hole for the push–pull. It is sharper where
a view is magnified or shifted by a fraction of a pixel: +0.6-1.3 dB against the ray-cast
ground truth with exact μ, +0.45 dB on VGG Corridor (docs/images.md, "Gathering"), at 2.4×
the splat's CPU time.

Design choices, measured against the ray-cast ground truth of :mod:`vsynth.groundtruth`
with exact μ (``python -m bench.splat_quality``, 512×384):

* ``z_tolerance`` (default :data:`Z_TOLERANCE` = 0.02): a contribution counts where its
  inverse depth is at least ``1/(1 + z_tolerance)`` of the nearest. The contributions to a
  target pixel come from sources up to ~2 px from the one that set its depth, so one
  slanted surface must pass: 2 % admits a relative inverse-depth gradient up to 1 %/px (a
  plane whose vanishing line is ≥ 100 px away) and keeps apart surfaces ≥ 2 % nearer. PSNR
  at t = 0.5 for tolerances 0.01 / 0.02 / 0.05 / 0.1, splatting: corridor 3.7° 37.45 / 37.96 /
  38.00 / 38.01 dB (its floor and walls are slanted); cube, over the pixels both views see,
  35.27 / 34.29 / 32.61 / 31.07 dB (a side face seen at a grazing angle by one view passes
  behind the front face near their shared edge). Gathering (2026-12-24, 0.01 / 0.02 / 0.1):
  corridor 39.21 / 39.22 / 39.23 dB, cube 37.42 / 36.95 / 32.50 dB — the tolerance kept.
* Which sources set a pixel's depth: only those that land in it (its nearest sources).
  Variants tried during development on a NumPy-ray-cast corridor and dropped: every
  bilinear target within 0.6, 0.75 or 1 px, and the source's pixel square mapped by the
  local Jacobian (so that magnified or rotated foreground leaves no unclaimed gaps). They
  grow foreground edges into the background and cost up to 2 dB (0.6, the Jacobian) or
  4 dB (0.75, 1) on the 2 px band around depth edges, with no gain elsewhere, also with
  view j rolled by 15°.
"""

from __future__ import annotations

import contextlib
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

from vsynth import kernels

from ._checks import check_matrix, check_times
from .errors import InvalidInput
from .exposure import check_vignetting, exposure_at, lens_frame
from .exposure import vignetting as falloff
from .images import IMAGE_DTYPES, device_of, field_input, image_input, output_array
from .motion import balanced_logarithm, powers_of_logarithm
from .splat_twins import pyramid_shapes
from .workers import available

Z_TOLERANCE = 0.02
#: How a frame takes the views' colours: "gather" (their inverse depths splatted, then each
#: view sampled backwards at the exact point by a cubic, ``kernels/gathering.py``) or "splat"
#: (their colours splatted forwards with bilinear weights, ``kernels/splatting.py``).
RESAMPLING = ("gather", "splat")
#: The default of :data:`RESAMPLING` (``RenderPlan``, ``render_view``, ``vsynth render``).
RESAMPLE = "gather"
#: A view counts at an output pixel, gathering, where the μ of its nearest pixel to the
#: back-projected point agrees with the point's μ within this fraction (it sees that point).
#: Measured with 0.02 / 0.05 / 0.1 (docs/images.md, "Gathering").
VISIBILITY = 0.05
_MAX_VALUES = 2**31 - 1  # values of one output frame (Warp's arrays: int32 lengths)

_POOL = ThreadPoolExecutor(2, thread_name_prefix="vsynth-splat")


def _motion_matrix(model) -> np.ndarray:
    M = getattr(model, "M", model)
    return check_matrix(M, "model", (4, 4))


def _frame_matrices(log: np.ndarray, d: np.ndarray, t: float, name: str = "t") -> np.ndarray:
    """``[A | b]`` of M^t and M^(t−1) → (2, 3, 4); InvalidInput naming ``name`` if they overflow."""
    try:
        return powers_of_logarithm(log, d, np.array([t, t - 1.0]))[:, :3, :]
    except InvalidInput:
        raise InvalidInput(f"{name}: M^t or M^(t−1) overflows at t = {t:g} (too far beyond the two views)") from None


def check_frame_times(model, times, name: str = "t") -> np.ndarray:
    """The values of t as :meth:`RenderPlan.set_time` takes them — finite, M^t and M^(t−1)
    finite for this model — checked before any work on the views → (K,) float64. Raises
    InvalidInput naming ``name``, or NoPrincipalLogarithm."""
    t = check_times(times, name)
    log, d = balanced_logarithm(_motion_matrix(model))
    try:
        powers_of_logarithm(log, d, np.concatenate([t, t - 1.0]))  # all of them in one call
    except InvalidInput:
        for value in t:  # which one
            _frame_matrices(log, d, float(value), name)
        raise
    return t


def lens_of(k, shape):
    """The kernels' :class:`~vsynth.kernels.Vignetting` of (k₁, k₂) (or None) on an image of
    ``shape`` (H, W): :func:`vsynth.exposure.vignetting` (``on`` = 0 for none or zero)."""
    lens = kernels.Vignetting()
    lens.on = int(k is not None and any(k))
    lens.k1, lens.k2 = k if k is not None else (0.0, 0.0)
    lens.cx, lens.cy, lens.inv_s2 = lens_frame(shape)
    return lens


class RenderPlan:
    """Everything a frame of the virtual view needs, allocated once.

    Parameters
    ----------
    model : a fitted :class:`vsynth.ViewSynthesis` (its ``M``) or a (4, 4) motion matrix M.
    image_i : (H, W) or (H, W, C) uint8 | float32, view i (NumPy, Warp, PyTorch, DLPack).
    mu_i : (H, W) float32, μ of every pixel of view i (Eq. 11; >= 0, larger = nearer).
    conf_i : (H, W) float32 in [0, 1] or None (all 1).
    image_j, mu_j, conf_j : view j (its own size H_j × W_j, the same C and dtype), with
        view j's own μ_j (``[x_j; μ_j] ≅ M [x_i; μ_i]``), or None for one view.
    shape : (height, width) of the output; default view i's.
    fill : fill the pixels no source reached (push–pull); else they are 0.
    device : Warp device; default that of array inputs, else Warp's default.
    threads : CPU threads (1 or 2; default: 2 where the CPU has them): view i and view j (or
        the two halves of view i) scatter into separate buffers, merged by per-pixel launches.
    z_tolerance : the soft z-buffer's relative tolerance (see the module docstring).
    resample : ``"gather"`` (default: each view sampled backwards through its M at the
        splatted inverse depth, by Keys's cubic, where it sees the point) or ``"splat"``
        (colours splatted forwards with bilinear weights); see :data:`RESAMPLING`.
    exposure : (gain, offset), each a number or C numbers, with view j ≈ gain · view i + offset
        in the images' units (e.g. :func:`vsynth.exposure.estimate_exposure`), or None (equal
        exposures): the virtual view's exposure moves from view i's to view j's with t
        (:func:`vsynth.exposure.exposure_at`), for one view as for two.
    vignetting : (k1, k2) of the lens both photographs share, ``V = 1 + k1·ρ² + k2·ρ⁴``
        (:func:`vsynth.exposure.vignetting`; e.g. ``Exposure.vignetting``), or None (none):
        the colours are splatted without it (divided by V at their source pixel) and the
        virtual view has it again (× V at its pixel); exposure then relates the images
        without vignetting. A clipped channel of a uint8 view (255) stays clipped where the
        exposure or the vignetting would darken it (the light it saw was at least that).

    The output, ``output``: (out_h, out_w) or (out_h, out_w, C) of image_i's dtype.
    """

    def __init__(
        self, model, image_i, mu_i, *, conf_i=None, image_j=None, mu_j=None, conf_j=None, shape=None,
        fill: bool = True, device=None, threads: int | None = None, z_tolerance: float = Z_TOLERANCE,
        exposure=None, vignetting=None, resample: str = RESAMPLE,
    ):  # fmt: skip
        M = _motion_matrix(model)
        if resample not in RESAMPLING:
            raise InvalidInput(f"resample: expected one of {RESAMPLING}, got {resample!r}")
        self.resample = resample
        self.device = device_of(device, image_i, mu_i, image_j, mu_j)
        self._log, self._d = balanced_logarithm(M)  # raises NoPrincipalLogarithm once, here
        if (image_j is None) != (mu_j is None):
            raise InvalidInput("image_j, mu_j: give both for a second view, or neither")
        if conf_j is not None and image_j is None:
            raise InvalidInput("conf_j: given without image_j")
        if not (np.isfinite(z_tolerance) and 0 <= z_tolerance < 1):
            raise InvalidInput(f"z_tolerance: expected a fraction in [0, 1), got {z_tolerance!r}")
        k = None if vignetting is None else check_vignetting(vignetting)
        self.vignetting = k if k is not None and any(k) else None  # (0, 0): none
        self._views = [self._view(image_i, mu_i, conf_i, "i")]
        if image_j is not None:
            self._views.append(self._view(image_j, mu_j, conf_j, "j"))
            (_, _, c_i, t_i), (_, _, c_j, t_j) = (v["image"] for v in self._views)
            if (c_j, t_j) != (c_i, t_i):
                raise InvalidInput(f"image_j: expected {c_i} channel(s) of {t_i} like image_i, got {c_j} of {t_j}")
        _, shape_i, self.channels, self.dtype = self._views[0]["image"]
        self._channel_axis = self._views[0]["ndim"] == 3  # (H, W, 1) in, (H, W, 1) out
        self.shape = self._shape(shape, shape_i)
        if self.shape[0] * self.shape[1] * self.channels > _MAX_VALUES:  # Warp's arrays index with int32
            raise InvalidInput(f"shape: {self.shape[0]} × {self.shape[1]} × {self.channels} channel(s) is more than "
                               f"{_MAX_VALUES:,} values a frame")  # fmt: skip
        self.fill, self.z_tolerance = bool(fill), float(z_tolerance)
        self.exposure = self._exposure(exposure)
        self._allocate(threads)
        self.set_time(0.0)
        self._warm = True  # one thread of each launch on this thread: Warp builds overloads
        self.launch()  # and loads modules at the first launch, which threads must not race
        self._warm = False
        for acc in self._acc + self._zacc:  # what the partial launches left
            acc.zero_()

    # ------------------------------------------------------------------ set-up

    def _view(self, image, mu, conf, which):
        *img, ndim = image_input(image, f"image_{which}", self.device)
        hw = img[1]
        n = hw[0] * hw[1]
        mu = field_input(mu, f"mu_{which}", hw, self.device, "mu")
        if conf is None:
            conf = wp.full(n, 1.0, dtype=wp.float32, device=self.device)
        else:
            conf = field_input(conf, f"conf_{which}", hw, self.device, "conf")
        uvzq = [wp.empty(n, dtype=wp.float32, device=self.device) for _ in range(4)]
        if self.vignetting is None or self.resample == "gather":  # (gathering computes V at x_v)
            inv_v = wp.zeros(1, dtype=wp.float32, device=self.device)  # not read
        else:
            inv_v = 1.0 / falloff(self.vignetting, hw, np.arange(hw[1])[None, :], np.arange(hw[0])[:, None])
            inv_v = wp.array(inv_v.astype(np.float32).ravel(), dtype=wp.float32, device=self.device)
        return dict(image=img, mu=mu, conf=conf, n=n, width=hw[1], shape=hw, uvzq=uvzq, ndim=ndim, inv_v=inv_v,
                    lens=lens_of(self.vignetting, hw))  # fmt: skip

    def _exposure(self, exposure):
        """(gain, offset) as two (C,) float64 arrays (gain > 0, finite), or None."""
        if exposure is None:
            return None
        try:
            gain, offset = (np.broadcast_to(np.asarray(x, np.float64), (self.channels,)) for x in exposure)
        except (TypeError, ValueError):
            raise InvalidInput(
                f"exposure: expected (gain, offset), each a number or {self.channels} numbers, got {exposure!r}"
            ) from None
        if not (np.all(np.isfinite(gain)) and np.all(np.isfinite(offset)) and np.all(gain > 0)):
            raise InvalidInput(f"exposure: expected a finite gain > 0 and a finite offset, got {exposure!r}")
        return gain.copy(), offset.copy()

    @staticmethod
    def _shape(shape, default):
        if shape is None:
            return tuple(default)
        try:
            h, w = (int(s) for s in shape)
        except (TypeError, ValueError):
            raise InvalidInput(f"shape: expected (height, width), got {shape!r}") from None
        if h < 1 or w < 1 or (h, w) != tuple(shape):
            raise InvalidInput(f"shape: expected two positive integers (height, width), got {shape!r}")
        return (h, w)

    def _allocate(self, threads):
        dev, (h, w) = self.device, self.shape
        if threads is None:
            threads = min(2, available())
        if threads not in (1, 2):
            raise InvalidInput(f"threads: expected 1 or 2, got {threads!r}")
        self.lanes = 2 if dev.is_cpu and threads == 2 else 1
        self.pixels = h * w
        self._k = kern = kernels.colour_kernels(self.channels)
        mat34d = kernels.transfer.mat34d
        # per frame: M^t and M^(t−1), view weights, gains and offsets; gathering, their inverses
        kinds, sizes = (mat34d, wp.float32, kern.vec, kernels.mat44d), (2, 2, 4, 2)
        kinds, sizes = (kinds, sizes) if self.resample == "gather" else (kinds[:3], sizes[:3])
        if dev.is_cpu:  # the kernels read the host buffers themselves
            self._host = [tuple(wp.zeros(n, dtype=k, device="cpu") for n, k in zip(sizes, kinds))]
            self._per_frame = self._host[0]
        else:
            self._host = [tuple(wp.zeros(n, dtype=k, device="cpu", pinned=True) for n, k in zip(sizes, kinds))
                          for _ in range(2)]  # fmt: skip
            self._per_frame = tuple(wp.zeros(n, dtype=k, device=dev) for n, k in zip(sizes, kinds))
        self._mats, self._weights, self._gains, *inverses = self._per_frame
        self._host_views = [tuple(a.numpy() for a in slot) for slot in self._host]
        self._copied = [None] * len(self._host)
        self._slot = 0
        self._zbuf = [wp.zeros(self.pixels, dtype=wp.float32, device=dev) for _ in range(self.lanes)]
        # splatting: the colour sums of each lane; gathering: one, written whole, and the inverse-depth
        # sums of each lane, cleared by gather_colour
        lanes = 1 if self.resample == "gather" else self.lanes
        self._acc = [wp.zeros(self.pixels, dtype=kern.vec, device=dev) for _ in range(lanes)]
        self._zacc = []
        if self.resample == "gather":
            self._kg = kernels.gather_kernels(self.channels)
            self._zacc = [wp.zeros(self.pixels, dtype=wp.vec2f, device=dev) for _ in range(self.lanes)]
        self._lens_out = lens_of(self.vignetting, self.shape)
        self._range = (0.5, 0.0, 255.0) if self.dtype == np.uint8 else (0.0, -3.0e38, 3.0e38)  # rounding, lo, hi
        # the sources of each lane: view i | view j, or the halves of view i, or all
        parts = [(k, 0, v["n"]) for k, v in enumerate(self._views)]
        if self.lanes == 1:
            lanes = [parts]
        elif len(parts) == 2:
            lanes = [[parts[0]], [parts[1]]]
        else:
            half = parts[0][2] // 2
            lanes = [[(0, 0, half)], [(0, half, parts[0][2])]]
        self._lanes = [[self._segment(lane, *part) for part in parts] for lane, parts in enumerate(lanes)]
        shapes = pyramid_shapes(self.shape)
        self._levels = shapes[1:] if len(shapes) > 1 else [(1, 1)]  # level 1 … 1 × 1
        self._pyramid = [wp.zeros(a * b, dtype=kern.vec, device=dev) for a, b in self._levels]
        self._reached = wp.zeros(len(self._pyramid[0]), dtype=wp.uint8, device=dev)
        out_shape = (*self.shape, self.channels) if self._channel_axis else self.shape
        self.output = wp.zeros(out_shape, dtype=IMAGE_DTYPES[self.dtype], device=dev)
        self._out = output_array(self.output, "output", self.shape, self.channels, self.dtype, dev)
        if self.resample == "gather":
            views = [[v["image"][0], v["mu"], v["conf"], v["shape"][1], v["shape"][0], v["lens"]] for v in self._views]
            self._gather_inputs = [*inverses, self._weights, self._gains, len(views), *views[0], *views[-1],
                                   self._range[2], self._lens_out, VISIBILITY, self._acc[0]]  # fmt: skip

    def _split(self, n):
        """Pixel ranges of a launch over pixels: halves on two CPU lanes (if worth a thread), else all."""
        return [(0, n)] if self.lanes == 1 or n < 4096 else [(0, n // 2), (n // 2, n)]

    def _segment(self, lane, view, a, b):
        """The launch inputs of pixels a … b − 1 of one view, on slices of its arrays."""
        (h, w), v, C = self.shape, self._views[view], self.channels
        u, v_, z, q = (x[a:b] for x in v["uvzq"])
        width = float(v["width"])
        transform = [v["mu"][a:b], v["conf"][a:b], self._mats, self._weights, view, float(a), width, 1.0 / width]
        seg = dict(count=b - a, transform=[*transform, float(w), float(h), u, v_, z, q],
                   depth=[u, v_, z, w, h, self._zbuf[lane]])  # fmt: skip
        if self.resample == "gather":
            seg["inverse_depth"] = [u, v_, z, q, w, h, self.z_tolerance, self._zbuf[0], self._zacc[lane]]
            return seg
        scaled = self.vignetting is not None
        top = self._range[2]  # the images' (and the output's) top: a channel there is clipped
        colour_args = [v["inv_v"][a:b] if scaled else v["inv_v"], int(scaled), top, self._lens_out, w, h,
                       self.z_tolerance, self._zbuf[0]]  # fmt: skip
        seg["colour"] = [u, v_, z, q, v["image"][0][C * a : C * b], self._gains, view, *colour_args, self._acc[lane]]
        return seg

    # ------------------------------------------------------------------ per frame

    def set_time(self, t, stream=None) -> None:
        """Write the matrices, view weights and exposures of one t (host work; on a GPU an
        asynchronous copy from one of two pinned slots, waiting only if the device is two
        frames behind). Views are weighted (1 − t, t), clipped to [0, 1]; one view: 1."""
        if np.ndim(t) != 0:
            raise InvalidInput(f"t: expected one value for one frame, got shape {np.shape(t)}")
        t = float(check_times(t)[0])
        mats = _frame_matrices(self._log, self._d, t)  # M^t, M^(t−1): [A | b]
        weights = [1.0, 0.0] if len(self._views) == 1 else [min(max(1.0 - t, 0.0), 1.0), min(max(t, 0.0), 1.0)]
        self._slot = (self._slot + 1) % len(self._host)
        if self._copied[self._slot] is not None:  # its previous copy must have read it
            wp.synchronize_event(self._copied[self._slot])
            self._copied[self._slot] = None
        m_host, w_host, g_host, *n_host = self._host_views[self._slot]
        m_host[:] = mats
        if n_host:  # gathering: [x; 1; μ] of each view back from the virtual view's [x; 1; z]
            n_host[0][:] = np.linalg.inv(
                np.concatenate([mats, np.broadcast_to([[[0.0, 0.0, 0.0, 1.0]]], (2, 1, 4))], 1)
            )
        w_host[:] = weights
        g_host[:] = 0.0
        g_host[0::2, :-1] = 1.0  # gains 1, offsets 0
        if self.exposure is not None:
            for k, (gain, offset) in enumerate(exposure_at(*self.exposure, t)):
                g_host[2 * k, :-1], g_host[2 * k + 1, :-1] = gain, offset
        self.t = float(t)
        if self.device.is_cpu:
            return
        for dst, src in zip(self._per_frame, self._host[self._slot]):
            wp.copy(dst, src, stream=stream)
        if not self.device.is_capturing:
            self._copied[self._slot] = (stream or wp.get_stream(self.device)).record_event()

    def render(self, t, out=None, *, stream=None):
        """:meth:`set_time` then :meth:`launch`; returns the output array."""
        self.set_time(t, stream)
        return self.launch(out, stream=stream)

    def launch(self, out=None, *, stream=None):
        """Enqueue one frame of the written t into ``out`` (an array of ``output``'s shape
        and dtype on the plan's device: Warp, PyTorch or DLPack, zero-copy) or ``output``.
        Returns ``out`` (or ``output``)."""
        flat = (
            self._out if out is None else output_array(out, "out", self.shape, self.channels, self.dtype, self.device)
        )
        if self.device.is_cpu:
            self._frame(flat)
        else:
            with wp.ScopedStream(stream) if stream is not None else contextlib.nullcontext():
                self._frame(flat)
        return self.output if out is None else out

    def _launch(self, kernel, dim, inputs):
        wp.launch(kernel, dim=min(dim, 1) if self._warm else dim, inputs=inputs, device=self.device)

    def _parallel(self, work, items) -> None:
        """``work(item)`` for each item: on two threads on the CPU unless capturing or warming."""
        if len(items) == 1 or self._warm or not self.device.is_cpu or self.device.is_capturing:
            for item in items:
                work(item)
            return
        for f in [_POOL.submit(work, item) for item in items]:
            f.result()

    def _frame(self, out) -> None:
        k = self._k

        def depth(lane):
            self._zbuf[lane].zero_()  # (the accumulators are cleared by normalise, their last reader)
            for seg in self._lanes[lane]:
                self._launch(kernels.transform_pixels, seg["count"], seg["transform"])
                self._launch(kernels.splat_depth, seg["count"], seg["depth"])

        def colour(lane):
            for seg in self._lanes[lane]:
                self._launch(k.splat_colour, seg["count"], seg["colour"])

        def inverse_depth(lane):
            for seg in self._lanes[lane]:
                self._launch(kernels.splat_inverse_depth, seg["count"], seg["inverse_depth"])

        lanes = list(range(self.lanes))
        self._parallel(depth, lanes)
        if self.lanes == 2:
            z0, z1 = self._zbuf
            merge = lambda r: self._launch(kernels.merge_depth, r[1] - r[0], [z0[r[0] : r[1]], z1[r[0] : r[1]]])  # noqa: E731
            self._parallel(merge, self._split(self.pixels))
        (h, w), (h1, w1), level1 = self.shape, self._levels[0], self._pyramid[0]
        if self.resample == "splat":
            self._parallel(colour, lanes)
            acc = [self._acc[0], self._acc[-1], self.lanes, w, h, w1]
        else:
            self._parallel(inverse_depth, lanes)
            self._over_pixels(self._kg.gather_colour, self.pixels, [self._zacc[0], self._zacc[-1], self.lanes, w],
                         self._gather_inputs)  # fmt: skip
            acc = [self._acc[0], self._acc[0], 1, w, h, w1]  # one accumulator, written whole
        offset, lo, hi = self._range
        self._over_pixels(k.normalise, len(level1), acc, [offset, lo, hi, self._lens_out, out, level1, self._reached])
        if not self.fill:
            return
        # push–pull: pull the reached pixels up the pyramid, push the filled levels down
        shapes, levels = self._levels, self._pyramid
        for i in range(1, len(levels)):
            (hf, wf), (hc, wc) = shapes[i - 1], shapes[i]
            self._over_pixels(k.pull, hc * wc, [levels[i - 1], wf, hf, wc], [levels[i]])
        for i in range(len(levels) - 1, 0, -1):
            (hf, wf), (hc, wc) = shapes[i - 1], shapes[i]
            self._over_pixels(k.push, hf * wf, [levels[i], wc, hc, wf], [levels[i - 1]])
        holes = [self._reached, level1, w1, h1, w]
        self._over_pixels(k.fill_holes, len(level1), holes, [offset, lo, hi, self._lens_out, out])

    def _over_pixels(self, kernel, n, before, after) -> None:
        """A launch over n pixels (each thread reads its own), split over the lanes' threads: inputs
        [*before, first, *after]."""
        ranges = self._split(n)
        self._parallel(lambda r: self._launch(kernel, r[1] - r[0], [*before, r[0], *after]), ranges)


def render_view(
    model, image_i, mu_i, t, *, image_j=None, mu_j=None, conf_i=None, conf_j=None, shape=None, fill: bool = True,
    device=None, exposure=None, vignetting=None, resample: str = RESAMPLE,
) -> np.ndarray:  # fmt: skip
    """The virtual view at t (or at each of K values of t) as NumPy image(s).

    Arguments as :class:`RenderPlan`; t : scalar or (K,) sequence. Returns an array of
    image_i's dtype, (out_h, out_w[, C]) for a scalar t, (K, out_h, out_w[, C]) for a
    sequence; grey images stay (H, W).
    """
    times = check_times(t)
    plan = RenderPlan(
        model, image_i, mu_i, conf_i=conf_i, image_j=image_j, mu_j=mu_j, conf_j=conf_j, shape=shape, fill=fill,
        device=device, exposure=exposure, vignetting=vignetting, resample=resample,
    )  # fmt: skip
    frames = np.stack([plan.render(tk).numpy().copy() for tk in times])  # .numpy() aliases the CPU output
    if np.ndim(t) == 0:
        return frames[0]
    return frames


__all__ = ["RESAMPLE", "RESAMPLING", "RenderPlan", "VISIBILITY", "Z_TOLERANCE", "check_frame_times", "render_view"]
