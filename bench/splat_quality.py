"""Quality of the image renderer against the ray-cast ground truth (``vsynth.groundtruth``).

``python -m bench.splat_quality [--size 512 384] [--setups corridor_3.7 corridor_7.4 cube]
[--tolerances 0.01 0.02 0.05 0.1] [--resample gather splat]``

For each set-up, the exact μ fields of both views (``TexturedPair.view_synthesis``) and the
renderer's frames at t ∈ {0.25, 0.5, 0.75} against the ray-cast view of the path's camera
at t (Eq. 22): PSNR (RGB in [0, 1]) over the whole image and over the pixels seen in both
views, for several soft z-buffer tolerances, from view i alone, each way of taking the
colours (``RenderPlan(resample=...)``: gathered, splatted), and for a linear morph — the
same splat (the float64 twin) with every pixel moved along the straight line between its
exact positions in the two views, occlusions ordered by the exact depth at t.
"""

from __future__ import annotations

import argparse

import numpy as np

from vsynth import splat_twins
from vsynth.groundtruth import corridor_pair, cube_pair
from vsynth.splat import RESAMPLING, Z_TOLERANCE, RenderPlan

TIMES = (0.25, 0.5, 0.75)
SETUPS = {
    "corridor_3.7": lambda size: corridor_pair(3.7, size),
    "corridor_7.4": lambda size: corridor_pair(7.4, size),
    "cube": lambda size: cube_pair(size),
}


def psnr(a, b, mask=None) -> float:
    e = ((np.asarray(a, np.float64) - b) ** 2).mean(-1)
    return float(10 * np.log10(1.0 / (e.mean() if mask is None else e[mask].mean())))


def linear_morph(pair, t: float, tolerance: float) -> np.ndarray:
    """Both views splatted along straight lines between their exact positions (the twin)."""
    w, h = pair.size
    grid = np.stack(np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float)), -1).reshape(-1, 2)
    depth_row = pair.camera(t)[2]
    sources = []
    for view, other, weight, s in ((pair.view_i, pair.x_i2j, 1 - t, t), (pair.view_j, pair.x_j2i, t, 1 - t)):
        x = (1 - s) * grid + s * other.reshape(-1, 2)
        X = view.points.reshape(-1, 3)
        z = 1.0 / (X @ depth_row[:3] + depth_row[3])  # exact inverse depth at t
        sources.append((x[:, 0], x[:, 1], z, np.full(h * w, weight), view.image.reshape(h * w, 3)))
    return splat_twins.render(sources, (h, w), tolerance, True, np.float64)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.splat_quality", description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, nargs=2, default=[512, 384], metavar=("W", "H"))
    parser.add_argument("--setups", nargs="+", default=list(SETUPS), choices=list(SETUPS))
    parser.add_argument("--tolerances", type=float, nargs="+", default=sorted({0.01, Z_TOLERANCE, 0.05, 0.1}))
    parser.add_argument("--resample", nargs="+", choices=RESAMPLING, default=list(RESAMPLING))
    args = parser.parse_args(argv)
    for name in args.setups:
        pair = SETUPS[name](tuple(args.size))
        exact = pair.view_synthesis()
        mu_i, mu_j = exact.mu_i.astype(np.float32), exact.mu_j.astype(np.float32)
        truth = {}
        for t in TIMES:
            view = pair.render_at(t)
            seen = pair.correspondences(view, pair.P_i)[1] & pair.correspondences(view, pair.P_j)[1]
            truth[t] = (view.image, seen)
        print(f"{name} {args.size[0]}×{args.size[1]}: PSNR dB, whole image / pixels seen in both views")
        print(f"  {'':30s} " + "  ".join(f"{f't = {t}':>13s}" for t in TIMES))

        def row(label, frames, truth=truth):
            cells = [
                f"{psnr(frames[t], truth[t][0]):5.2f} / {psnr(frames[t], truth[t][0], truth[t][1]):5.2f}" for t in TIMES
            ]
            print(f"  {label:30s} " + "  ".join(cells))

        for resample in args.resample:
            for tol in args.tolerances:
                plan = RenderPlan(exact.fit, pair.view_i.image, mu_i, image_j=pair.view_j.image, mu_j=mu_j,
                                  z_tolerance=tol, resample=resample)  # fmt: skip
                row(f"{resample}, two views, z_tolerance {tol:g}", {t: plan.render(t).numpy().copy() for t in TIMES})
            plan = RenderPlan(exact.fit, pair.view_i.image, mu_i, resample=resample)
            row(f"{resample}, view i alone", {t: plan.render(t).numpy().copy() for t in TIMES})
        row("linear morph, two views", {t: linear_morph(pair, t, Z_TOLERANCE) for t in TIMES})


if __name__ == "__main__":
    main()
