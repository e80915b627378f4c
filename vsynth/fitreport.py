"""The report of ``vsynth fit``: what the front end found, drawn on both images, and the
choices it made with their reasons (markdown).

:func:`write_report` writes into a folder:

* ``cues.png`` — both images side by side: matches (inliers of F as dots, their plane's
  colour; outliers as red crosses), every detected segment (thin grey), matched segments in
  the colour of their vanishing point, vanishing points (a marker where inside the image, an
  arrow from the centre towards it otherwise), the planes' convex hulls;
* ``report.md`` — counts, the vanishing points, planes, parallel-pair decisions, every
  candidate source of A∞ with its tests and predicted error, the choice, and the timings.
"""

from __future__ import annotations

import os

import numpy as np

from ._io import atomic_path, staged_paths

_VP_COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange")


def _draw_vanishing(ax, v, size, colour, label):
    w, h = size
    c = np.array([w / 2, h / 2])
    if abs(v[2]) > 1e-12:
        p = v[:2] / v[2]
        if 0 <= p[0] <= w and 0 <= p[1] <= h:
            ax.plot(*p, marker="*", ms=14, color=colour, mec="k", mew=0.6, label=label)
            return
        d = p - c
    else:
        d = v[:2]
    d = d / np.linalg.norm(d) * 0.3 * min(w, h)
    ax.annotate("", xy=c + d, xytext=c, arrowprops=dict(arrowstyle="->", color=colour, lw=2))
    ax.plot([], [], color=colour, lw=2, label=label + " (direction)")


def plot_cues(path: str, image_i, image_j, cues, *, dpi: int = 110) -> None:
    """``cues.png`` at ``path`` (written whole or not at all): the cues on both images (see the
    module docstring); images as :func:`vsynth.features.load_image` takes them."""
    with atomic_path(path) as tmp:
        _save_cues_figure(tmp, image_i, image_j, cues, dpi)


def _save_cues_figure(path: str, image_i, image_j, cues, dpi: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.spatial import ConvexHull

    from .features import load_pair

    image_i, image_j = load_pair(image_i, image_j)
    w, h = cues.image_size
    fig, axes = plt.subplots(1, 2, figsize=(14, 7 * h / w + 0.8), dpi=dpi, layout="constrained")
    cmap = plt.get_cmap("tab20")
    sm = cues.segment_matches
    seg_colour = np.full(len(sm), "yellow", dtype=object)
    for k, v in enumerate(cues.vanishing):
        seg_colour[v.segments] = _VP_COLOURS[k % len(_VP_COLOURS)]
    labels = cues.labels if cues.labels is not None else np.full(len(cues.matches), -1)
    for side, ax in enumerate(axes):
        img = image_i if side == 0 else image_j
        ax.imshow(img.rgb)
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
        ax.set_axis_off()
        x = cues.matches.x_i if side == 0 else cues.matches.x_j
        segs = cues.segments_i if side == 0 else cues.segments_j
        for s in segs:
            ax.plot(s[:, 0], s[:, 1], color="0.6", lw=0.4)
        matched = sm.seg_i if side == 0 else sm.seg_j
        for s, col in zip(matched, seg_colour):
            ax.plot(s[:, 0], s[:, 1], color=col, lw=1.6)
        out = ~cues.inliers
        ax.scatter(*x[out].T, s=10, marker="x", c="red", linewidths=0.6, label=f"outliers of F ({int(out.sum())})")
        off = cues.inliers & (labels < 0)
        ax.scatter(
            *x[off].T, s=6, c="white", edgecolors="k", linewidths=0.3, label=f"off the planes ({int(off.sum())})"
        )
        chosen = cues.choice
        used = (
            set()
            if chosen is None or "parallel" not in chosen.arguments
            else {int(k) for k in np.ravel(chosen.arguments["parallel"])}
        )
        for p in cues.planes:
            col = cmap(p.label % 20)
            pts = x[p.members]
            ax.scatter(*pts.T, s=10 if p.label in used else 6, color=col,
                       label=f"plane {p.label} ({len(pts)}{', used' if p.label in used else ''})")  # fmt: skip
            if len(pts) >= 3:
                try:
                    hull = pts[ConvexHull(pts).vertices]
                    ax.fill(*hull.T, color=col, alpha=0.15, lw=1.0, ec=col)
                except Exception:  # noqa: BLE001 (collinear points: no hull to draw)
                    pass
        for k, v in enumerate(cues.vanishing):
            _draw_vanishing(ax, v.vp_i if side == 0 else v.vp_j, (w, h), _VP_COLOURS[k % len(_VP_COLOURS)],
                            f"vanishing point {k} ({len(v.segments)} segments)")  # fmt: skip
        ax.set_title(f"image {'i' if side == 0 else 'j'}: {os.path.basename(img.source)}", fontsize=10)
    axes[1].legend(fontsize=7, loc="lower right", framealpha=0.8)
    try:
        fig.savefig(path, format="png")
    finally:
        plt.close(fig)


def _fmt_vp(v) -> str:
    if abs(v[2]) < 1e-9 * np.linalg.norm(v[:2]):
        return f"at infinity, direction ({v[0]:.3f}, {v[1]:.3f})"
    return f"({v[0] / v[2]:.1f}, {v[1] / v[2]:.1f})"


def report_text(cues, *, command: str | None = None) -> str:
    """The markdown of the choices made, with their reasons."""
    m, sm = cues.matches, cues.segment_matches
    lines = ["# vsynth fit: what the two images gave", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += [
        f"- images: {cues.image_size[0]} × {cues.image_size[1]} px",
        f"- SIFT: {m.n_keypoints[0]} and {m.n_keypoints[1]} keypoints, "
        + (
            f"{len(m)} matches after the ratio test and the mutual check"
            if m.n_unguided is None
            else f"{m.n_unguided} matches after the ratio test and the mutual check, {len(m)} along the epipolar lines "
            "of their F (guided)"
        )
        + f", {int(cues.inliers.sum())} inliers of F (σ̂ = {cues.sigma:.3f} px, threshold "
        f"{cues.threshold:.2f} px); one homography explains {100 * cues.homography_fraction:.0f} % of them",
        f"- segments: {len(cues.segments_i)} and {len(cues.segments_j)} detected, {len(sm)} matched under F "
        f"({sm.n_candidates} candidate pairs scored); unmatched segments of image i: "
        + ", ".join(f"{v} {k}" for k, v in sm.rejected.items() if v),
        "",
        "## Vanishing points",
        "",
        "| # | segments | image i | image j |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {k} | {len(v.segments)} | {_fmt_vp(v.vp_i)} | {_fmt_vp(v.vp_j)} |" for k, v in enumerate(cues.vanishing)
    ]
    lines += ["", f"## Planes (segmentation {cues.segmentation} of {cues.attempts}: the kept candidate's)", "",
              "| plane | points | orientation (vanishing points) |", "|---|---|---|"]  # fmt: skip
    lines += [f"| {p.label} | {len(p.members)} | {p.orientation if p.orientation else '—'} |" for p in cues.planes]
    lines += ["", "## Pairs of planes", "", "| pair | verdict | |μ−1| | reason |", "|---|---|---|---|"]
    lines += [f"| {d.a}-{d.b} | {'parallel' if d.accepted else 'rejected'} | {d.strength:.3f} | {d.reason} |"
              for d in cues.decisions]  # fmt: skip
    lines += ["", "## Sources of A∞ tried", "", "| candidate | predicted model RMSE (px) | tests (T²) | verdict |",
              "|---|---|---|---|"]  # fmt: skip
    for k, c in enumerate(cues.candidates):
        a = c.assessment
        tests = "; ".join(f"{t.name} {t.chi2:.1f}{'' if t.passed else ' ✗'}" for t in a.tests) if a else ""
        verdict = ("**kept**, " if k == cues.chosen else "") + ("passed" if c.passed else c.reason)
        lines.append(f"| {c.description} | {a.model_rmse:.3f} | {tests} | {verdict} |" if a else
                     f"| {c.description} | — | — | {verdict} |")  # fmt: skip
    lines += ["", "## Choices, in order", ""] + [f"- {n}" for n in cues.notes]
    c = cues.choice
    if c is not None and c.assessment is not None:
        a = c.assessment
        lines += ["", "## Result", "",
                  f"- {'accepted' if c.passed else 'REFUSED: ' + c.reason}",
                  f"- method {c.method}; predicted RMSE of x(0.5) over {int(np.count_nonzero(a.per_point_model))} "
                  f"points: {a.predicted_rmse:.3f} px (model {a.model_rmse:.3f} px, the correspondences' own noise "
                  f"{a.noise_rmse:.3f} px); limit {a.max_error:g} px on the model part"
                  + ("" if a.model_bound is None else f" and its upper 95 % bound, {a.model_bound:.3f} px"),
                  f"- bootstrap: {a.replicates - a.failed} of {a.replicates} replicates fitted"]  # fmt: skip
        for t in a.tests:
            lines.append(f"- test {t.name}: T² {t.chi2:.2f} (limit {t.limit:.1f}) — {t.detail} — "
                         f"{'passed' if t.passed else 'FAILED'}")  # fmt: skip
        lines += [f"- {n}" for n in a.notes]
    lines += ["", "## Where the time went", "", "| stage | s |", "|---|---|"]
    lines += [f"| {k} | {v:.2f} |" for k, v in cues.timings.items()]
    lines.append(f"| total | {sum(cues.timings.values()):.2f} |")
    return "\n".join(lines) + "\n"


def scene_arrays(fit, cues) -> dict:
    """The SCENE.npz of ``vsynth fit``: the arguments the kept fit was made with (so that
    ``vsynth synth`` refits it exactly), and the cues under ``cue_`` keys."""
    c = cues.choice
    args = c.arguments
    out = dict(x_i=cues.matches.x_i, x_j=cues.matches.x_j, method=np.str_(c.method), refine=np.bool_(True),
               seed=np.uint64(args.get("seed", 0)), reference=np.int64(fit.reference))  # fmt: skip
    if args.get("plane") is not None:
        out["plane"] = np.asarray(args["plane"], dtype=np.int64)
    if args.get("parallel") is not None:
        out["parallel"] = np.asarray(args["parallel"], dtype=np.int64)
    for side in "ij":
        for k, seg in enumerate(args.get(f"vp_segments_{side}") or []):
            out[f"vp_segments_{side}_{k}"] = np.asarray(seg, dtype=np.float64)
    a, sm = c.assessment, cues.segment_matches
    cue = dict(
        inliers=cues.inliers, F=cues.F, sigma=np.float64(cues.sigma), segments_i=cues.segments_i,
        segments_j=cues.segments_j, segment_pairs=sm.pairs, segment_scores=sm.score,
        vp_i=np.array([v.vp_i for v in cues.vanishing]).reshape(-1, 3),
        vp_j=np.array([v.vp_j for v in cues.vanishing]).reshape(-1, 3),
        labels=cues.labels, predicted_rmse=np.float64(a.predicted_rmse), model_rmse=np.float64(a.model_rmse),
        predicted_per_point=a.per_point, accepted=np.bool_(c.passed), reason=np.str_(c.reason),
        description=np.str_(c.description), A_inf=fit.A_inf, M=fit.M, fit_F=fit.F,
    )  # fmt: skip
    out.update({f"cue_{k}": v for k, v in cue.items()})
    return out


def write_report(folder: str, image_i, image_j, cues, *, command: str | None = None, dpi: int = 110,
                 stage=None) -> list[str]:  # fmt: skip
    """``cues.png`` and ``report.md`` into ``folder`` (created) → the paths written.

    Both appear together at the end, or neither (:func:`vsynth._io.staged_paths`); with
    ``stage`` (the ``stage`` of a caller's ``staged_paths``) they are staged there instead, to
    be published with the caller's other outputs. Images as :func:`vsynth.features.load_image`
    takes them (an :class:`~vsynth.features.Image` is not decoded again)."""
    if stage is None:
        with staged_paths() as own:
            return write_report(folder, image_i, image_j, cues, command=command, dpi=dpi, stage=own)
    png, md = os.path.join(folder, "cues.png"), os.path.join(folder, "report.md")
    _save_cues_figure(stage(png), image_i, image_j, cues, dpi)
    with open(stage(md), "w", encoding="utf-8") as f:
        f.write(report_text(cues, command=command))
    return [png, md]


__all__ = ["plot_cues", "report_text", "scene_arrays", "write_report"]
