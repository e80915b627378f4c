"""The ``vsynth`` command line: ``demo``, ``experiment``, ``real``, ``synth`` and ``fit``.

Invalid input or a degenerate configuration ends the run with one line on stderr naming the
key or the problem, exit status 2, and no output file.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from .errors import VSynthError
from .experiments import EXPERIMENTS
from .pipeline import METHODS, MOTIONS


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vsynth", description="View synthesis from two uncalibrated views (Canclini et al.)."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    device_help = "Warp device, e.g. cpu or cuda (default: Warp's default)"

    demo = sub.add_parser("demo", help="the paper's synthetic setup at σ = 1 px, the four A∞ sources")
    demo.add_argument("--out", default="vsynth-demo", help="output folder for the CSV and PNG (default: %(default)s)")
    demo.add_argument("--trials", type=int, default=200, help="noise realisations (default: %(default)s)")
    demo.add_argument("--sigma", type=float, default=1.0, help="noise, pixels (default: %(default)s)")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--motion", choices=MOTIONS, default="closed", help="how D is obtained (default: %(default)s)")
    demo.add_argument("--device", default=None, help=device_help)

    exp = sub.add_parser("experiment", help="the paper's experiments (fig6, fig7a, fig7b, fig9) and an outlier study")
    exp.add_argument("name", choices=EXPERIMENTS)
    exp.add_argument("--trials", type=int, default=1000, help="noise realisations per level (default: %(default)s)")
    exp.add_argument("--seed", type=int, default=0)
    exp.add_argument("--out", default="experiments", help="output folder (default: %(default)s)")
    exp.add_argument("--refine", action="store_true", help="also run the refined pipeline on the same observations")
    exp.add_argument("--workers", type=int, default=None, help="processes (default: one per core)")

    real = sub.add_parser("real", help="synthesise and evaluate on two views of a VGG Oxford multi-view set")
    real.add_argument("path", metavar="PATH", help="folder of the set (2D/, 3D/, images/)")
    real.add_argument("--views", nargs=2, required=True, metavar=("A", "B"))
    real.add_argument("-t", type=float, default=0.5, help="virtual view to evaluate (default: %(default)s)")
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
    real.add_argument("--seed", type=int, default=0)
    real.add_argument("--out", default=None, help="folder for the figure (default: none)")

    synth = sub.add_parser("synth", help="transfer the correspondences of SCENE.npz to the virtual views at T")
    synth.add_argument("scene", metavar="SCENE.npz")
    synth.add_argument(
        "-t", type=float, nargs="+", required=True, metavar="T", help="values of t (0: view i, 1: view j)"
    )
    synth.add_argument("-o", "--out", required=True, metavar="OUT.npz")
    synth.add_argument(
        "--method", choices=METHODS, default=None, help="source of A∞ (default: the strongest the file supports)"
    )
    synth.add_argument("--motion", choices=MOTIONS, default="closed", help="how D is obtained (default: %(default)s)")
    synth.add_argument("--device", default=None, help=device_help)
    synth.add_argument("--dtype", choices=("float32", "float64"), default="float32", help="kernel storage precision")
    synth.add_argument("--refine", action="store_true", help="robust, maximum-likelihood estimation (for real data)")
    synth.add_argument(
        "--threshold", type=float, default=None, help="refine: inlier threshold, px (default: estimated)"
    )
    synth.add_argument(
        "--seed", type=int, default=None, help="refine: seed of the random sampling (default: the file's, or 0)"
    )
    synth.add_argument("--points", default=None, metavar="PTS.npz",
                       help="transfer these correspondences (keys x_i, x_j) with the fitted model instead of its own")  # fmt: skip

    fit = sub.add_parser("fit", help="find the cues in two photographs and write the SCENE.npz that synth reads")
    fit.add_argument("image_i", metavar="IMAGE_I")
    fit.add_argument("image_j", metavar="IMAGE_J")
    fit.add_argument("-o", "--out", required=True, metavar="SCENE.npz")
    fit.add_argument("--report", default=None, metavar="DIR", help="also write cues.png and report.md there")
    fit.add_argument("--max-error", type=float, default=None, metavar="PX",
                     help="largest predicted model RMSE of x(0.5), px (default: vsynth.confidence.MAX_ERROR_PX)")  # fmt: skip
    fit.add_argument("--methods", nargs="+", choices=("pln", "plnvp", "vp3"), default=None, help="sources of A∞ to try")
    fit.add_argument("--seed", type=int, default=0)
    fit.add_argument("--quiet", action="store_true", help="no progress bars")
    return parser


def _synth(args) -> None:
    from .pipeline import ViewSynthesis
    from .scenefile import load_scene, save_atomically

    scene = load_scene(args.scene)
    x_i, x_j = scene.pop("x_i"), scene.pop("x_j")
    method = args.method or scene.pop("method", None)
    scene.pop("method", None)
    seed = scene.pop("seed", 0) if args.seed is None else args.seed
    scene.pop("seed", None)
    refine = args.refine or bool(scene.pop("refine", False))
    scene.pop("refine", None)
    options = dict(refine=True, threshold=args.threshold, seed=seed) if refine else {}
    points = _load_points(args.points) if args.points else None
    vs = ViewSynthesis.fit(x_i, x_j, method=method, motion=args.motion, **options, **scene)
    t = np.asarray(args.t, dtype=np.float64)
    if points is None:
        x_t, mu = vs.transfer(t, device=args.device, dtype=args.dtype), vs.mu
    else:  # their own μ, from the correspondences corrected onto F in refine mode
        p_i, p_j = vs.correct(*points, args.device, dtype=np.float64) if vs.refine else points
        mu = vs.structure(p_i, p_j, args.device, dtype=np.float64)
        x_t = vs.transfer(t, *points, device=args.device, dtype=args.dtype)
    save_atomically(
        args.out, t=t, x_t=x_t, mu=mu, A_inf=vs.A_inf, M=vs.M, F=vs.F, e_ij=vs.e_ij, e_ji=vs.e_ji,
        epipole=vs.epipole, reference=vs.reference, method=vs.method, motion=vs.motion, inliers=vs.inliers,
    )  # fmt: skip
    refined = ", refined" if vs.refine else ""
    print(f"{args.out}: {len(t)} views × {x_t.shape[1]} points, method {vs.method}, D {vs.motion}{refined}")


def _load_points(path: str):
    """x_i, x_j of PTS.npz (N, 2) each, checked."""
    import zipfile

    from ._checks import check_correspondences
    from .errors import InvalidInput

    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise InvalidInput(f"--points: {path}: no such file") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise InvalidInput(f"--points: {path}: not a readable .npz file without pickled objects ({exc})") from None
    for key in ("x_i", "x_j"):
        if key not in arrays:
            raise InvalidInput(f"--points: {path}: missing key '{key}'")
    return check_correspondences(arrays["x_i"], arrays["x_j"], names=("--points x_i", "--points x_j"))


def _fit(args) -> None:
    from .confidence import MAX_ERROR_PX
    from .fitreport import scene_arrays, write_report
    from .frontend import METHODS, from_images
    from .scenefile import save_atomically

    vs, cues = from_images(
        args.image_i, args.image_j, seed=args.seed, methods=tuple(args.methods or METHODS),
        max_error=MAX_ERROR_PX if args.max_error is None else args.max_error, progress=not args.quiet and sys.stderr.isatty(),
    )  # fmt: skip
    save_atomically(args.out, **scene_arrays(vs, cues))
    if args.report:
        write_report(args.report, args.image_i, args.image_j, cues, fit=vs, command="vsynth " + " ".join(sys.argv[1:]))
    a = cues.choice.assessment
    print(f"{args.out}: {len(cues.matches)} matches, {len(cues.planes)} planes, {len(cues.vanishing)} vanishing points; "
          f"{cues.choice.description.split(' [')[0]}; predicted RMSE of x(0.5) {a.predicted_rmse:.2f} px "
          f"(model {a.model_rmse:.2f} px)")  # fmt: skip


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    import warp as wp
    from threadpoolctl import threadpool_limits

    threadpool_limits(1, user_api="blas")  # small matrices: BLAS threads only cost (2.6× measured)
    wp.config.log_level = wp.LOG_WARNING  # no greeting, no module-load lines
    try:
        if getattr(args, "trials", 1) < 1:
            raise VSynthError(f"--trials: expected a positive count, got {args.trials}")
        if args.command == "demo":
            from .demo import run_demo

            run_demo(
                args.out, trials=args.trials, sigma=args.sigma, seed=args.seed, motion=args.motion, device=args.device
            )
        elif args.command == "experiment":
            from .experiments import run_experiment

            command = "vsynth " + " ".join(sys.argv[1:] if argv is None else argv)
            text = run_experiment(
                args.name, trials=args.trials, seed=args.seed, out=args.out, refine=args.refine,
                workers=args.workers, command=command,
            )  # fmt: skip
            print(text)
        elif args.command == "real":
            from .real import run_real

            print(run_real(args.path, *args.views, t=args.t, planes=args.planes, method=args.method, refine=args.refine,
                           seed=args.seed, heldout=args.heldout, out=args.out))  # fmt: skip
        elif args.command == "fit":
            _fit(args)
        else:
            _synth(args)
    except VSynthError as exc:
        print(f"vsynth: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
