"""Dense μ on VGG Corridor 000–004: left–right consistency and VGG's own corners.

``python docs/dense_report.py [--set PATH] [--views 000 004] [--configs ...]``

The model is fitted as ``vsynth real PATH --views A B`` fits it (two parallel pairs of planes
from the 3D points, refined; :func:`vsynth.real.evaluate_pair`), and, beside it, from the
set's cameras (``ppm``, refined). For each model and matcher configuration it prints the
fraction of pixels that pass the left–right check in each view, and how far the μ of VGG's
own corner correspondences (Eq. 11 from the corners themselves) are from the dense field at
those pixels: the distance in view j between the corner's transfer with its own μ and with
the dense μ (nearest pixel) — the fraction beyond 3 px, over all corners (completed field)
and over those at consistent pixels. The issue's prototype (ZNCC sweep, no aggregation):
43 % / 67 % consistent, 3.3 % of the corners beyond 3 px; DIS flow: 24 %, 17 %.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from vsynth.datasets import VGGSet
from vsynth.fields import dense_structure
from vsynth.matching import SweepParameters
from vsynth.pipeline import ViewSynthesis
from vsynth.real import evaluate_pair
from vsynth.twins import relative_affine_structure

DEFAULT = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "oxford_corridor")
CONFIGS = {
    "sweep": SweepParameters(),
    "sweep-4paths": SweepParameters(directions=4),
    "sweep-8paths": SweepParameters(directions=8),
    "sweep-coarse-to-fine": SweepParameters(max_planes=128),
    "dis": None,
}


def corner_distances(model, x_i, x_j, mu_field) -> np.ndarray:
    """|transfer with the corner's own μ − transfer with the dense μ| in px, per corner."""
    A, e = model.A_inf, model.epipole
    mu_c = relative_affine_structure(A, e, x_i, x_j)  # Eq. 11 from the corners
    H, W = mu_field.shape
    r = np.clip(np.round(x_i[:, 1]).astype(int), 0, H - 1)
    c = np.clip(np.round(x_i[:, 0]).astype(int), 0, W - 1)
    y = np.column_stack([x_i, np.ones(len(x_i))]) @ A.T

    def transfer(mu):
        return (y[:, :2] + mu[:, None] * e[:2]) / (y[:, 2:] + mu[:, None] * e[2])

    return np.linalg.norm(transfer(mu_field[r, c].astype(np.float64)) - transfer(mu_c), axis=1), (r, c)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", default=DEFAULT)
    parser.add_argument("--views", nargs=2, default=("000", "004"))
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    parser.add_argument("--models", nargs="+", default=["pln", "ppm"], choices=["pln", "ppm"])
    args = parser.parse_args(argv)
    data = VGGSet(args.set)
    a, b = args.views
    image_i, image_j = data.image(a), data.image(b)
    corr = data.correspondences(a, b)
    models = {}
    if "pln" in args.models:
        ev, fig = evaluate_pair(args.set, a, b, method="pln")  # as `vsynth real` fits it
        models["pln"] = fig["model"]
        if fig["model"] is None:
            print(f"  vsynth real (pln): {ev.note}; it reports A∞ from the cameras (ppm) instead")
    if "ppm" in args.models:
        P = data.metric_cameras
        models["ppm"] = ViewSynthesis.fit(corr.x_a, corr.x_b, method="ppm", P_i=P[data.index(a)], P_j=P[data.index(b)],
                                          refine=True, seed=0)  # fmt: skip
    print(f"{data.name} {a}–{b}: {len(corr.ids)} corner correspondences, images {image_i.shape}")
    for mname, model in models.items():
        if model is None:
            continue
        for cname in args.configs:
            params = CONFIGS[cname]
            method = "dis" if params is None else "sweep"
            t = time.perf_counter()
            out = dense_structure(model, image_i, image_j, method=method, sweep=params, device="cpu")
            seconds = time.perf_counter() - t
            d, (r, c) = corner_distances(model, corr.x_a, corr.x_b, out.mu_i)
            consistent = out.matched_i[r, c]
            if method == "sweep":  # the left–right check itself: within 1 px after the round trip
                lr_i, lr_j = (
                    float(np.mean((e >= 0) & (e <= 1.0))) for e in (out.info["lr_error_i"], out.info["lr_error_j"])
                )
            else:  # forward–backward (and epipolar) consistency of the flow
                lr_i, lr_j = (float(np.mean(out.info[k] > 0)) for k in ("match_confidence_i", "match_confidence_j"))
            kept_i, kept_j = float(np.mean(out.matched_i)), float(np.mean(out.matched_j))
            print(f"  model {mname}, {cname}: left–right consistent {lr_i:.1%} / {lr_j:.1%} (kept as matched "
                  f"{kept_i:.1%} / {kept_j:.1%}); corners > 3 px off: {np.mean(d > 3):.1%} of all {len(d)}, "
                  f"{np.mean(d[consistent] > 3):.1%} of the {int(consistent.sum())} at matched pixels; "
                  f"median {np.median(d):.2f} px; {seconds:.1f} s with completion")  # fmt: skip


if __name__ == "__main__":
    main()
