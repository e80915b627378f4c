"""Quality of the splatting renderer against exact ray-cast images of a planar corridor.

``python -m bench.splat_quality [--size 512x384] [--degrees 3.7] [--forward 0.35] [--roll 0]``

The corridor of ``tests/planar_scene.py`` (walls, floor, ceiling, end wall, two pillars;
smooth procedural textures, 3×3 super-sampled) seen by view i, by view j (stepped forward
and sideways, turned by ``--degrees``) and by the ground-truth camera of the path at t
(Eq. 22). With the exact μ fields of both views, the renderer's frame at t ∈ {0.25, 0.5,
0.75} is compared with the ground truth (PSNR, colour in [0, 1], over the whole image and
over a 2 px band around depth edges), for several soft z-buffer tolerances, from view i
alone, and against a linear morph: the same splat (the float64 twin) with every pixel
moved along the straight line between its exact positions in the two views.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
from scipy.ndimage import binary_dilation

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tests"))

from planar_scene import corridor, project, raycast  # noqa: E402

from vsynth import splat_twins  # noqa: E402
from vsynth.splat import Z_TOLERANCE, RenderPlan  # noqa: E402

TIMES = (0.25, 0.5, 0.75)


def psnr(a, b, mask=None) -> float:
    e = ((np.asarray(a, np.float64) - b) ** 2).mean(-1)
    return float(10 * np.log10(1.0 / (e.mean() if mask is None else e[mask].mean())))


def depth_edges(P, X) -> np.ndarray:
    """Pixels within 2 px of a jump of more than 10 % in inverse depth."""
    iz = 1.0 / (np.concatenate([X, np.ones((*X.shape[:2], 1))], -1) @ P[2])
    jx, jy = np.abs(np.log(iz[:, 1:] / iz[:, :-1])) > 0.1, np.abs(np.log(iz[1:] / iz[:-1])) > 0.1
    edge = np.zeros(iz.shape, bool)
    edge[:, 1:] |= jx
    edge[:, :-1] |= jx
    edge[1:] |= jy
    edge[:-1] |= jy
    return binary_dilation(edge, iterations=2)


def linear_morph(scene, t, views, tolerance):
    """The twin's splat of both views with straight-line motion between exact positions,
    occlusions ordered by the exact inverse depth of the path's camera."""
    h, w = scene.shape
    c, r = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    grid = np.stack([c.ravel(), r.ravel()], 1)
    P_t = scene.camera(t)
    sources = []
    for (image, X, P_other), weight in zip(views, (1 - t, t)):
        other = project(P_other, X)
        x = (1 - t) * grid + t * other if P_other is scene.P_j else t * grid + (1 - t) * other
        z = 1.0 / (np.concatenate([X.reshape(-1, 3), np.ones((h * w, 1))], 1) @ P_t[2])
        sources.append((x[:, 0], x[:, 1], z, np.full(h * w, weight), image.reshape(h * w, -1)))
    return splat_twins.render(sources, scene.shape, tolerance, True, np.float64)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.splat_quality", description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="512x384", help="WIDTHxHEIGHT")
    parser.add_argument("--degrees", type=float, default=3.7)
    parser.add_argument("--forward", type=float, default=0.35)
    parser.add_argument("--roll", type=float, default=0.0)
    parser.add_argument("--tolerances", type=float, nargs="+", default=[0.01, 0.02, Z_TOLERANCE, 0.1])
    args = parser.parse_args(argv)
    w, h = (int(s) for s in args.size.lower().split("x"))
    scene = corridor((h, w), args.degrees, args.forward, args.roll)
    model = scene.fit(np.random.default_rng(0))
    (img_i, X_i), (img_j, X_j) = (raycast(P, scene.shape, scene.rects, 3) for P in (scene.P_i, scene.P_j))
    mu_i, mu_j = scene.mu(model, X_i, "i"), scene.mu(model, X_j, "j")
    flow = project(scene.P_j, X_i) - np.stack(np.meshgrid(np.arange(w), np.arange(h)), -1).reshape(-1, 2)
    truth = {}
    for t in TIMES:
        image, X = raycast(scene.camera(t), scene.shape, scene.rects, 3)
        truth[t] = (image, depth_edges(scene.camera(t), X))
    print(
        f"corridor {w}×{h}, view j turned {args.degrees}°, stepped {args.forward} forward, rolled {args.roll}°; "
        f"flow up to {np.abs(flow).max():.0f} px; depth-edge band {truth[0.5][1].mean():.1%} of the pixels"
    )
    print(f"  {'renderer':34s} " + " ".join(f"t={t:<4} edges " for t in TIMES))

    def row(name, frames):
        cells = [f"{psnr(frames[t], truth[t][0]):5.2f} {psnr(frames[t], truth[t][0], truth[t][1]):5.2f}" for t in TIMES]
        print(f"  {name:34s} " + "  ".join(cells) + "  dB")

    for tol in args.tolerances:
        plan = RenderPlan(model, img_i, mu_i, image_j=img_j, mu_j=mu_j, z_tolerance=tol)
        row(f"two views, z_tolerance {tol:g}", {t: plan.render(t).numpy().copy() for t in TIMES})
    plan = RenderPlan(model, img_i, mu_i)
    row("view i alone", {t: plan.render(t).numpy().copy() for t in TIMES})
    views = ((img_i, X_i, scene.P_j), (img_j, X_j, scene.P_i))
    row("linear morph, two views", {t: linear_morph(scene, t, views, Z_TOLERANCE) for t in TIMES})


if __name__ == "__main__":
    main()
