"""The ``vsynth`` command line: ``demo`` and ``synth``.

Invalid input or a degenerate configuration ends the run with one line on stderr naming the
key or the problem, exit status 2, and no output file.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from .errors import VSynthError
from .pipeline import METHODS, MOTIONS


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vsynth", description="View synthesis from two uncalibrated views (Canclini et al.)."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="the paper's synthetic setup at σ = 1 px, the four A∞ sources")
    demo.add_argument("--out", default="vsynth-demo", help="output folder for the CSV and PNG (default: %(default)s)")
    demo.add_argument("--trials", type=int, default=200, help="noise realisations (default: %(default)s)")
    demo.add_argument("--sigma", type=float, default=1.0, help="noise, pixels (default: %(default)s)")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--motion", choices=MOTIONS, default="closed", help="how D is obtained (default: %(default)s)")
    demo.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda (default: Warp's default)")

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
    synth.add_argument("--device", default=None, help="Warp device, e.g. cpu or cuda (default: Warp's default)")
    synth.add_argument("--dtype", choices=("float32", "float64"), default="float32", help="kernel storage precision")
    return parser


def _synth(args) -> None:
    from .pipeline import ViewSynthesis
    from .scenefile import load_scene, save_atomically

    scene = load_scene(args.scene)
    vs = ViewSynthesis.fit(scene.pop("x_i"), scene.pop("x_j"), method=args.method, motion=args.motion, **scene)
    t = np.asarray(args.t, dtype=np.float64)
    x_t = vs.transfer(t, device=args.device, dtype=args.dtype)
    save_atomically(
        args.out, t=t, x_t=x_t, mu=vs.mu, A_inf=vs.A_inf, M=vs.M, F=vs.F, e_ij=vs.e_ij, e_ji=vs.e_ji,
        epipole=vs.epipole, reference=vs.reference, method=vs.method, motion=vs.motion,
    )  # fmt: skip
    print(f"{args.out}: {len(t)} views × {x_t.shape[1]} points, method {vs.method}, D {vs.motion}")


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING  # no greeting, no module-load lines
    try:
        if args.command == "demo":
            from .demo import run_demo

            if args.trials < 1:
                raise VSynthError(f"--trials: expected a positive count, got {args.trials}")
            run_demo(
                args.out, trials=args.trials, sigma=args.sigma, seed=args.seed, motion=args.motion, device=args.device
            )
        else:
            _synth(args)
    except VSynthError as exc:
        print(f"vsynth: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
