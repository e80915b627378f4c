"""The ``vsynth`` command line: ``demo``, ``experiment``, ``real``, ``synth``, ``fit`` and ``render``.

Invalid input or a degenerate configuration ends the run with one line on stderr naming the
key or the option, exit status 2, and no output file; SIGINT and SIGTERM end it with one
line and status 130 / 143, temporaries removed (:mod:`vsynth.cliruntime`). Every option is
checked while the arguments are parsed, output paths included, before any work
(:mod:`vsynth.cliargs`).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from .cliargs import (
    MAX_SIGMA,
    MAX_TIMES,
    MAX_TRIALS,
    MAX_WORKERS,
    ArgumentParser,
    add_device_option,
    check_values,
    count,
    finite_float,
    output_dir,
    output_file,
    positive_float,
    seed,
)
from .cliruntime import run, start_warp
from .experiments import EXPERIMENTS
from .pipeline import METHODS, MOTIONS
from .splat import RESAMPLE, RESAMPLING


def _parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog="vsynth", description="View synthesis from two uncalibrated views (Canclini et al.).")
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="the paper's synthetic setup at σ = 1 px, the four A∞ sources")
    demo.add_argument("--out", type=output_dir("demo_rmse.csv", "demo_rmse.png"), default="vsynth-demo",
                      help="output folder for the CSV and PNG (default: %(default)s)")  # fmt: skip
    demo.add_argument("--trials", type=count(MAX_TRIALS), default=200, help="noise realisations (default: %(default)s)")
    demo.add_argument(
        "--sigma", type=positive_float(MAX_SIGMA), default=1.0, help="noise, pixels (default: %(default)s)"
    )
    demo.add_argument("--seed", type=seed, default=0)
    demo.add_argument("--motion", choices=MOTIONS, default="closed", help="how D is obtained (default: %(default)s)")
    add_device_option(demo)

    exp = sub.add_parser("experiment", help="the paper's experiments (fig6, fig7a, fig7b, fig9) and an outlier study")
    exp.add_argument("name", choices=EXPERIMENTS)
    exp.add_argument("--trials", type=count(MAX_TRIALS), default=1000,
                     help="noise realisations per level (default: %(default)s)")  # fmt: skip
    exp.add_argument("--seed", type=seed, default=0)
    exp.add_argument("--out", type=output_dir(), default="experiments", help="output folder (default: %(default)s)")
    exp.add_argument("--refine", action="store_true", help="also run the refined pipeline on the same observations")
    exp.add_argument("--workers", type=count(MAX_WORKERS), default=None, help="processes (default: one per core)")

    real = sub.add_parser("real", help="synthesise and evaluate on two views of a VGG Oxford multi-view set")
    real.add_argument("path", metavar="PATH", help="folder of the set (2D/, 3D/, images/)")
    real.add_argument("--views", nargs=2, required=True, metavar=("A", "B"))
    real.add_argument("-t", type=finite_float, default=0.5, help="virtual view to evaluate (default: %(default)s)")
    real.add_argument(
        "--planes", choices=("3d", "auto"), default="3d", help="segment planes from the 3D points or the images alone"
    )
    real.add_argument("--method", choices=("pln", "plnvp", "ppm"), default="pln")
    real.add_argument(
        "--refine", action=argparse.BooleanOptionalAction, default=True, help="refined estimation (default: on)"
    )
    real.add_argument(
        "--heldout", nargs="*", default=None, metavar="V", help="frames between A and B to synthesise and compare"
    )
    real.add_argument("--seed", type=seed, default=0)
    real.add_argument("--out", type=output_dir(), default=None, help="folder for the figure (default: none)")

    synth = sub.add_parser("synth", help="transfer the correspondences of SCENE.npz to the virtual views at T")
    synth.add_argument("scene", metavar="SCENE.npz")
    synth.add_argument(
        "-t", type=finite_float, nargs="+", required=True, metavar="T", help="values of t (0: view i, 1: view j)"
    )
    synth.add_argument("-o", "--out", type=output_file, required=True, metavar="OUT.npz")
    synth.add_argument(
        "--method", choices=METHODS, default=None, help="source of A∞ (default: the strongest the file supports)"
    )
    synth.add_argument("--motion", choices=MOTIONS, default="closed", help="how D is obtained (default: %(default)s)")
    add_device_option(synth)
    synth.add_argument("--dtype", choices=("float32", "float64"), default="float32", help="kernel storage precision")
    synth.add_argument("--refine", action="store_true", help="robust, maximum-likelihood estimation (for real data)")
    synth.add_argument(
        "--threshold", type=positive_float(), default=None, help="refine: inlier threshold, px (default: estimated)"
    )
    synth.add_argument(
        "--seed", type=seed, default=None, help="refine: seed of the random sampling (default: the file's, or 0)"
    )
    synth.add_argument("--points", default=None, metavar="PTS.npz",
                       help="transfer these correspondences (keys x_i, x_j) with the fitted model instead of its own")  # fmt: skip

    fit = sub.add_parser("fit", help="find the cues in two photographs and write the SCENE.npz that synth reads")
    fit.add_argument("image_i", metavar="IMAGE_I")
    fit.add_argument("image_j", metavar="IMAGE_J")
    fit.add_argument("-o", "--out", type=output_file, required=True, metavar="SCENE.npz")
    fit.add_argument("--report", type=output_dir("cues.png", "report.md"), default=None, metavar="DIR",
                     help="also write cues.png and report.md there")  # fmt: skip
    fit.add_argument("--max-error", type=positive_float(), default=None, metavar="PX",
                     help="largest predicted model RMSE of x(0.5), px (default: vsynth.confidence.MAX_ERROR_PX)")  # fmt: skip
    fit.add_argument("--methods", nargs="+", choices=("pln", "plnvp", "vp3"), default=None, help="sources of A∞ to try")
    fit.add_argument("--seed", type=seed, default=0)
    fit.add_argument("--no-guided", action="store_true",
                     help="fit to the first matches alone (default: matched again along their F's epipolar lines)")  # fmt: skip
    fit.add_argument("--workers", type=count(1024), default=None, metavar="N",
                     help="processes for the bootstrap (default: every available core; the same result for any N)")  # fmt: skip
    fit.add_argument("--quiet", action="store_true", help="no progress bars")

    render = sub.add_parser("render", help="the in-between images of two views as PNG frames (and a video)")
    render.add_argument("path", metavar="SET_DIR|SCENE.npz", help="a VGG Oxford set folder, or a scene file of synth")
    render.add_argument("--views", nargs=2, metavar=("A", "B"), help="a set: the two views")
    render.add_argument("--images", nargs=2, metavar=("IMAGE_I", "IMAGE_J"), help="a scene file: its two images")
    times = render.add_mutually_exclusive_group(required=True)
    times.add_argument("-t", type=finite_float, nargs="+", metavar="T", help="values of t (0: view i, 1: view j)")
    times.add_argument("--frames", type=count(MAX_TIMES), metavar="N", help="N values of t evenly spaced in [0, 1]")
    render.add_argument("-o", "--out", type=output_dir(), required=True, metavar="OUT_DIR",
                        help="folder of frame_0000.png, …")  # fmt: skip
    render.add_argument("--method", choices=METHODS, default=None,
                        help="source of A∞ (a set: pln, plnvp or ppm; default: the first that applies, else the "
                        "set's cameras)")  # fmt: skip
    render.add_argument("--planes", choices=("3d", "auto"), default=None, help="a set: planes as vsynth real")
    render.add_argument("--refine", action=argparse.BooleanOptionalAction, default=None,
                        help="refined estimation (default: on for a set; a scene file's own, else off)")  # fmt: skip
    render.add_argument("--dense", choices=("sweep", "dis", "flow"), default="sweep",
                        help="dense μ: the epipolar sweep matcher, OpenCV DIS, or --flow (default: %(default)s)")  # fmt: skip
    render.add_argument("--flow", default=None, metavar="FILE.npy", help="--dense flow: (H, W, 2) x_j − x_i")
    render.add_argument("--exposure", action=argparse.BooleanOptionalAction, default=True,
                        help="move the exposure from view i's to view j's with t and give the virtual view "
                        "the lens's vignetting, both fitted to the matched pixels (default: on)")  # fmt: skip
    render.add_argument("--resample", choices=RESAMPLING, default=RESAMPLE,
                        help="gather: each view sampled backwards at the splatted depth by a cubic; splat: "
                        "colours splatted forwards, bilinear (default: %(default)s)")  # fmt: skip
    render.add_argument("--video", type=output_file, default=None, metavar="FILE.mp4|FILE.gif",
                        help="also write a video")  # fmt: skip
    render.add_argument("--fps", type=positive_float(1000.0), default=10.0,
                        help="video frames per second (default: %(default)s)")  # fmt: skip
    render.add_argument("--seed", type=seed, default=None, help="refine: seed (default: a scene file's, or 0)")
    add_device_option(render)
    return parser


def _synth(args) -> None:
    from ._io import check_not_an_input
    from .dense import transfer_points
    from .pipeline import ViewSynthesis
    from .scenefile import fit_options, load_points, load_scene, require_finite_outputs, save_atomically

    t = np.asarray(check_values(args.t, "-t", MAX_TIMES), dtype=np.float64)
    check_not_an_input(args.out, "-o", (args.scene, args.points))
    scene = load_scene(args.scene)
    x_i, x_j = scene.pop("x_i"), scene.pop("x_j")
    method, options = fit_options(scene, method=args.method, refine=True if args.refine else None, seed=args.seed,
                                  threshold=args.threshold)  # the fit `vsynth fit` made, reproduced  # fmt: skip
    points = load_points(args.points) if args.points else None
    vs = ViewSynthesis.fit(x_i, x_j, method=method, motion=args.motion, **options, **scene)
    if points is None:
        p_i, mu = vs.x_i, vs.mu
    else:  # their own μ, from the correspondences corrected onto F in refine mode
        p_i, p_j = vs.correct(*points, args.device, dtype=np.float64) if vs.refine else points
        mu = vs.structure(p_i, p_j, args.device, dtype=np.float64)
    x_t = transfer_points(vs.M, p_i, mu, t, args.device, dtype=args.dtype)  # from the μ written (Eq. 29)
    arrays = dict(t=t, x_t=x_t, mu=mu, A_inf=vs.A_inf, M=vs.M, F=vs.F, e_ij=vs.e_ij, e_ji=vs.e_ji,
                  epipole=vs.epipole)  # fmt: skip
    require_finite_outputs(arrays)
    save_atomically(args.out, **arrays, reference=vs.reference, method=vs.method, motion=vs.motion, inliers=vs.inliers)
    refined = ", refined" if vs.refine else ""
    print(f"{args.out}: {len(t)} views × {x_t.shape[1]} points, method {vs.method}, D {vs.motion}{refined}")


def _fit(args, argv) -> None:
    from ._io import check_not_an_input, staged_paths
    from .confidence import MAX_ERROR_PX
    from .features import load_pair
    from .fitreport import scene_arrays, write_report
    from .frontend import METHODS, from_images

    check_not_an_input(args.out, "-o", (args.image_i, args.image_j))  # (--report, a folder, cannot be one)
    images = load_pair(args.image_i, args.image_j)  # decoded once, for the fit and the report
    vs, cues = from_images(
        *images, seed=args.seed, methods=tuple(args.methods or METHODS),
        max_error=MAX_ERROR_PX if args.max_error is None else args.max_error,
        progress=not args.quiet and sys.stderr.isatty(), workers=args.workers, guided=not args.no_guided,
    )  # fmt: skip
    with staged_paths() as stage:  # SCENE.npz and the report appear together at the end, or nothing does
        with open(stage(args.out), "wb") as f:
            np.savez(f, **scene_arrays(vs, cues))
        if args.report:
            write_report(args.report, *images, cues, command=_command(argv), stage=stage)
    a = cues.choice.assessment
    print(f"{args.out}: {len(cues.matches)} matches, {len(cues.planes)} planes, {len(cues.vanishing)} vanishing points; "
          f"{cues.choice.description.split(' [')[0]}; predicted RMSE of x(0.5) {a.predicted_rmse:.2f} px "
          f"(model {a.model_rmse:.2f} px)")  # fmt: skip


def _command(argv) -> str:
    """The command line as given: ``argv`` of :func:`main`, else the process's."""
    return "vsynth " + " ".join(sys.argv[1:] if argv is None else argv)


def _demo(args) -> None:
    from .demo import run_demo

    run_demo(args.out, trials=args.trials, sigma=args.sigma, seed=args.seed, motion=args.motion, device=args.device,
             progress=sys.stderr.isatty())  # fmt: skip


def _experiment(args, argv) -> None:
    from .experiments import run_experiment

    print(run_experiment(args.name, trials=args.trials, seed=args.seed, out=args.out, refine=args.refine,
                         workers=args.workers, command=_command(argv), progress=sys.stderr.isatty()))  # fmt: skip


def _real(args) -> None:
    from .real import run_real

    print(run_real(args.path, *args.views, t=args.t, planes=args.planes, method=args.method, refine=args.refine,
                   seed=args.seed, heldout=args.heldout, out=args.out))  # fmt: skip


def _render(args) -> None:
    from .render_cmd import run_render

    print(run_render(args))


COMMANDS = {"demo": _demo, "real": _real, "synth": _synth, "render": _render}
#: The commands that record their command line (given ``main``'s argv).
RECORDING = {"experiment": _experiment, "fit": _fit}


def main(argv=None) -> int:
    """Run ``vsynth`` with ``argv`` (default ``sys.argv[1:]``) → the exit status."""

    def body() -> None:
        args = _parser().parse_args(argv)
        from threadpoolctl import threadpool_limits

        threadpool_limits(1, user_api="blas")  # small matrices: BLAS threads only cost (2.6× measured)
        args.device = start_warp(getattr(args, "device", None))
        if args.command in RECORDING:
            RECORDING[args.command](args, argv)
        else:
            COMMANDS[args.command](args)

    return run(body)


if __name__ == "__main__":
    sys.exit(main())
