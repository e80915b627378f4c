"""``vsynth render``: the in-between images of two views as PNG frames (and a video).

``vsynth render SET_DIR --views A B -t T [T ...] -o OUT_DIR`` (a VGG Oxford set) or
``vsynth render SCENE.npz --images IMAGE_I IMAGE_J -t T [T ...] -o OUT_DIR`` (a scene file of
``vsynth synth``); ``--frames N`` instead of ``-t``: N values evenly spaced in [0, 1].

1. The model. A set: fitted as ``vsynth real`` fits it (:func:`vsynth.real.evaluate_pair`,
   ``--method``, ``--planes``); without ``--method`` the first of ``pln``, ``plnvp`` that
   applies, else A∞ from the set's cameras (``ppm``), said in one line on stderr. A scene
   file: :meth:`vsynth.ViewSynthesis.fit` on its keys, as ``vsynth synth``.
2. Dense μ of both views (:func:`vsynth.dense_structure`, ``--dense sweep|dis|flow``,
   ``--flow FILE.npy`` of x_j − x_i for ``flow``), completed.
3. One :class:`vsynth.RenderPlan` over both views; one frame per t, in the order given:
   ``OUT_DIR/frame_0000.png`` …, image i's size and channels, 8-bit (blank border rows and
   columns, entirely 0 or broken, take no part: :func:`blank_border`); the exposure moves from view
   i's to view j's with t and the lens's vignetting is taken off the views and given to the
   virtual one (:func:`vsynth.exposure.estimate_exposure` on the matched pixels, said on
   stderr; ``--no-exposure``: neither); each view's colours sampled backwards at the depth the
   z-buffer finds (``--resample gather``, the default) or splatted forwards (``splat``);
   ``--video`` adds an
   .mp4 (ffmpeg, H.264; odd sizes padded to even by the encoder's block size) or a .gif.

Nothing half-written: the output folder and the video are checked before any work
(:func:`check_outputs`: OUT_DIR writable, none of this run's frame names a directory, no
``frame_NNNN.png`` of an earlier, longer run in it — refused, not removed — and the video a
writable file; OUT_DIR and the video also at parse time on the command line); the frames are
staged beside OUT_DIR and moved in one by one at the end (:func:`vsynth._io.staged_outputs`),
then the video, written to a temporary, is renamed (:func:`vsynth._io.atomic_path`); any
failure or interrupt before the moves removes them all. Bad input (an
unreadable image, images of different channels, correspondences outside the images, a flow
of the wrong shape, an unwritable output) raises :class:`~vsynth.errors.InvalidInput`
naming it; :mod:`vsynth.cliruntime` makes it one line and exit status 2. Images are read by
:func:`vsynth.imagefile.read_image` (grey files stay grey, colour ones become RGB).
"""

from __future__ import annotations

import contextlib
import os
import re
import sys

import numpy as np

from ._checks import check_times
from ._io import atomic_path, check_not_an_input, check_output_dir, check_output_file, staged_outputs
from .errors import DegenerateConfiguration, InvalidInput
from .splat import RESAMPLE

VIDEO_EXTENSIONS = (".mp4", ".gif")
SET_METHODS = ("pln", "plnvp", "ppm")  # vsynth real's; without --method tried in this order
FRAME_NAME = re.compile(r"frame_[0-9]+\.png")  # a frame of a run, this one's or an earlier one's


def frame_times(t=None, frames: int | None = None) -> np.ndarray:
    """The values of t: as given (``t``), or ``frames`` evenly spaced in [0, 1] → (K,) float64."""
    if (t is None) == (frames is None):
        raise InvalidInput("-t/--frames: give the values of t or a number of frames, not both")
    if frames is not None:
        if int(frames) != frames or frames < 1:
            raise InvalidInput(f"--frames: expected a positive count, got {frames!r}")
        return np.linspace(0.0, 1.0, int(frames))
    return check_times(t, "-t")


def read_image(path: str, name: str) -> np.ndarray:
    """An image file → uint8 (H, W) for a grey file, (H, W, 3) RGB for a colour one
    (:func:`vsynth.imagefile.read_image`: its checks and its messages naming ``name``)."""
    from PIL import Image

    from .imagefile import _MODES
    from .imagefile import read_image as read

    grey = False
    with contextlib.suppress(Exception):  # an unreadable file: read() says why
        with Image.open(path) as img:
            grey = _MODES.get(img.mode) == "grey"
    return read(path, name, grey=grey)


def frame_names(count: int) -> list[str]:
    """The names of ``count`` frames in OUT_DIR: ``frame_0000.png`` …"""
    return [f"frame_{k:04d}.png" for k in range(count)]


def check_outputs(out_dir: str, video: str | None, frames: int = 0) -> list[str]:
    """OUT_DIR: a folder that exists or can be created, writable, where none of the names of
    ``frames`` frames is a directory or special file, and holding no ``frame_NNNN.png`` this
    run would not write (an earlier, longer run's: a mix of two runs); the video: a writable
    .mp4 or .gif file. Creates nothing → the frame names."""
    names = frame_names(frames)
    check_output_dir(out_dir, "-o", names)
    if os.path.isdir(out_dir):
        stale = sorted(set(n for n in os.listdir(out_dir) if FRAME_NAME.fullmatch(n)) - set(names))
        if stale:
            raise InvalidInput(
                f"-o: {out_dir} holds {len(stale)} frame(s) this run would not write ({stale[0]}"
                f"{' …' if len(stale) > 1 else ''}: an earlier run's); remove them or choose another folder"
            )
    if video is not None:
        if os.path.splitext(video)[1].lower() not in VIDEO_EXTENSIONS:
            raise InvalidInput(f"--video: expected a .mp4 or .gif file, got {video!r}")
        check_output_file(video, "--video")
    return names


def set_image(data, view: str) -> np.ndarray:
    """The image of a view of a :class:`vsynth.datasets.VGGSet` as :func:`read_image` reads it
    (grey or RGB); InvalidInput naming ``--views`` where the set has none."""
    path = data.image_path(view)
    if path is None:
        raise InvalidInput(f"--views: the set has no image of view {view!r} in {os.path.join(data.path, 'images')}")
    return read_image(path, f"image of view {view}")


def fit_set(set_dir: str, a: str, b: str, *, method=None, planes="3d", refine=True, seed=0):
    """The model of views a, b of a VGG set as ``vsynth real`` fits it → (model, method, note).

    Without ``method``: pln, then plnvp, then the set's cameras (ppm); ``note`` says which
    source gave A∞ and why the others did not apply (one line)."""
    from .real import evaluate_pair

    tried = []
    for m in (method,) if method else SET_METHODS:
        ev, fig = evaluate_pair(set_dir, a, b, planes=planes, method=m, refine=refine, seed=seed)
        if fig["model"] is not None:
            refined = ", refined" if refine else ""
            why = f" ({'; '.join(tried)})" if tried else ""
            what = {"pln": "two pairs of parallel planes", "plnvp": "a parallel pair and a vanishing point",
                    "ppm": "the set's cameras"}[m]  # fmt: skip
            return fig["model"], m, f"model: A∞ from {what} ({m}{refined}){why}"
        tried.append(f"{m} does not apply: {ev.note}".replace("\n", " "))
    raise DegenerateConfiguration(f"--method {method}: {'; '.join(tried)}")


def fit_scene(scene_path: str, shape_i, shape_j, *, method=None, refine=None, seed=None):
    """The model of a SCENE.npz whose correspondences must lie in images of these (H, W) → model;
    ``method``, ``refine``, ``seed``: the scene's own (``vsynth fit`` writes them; else the
    strongest method, not refined, seed 0) where None (:func:`vsynth.scenefile.fit_options`)."""
    from .pipeline import ViewSynthesis
    from .scenefile import fit_options, load_scene

    scene = load_scene(scene_path)
    x_i, x_j = scene.pop("x_i"), scene.pop("x_j")
    for x, shape, key, image in ((x_i, shape_i, "x_i", "IMAGE_I"), (x_j, shape_j, "x_j", "IMAGE_J")):
        x = np.asarray(x, np.float64)
        if x.ndim == 2 and x.shape[1] == 2 and np.isfinite(x).all() and len(x):
            h, w = shape
            outside = (x[:, 0] < -0.5) | (x[:, 0] > w - 0.5) | (x[:, 1] < -0.5) | (x[:, 1] > h - 0.5)
            if outside.any():
                lo, hi = x.min(axis=0), x.max(axis=0)
                raise InvalidInput(
                    f"{key}: {int(outside.sum())} of {len(x)} correspondences lie outside {image} ({w}×{h} px): "
                    f"u in [{lo[0]:.1f}, {hi[0]:.1f}], v in [{lo[1]:.1f}, {hi[1]:.1f}]; the scene and the image "
                    "sizes disagree"
                )
    method, options = fit_options(scene, method=method, refine=refine, seed=seed)
    return ViewSynthesis.fit(x_i, x_j, method=method, **options, **scene)


#: A border line (row or column) that is not entirely 0 still carries no image when its mean
#: absolute difference from the next line inward exceeds DEAD_LINE_FACTOR times that line's
#: own difference from the one after it, plus DEAD_LINE_FLOOR of the image's value range: a
#: digitiser's broken line (VGG Corridor: column 0 correlates −0.16 with column 1, where
#: neighbouring columns correlate 0.995; the last column is at half the brightness of the one
#: before). At most MAX_DEAD_LINES such lines from each edge, after the lines of zeros.
DEAD_LINE_FACTOR, DEAD_LINE_FLOOR, MAX_DEAD_LINES = 4.0, 0.01, 4


def blank_border(image) -> np.ndarray:
    """The rows and columns at the edges of an image that carry no image → (H, W) bool:
    entirely 0 (a frame grabber's blank lines: VGG Corridor's last two rows), then, inward,
    up to :data:`MAX_DEAD_LINES` lines unlike their neighbours (:data:`DEAD_LINE_FACTOR`:
    its first and last columns). Their pixels take no part in a frame (else they splat a
    seam across the in-between views) nor in the scores of docs/images_report.py."""
    a = np.asarray(image)
    grey = a.astype(np.float64) if a.ndim == 2 else a.mean(axis=2, dtype=np.float64)  # (no float64 copy of C)
    zero = (a == 0) if a.ndim == 2 else np.all(a == 0, axis=2)
    floor = DEAD_LINE_FLOOR * float(grey.max() - grey.min())
    out = np.zeros(zero.shape, bool)
    for axis in (0, 1):
        lines = np.all(zero, axis=1 - axis)  # per row (axis 0) or column (axis 1)
        n = len(lines)
        for edge in (1, -1):  # from the first line inward, then from the last
            order = np.arange(n) if edge == 1 else np.arange(n)[::-1]
            k = int(np.argmin(lines[order])) if not lines.all() else n  # the lines of zeros
            dead = 0
            while k + 2 < n and dead < MAX_DEAD_LINES:
                l0, l1, l2 = (np.take(grey, order[k + d], axis=axis) for d in range(3))
                if not np.mean(np.abs(l0 - l1)) > DEAD_LINE_FACTOR * np.mean(np.abs(l1 - l2)) + floor:
                    break
                k, dead = k + 1, dead + 1
            sl = [slice(None), slice(None)]
            sl[axis] = order[:k]
            out[tuple(sl)] = True
    return out


def _video_writer(path: str, fps: float):
    import imageio.v2 as iio2

    if path.lower().endswith(".gif"):
        return iio2.get_writer(path, mode="I", duration=1000.0 / fps, loop=0)
    return iio2.get_writer(path, fps=fps, codec="libx264", macro_block_size=2, ffmpeg_log_level="error")


def fit_exposure(model, image_i, image_j, dense, *, fit_vignetting: bool = True):
    """The exposure and vignetting ``vsynth render`` applies: :func:`vsynth.exposure.estimate_exposure`
    on the matched pixels of view i off its blank border (:func:`blank_border`)."""
    from .exposure import estimate_exposure

    return estimate_exposure(model, image_i, image_j, dense.mu_i, dense.matched_i & ~blank_border(image_i),
                             fit_vignetting=fit_vignetting)  # fmt: skip


def off_border(conf, image) -> np.ndarray:
    """A view's confidence as ``vsynth render`` splats it: float32, 0 on the image's blank
    border (:func:`blank_border`), whose pixels take no part."""
    return np.where(blank_border(image), 0.0, conf).astype(np.float32)


def render_frames(model, image_i, image_j, dense, times, out_dir: str, *, video=None, fps: float = 10.0,
                  device=None, progress: bool = True, exposure=None, resample: str = RESAMPLE) -> list[str]:  # fmt: skip
    """Render and write one frame per t (see the module docstring) → the frame paths.
    ``exposure``: a :class:`vsynth.exposure.Exposure` of view j against view i (its exposure
    and vignetting), or None; ``resample``: :class:`vsynth.RenderPlan`'s."""
    import imageio.v3 as iio
    from tqdm import tqdm

    from .splat import RenderPlan

    conf_i, conf_j = off_border(dense.conf_i, image_i), off_border(dense.conf_j, image_j)
    options = {} if exposure is None else exposure.options()
    plan = RenderPlan(model, image_i, dense.mu_i, conf_i=conf_i, image_j=image_j, mu_j=dense.mu_j, conf_j=conf_j,
                      device=device, resample=resample, **options)  # fmt: skip
    names = check_outputs(out_dir, video, len(times))  # (again: run_render checked before the fit)
    with contextlib.ExitStack() as stack:  # contexts close last in, first out:
        video_path = stack.enter_context(atomic_path(video)) if video is not None else None  # renamed last,
        stage = stack.enter_context(staged_outputs(out_dir))  # after the frames moved into OUT_DIR;
        writer = None
        if video is not None:
            writer = _video_writer(video_path, fps)
            stack.callback(writer.close)  # closed first; any failure removes the frames and the video
        for name, t in zip(names, tqdm(times, desc="vsynth render", unit="frame", disable=None if progress else True)):
            frame = plan.render(float(t)).numpy()  # (H, W[, C]) uint8, aliases the plan's output
            iio.imwrite(stage(name), frame, extension=".png")
            if writer is not None:
                writer.append_data(frame if frame.ndim == 3 else np.repeat(frame[..., None], 3, axis=2))
    return [os.path.join(out_dir, n) for n in names]


def run_render(args) -> str:
    """``vsynth render`` on parsed arguments → the summary line (stdout); notes go to stderr."""
    from .cliargs import MAX_TIMES, check_values
    from .fields import dense_structure
    from .splat import check_frame_times

    times = frame_times(None if args.t is None else check_values(args.t, "-t", MAX_TIMES), args.frames)
    check_outputs(args.out, args.video, len(times))
    if args.video is not None:
        check_not_an_input(args.video, "--video", (args.path, *(args.images or ()), args.flow))
    if not (np.isfinite(args.fps) and args.fps > 0):
        raise InvalidInput(f"--fps: expected a positive number, got {args.fps!r}")
    if args.dense != "flow" and args.flow is not None:
        raise InvalidInput(f"--flow: given with --dense {args.dense}; use --dense flow")
    if args.dense == "flow" and args.flow is None:
        raise InvalidInput("--dense flow: needs --flow FILE.npy (x_j − x_i, (H, W, 2))")
    if not os.path.exists(args.path):
        raise InvalidInput(f"{args.path}: no such file or folder (a VGG set folder or a SCENE.npz)")
    if os.path.isdir(args.path):
        from .datasets import VGGSet

        if args.views is None or args.images is not None:
            raise InvalidInput(f"{args.path}: a VGG set folder takes --views A B (not --images)")
        if args.method is not None and args.method not in SET_METHODS:
            raise InvalidInput(f"--method: a VGG set takes one of {SET_METHODS}, got {args.method!r}")
        data = VGGSet(args.path)
        image_i, image_j = (set_image(data, v) for v in args.views)
        names = tuple(f"the image of view {v}" for v in args.views)
    else:
        if args.images is None or args.views is not None:
            raise InvalidInput(f"{args.path}: a scene file takes --images IMAGE_I IMAGE_J (not --views)")
        if args.planes is not None:
            raise InvalidInput("--planes: only for a VGG set folder")
        names = ("IMAGE_I", "IMAGE_J")
        image_i, image_j = (read_image(p, n) for p, n in zip(args.images, names))
    c_i, c_j = (1 if a.ndim == 2 else a.shape[2] for a in (image_i, image_j))
    if c_i != c_j:
        raise InvalidInput(f"{names[1]}: {c_j} channel(s), expected {c_i} like {names[0]}")
    if args.dense == "dis" and image_i.shape[:2] != image_j.shape[:2]:  # (before the fit, not after it)
        (h_i, w_i), (h_j, w_j) = image_i.shape[:2], image_j.shape[:2]
        raise InvalidInput(f"{names[1]}: {w_j}×{h_j} pixels, {names[0]} {w_i}×{h_i}: --dense dis needs one size")
    flow = None
    if args.dense == "flow":
        from .flowstructure import load_flow

        flow = load_flow(args.flow, "--flow", image_i.shape[:2])
    if os.path.isdir(args.path):
        refine = True if args.refine is None else args.refine  # vsynth real's default
        model, _, note = fit_set(args.path, *args.views, method=args.method, planes=args.planes or "3d",
                                 refine=refine, seed=args.seed or 0)  # fmt: skip
        print(f"vsynth: {note}", file=sys.stderr)
    else:
        model = fit_scene(args.path, image_i.shape[:2], image_j.shape[:2], method=args.method, refine=args.refine,
                          seed=args.seed)  # (the scene's own fit, as vsynth synth; else not refined)  # fmt: skip
    check_frame_times(model, times, "-t")  # M^t of every t, before the matching
    dense = dense_structure(model, image_i, image_j, method=args.dense, flow=flow, device=args.device)
    exposure = None
    if args.exposure:
        exposure = fit_exposure(model, image_i, image_j, dense)
        print(f"vsynth: {exposure.note}", file=sys.stderr)
    paths = render_frames(model, image_i, image_j, dense, times, args.out, video=args.video, fps=args.fps,
                          device=args.device, exposure=exposure, resample=args.resample)  # fmt: skip
    h, w = image_i.shape[:2]
    video = f" and {args.video}" if args.video else ""
    return (f"{args.out}: {len(paths)} frame(s) {w}×{h}, {c_i} channel(s){video}; A∞ {model.method}, dense "
            f"{args.dense}: {np.mean(dense.matched_i):.0%} / {np.mean(dense.matched_j):.0%} of the pixels matched")  # fmt: skip


__all__ = [
    "blank_border",
    "check_outputs",
    "fit_exposure",
    "fit_scene",
    "fit_set",
    "frame_names",
    "frame_times",
    "off_border",
    "read_image",
    "render_frames",
    "run_render",
    "set_image",
]
