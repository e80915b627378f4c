"""Dense matching of one image pair: time per stage, total, memory.

``python -m bench.matching [--device cpu|cuda] [--pair corridor|planes] [--size WxH] [--repeats 5]``

* ``corridor``: VGG Corridor 000–004 (512×512 grey, ../shared/data), the model fitted from
  the set's cameras (ppm, refine); ``planes``: the textured planar scene of
  :mod:`vsynth.planar_scene` rendered at ``--size`` (default 512×512; e.g. 3840x2160).
* After a warm-up (compilation, allocation), ``--repeats`` matches of the pair; reported:
  the median wall time of a whole match (both views, left–right check, the fields into new
  NumPy arrays, or ``--output device`` left on the device, or ``--output reused`` into the
  page-locked arrays of one ``empty_result()``; the images given as NumPy arrays, or with
  ``--input device`` uploaded once before as Warp arrays on the device; on the CPU the two
  views run on two threads unless ``--threads 1``), then one profiled match whose stages are
  timed with a device synchronisation between them (so their sum exceeds the median a bit),
  on one thread, summed over both views, and the device bytes of the matcher's buffers
  (:meth:`vsynth.matching.SweepMatcher.memory_bytes`: both views, every level). A copy of the cost volume's bytes on
  the same device is timed in the same process as a reference (the machine is shared: quote
  ratios to it).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np
import warp as wp

from bench.__main__ import add_copies_option, apply_copies
from vsynth import sweepview
from vsynth.matching import SweepMatcher, SweepParameters

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "oxford_corridor")


def corridor_pair():
    from vsynth.datasets import VGGSet
    from vsynth.pipeline import ViewSynthesis

    data = VGGSet(DATA)
    c = data.correspondences("000", "004")
    P = data.metric_cameras
    model = ViewSynthesis.fit(c.x_a, c.x_b, method="ppm", P_i=P[data.index("000")], P_j=P[data.index("004")],
                              refine=True, seed=0)  # fmt: skip
    return model, data.image("000"), data.image("004")


def planes_pair(width: int, height: int):
    from vsynth.planar_scene import planar_pair

    scene = planar_pair((height, width), seed=0, baseline=0.35 * 512 / width * 2.0)
    return scene.model, scene.image_i, scene.image_j


def _host(field) -> np.ndarray:
    return field.numpy() if isinstance(field, wp.array) else field


def _median_time(fn, repeats: int, device) -> float:
    times = []
    for _ in range(repeats):
        wp.synchronize_device(device)
        t = time.perf_counter()
        fn()
        wp.synchronize_device(device)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.matching", description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu", help="cpu or cuda (default: %(default)s)")
    parser.add_argument("--pair", choices=("corridor", "planes"), default="corridor")
    parser.add_argument("--size", default="512x512", help="planes: WxH (default: %(default)s)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None, help="CPU threads (default: 2 on the CPU)")
    parser.add_argument("--directions", type=int, default=None, help="aggregation paths, 4 or 8")
    parser.add_argument(
        "--aggregation",
        choices=("fronts", "scanlines"),
        default=None,
        help="fronts (CPU default) or scanlines (GPU default)",
    )
    parser.add_argument("--max-planes", type=int, default=None, help="candidates beyond which it goes coarse-to-fine")
    parser.add_argument("--output", choices=("numpy", "device", "reused"), nargs="+", default=["numpy"],
                        help="where the match leaves its fields: new NumPy arrays, new device arrays, or the "
                             "NumPy arrays of one empty_result() reused by every match (default: %(default)s)")  # fmt: skip
    parser.add_argument("--input", choices=("numpy", "device"), nargs="+", default=["numpy"],
                        help="what the match is given: the NumPy images, or the same uploaded once to the "
                             "matcher's device as Warp arrays (read in place); several: each with each --output")  # fmt: skip
    parser.add_argument("--sums", choices=sweepview.SUM_FORMS, nargs="+", default=[sweepview.SUMS],
                        help="how the one-launch aggregation sums its paths (sweepview.SUMS, default %(default)s; "
                             "several: each, in one process)")  # fmt: skip
    parser.add_argument("--group", type=int, nargs="+", default=[sweepview.GROUP],
                        help="CUDA: threads of a warp on each scanline of the packed aggregation (sweepview.GROUP); "
                             "several: each with each --output, in one process (one rendering of the pair)")  # fmt: skip
    parser.add_argument("--json", default=None, help="write the figures to this file")
    add_copies_option(parser)
    args = parser.parse_args(argv)
    apply_copies(args.copies)
    wp.config.quiet = True
    device = wp.get_device(args.device)
    if args.pair == "corridor":
        if not os.path.isdir(DATA):
            parser.error(f"the Corridor set is not at {os.path.abspath(DATA)}; use --pair planes")
        model, image_i, image_j = corridor_pair()
    else:
        w, h = (int(s) for s in args.size.lower().split("x"))
        model, image_i, image_j = planes_pair(w, h)
    options = {}
    if args.directions:
        options["directions"] = args.directions
    if args.aggregation:
        options["aggregation"] = args.aggregation
    if args.max_planes:
        options["max_planes"] = args.max_planes
    params = SweepParameters(**options)
    matcher = SweepMatcher(model, image_i.shape, image_j.shape, params, device)
    inputs_on_device = [wp.array(np.ascontiguousarray(im), device=device) for im in (image_i, image_j)]
    runs = []
    combos = [(sums, group) for sums in args.sums for group in (args.group if sums == "packed" else [1])]
    for sums, group in combos:
        sweepview.SUMS, sweepview.GROUP = sums, int(group)
        for given, output in [(given, output) for given in args.input for output in args.output]:
            images = (image_i, image_j) if given == "numpy" else inputs_on_device
            where = dict(output="device") if output == "device" else {}
            if output == "reused":
                where["out"] = matcher.empty_result()
            t0 = time.perf_counter()
            matcher.match(*images, threads=args.threads, **where)
            first = time.perf_counter() - t0
            total = _median_time(lambda w=where, im=images: matcher.match(*im, threads=args.threads, **w),
                                 args.repeats, device)  # fmt: skip
            profiled = matcher.match(*images, threads=1, profile=True, **where)
            runs.append(dict(sums=sums, group=group, input=given, output=output, first_call_s=first, median_s=total,
                             stages_s_threads1=profiled.info["times"]))  # fmt: skip
            stages = ", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in profiled.info["times"].items())
            print(f"  sums {sums}, group {group}, images from {given}, fields to {output}: whole match, median of "
                  f"{args.repeats}: {total * 1e3:.0f} ms (first call {first:.1f} s); stages, one thread, both views: "
                  f"{stages}", flush=True)  # fmt: skip
    first, total = runs[0]["first_call_s"], runs[0]["median_s"]
    volume = max(h * (w + 2 * params.radius) * d for _, sizes in matcher.plan for h, w, d in sizes)
    del profiled.info["planes"]
    src = wp.zeros(volume, dtype=wp.uint16, device=device)
    dst = wp.zeros_like(src)
    copy = _median_time(lambda: wp.copy(dst, src), 20, device)
    res = profiled
    report = dict(
        device=str(device),
        pair=args.pair,
        shape_i=list(image_i.shape[:2]),
        plan=[(level, [list(s) for s in sizes]) for level, sizes in matcher.plan],
        directions=matcher.params.directions,
        aggregation=matcher.params.aggregation,
        threads=args.threads,
        repeats=args.repeats,
        input=args.input[0],
        output=args.output[0],
        sums=combos[0][0],
        group=combos[0][1],
        runs=runs,
        first_call_s=first,
        median_s=total,
        stages_s_threads1=runs[0]["stages_s_threads1"],
        memory_bytes=matcher.memory_bytes(),
        memory_bytes_per_pixel=matcher.memory_bytes() / (image_i.shape[0] * image_i.shape[1] * 2),
        copy_of_cost_volume_s=copy,
        lr_pass_i=float(np.mean(_host(res.conf_i) > 0)),
        lr_pass_j=float(np.mean(_host(res.conf_j) > 0)),
    )
    print(f"{args.pair} {image_i.shape[1]}×{image_i.shape[0]} on {device}: plan (level, (H, W, candidates) of i, j) "
          f"{report['plan']}, {matcher.params.directions} paths by {matcher.params.aggregation}")  # fmt: skip
    print(f"  the first of those: sums {combos[0][0]}, group {combos[0][1]}, images from {args.input[0]}, "
          f"fields to {args.output[0]}, "
          f"{total * 1e3:.0f} ms")  # fmt: skip
    print(f"  device memory {report['memory_bytes'] / 2**20:.0f} MiB ({report['memory_bytes_per_pixel']:.0f} B per pixel "
          f"of each view); copy of one cost volume ({volume * 2 / 2**20:.0f} MiB): {copy * 1e3:.1f} ms")  # fmt: skip
    print(
        f"  matched (left–right consistent, confidence > 0): {report['lr_pass_i']:.3f} (view i), {report['lr_pass_j']:.3f} (view j)"
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
