"""Generate docs/real-data.md and its figures: ``python docs/real_data_report.py [DATA]``.

Runs ``vsynth.real.evaluate_pair`` on the VGG Oxford sets found under DATA (default
../shared/data) for the pairs below, with the refined estimation, planes from the 3D points
and from the images alone, methods pln and plnvp, t = 0.5; and the held-out frames of the
corridor's 000-004 walk.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np
import warp as wp
from threadpoolctl import threadpool_limits

from vsynth import ViewSynthesis, VSynthError
from vsynth.conventions import apply_homography, normalizing_similarity
from vsynth.datasets import VGGSet
from vsynth.fundamental import epipoles_from_fundamental
from vsynth.homography import homography_from_fundamental
from vsynth.infinite import infinite_homography_from_cameras
from vsynth.real import SEGMENTATION_ATTEMPTS, evaluate_pair, format_evaluation, ground_truth, plot_pair
from vsynth.refine import refine_fundamental
from vsynth.robust import fundamental_matrix_msac
from vsynth.vanishing import vanishing_line_sine

PAIRS = {
    "oxford_corridor": [("000", "002"), ("000", "004"), ("000", "006"), ("002", "006")],
    "oxford_model_house": [("000", "002"), ("000", "004")],
    "oxford_merton1": [("001", "002"), ("001", "003"), ("002", "003")],
    "oxford_merton2": [("001", "002"), ("001", "003"), ("002", "003")],
    "oxford_merton3": [("001", "002"), ("001", "003"), ("002", "003")],
    "oxford_library": [("001", "002"), ("001", "003"), ("002", "003")],
    "oxford_wadham": [("001", "002"), ("001", "003"), ("002", "004")],
}


# The corridor's planes as SOURCE.md selects them (frame of the files): normal, offset range.
# Used only to say which surfaces the automatic planes are, and for the hand-picked pairs.
_A0, _A1, _A2 = np.array([0.006, -0.992, -0.128]), np.array([0.989, -0.012, -0.146]), np.array([0.021, -0.139, 0.990])
SOURCE_PLANES = {"floor": (_A0, 6.75, 7.3), "ceiling": (_A0, -4.6, -4.0), "right wall": (_A1, -1.7, -1.1),
                 "left wall": (_A1, 5.1, 6.1), "pillar face": (_A2, -16.4, -15.8), "far end": (_A2, -28.3, -27.3)}  # fmt: skip


def source_labels(data: VGGSet, ids) -> np.ndarray:
    names = np.array(["—"] + list(SOURCE_PLANES), dtype=object)
    label = np.zeros(len(ids), int)
    for k, (normal, lo, hi) in enumerate(SOURCE_PLANES.values(), start=1):
        s = data.points3d[ids] @ normal
        label[(s > lo) & (s < hi)] = k
    return names[label]


def corridor_target_details(path: str, target) -> list[str]:
    """What the automatic planes are, the target over seeds, and SOURCE.md's pairs by hand."""
    data = VGGSet(path)
    corr = data.correspondences("000", "004")
    surface = source_labels(data, corr.ids)
    _, fig = evaluate_pair(path, "000", "004", planes="auto", method="pln", refine=True)
    out = ["", "Planes the image-only segmentation found, and the SOURCE.md surfaces their points lie on:", "",
           "| plane | points | vanishing points on its vanishing line | SOURCE.md surfaces (points) | used |",
           "|---|---|---|---|---|"]  # fmt: skip
    for label, n, orientation in target.planes:
        names, counts = np.unique(surface[fig["labels"] == label], return_counts=True)
        parts = ", ".join(f"{a} {c}" for a, c in sorted(zip(names, counts), key=lambda x: -x[1]))
        used = "yes" if any(label in p for p in target.pairs) else ""
        out.append(f"| {label} | {n} | {orientation} | {parts} | {used} |")
    results = []
    for seed in range(10):
        ev, _ = evaluate_pair(path, "000", "004", planes="auto", method="pln", refine=True, seed=seed)
        results.append(ev.rmse)
    got = [r for r in results if r is not None]
    out += ["", f"Over seeds 0-9 (the random sampling of F, planes and vanishing points; up to {SEGMENTATION_ATTEMPTS} segmentations each): {len(got)} of 10 give a result, "
            f"{sum(r < 0.5 for r in got)} under 0.5 px; RMSE " + ", ".join("n/a" if r is None else f"{r:.3f}" for r in results) + "."]  # fmt: skip
    out += ["", "SOURCE.md's planes picked by hand (its offset ranges; the same refined pln):", "",
            "| parallel pairs | RMSE | median | 95th pct | result |", "|---|---|---|---|---|"]  # fmt: skip
    names = list(SOURCE_PLANES)
    labels = np.array([names.index(x) if x in names else -1 for x in surface])
    truth = ground_truth(data.metric_cameras[0], data.metric_cameras[4], data.metric_points[corr.ids], [0.5])[0]
    for title, pairs in (("walls; pillar face ∥ far end (the issue's)", [("right wall", "left wall"), ("pillar face", "far end")]),
                         ("floor ∥ ceiling; pillar face ∥ far end", [("floor", "ceiling"), ("pillar face", "far end")]),
                         ("all three", [("floor", "ceiling"), ("pillar face", "far end"), ("right wall", "left wall")])):  # fmt: skip
        parallel = [(names.index(a), names.index(b)) for a, b in pairs]
        try:
            vs = ViewSynthesis.fit(corr.x_a, corr.x_b, method="pln", plane=labels, parallel=parallel, refine=True)
        except VSynthError as exc:
            out.append(f"| {title} | | | | {exc} |")
            continue
        d = np.linalg.norm(vs.transfer(0.5, dtype=np.float64)[0] - truth, axis=1)
        out.append(f"| {title} | {np.sqrt(np.mean(d**2)):.3f} | {np.median(d):.3f} | {np.percentile(d, 95):.3f} | |")
    # why the walls are the weak pair: their homographies under the cameras' A∞
    F = refine_fundamental(
        fundamental_matrix_msac(corr.x_a, corr.x_b, np.random.default_rng(0)).model, corr.x_a, corr.x_b
    )
    _, e = epipoles_from_fundamental(F)
    A = infinite_homography_from_cameras(data.metric_cameras[0], data.metric_cameras[4])
    T = normalizing_similarity(corr.x_a, corr.x_b)
    H = {k: homography_from_fundamental(F, e, corr.x_a[labels == k], corr.x_b[labels == k]) for k in range(len(names))}
    wall = corr.x_a[labels == 2]
    wall_rms = np.sqrt(np.mean(np.sum((apply_homography(H[2], wall) - corr.x_b[labels == 2]) ** 2, axis=1)))
    sines = ", ".join(
        f"{names[a]} ∥ {names[b]} {vanishing_line_sine(A, H[a], H[b], e, T):.3f}" for a, b in ((0, 1), (4, 5), (2, 3))
    )
    out += ["", f"(Plane labels in the messages: {', '.join(f'{k} = {n}' for k, n in enumerate(names))}.) Under the A∞ of "
            f"the camera matrices the vanishing lines of each pair's two F-compatible homographies are apart by (sine): "
            f"{sines}. The right wall's {len(wall)} corners lie in a {np.ptp(wall[:, 0]):.0f}-pixel-wide strip at a "
            f"grazing angle and miss their own homography by {wall_rms:.2f} px RMS: the walls pair is the weak one, and the "
            "automatic planes do without it.", ""]  # fmt: skip
    return out


def main(data: str) -> None:
    wp.config.log_level = wp.LOG_WARNING
    threadpool_limits(1, user_api="blas")
    here = os.path.dirname(os.path.abspath(__file__))
    figures = os.path.join(here, "real-data")
    os.makedirs(figures, exist_ok=True)
    for old in os.listdir(figures):
        os.remove(os.path.join(figures, old))
    rows, logs = [], []
    started = time.time()
    for name, pairs in PAIRS.items():
        path = os.path.join(data, name)
        if not os.path.isdir(path):
            continue
        for a, b in pairs:
            figure = f"{name}_{a}-{b}.png"  # one figure per pair: its best-ranked result below
            done = {}
            for planes in ("3d", "auto"):
                for method in ("pln", "plnvp"):
                    heldout = (
                        ["001", "002", "003"]
                        if (name, a, b, planes, method) == ("oxford_corridor", "000", "004", "auto", "pln")
                        else None
                    )
                    ev, fig = evaluate_pair(path, a, b, planes=planes, method=method, refine=True, heldout=heldout)
                    logs.append(format_evaluation(ev))
                    done[(planes, method)] = (ev, fig)
                    rows.append((ev, figure))
                    print(logs[-1].splitlines()[0], "→", "n/a" if ev.rmse is None else f"{ev.rmse:.3f} px", flush=True)
            ranked = [done[k] for k in (("auto", "pln"), ("3d", "pln"), ("auto", "plnvp"), ("3d", "plnvp"))]
            ev, fig = next(((e, f) for e, f in ranked if e.rmse is not None), ranked[2])
            plot_pair(os.path.join(figures, figure), ev, fig, dpi=60)
    lines = ["# Real photographs: the VGG Oxford multi-view sets", "",
             f"Generated by `python docs/real_data_report.py` ({time.time() - started:.0f} s on this repository's CPU "
             "machine). Refined estimation; t = 0.5; ground truth by Eq. 22 from the given cameras (made metric) and "
             "3D points, over all points seen in both views. `ppm` is A∞ from the camera matrices: the floor of what "
             "a better A∞ could give. \"n/a\": the method does not apply (the reason is in the log below).", "",
             "| sequence | views | # points | t | planes | method | RMSE (px) | median | 95th pct | ppm RMSE | ppm median | pairs used |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for ev, _figure in rows:
        value = lambda v: "n/a" if v is None else f"{v:.3f}"  # noqa: E731
        lines.append(f"| {ev.set_name} | {ev.views[0]}-{ev.views[1]} | {ev.n_points} | {ev.t:g} | {ev.planes_mode} | {ev.method} | "
                     f"{value(ev.rmse)} | {value(ev.median)} | {value(ev.p95)} | {ev.floor['rmse']:.3f} | {ev.floor['median']:.3f} | "
                     f"{ev.pairs or '—'} |")  # fmt: skip
    corridor = {(ev.views, ev.planes_mode, ev.method): ev for ev, _ in rows if ev.set_name == "oxford_corridor"}
    target = corridor.get((("000", "004"), "auto", "pln"))
    if target is not None:
        got = "n/a — " + target.note if target.rmse is None else f"{target.rmse:.3f} px"
        lines += ["", "## The corridor target (000-004, two automatically found parallel pairs, refined, t = 0.5)", "",
                  f"- pln with planes from the images alone: {got}",
                  f"- A∞ from the camera matrices, beside it: RMSE {target.floor['rmse']:.3f} px, median "
                  f"{target.floor['median']:.3f}, 95th percentile {target.floor['p95']:.3f}"]  # fmt: skip
        lines += corridor_target_details(os.path.join(data, "oxford_corridor"), target)
        for key in ((("000", "004"), "3d", "pln"), (("000", "004"), "3d", "plnvp"), (("000", "004"), "auto", "plnvp")):
            ev = corridor.get(key)
            if ev is not None:
                value = (
                    "n/a"
                    if ev.rmse is None
                    else f"RMSE {ev.rmse:.3f} px, median {ev.median:.3f}, 95th percentile {ev.p95:.3f}"
                )
                lines.append(
                    f"- {key[2]} with planes from {'the 3D points' if key[1] == '3d' else 'the images'}: {value}"
                )
    held = [ev for ev, _ in rows if ev.heldout]
    if held:
        lines += ["", "## Held-out frames of the corridor walk (000 → 004)", "",
                  "| frame | t (camera centre along the path) | corners | synthesised RMSE | with A∞ from cameras | floor: ideal camera on the path |",
                  "|---|---|---|---|---|---|"]  # fmt: skip
        for h in held[0].heldout:
            s = "n/a" if h["method"] is None else f"{h['method'][0]:.3f} (median {h['method'][1]:.3f})"
            lines.append(f"| {h['view']} | {h['t']:.3f} | {h['n']} | {s} | {h['ppm'][0]:.3f} (median {h['ppm'][1]:.3f}) | "
                         f"{h['ideal'][0]:.3f} (median {h['ideal'][1]:.3f}) |")  # fmt: skip
    lines += ["", "## Figures", ""]
    lines += [
        f"![{f}](real-data/{f})" for f in dict.fromkeys(f for _, f in rows) if os.path.exists(os.path.join(figures, f))
    ]
    lines += ["", "## Log", "", "```"] + logs + ["```", ""]
    with open(os.path.join(here, "real-data.md"), "w") as f:
        f.write("\n".join(lines))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data"))
