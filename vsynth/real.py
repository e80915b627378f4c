"""``vsynth real``: view synthesis on a pair of VGG Oxford views, and its evaluation.

1. Correspondences of the pair from the n-view tables; F robustly (MSAC + ML), once: the
   segmentation and every fit below share it (:func:`vsynth.estimates.estimate_epipolar`).
2. Planes: from the 3D points (``3d``) or from the images alone (``auto``), see
   :mod:`vsynth.planes`; parallel pairs by the homology test (:mod:`vsynth.parallel`); the two pairs (``pln``) whose
   pencils meet best, or the strongest pair plus the vanishing points of the matched
   segments (``plnvp``).
3. The pipeline (refined by default) and, beside it, A∞ from the camera matrices (``ppm``,
   the floor of what a better A∞ could give).
4. Ground truth by Eq. 22 (:func:`vsynth.synthetic.ground_truth`) from the given cameras
   (made metric, ``K [R | t]``) and 3D points:
   RMSE, median and 95th percentile over all points seen in both views.
5. Held-out frames between the two views: t from where their camera centres lie along the
   path, transferred points against the corners actually observed there; the floor is the
   ideal camera on the path (Eq. 22) against the same corners.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._checks import check_choice, check_flag, check_real, check_seed
from ._io import check_output_dir, staged_outputs
from .conventions import homogeneous, normalizing_similarity
from .datasets import VGGSet
from .errors import VSynthError
from .estimates import estimate_epipolar
from .infinite import MAX_PENCIL_RESIDUAL
from .parallel import MAX_NORMAL_ANGLE_DEG, MAX_VANISHING_LINE_SINE, normal_angle_deg, pairs_for_pln, parallel_pairs
from .pipeline import ViewSynthesis, fit_dropping_misfits
from .planes import dominant_directions, labels_of, planes_from_images, planes_from_points3d
from .synthetic import ground_truth
from .vanishing import vanishing_point_pairs

#: Inlier threshold of the image-only plane segmentation, in multiples of the inlier
#: threshold of F (3σ̂ of the Sampson distances): a plane's transfer error adds its own
#: departure from planarity to the noise.
AUTO_THRESHOLD = 1.6


#: pln: the random segmentation (planes, vanishing points) is sampled afresh, up to this many
#: times in all, until it gives two parallel pairs that meet (a RANSAC restart: the choice
#: uses only the images' own criteria, never the ground truth).
SEGMENTATION_ATTEMPTS = 3


@dataclass
class Evaluation:
    set_name: str
    views: tuple
    t: float
    method: str
    planes_mode: str
    n_points: int
    rmse: float | None = None
    median: float | None = None
    p95: float | None = None
    floor: dict = field(default_factory=dict)  # ppm: rmse, median, p95
    planes: list = field(default_factory=list)
    decisions: list = field(default_factory=list)
    pairs: list = field(default_factory=list)
    pair_notes: list = field(default_factory=list)  # why pairs beyond the first two were used or not
    heldout: list = field(default_factory=list)  # per frame: view, t, n, and (rmse, median, p95) of each source
    note: str = ""
    attempts: int = 1  # segmentations sampled (pln: until two pairs meet, at most SEGMENTATION_ATTEMPTS)


def _stats(d: np.ndarray) -> tuple[float, float, float]:
    return float(np.sqrt(np.mean(d**2))), float(np.median(d)), float(np.percentile(d, 95))


def _one_orientation(a, b) -> bool:
    """Whether planes a and b (one of each pair) were found with the same orientation: then
    the two pairs are parallel to each other and cannot fix A∞ together."""
    if a.orientation is not None and b.orientation is not None:
        return a.orientation == b.orientation
    if a.normal is not None and b.normal is not None:
        return normal_angle_deg(a, b) < MAX_NORMAL_ANGLE_DEG
    return False


def _choose_pairs(planes, decisions, e_ji, x_i, x_j, reference):
    """The parallel pairs for ``pln``: the two accepted pairs, on four planes, whose pencils
    meet best (smallest Sec. 5.2.2 residual); then every other accepted pair whose planes
    have one vanishing line under the A∞ of those two (the refined mode fits them all).

    Returns (pairs, residual of the first two, notes on the other pairs); ([], best residual
    or None, []) when no two pairs meet within MAX_PENCIL_RESIDUAL."""
    accepted = [(d.a, d.b) for d in decisions if d.accepted]
    H = {p.label: p.homography for p in planes}
    by_label = {p.label: p for p in planes}
    T = normalizing_similarity(x_i, x_j)
    apart = lambda p, q: not _one_orientation(by_label[p[0]], by_label[q[0]])
    two, residual, chosen, others, failure = pairs_for_pln(accepted, H, e_ji, x_i[reference], x_j[reference], T,
                                                           apart=apart, max_residual=MAX_PENCIL_RESIDUAL)  # fmt: skip
    if failure:
        return [], residual, [f"pairs {two[0][0]}-{two[0][1]} and {two[1][0]}-{two[1][1]} give no A∞: {failure}"]
    if two is None or residual > MAX_PENCIL_RESIDUAL:
        return [], residual, []
    notes = [f"pair {p[0]}-{p[1]} {'added' if p in chosen else 'left out'}: its vanishing lines under that A∞ are "
             f"{sine:.3f} apart (sine; at most {MAX_VANISHING_LINE_SINE})" for p, sine in others]  # fmt: skip
    return chosen, residual, notes


def _fit_dropping_misfits(ev: Evaluation, x_i, x_j, reference, fit_args):
    """``pln`` on ev.pairs (:func:`vsynth.pipeline.fit_dropping_misfits`: a plane that does not
    fit its partners takes the pairs beyond the first two that hold it); the pairs dropped go
    to ``ev.pair_notes``. None (with a note) when the fit fails."""
    try:
        vs, ev.pairs, dropped = fit_dropping_misfits(x_i, x_j, ev.pairs, method="pln", reference=reference, **fit_args)
    except VSynthError as exc:
        ev.note = f"pln: {exc}"
        return None
    ev.pair_notes += [f"pair {p[0]}-{p[1]} dropped: {exc}" for extra, exc in dropped for p in extra]
    return vs


def evaluate_pair(path: str, a: str, b: str, *, t: float = 0.5, planes: str = "3d", method: str = "pln",
                  refine: bool = True, seed: int = 0, heldout=None) -> tuple[Evaluation, dict]:  # fmt: skip
    """Run and evaluate the pipeline on views a, b of the set at ``path``.

    Returns the evaluation and what a figure needs (points, labels, transfers)."""
    planes, method = (
        check_choice(planes, "planes", ("3d", "auto")),
        check_choice(method, "method", ("pln", "plnvp", "ppm")),
    )
    t, refine, seed = check_real(t, "t"), check_flag(refine, "refine"), check_seed(seed)
    data = VGGSet(path)
    ia, ib = data.index(a), data.index(b)
    for k in heldout or []:  # every view named before any work
        data.index(k, "heldout")
    a, b = data.views[ia], data.views[ib]
    corr = data.correspondences(a, b)
    x_i, x_j, ids = corr.x_a, corr.x_b, corr.ids
    P_a, P_b = data.metric_cameras[ia], data.metric_cameras[ib]
    X = data.metric_points[ids]
    ev = Evaluation(data.name, (a, b), t, method, planes, len(ids))
    rng = np.random.default_rng(seed)
    epipolar = estimate_epipolar(x_i, x_j, refine=True, rng=rng)  # F once per pair: the fits below reuse it
    F, e_ji = epipolar.F_pixels, epipolar.e_ji_pixels
    seg_i, seg_j, _ = data.line_matches(a, b)
    slab = 0.015 * np.median((homogeneous(X) @ P_a.T)[:, 2])  # 3D plane threshold: 1.5 % of the depth
    for attempt in range(1, (SEGMENTATION_ATTEMPTS if method == "pln" else 1) + 1):  # noqa: B007 (read after)
        if planes == "3d":
            normals = dominant_directions(data.metric_lines, rng) if len(data.lines3d) else None
            found = planes_from_points3d(X, x_i, x_j, F, rng, threshold=slab, normals=normals,
                                         min_points=10, pixel_threshold=3.0)  # fmt: skip
        vanishing = vanishing_point_pairs(seg_i, seg_j, rng)
        if planes == "auto":
            threshold = AUTO_THRESHOLD * epipolar.threshold_pixels
            found = planes_from_images(x_i, x_j, F, rng, vanishing=vanishing, threshold=threshold)
        decisions = parallel_pairs(found, x_i, seg_i, seg_j, rng, vanishing=vanishing, epipole_j=e_ji) if found else []
        labels = labels_of(found, len(ids))
        off = np.flatnonzero(labels == -1)
        reference = int(off[len(off) // 2]) if len(off) else None
        if method == "pln":
            ev.pairs, residual, ev.pair_notes = _choose_pairs(
                found, decisions, e_ji, x_i, x_j, reference if reference is not None else 0
            )
            if len(ev.pairs) >= 2:
                break
    ev.attempts = attempt
    ev.planes = [(p.label, len(p.members), p.orientation) for p in found]
    ev.decisions = decisions
    truth = ground_truth(P_a, P_b, X, [t])[0]
    shared = dict(refine=refine, seed=seed, epipolar=epipolar if refine else None)
    fit_args = dict(plane=labels, **shared)
    # the floor: A∞ from the camera matrices
    floor = ViewSynthesis.fit(x_i, x_j, method="ppm", P_i=P_a, P_j=P_b, **shared)
    ev.floor = dict(
        zip(("rmse", "median", "p95"), _stats(np.linalg.norm(floor.transfer(t, dtype=np.float64)[0] - truth, axis=1)))
    )
    vs = floor if method == "ppm" else None
    if method == "pln":
        if len(ev.pairs) < 2:
            far = residual is not None and residual > MAX_PENCIL_RESIDUAL
            detail = f" (best pencil residual {residual:.3f} > {MAX_PENCIL_RESIDUAL})" if far else ""
            ev.note = (f"no two parallel pairs of planes that meet in one A∞{detail}, in {ev.attempts} segmentations: "
                       "the two-pair method does not apply to this pair")  # fmt: skip
        else:
            vs = _fit_dropping_misfits(ev, x_i, x_j, reference, fit_args)
    elif method == "plnvp":
        accepted = sorted((d for d in decisions if d.accepted), key=lambda d: -d.strength)
        if not accepted or not vanishing:
            ev.note = "no parallel pair of planes" if not accepted else "no vanishing point from the matched segments"
        else:
            ev.pairs = [(accepted[0].a, accepted[0].b)]
            segs_i = [seg_i[vp.segments] for vp in vanishing]
            segs_j = [seg_j[vp.segments] for vp in vanishing]
            try:
                vs = ViewSynthesis.fit(x_i, x_j, method="plnvp", parallel=ev.pairs, vp_segments_i=segs_i, vp_segments_j=segs_j,
                                       reference=reference, **fit_args)  # fmt: skip
            except VSynthError as exc:
                ev.note = f"plnvp: {exc}"
    figure = dict(data=data, a=a, b=b, x_i=x_i, labels=labels, truth=truth, model=vs)
    if vs is not None:
        x_t = vs.transfer(t, dtype=np.float64)[0]
        ev.rmse, ev.median, ev.p95 = _stats(np.linalg.norm(x_t - truth, axis=1))
        figure["x_t"] = x_t
    for k in heldout or []:
        ik = data.index(k, "heldout")
        C_a, C_b, C_k = data.centre(a), data.centre(b), data.centre(data.views[ik])
        tk = float((C_k - C_a) @ (C_b - C_a) / ((C_b - C_a) @ (C_b - C_a)))  # where C_k lies along the path
        corner_ids = data.corner_ids(data.views[ik])[ids]
        seen = corner_ids >= 0
        observed = data.corners(data.views[ik])[corner_ids[seen]]
        error = lambda x, observed=observed: _stats(np.linalg.norm(x - observed, axis=1))  # noqa: E731
        ideal = error(ground_truth(P_a, P_b, X[seen], [tk])[0])  # the ideal camera on the path, Eq. 22
        with_cameras = error(floor.transfer(tk, dtype=np.float64)[0][seen])
        synthesised = error(vs.transfer(tk, dtype=np.float64)[0][seen]) if vs is not None and vs is not floor else None
        ev.heldout.append(
            dict(view=data.views[ik], t=tk, n=int(seen.sum()), method=synthesised, ppm=with_cameras, ideal=ideal)
        )
    return ev, figure


def format_evaluation(ev: Evaluation) -> str:
    lines = [f"{ev.set_name} views {ev.views[0]}-{ev.views[1]}: {ev.n_points} common points, t = {ev.t:g}, "
             f"method {ev.method}, planes {ev.planes_mode}"]  # fmt: skip
    if ev.planes:
        lines.append(
            "  planes (label: points[, the vanishing points on its vanishing line]): "
            + ", ".join(f"{p}: {n}" + (f" (vp {o[0]},{o[1]})" if o else "") for p, n, o in ev.planes)
        )
    for d in ev.decisions:
        lines.append(
            f"  pair {d.a}-{d.b}: {'ACCEPTED' if d.accepted else 'rejected'} — {d.reason} (|μ−1| = {d.strength:.3f})"
        )
    if ev.pairs:
        again = f" (segmentation {ev.attempts} of at most {SEGMENTATION_ATTEMPTS})" if ev.attempts > 1 else ""
        lines.append(f"  used parallel pairs: {ev.pairs}{again}")
    lines += [f"  {note}" for note in ev.pair_notes]
    if ev.note:
        lines.append(f"  {ev.note}")
    if ev.rmse is not None:
        lines.append(
            f"  A∞ from planes ({ev.method}): RMSE {ev.rmse:.3f} px, median {ev.median:.3f}, 95th percentile {ev.p95:.3f}"
        )
    f = ev.floor
    lines.append(
        f"  A∞ from the cameras (floor): RMSE {f['rmse']:.3f} px, median {f['median']:.3f}, 95th percentile {f['p95']:.3f}"
    )
    for h in ev.heldout:
        parts = [f"  held-out frame {h['view']} (t = {h['t']:.3f}, {h['n']} observed corners):"]
        if h["method"] is not None:
            parts.append(f"{ev.method} RMSE {h['method'][0]:.3f} px (median {h['method'][1]:.3f});")
        parts.append(f"A∞ from cameras {h['ppm'][0]:.3f} px (median {h['ppm'][1]:.3f});")
        parts.append(f"floor, ideal camera on the path {h['ideal'][0]:.3f} px (median {h['ideal'][1]:.3f})")
        lines.append(" ".join(parts))
    return "\n".join(lines)


def plot_pair(path: str, ev: Evaluation, fig_data: dict, dpi: int = 110) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ._io import atomic_path

    data = fig_data["data"]
    img = data.image(fig_data["a"])
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.4), dpi=dpi, layout="constrained")
    for ax in axes:
        if img is not None:
            ax.imshow(img, cmap="gray")
        else:
            w, h = data.image_size(fig_data["a"])
            ax.set_xlim(0, w)
            ax.set_ylim(h, 0)
        ax.set_aspect("equal")
    labels, x_i = fig_data["labels"], fig_data["x_i"]
    cmap = plt.get_cmap("tab10")
    axes[0].scatter(*x_i[labels < 0].T, s=6, c="white", edgecolors="k", linewidths=0.3, label="off the planes")
    for lab in sorted(set(labels[labels >= 0].tolist())):
        used = any(lab in p for p in ev.pairs)
        axes[0].scatter(
            *x_i[labels == lab].T,
            s=10 if used else 5,
            color=cmap(lab % 10),
            label=f"plane {lab}" + (" (used)" if used else ""),
        )
    axes[0].legend(fontsize=7, loc="lower right")
    axes[0].set_title(f"{ev.set_name} {ev.views[0]}: planes ({ev.planes_mode})", fontsize=10)
    axes[1].scatter(
        *fig_data["truth"].T,
        s=14,
        marker="D",
        facecolors="none",
        edgecolors="k",
        linewidths=0.6,
        label="ground truth (Eq. 22)",
    )
    if "x_t" in fig_data:
        axes[1].scatter(
            *fig_data["x_t"].T,
            s=12,
            marker="x",
            c="r",
            linewidths=0.8,
            label=f"synthesised ({ev.method}), RMSE {ev.rmse:.2f} px",
        )
    axes[1].legend(fontsize=7, loc="lower right")
    axes[1].set_title(f"t = {ev.t:g} between {ev.views[0]} and {ev.views[1]}", fontsize=10)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def run_real(
    path: str, a: str, b: str, *, t: float, planes: str, method: str, refine: bool, seed: int, heldout, out: str | None
) -> str:
    if out is not None:
        out = check_output_dir(out, "out")
    ev, fig = evaluate_pair(path, a, b, t=t, planes=planes, method=method, refine=refine, seed=seed, heldout=heldout)
    text = format_evaluation(ev)
    if out is not None:
        with staged_outputs(out) as stage:
            plot_pair(stage(f"{ev.set_name}_{ev.views[0]}-{ev.views[1]}_{method}_{planes}.png"), ev, fig)
    return text


__all__ = ["evaluate_pair", "format_evaluation", "ground_truth", "plot_pair", "run_real"]
