"""Generate docs/photos-only.md and its figures: ``python docs/photos_only_report.py [DATA]``.

Every VGG Oxford pair below whose set has images (under DATA, default ../shared/data) is
fitted from its two images alone (:func:`vsynth.from_images`, defaults); VGG's own
correspondences of the pair are then transferred with the fitted model to t = 0.5 and scored
against Eq. 22 from the given cameras (``vsynth.real.ground_truth``), beside the camera
floor (A∞ from the cameras, fitted on VGG's correspondences, as ``vsynth real`` does). A
refused fit is scored too (``refuse=False``), to show what the refusal kept out. Synthetic
rows: the textured room of :mod:`vsynth.texscene` and the ray-cast corridor and cube of
:mod:`vsynth.groundtruth`, scored on their exact correspondences (floor 0). Then: the
correlation of predicted and measured errors, where the time goes on one 512 × 512 pair, and
what the corridor's lens distortion costs.
"""

from __future__ import annotations

import glob
import os
import sys
import time

import numpy as np
import warp as wp
from threadpoolctl import threadpool_limits

from vsynth import ViewSynthesis, VSynthError, from_images
from vsynth.choice import BORDERLINE_ABOVE, BORDERLINE_BELOW, BORDERLINE_FACTOR, SCREEN_REPLICATES
from vsynth.confidence import BOUND_Z, BREAKDOWN_FACTOR, MAX_ERROR_PX, MU_NEIGHBOUR_RATIO, MU_NEIGHBOURS, REPLICATES
from vsynth.conventions import homogeneous
from vsynth.datasets import VGGSet
from vsynth.frontplanes import MAX_AXIS_RATIO
from vsynth.real import ground_truth
from vsynth.robust import sampson_distances
from vsynth.workers import available

HERE = os.path.dirname(os.path.abspath(__file__))
PAIRS = {  # the issue's nine, then further pairs of the same sets
    "oxford_corridor": [("000", "002"), ("000", "004"), ("000", "006"), ("002", "006"), ("004", "008"), ("006", "010")],
    "oxford_model_house": [("000", "002"), ("000", "004"), ("002", "004")],
    "oxford_merton1": [("001", "002"), ("001", "003"), ("002", "003")],
}
ISSUE_PAIRS = (
    {("oxford_corridor", a) for a in ("000-002", "000-004", "000-006", "002-006")}
    | {("oxford_model_house", a) for a in ("000-002", "000-004")}
    | {("oxford_merton1", a) for a in ("001-002", "001-003", "002-003")}
)


def _stats(d):
    return float(np.sqrt(np.mean(d**2))), float(np.median(d)), float(np.percentile(d, 95))


def _fit(image_i, image_j):
    """from_images, refused fits kept (flagged); (fit, cues, error text or None, seconds)."""
    t0 = time.perf_counter()
    try:
        fit, cues = from_images(image_i, image_j, refuse=False)
        return fit, cues, None, time.perf_counter() - t0
    except VSynthError as exc:
        return None, getattr(exc, "cues", None), str(exc), time.perf_counter() - t0


def _row(name, views, n, fit, cues, error, seconds, x_i, x_j, truth, floor):
    row = dict(set=name, views=views, n=n, seconds=seconds, floor=floor, error=error)
    row["tolerance"] = max(2 * floor[0], floor[0] + 0.5)
    row["issue"] = (name, views) in ISSUE_PAIRS
    if fit is None:
        row.update(method="—", verdict="no fit", reason=error)
        return row
    c = cues.choice
    x_t = fit.transfer([0.5], x_i, x_j, dtype=np.float64)[0]
    row["measured"] = _stats(np.linalg.norm(x_t - truth, axis=1))
    model, total = c.assessment.predict(fit, x_i, x_j)
    row["predicted"] = float(np.sqrt(np.mean(total**2)))
    row["predicted_model"] = float(np.sqrt(np.mean(model**2)))
    row["own_model"] = c.assessment.model_rmse
    row["method"] = c.description.split(" [")[0]
    row["verdict"] = "accepted" if c.passed else "refused"
    row["reason"] = c.reason
    return row


def vgg_pairs(data: str):
    """Each pair of PAIRS whose set has images: (set, (a, b), image paths, VGG's
    correspondences, their Eq. 22 truth at t = 0.5, the camera floor (RMSE, median, 95th))."""
    for name, pairs in PAIRS.items():
        path = os.path.join(data, name)
        if not os.path.isdir(os.path.join(path, "images")):
            continue
        s = VGGSet(path)
        for a, b in pairs:
            images = [glob.glob(os.path.join(path, "images", f"{s.prefix}{v}.*"))[0] for v in (a, b)]
            corr = s.correspondences(a, b)
            P_a, P_b = s.metric_cameras[s.index(a)], s.metric_cameras[s.index(b)]
            truth = ground_truth(P_a, P_b, s.metric_points[corr.ids], [0.5])[0]
            cam = ViewSynthesis.fit(corr.x_a, corr.x_b, method="ppm", P_i=P_a, P_j=P_b, refine=True)
            floor = _stats(np.linalg.norm(cam.transfer(0.5, dtype=np.float64)[0] - truth, axis=1))
            yield name, (a, b), images, corr, truth, floor


def vgg_rows(data: str) -> list[dict]:
    rows = []
    for name, (a, b), images, corr, truth, floor in vgg_pairs(data):
        fit, cues, error, seconds = _fit(*images)
        row = _row(name, f"{a}-{b}", len(corr.ids), fit, cues, error, seconds, corr.x_a, corr.x_b, truth, floor)
        rows.append(row)
        print(_line(row), flush=True)
        if fit is not None and (name, a, b) == ("oxford_corridor", "000", "004"):
            from vsynth.fitreport import write_report

            write_report(os.path.join(HERE, "photos-only", "corridor_000-004"), *images, cues,
                         command="vsynth fit bt.000.pgm bt.004.pgm -o scene.npz --report corridor_000-004", dpi=72)  # fmt: skip
    return rows


def synthetic_rows() -> list[dict]:
    from vsynth.groundtruth import corridor_pair, cube_pair, path_camera
    from vsynth.texscene import render_room

    rows = []
    room = render_room()
    sc = room.scene
    x_i, x_j = sc.project(sc.points, sc.P_i), sc.project(sc.points, sc.P_j)
    fit, cues, error, seconds = _fit(room.image_i, room.image_j)
    rows.append(_row("texscene room", "i-j", len(x_i), fit, cues, error, seconds, x_i, x_j, sc.ground_truth([0.5])[0],
                     (0.0, 0.0, 0.0)))  # fmt: skip
    print(_line(rows[-1]), flush=True)
    for label, make in (("ray-cast corridor 3.7°", lambda: corridor_pair()), ("ray-cast corridor 7.4°", lambda: corridor_pair(7.4)),
                        ("ray-cast paper cube", lambda: cube_pair())):  # fmt: skip
        pair = make()
        images = [(np.clip(v.image, 0, 1) * 255).round().astype(np.uint8) for v in (pair.view_i, pair.view_j)]
        H, W = pair.visible_i2j.shape
        r, c = (g.ravel() for g in np.mgrid[4:H:8, 4:W:8])
        seen = pair.visible_i2j[r, c]
        r, c = r[seen], c[seen]
        x_i, x_j = np.column_stack([c, r]).astype(np.float64), pair.x_i2j[r, c]
        y = homogeneous(pair.view_i.points[r, c]) @ path_camera(pair.P_i, pair.P_j, 0.5)[0].T
        fit, cues, error, seconds = _fit(*images)
        rows.append(
            _row(label, "i-j", len(x_i), fit, cues, error, seconds, x_i, x_j, y[:, :2] / y[:, 2:], (0.0, 0.0, 0.0))
        )
        print(_line(rows[-1]), flush=True)
    return rows


def threshold_sensitivity(data: str, rows: list) -> list[str]:
    """The issue's pairs not accepted at the default, fitted again with larger ``max_error``."""
    out = ["| set | views | max_error 1.0 px | max_error 2.0 px |", "|---|---|---|---|"]
    for r in rows:
        if not r["issue"] or r["verdict"] == "accepted":
            continue
        path = os.path.join(data, r["set"])
        s = VGGSet(path)
        a, b = r["views"].split("-")
        images = [glob.glob(os.path.join(path, "images", f"{s.prefix}{v}.*"))[0] for v in (a, b)]
        cells = []
        for limit in (1.0, 2.0):
            try:
                fit, cues = from_images(*images, max_error=limit, refuse=False)
            except VSynthError as exc:
                cells.append(f"no fit ({str(exc).split(':')[0]})")
                continue
            corr = s.correspondences(a, b)
            P_a, P_b = s.metric_cameras[s.index(a)], s.metric_cameras[s.index(b)]
            truth = ground_truth(P_a, P_b, s.metric_points[corr.ids], [0.5])[0]
            rmse = _stats(np.linalg.norm(fit.transfer([0.5], corr.x_a, corr.x_b, dtype=np.float64)[0] - truth, axis=1))[
                0
            ]
            c = cues.choice
            verdict = "accepted" if c.passed else "refused"
            within = "within" if rmse <= r["tolerance"] else "**over**"
            cells.append(
                f"{verdict} {c.method}, {rmse:.3f} px ({within} {r['tolerance']:.3f}), model {c.assessment.model_rmse:.2f} px"
            )
        out.append(f"| {r['set']} | {r['views']} | {cells[0]} | {cells[1]} |")
        print(out[-1], flush=True)
    return out


#: Further seeds of every random sampling (SIFT's ratio test is not random; MSAC, the plane
#: segmentation, the vanishing points' RANSAC and the bootstrap are) for the issue's pairs.
SEEDS = (1, 2, 3, 4, 5, 6, 7)
#: Seeds not looked at when the rules of 2026-12-24 (guided matching by default, the verdict on
#: the upper bound of the predicted error) were chosen on seeds 0-7; and seeds looked at for
#: none of them (the choice by agreement was made after seeds 0-15).
HELD_OUT_SEEDS, FRESH_SEEDS = tuple(range(8, 16)), tuple(range(16, 24))


def seed_sweep(data: str, rows: list, seeds=SEEDS, with_first: bool = True) -> tuple[list[str], dict, dict]:
    """The issue's pairs fitted again with each of ``seeds`` (``with_first``: seed 0's column
    from ``rows`` first) → (markdown lines, per seed (within, accepted over their tolerance),
    seconds of each fit by pair)."""
    shown = (0, *seeds) if with_first else tuple(seeds)
    out = [
        "| set | views | " + " | ".join(f"seed {k}" for k in shown) + " |",
        "|---|---|" + "---|" * len(shown),
    ]
    counts = {k: [0, 0] for k in shown}
    seconds: dict = {}

    def cell(verdict, rmse, tolerance, seed):
        if rmse is None:
            return "—"
        within = rmse <= tolerance
        if verdict == "accepted":
            counts[seed][0 if within else 1] += 1
        text = f"{'A' if verdict == 'accepted' else 'R'} {rmse:.3f}"
        return text if within else f"**{text} over**"

    for r in rows:
        if not r["issue"]:
            continue
        path = os.path.join(data, r["set"])
        s = VGGSet(path)
        a, b = r["views"].split("-")
        images = [glob.glob(os.path.join(path, "images", f"{s.prefix}{v}.*"))[0] for v in (a, b)]
        corr = s.correspondences(a, b)
        P_a, P_b = s.metric_cameras[s.index(a)], s.metric_cameras[s.index(b)]
        truth = ground_truth(P_a, P_b, s.metric_points[corr.ids], [0.5])[0]
        first = r["measured"][0] if r.get("measured") else None
        cells = [cell(r["verdict"], first, r["tolerance"], 0)] if with_first else []
        for seed in seeds:
            t0 = time.perf_counter()
            try:
                fit, cues = from_images(*images, seed=seed, refuse=False)
            except VSynthError:
                cells.append("—")
                continue
            finally:
                seconds.setdefault(f"{r['set']} {r['views']}", []).append(time.perf_counter() - t0)
            x_t = fit.transfer([0.5], corr.x_a, corr.x_b, dtype=np.float64)[0]
            verdict = "accepted" if cues.choice.passed else "refused"
            cells.append(cell(verdict, _stats(np.linalg.norm(x_t - truth, axis=1))[0], r["tolerance"], seed))
        out.append(f"| {r['set']} | {r['views']} | " + " | ".join(cells) + " |")
        print(out[-1], flush=True)
    return out, counts, seconds


#: The convergence study: resampling seeds of the default-size bootstrap, and the large one.
CONVERGENCE_SEEDS, CONVERGENCE_REPLICATES = tuple(range(12)), 192


def replicate_convergence(data: str) -> tuple[list[str], dict]:
    """Corridor 000-006 at seed 0: each full-assessed candidate's predicted model RMSE from
    REPLICATES replicates over CONVERGENCE_SEEDS resampling seeds, and from
    CONVERGENCE_REPLICATES; the share of the squared spread that the farthest 5 % carry."""
    from vsynth.confidence import _transfer, assess, structure_inliers

    path = os.path.join(data, "oxford_corridor")
    images = [os.path.join(path, "images", f"bt.{v}.pgm") for v in ("000", "006")]
    fit, cues = from_images(*images, refuse=False)
    x_i, x_j = cues.matches.x_i, cues.matches.x_j
    s = VGGSet(path)
    corr = s.correspondences("000", "006")
    P_a, P_b = s.metric_cameras[s.index("000")], s.metric_cameras[s.index("006")]
    truth = ground_truth(P_a, P_b, s.metric_points[corr.ids], [0.5])[0]
    cam = ViewSynthesis.fit(corr.x_a, corr.x_b, method="ppm", P_i=P_a, P_j=P_b, refine=True)
    floor = _stats(np.linalg.norm(cam.transfer(0.5, dtype=np.float64)[0] - truth, axis=1))[0]
    out = [f"| candidate | {REPLICATES} replicates, {len(CONVERGENCE_SEEDS)} resampling seeds: min / median / max | "
           f"{CONVERGENCE_REPLICATES} replicates | farthest 5 % of them: share of the squared spread | measured RMSE "
           "(VGG's points) | beyond the floor, √(RMSE² − floor²) | verdict now |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    facts = {}
    for c in cues.candidates:
        if c.assessment is None or c.assessment.replicates < REPLICATES:
            continue  # screened out
        kw = dict(check_vanishing=c.check_vanishing, vanishing_labels=c.vanishing_labels, **c.arguments)
        small = [assess(c.fit, x_i, x_j, replicates=REPLICATES, resample_seed=k, **kw).model_rmse
                 for k in CONVERGENCE_SEEDS]  # fmt: skip
        big = assess(c.fit, x_i, x_j, replicates=CONVERGENCE_REPLICATES, resample_seed=100, **kw)
        inl = structure_inliers(c.fit)
        ref = _transfer(c.fit, x_i, x_j, 0.5)[inl]
        d2 = np.sort([np.mean(np.sum((_transfer(m, x_i, x_j, 0.5)[inl] - ref) ** 2, 1)) for m in big.models])[::-1]
        share = float(d2[: max(1, len(d2) // 20)].sum() / d2.sum())
        name = c.description.split(" [")[0]
        rmse = _stats(np.linalg.norm(c.fit.transfer([0.5], corr.x_a, corr.x_b, dtype=np.float64)[0] - truth, axis=1))[0]
        beyond = float(np.sqrt(max(rmse**2 - floor**2, 0.0)))
        verdict = "accepted" if c.passed else f"refused ({c.reason.split(':')[0]})"
        out.append(f"| {name} | {min(small):.3f} / {np.median(small):.3f} / {max(small):.3f} | {big.model_rmse:.3f} | "
                   f"{100 * share:.0f} % | {rmse:.3f} | {beyond:.3f} | {verdict}, {c.assessment.model_rmse:.3f} px on {c.assessment.replicates} |")  # fmt: skip
        facts[name] = dict(big=big.model_rmse, beyond=beyond, d2=d2)
        print(out[-1], flush=True)
    out += ["", *_rule_simulation(next(iter(facts.values()))["d2"])]
    return out, dict(facts=facts, floor=floor)


def _rule_simulation(d2: np.ndarray, draws: int = 3000) -> list[str]:
    """How often a fit is accepted at MAX_ERROR_PX under the former and the present borderline
    rule, its replicates drawn from these squared distances (the breakdown rule applied),
    scaled to a converged model RMSE of 0.45, 0.55 and 0.7 px."""
    rng = np.random.default_rng(0)
    limit, truths = MAX_ERROR_PX, (0.45, 0.55, 0.7)
    rules = (("former: within 1.25× either side, on 48", 1.25, 1.25, 2),
             ("present", BORDERLINE_BELOW, BORDERLINE_ABOVE, BORDERLINE_FACTOR))  # fmt: skip

    def rms(x):
        d = np.sqrt(x)
        return float(np.sqrt(np.mean(x[d <= BREAKDOWN_FACTOR * np.median(d)])))

    lines = [f"A simulation of the rule ({draws} bootstraps a case, replicates drawn from the squared distances of "
             f"the first row's {len(d2)}, scaled to the converged model RMSE named; `max_error` {limit:g} px): "
             "how often the fit is accepted, and the mean number of replicates.", "",
             "| rule | " + " | ".join(f"{t:g} px" for t in truths) + " |", "|---|" + "---|" * len(truths)]  # fmt: skip
    for label, below, above, factor in rules:
        cells = []
        for t in truths:
            x = d2 * t**2 / np.mean(d2)
            accepted = count = 0
            for _ in range(draws):
                sample = rng.choice(x, factor * REPLICATES)
                e = rms(sample[:REPLICATES])
                n = REPLICATES
                if limit / below < e < limit * above:
                    e, n = rms(sample), factor * REPLICATES
                accepted += e <= limit
                count += n
            cells.append(f"{100 * accepted / draws:.0f} % ({count / draws:.0f})")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def _line(row) -> str:
    m = row.get("measured")
    got = f"{m[0]:.3f}" if m else "—"
    return f"{row['set']} {row['views']}: {row['verdict']} {row['method']} measured {got} floor {row['floor'][0]:.3f} ({row['seconds']:.1f} s) {row.get('reason') or ''}"


def timing(images, runs: int = 3) -> tuple[list, dict]:
    """Per-stage medians of ``runs`` fits of one pair in this process (after a warm-up)."""
    from_images(*images)  # warm-up: Warp modules loaded, OpenCV initialised
    totals, stages = [], {}
    for _ in range(runs):
        t0 = time.perf_counter()
        _, cues = from_images(*images)
        totals.append(time.perf_counter() - t0)
        for k, v in cues.timings.items():
            stages.setdefault(k, []).append(v)
    return totals, {k: float(np.median(v)) for k, v in stages.items()}


def distortion(data: str) -> tuple[list[str], dict]:
    """What the corridor's lens distortion costs: epipolar residuals of the front end's
    matches, and the transfer errors of VGG's correspondences, by distance from the centre →
    (markdown lines, the figures the text quotes: ``reach`` the farthest inlier from the
    centre (px), ``gain`` the best division model's relative drop of the median residual and
    its ``lam``, ``excess`` (lowest, highest) of our RMSE minus the floor's over the bands)."""
    path = os.path.join(data, "oxford_corridor")
    s = VGGSet(path)
    images = [os.path.join(path, "images", f"bt.{v}.pgm") for v in ("000", "004")]
    fit, cues = from_images(*images)
    corr = s.correspondences("000", "004")
    truth = ground_truth(s.metric_cameras[0], s.metric_cameras[4], s.metric_points[corr.ids], [0.5])[0]
    cam = ViewSynthesis.fit(
        corr.x_a, corr.x_b, method="ppm", P_i=s.metric_cameras[0], P_j=s.metric_cameras[4], refine=True
    )
    err = np.linalg.norm(fit.transfer([0.5], corr.x_a, corr.x_b, dtype=np.float64)[0] - truth, axis=1)
    err_cam = np.linalg.norm(cam.transfer(0.5, dtype=np.float64)[0] - truth, axis=1)
    centre = np.array([255.5, 255.5])
    m = cues.matches
    d = sampson_distances(fit.F[None], homogeneous(m.x_i), homogeneous(m.x_j))[0]
    r_m = np.linalg.norm(m.x_i - centre, axis=1)
    r_v = np.linalg.norm(corr.x_a - centre, axis=1)
    out = ["| distance from the image centre (px) | SIFT inliers | median Sampson distance (px) | VGG points | "
           "RMSE from the images (px) | RMSE, A∞ from the cameras (px) |", "|---|---|---|---|---|---|"]  # fmt: skip
    excess = []
    for lo, hi in ((0, 100), (100, 200), (200, 300), (300, 400)):
        sel_m = (r_m >= lo) & (r_m < hi) & cues.inliers
        sel_v = (r_v >= lo) & (r_v < hi)
        if not sel_m.any() and not sel_v.any():
            continue
        med = f"{np.median(d[sel_m]):.3f}" if sel_m.any() else "—"
        e = f"{np.sqrt(np.mean(err[sel_v] ** 2)):.3f}" if sel_v.any() else "—"
        ec = f"{np.sqrt(np.mean(err_cam[sel_v] ** 2)):.3f}" if sel_v.any() else "—"
        if sel_v.any():
            excess.append(float(np.sqrt(np.mean(err[sel_v] ** 2)) - np.sqrt(np.mean(err_cam[sel_v] ** 2))))
        out.append(f"| {lo}-{hi} | {int(sel_m.sum())} | {med} | {int(sel_v.sum())} | {e} | {ec} |")
    # a one-parameter division model x_u = c + (x − c) / (1 + λ r²), r in units of 256 px, fitted to the matches
    from vsynth.imagecues import _epipolar

    out += ["", "Epipolar residuals of the front end's inliers after undistorting both images' matches by a division "
            "model `x_u = c + (x − c) / (1 + λ r²)` (c the image centre, r in units of 256 px), F refitted:", "",
            "| λ | inliers | median Sampson distance (px) | RMS (px) |", "|---|---|---|---|"]  # fmt: skip
    x_i, x_j = m.x_i[cues.inliers], m.x_j[cues.inliers]
    undistort = lambda x, lam: (
        centre + (x - centre) / (1 + lam * np.sum(((x - centre) / 256.0) ** 2, axis=1, keepdims=True))
    )  # noqa: E731
    medians = {}
    for lam in (-0.06, -0.03, -0.015, 0.0, 0.015, 0.03):
        u_i, u_j = undistort(x_i, lam), undistort(x_j, lam)
        F, inl, _, _ = _epipolar(u_i, u_j, np.random.default_rng(0))
        dd = sampson_distances(F[None], homogeneous(u_i), homogeneous(u_j))[0][inl]
        medians[lam] = float(np.median(dd))
        out.append(f"| {lam:+.3f} | {int(inl.sum())} | {np.median(dd):.3f} | {np.sqrt(np.mean(dd**2)):.3f} |")
    best = min(medians, key=medians.get)
    facts = dict(reach=float(r_m[cues.inliers].max()), lam=best, gain=1.0 - medians[best] / medians[0.0],
                 excess=(min(excess), max(excess)))  # fmt: skip
    return out, facts


def main(data: str) -> None:
    wp.config.log_level = wp.LOG_WARNING
    t_start = time.perf_counter()
    with threadpool_limits(1, user_api="blas"):
        rows = vgg_rows(data)
        rows += synthetic_rows()
        sensitivity = threshold_sensitivity(data, rows)
        seeds, seed_counts, seed_seconds = seed_sweep(data, rows)
        held, held_counts, _ = seed_sweep(data, rows, HELD_OUT_SEEDS, with_first=False)
        fresh, fresh_counts, _ = seed_sweep(data, rows, FRESH_SEEDS, with_first=False)
        convergence, conv = replicate_convergence(data)
        corridor = [os.path.join(data, "oxford_corridor", "images", f"bt.{v}.pgm") for v in ("000", "004")]
        totals, stages = timing(corridor)
        lens, lens_facts = distortion(data)
    elapsed = time.perf_counter() - t_start
    md = ["# Two photographs and nothing else: the front end on the VGG images", "",
          f"Generated by `python docs/photos_only_report.py` ({elapsed:.0f} s on this repository's 2-core CPU machine). "
          "Each pair is fitted from its two images alone with `vsynth.from_images` (defaults: SIFT matched again "
          "along the first F's epipolar lines (guided, docs/guided-matching.md), LSD, "
          f"refined fits, {REPLICATES}-replicate bootstrap, `max_error` {MAX_ERROR_PX:g} px on the upper 95 % bound of "
          "the predicted model error); VGG's own correspondences of the pair are then "
          "transferred with the fitted model to t = 0.5 and scored against Eq. 22 from the given cameras. *floor*: A∞ "
          "from the cameras fitted on VGG's correspondences (as `vsynth real`); *tolerance*: max(2 × floor, floor + "
          "0.5 px), the issue's. *predicted*: the fit's own predicted RMSE for these points (bootstrap model spread and the points' "
          "noise, σ̂ from their epipolar residuals), *model*: its model part (the refusal is on the model part over the "
          "front end's own matches, *own*). A refused fit is scored too (flagged, `refuse=False`). Synthetic rows "
          "(no noise added): exact correspondences, floor 0.", "",
          "| set | views | # points | method | verdict | RMSE (px) | median | 95th pct | floor | tolerance | within | "
          "predicted | model | own | time (s) |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        m = r.get("measured")
        fmt = lambda v: "—" if v is None else f"{v:.3f}"  # noqa: E731
        within = "—" if not m else ("yes" if m[0] <= r["tolerance"] else "**no**")
        verdict = r["verdict"] if r["verdict"] == "accepted" else f"{r['verdict']}: {r['reason']}"
        md.append(
            f"| {r['set']}{' ★' if r['issue'] else ''} | {r['views']} | {r['n']} | {r['method']} | {verdict} | "
            f"{fmt(m[0] if m else None)} | {fmt(m[1] if m else None)} | {fmt(m[2] if m else None)} | "
            f"{r['floor'][0]:.3f} | {r['tolerance']:.3f} | {within} | "
            f"{fmt(r.get('predicted'))} | {fmt(r.get('predicted_model'))} | {fmt(r.get('own_model'))} | {r['seconds']:.1f} |"
        )
    issue = [r for r in rows if r["issue"]]
    acc = [r for r in issue if r["verdict"] == "accepted"]
    good = [r for r in acc if r["measured"][0] <= r["tolerance"]]
    bad_acc = [r for r in rows if r["verdict"] == "accepted" and r["measured"][0] > r["tolerance"]]
    over = [r for r in rows if r.get("measured") and r["measured"][0] > r["tolerance"]]
    scored = [r for r in rows if r.get("measured")]
    pred = np.array([r["predicted"] for r in scored])
    meas = np.array([r["measured"][0] for r in scored])
    pearson = float(np.corrcoef(pred, meas)[0, 1])
    log_pearson = float(np.corrcoef(np.log(pred), np.log(meas))[0, 1])
    from scipy.stats import spearmanr

    rank = float(spearmanr(pred, meas).statistic)
    md += ["", "★: the issue's nine pairs.", "", "## Against the targets", "",
           f"- Coverage: {len(good)} of the issue's {len(issue)} pairs give an accepted result within the tolerance "
           f"({len(acc)} accepted in all); target ≥ 7.",
           f"- No confidently wrong answer: {len(bad_acc)} accepted row(s) over their tolerance, over all "
           f"{len(rows)} rows; {len(over)} row(s) over their tolerance in all, "
           f"{sum(r['verdict'] != 'accepted' for r in over)} of them refused.",
           f"- Predicted against measured RMSE over the {len(scored)} rows with a fit (accepted and refused): "
           f"Pearson r = {pearson:.2f} (of the logarithms: {log_pearson:.2f}), Spearman ρ = {rank:.2f}.",
           "- Corridor 000-004 from its two images alone: "
           + next((f"RMSE {r['measured'][0]:.3f} px ({r['verdict']}; floor {r['floor'][0]:.3f})" for r in rows
                   if r["set"] == "oxford_corridor" and r["views"] == "000-004" and r.get("measured")), "no fit")
           + "; target ≤ 0.5 px.",
           f"- Time, corridor 000-004 (512 × 512), {len(totals)} fits in one process after a warm-up: median "
           f"{np.median(totals):.2f} s (runs {', '.join(f'{t:.2f}' for t in totals)}); target < 10 s. Over the "
           f"table's rows, with the bootstrap's replicates fitted in {available()} worker processes (`workers`, "
           "default: every core): the 512 × 512 pairs (corridor) "
           + ", ".join(f"{r['seconds']:.1f}" for r in rows if r["set"] == "oxford_corridor")
           + f" s ({sum(r['seconds'] >= 10 for r in rows if r['set'] == 'oxford_corridor')} of them over 10 s); "
           f"the slowest row {max(r['seconds'] for r in rows):.1f} s "
           f"({max(rows, key=lambda r: r['seconds'])['set']} {max(rows, key=lambda r: r['seconds'])['views']}).", "",
           "## The refusal threshold", "",
           "The default `max_error` is 0.5 px of predicted model RMSE: the issue's own margin (an accepted result "
           "within 0.5 px of the camera floor when the floor is small), and about what makes a synthesised point "
           "visibly misplaced. The issue's pairs not accepted at the default, fitted again with larger limits (same "
           "seed):", ""] + sensitivity + ["",
           "Two rules of the prediction (`vsynth.confidence`, added 2026-12-18; measured with this report before "
           "and after). A point whose μ differs more than "
           f"{MU_NEIGHBOUR_RATIO:g}× from that of each of its {MU_NEIGHBOURS} nearest points is left out of the "
           "prediction, as the fence in log μ leaves out points outside the scene's range: a match wrong along its "
           "epipolar line. On corridor 000-006 one such point (μ = 15.2 at (328, 206), its four neighbours within "
           "8 px 0.57-0.60, the scene 0.05-1.44) had a predicted error of 31.6 px and set the own model RMSE "
           "alone (2.40 px; the median point 0.15 px). And a replicate whose x(0.5) lies more than "
           f"{BREAKDOWN_FACTOR:g} times the median replicate's distance from the fit has broken down and counts "
           "as a failed one (more than 20 % of them: unstable), not in the spread: there 2 of 24 replicates of "
           "the plnvp fit on parallel pair (1, 2) lay 2.3 and 11 px out where the others lay 0.05-0.64 px, and "
           "set its RMS spread to 2.8 px. With both, that fit is kept (0.626 px measured, within 0.857) and "
           "coverage went from 6 to 7 of the 9 pairs; model house 002-004, before refused only for its "
           "predicted error, is now refused by its rotation test (its kept candidate changed): a fit biased by "
           "its cues that the bootstrap does not see (predicted 0.27 px, measured 2.65 px), which is why the "
           "correlation of predicted and measured errors fell (Pearson 0.67 before, over the rows of then).", "",
           "## Other seeds", "",
           "The defaults fix `seed = 0`; the issue's pairs fitted again with other seeds (the table above is seed 0). "
           "A: accepted, R: refused, then the measured RMSE (px) at t = 0.5; —: no fit; **over**: beyond the row's "
           "tolerance:", ""] + seeds + ["",
           "Accepted within / over their tolerance: " + "; ".join(
               f"seed {k}: {w} / {o}" for k, (w, o) in seed_counts.items()) + ". "
           f"Coverage of at least 7 at {sum(w >= 7 for w, _ in seed_counts.values())} of the {len(seed_counts)} "
           f"seeds (mean {np.mean([w for w, _ in seed_counts.values()]):.2f}); a confidently wrong answer (accepted "
           f"over its tolerance) at {sum(o > 0 for _, o in seed_counts.values())} of them. Time of these fits "
           "(seeds 1-" f"{SEEDS[-1]}): corridor 000-004 median "
           f"{np.median(seed_seconds['oxford_corridor 000-004']):.1f} s, slowest "
           f"{max(seed_seconds['oxford_corridor 000-004']):.1f} s; slowest 512 × 512 pair "
           + (lambda k: f"{max(seed_seconds[k]):.1f} s ({k}); ")(
               max((k for k in seed_seconds if k.startswith("oxford_corridor")), key=lambda k: max(seed_seconds[k])))
           + "slowest of all pairs "
           f"{max(max(v) for v in seed_seconds.values()):.1f} s "
           f"({max(seed_seconds, key=lambda k: max(seed_seconds[k]))}).", "",
           "Each candidate that passes the screen is now bootstrapped in full before the cross-check and the "
           "choice (2026-12-18; before, only the best screened one, and the next if that one was refused). "
           "Measured before the change with the same sweep over seeds 0-7 (commit a1b4f87): within / over "
           "7 / 0, 6 / 0, 6 / 1, 6 / 1, 6 / 0, 5 / 0, 5 / 0, 5 / 0 — at seed 3 the screen's 8 replicates ranked "
           "merton1 001-002's plnvp fit (measured 1.23 px, tolerance 0.646) above its vp3 fit (0.095 px); in "
           "full, vp3 ranks first. The cost: a bootstrap per passing candidate, not one. And a full assessment "
           f"whose predicted model error lies between `max_error` / {BORDERLINE_BELOW:g} and {BORDERLINE_ABOVE:g} × `max_error`, its replicates "
           f"and tests passing, is extended to {BORDERLINE_FACTOR * REPLICATES} replicates (`vsynth.choice."
           "BORDERLINE_BELOW`; see below). This report before that rule (commit 7334ed0): 7 / 0, 6 / 0, 6 / 1, 7 / 0, "
           "6 / 0, 5 / 0, 6 / 0, 6 / 0; with it at 1.25× and 48 replicates (commit a7727e3): 7 / 0, 6 / 0, 6 / 1, "
           "7 / 0, 7 / 0, 6 / 0, 6 / 0, 6 / 0.", "",
           "Under a weak homology every point moves little, so the parallel-pair test's sine alone "
           "(`vsynth.parallel.MAX_AXIS_SINE`) passed vanishing points far off the axis; a pair is now also "
           f"refused when the sine exceeds {MAX_AXIS_RATIO:g} × the homology's strength |μ − 1| "
           "(`vsynth.frontplanes.MAX_AXIS_RATIO`, 2026-12-24: the sine over the strength is how far the point "
           "lies off the axis, whatever the strength). Before it (commit fae05d7), the sweep above gave "
           "within / over 6 / 0, 5 / 0, 6 / 0, 6 / 0, 7 / 0, 6 / 0, 6 / 0, 7 / 0 (mean 6.12): at seed 1 merton1 "
           "001-002's fit (1.24 px, refused) is now one at 0.129 px, accepted; and model house 000-002 at seed 0, "
           "refused before and after, now keeps a vp3 fit (6.56 px) before a plnvp one (2.40 px).", "",
           "Two changes of 2026-12-24 (its second session): guided matching is the default "
           "(`vsynth.features.GUIDED`, docs/guided-matching.md), and the verdict on a full assessment rests on the "
           "upper one-sided 95 % bound of its predicted model error, sqrt(mean(s_b) + "
           f"{BOUND_Z:g} · std(s_b)/√B) over its B replicates, s_b a replicate's mean squared distance from the fit "
           "(`vsynth.confidence.BOUND_Z`; the screen's 8 replicates decide on the estimate alone). Before them "
           "(commit 1123c96: unguided, the estimate alone) the sweep above gave within / over 6 / 0, 6 / 0, 6 / 0, "
           "6 / 0, 7 / 0, 6 / 0, 6 / 0, 7 / 0 (mean 6.25); guided matching alone gave 7 at every seed but accepted "
           "model house 002-004 at seed 6 at 2.36 px (tolerance 1.51) on a predicted model error of 0.498 px over "
           "85 replicates, its bound 0.541 px: the bias of a wrong vanishing point, which no replicate shows, "
           "accepted on a coin toss at the limit. Applied to the screen as well, the bound refused merton1 "
           "002-003 at seed 5 on 8 replicates (0.60 px) before its full bootstrap (0.388 px, bound 0.435).", "",
           "Where three or more candidates pass, the one kept is now the one that agrees best with the others "
           "(the median, over the others, of x(0.5)'s RMS distance from theirs over the two predicted model errors; "
           "`vsynth.choice.rank`), then the one of the smallest predicted error, as before: at seed 0 merton1 001-002 "
           "kept a plnvp fit on parallel pair (1, 2) (0.60 px measured) that lies 2.1 and 2.7 predicted spreads from "
           "the two others, which lie 0.7 apart (0.14 and 0.15 px measured). Made after seeds 0-15 were seen; before "
           f"it, seeds {HELD_OUT_SEEDS[0]}-{HELD_OUT_SEEDS[-1]} (not looked at when the two rules above were chosen) "
           "gave within / over 7 / 0, 7 / 0, 7 / 0, 7 / 0, 7 / 0, 6 / 0, 6 / 1, 6 / 0 (mean 6.62): at seed 14 "
           "merton1 001-002 accepted a plnvp fit 0.673 px off (tolerance 0.646), the only other passing candidate, "
           "a vp3 fit at 0.129 px, 0.72 px RMS from it (within the cross-check's 3 × 0.228 + 0.1 px). With the "
           "defaults now:", ""] + held + ["",
           "Accepted within / over their tolerance: " + "; ".join(
               f"seed {k}: {w} / {o}" for k, (w, o) in held_counts.items()) + ". "
           f"And seeds {FRESH_SEEDS[0]}-{FRESH_SEEDS[-1]}, looked at for none of the rules:", ""] + fresh + ["",
           "Accepted within / over their tolerance: " + "; ".join(
               f"seed {k}: {w} / {o}" for k, (w, o) in fresh_counts.items()) + ". "
           f"Coverage of at least 7 at {sum(w >= 7 for w, _ in fresh_counts.values())} of these "
           f"{len(fresh_counts)} seeds (mean {np.mean([w for w, _ in fresh_counts.values()]):.2f}); a confidently "
           f"wrong answer at {sum(o > 0 for _, o in fresh_counts.values())} of them.", "",
           "## How many replicates", "",
           "Corridor 000-006 at seed 0, each candidate that passed the screen: its predicted model RMSE (px) from "
           f"{REPLICATES} replicates under {len(CONVERGENCE_SEEDS)} resampling seeds, and from "
           f"{CONVERGENCE_REPLICATES} (`replicate_convergence` in this script):", ""] + convergence + ["",
           "The distances of the replicates from the fit are heavy-tailed: a resample that draws a plane's "
           "points from few of its spatial blocks fixes that plane poorly, and the farthest few replicates carry "
           f"much of the squared spread. {REPLICATES} replicates then often miss the tail and the predicted error "
           "of one and the same fit moves across the limit with the seed; the verdict on a candidate between "
           f"`max_error` / {BORDERLINE_BELOW:g} and {BORDERLINE_ABOVE:g} × `max_error` is therefore made on {BORDERLINE_FACTOR * REPLICATES} (until "
           "2026-12-23: within 1.25×, on 48; the further replicates are drawn after the first, which are kept, "
           "as the full bootstrap now extends the screen's). The floor of this pair is "
           f"{conv['floor']:.3f} px; its candidates' spreads from {CONVERGENCE_REPLICATES} replicates are "
           + ", ".join(f"{v['big']:.3f}" for v in conv["facts"].values()) + " px against "
           + ", ".join(f"{v['beyond']:.3f}" for v in conv["facts"].values())
           + " px of measured error beyond the floor: it lies on the limit.", "",
           "## Where the time goes (corridor 000-004, medians)", "", "| stage | s |", "|---|---|"]  # fmt: skip
    md += [f"| {k} | {v:.2f} |" for k, v in stages.items()]
    front = sum(v for k, v in stages.items() if "fit" not in k and "bootstrap" not in k)
    md += ["", f"The two bootstraps ({SCREEN_REPLICATES} replicates per candidate to screen, {REPLICATES} for each that passes it, each a refined "
           f"fit, in {available()} worker processes) are most of it; loading, SIFT, F, LSD and the segment matching, the vanishing points and the "
           f"segmentation together take {front:.2f} s.", "",
           "## What the lens distortion costs (corridor 000-004)", ""]  # fmt: skip
    md += lens
    md += ["", f"What this shows. The front end's SIFT inliers do not reach the corners (the farthest lies "
           f"{lens_facts['reach']:.0f} px from the centre), and within that radius their epipolar residuals do not "
           "grow outwards; the transfer errors fall outwards, both ours and the camera floor's — near the centre lie "
           "the points near the epipole (forward motion), whose depth and so x(0.5) is the least determined. A "
           f"division model fitted to the matches lowers their median residual by {100 * lens_facts['gain']:.0f} % "
           f"at its best λ ({lens_facts['lam']:+.3f}): the distortion is there, but below the noise of the matches "
           "over the radius they cover, and the pinhole F absorbs most of it. What it costs the synthesis cannot be "
           "separated here from what it costs the ground truth, itself a pinhole model VGG fitted to the distorted "
           f"corners: our error minus the camera floor's is {lens_facts['excess'][0]:+.2f} to "
           f"{lens_facts['excess'][1]:+.2f} px over the bands. Correcting it would need the distortion in the ground "
           "truth as well (the VGG cameras state none).", "",
           "## The report of one fit", "",
           "`vsynth fit bt.000.pgm bt.004.pgm -o scene.npz --report DIR` writes `cues.png` and `report.md`; those of "
           "corridor 000-004: [report.md](photos-only/corridor_000-004/report.md)", "",
           "![cues](photos-only/corridor_000-004/cues.png)", ""]  # fmt: skip
    with open(os.path.join(HERE, "photos-only.md"), "w", encoding="utf-8") as f:
        f.write("\n".join(md))
    print("\n".join(md[-40:]))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else os.path.join(HERE, "..", "..", "shared", "data"))
