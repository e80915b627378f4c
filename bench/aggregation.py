"""The semi-global aggregation alone: every path in one launch, two ways of summing.

``python -m bench.aggregation [--device cuda] [--size 3840x2160] [--planes 16] [--directions 8]``

On a random cost volume of the 4K level (uint16 costs up to ``COST_SCALE``) and a random
grey image, after a warm-up, the median of ``--repeats`` launches (the zeroing of the sum
and any narrowing included) of

* ``int32``: :func:`kernels.aggregation.sgm_paths`, the sum by int32 atomics into a scratch
  volume, then narrowed into the uint16 one (the matcher's aggregation until 2026-12-24);
* ``packed``: :func:`kernels.packedpaths.sgm_paths_packed`, int64 atomics on words of four
  uint16 lanes straight into the uint16 volume, one thread per scanline;
* ``group-G``: the same with ``group=G``, G threads of a warp on each scanline (CUDA; warp
  shuffles; left out on the CPU, and where Dp/4 is not a multiple of G). The matcher's
  default on CUDA: ``group=4`` (:data:`vsynth.sweepview.GROUP`).

The sums are checked equal to the int32 one (a variant that differs is flagged, and the
exit status is 1). Bytes per pixel and path, counted: 2·Dp of cost and 8 of image read, and
the sum's read and write (4·Dp each in int32, 2·Dp packed); with the zeroing and narrowing
of the whole volume once. Achieved GB/s against a ``wp.copy`` of the same bytes in the same
process (ratios, not absolute times: the machine is shared). Two forms measured on one
NVIDIA H200 on 2026-12-24 and removed since (bench/RESULTS.md): the next pixel's words
loaded ahead (8.00 against 7.90 ms packed) and each path's L stored apart for a separate sum
(9.71 ms).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import warp as wp
from vsynth.kernels import aggregation as ak
from vsynth.kernels import packedpaths as kp
from vsynth.kernels.sweepcost import COST_SCALE

from bench.matching import _median_time
from vsynth.sweepplan import DIRECTIONS

VARIANTS = ("int32", "packed", "group-2", "group-4")


def _group_of(variant: str) -> int:
    """Threads per scanline of a variant: ``int32`` and ``packed`` 1, ``group-G`` G."""
    return int(variant.split("-")[1]) if variant.startswith("group-") else 1


def _median(fn, repeats: int, device) -> float:
    fn()  # warm-up
    return _median_time(fn, repeats, device)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.aggregation", description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda" if wp.is_cuda_available() else "cpu")
    parser.add_argument("--size", default="3840x2160", help="WxH (default: %(default)s)")
    parser.add_argument("--planes", type=int, default=16, help="candidates per pixel, a multiple of 4 up to 64")
    parser.add_argument("--directions", type=int, choices=(4, 8), default=8)
    parser.add_argument("--radius", type=int, default=2, help="the padding of the row-padded grid")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    wp.config.quiet = True
    device = wp.get_device(args.device)
    W, H = (int(s) for s in args.size.lower().split("x"))
    D, R = args.planes, args.radius
    Wp = W + 2 * R
    rng = np.random.default_rng(0)
    cost = np.zeros((H, Wp, D), np.uint16)
    cost[:, R : R + W] = rng.integers(0, COST_SCALE + 1, (H, W, D), dtype=np.uint16)
    image = rng.random((H + 2 * R) * Wp, dtype=np.float32)
    directions = DIRECTIONS[: args.directions]
    lines = [H if dr == 0 else W if dc == 0 else H + W - 1 for dr, dc in directions]
    firsts = np.concatenate([[0], np.cumsum(lines)[:-1]])
    table = wp.array(np.array([(dr, dc, f) for (dr, dc), f in zip(directions, firsts)], np.int32), dtype=wp.vec3i,
                     device=device)  # fmt: skip
    volume = wp.array(cost.ravel(), device=device)
    grey = wp.array(image, device=device)
    S = wp.zeros(volume.size, dtype=wp.uint16, device=device)
    scratch = wp.zeros(volume.size, dtype=wp.int32, device=device)
    words, S_words = kp.as_words(volume), kp.as_words(S)
    common = [W, H, R, table, 40, 400, 0.05]

    def run(variant: str) -> None:
        if variant == "int32":
            scratch.zero_()
            wp.launch(ak.sgm_paths(D), dim=sum(lines), inputs=[volume, grey, *common], outputs=[scratch], device=device)
            wp.launch(ak.narrow_sum, dim=S.size, inputs=[scratch], outputs=[S], device=device)
        else:
            S.zero_()
            group = _group_of(variant)
            wp.launch(kp.sgm_paths_packed(D, group=group), dim=group * sum(lines), inputs=[words, grey, *common],
                      outputs=[S_words], device=device)  # fmt: skip

    sums, report = {}, dict(device=str(device), size=[W, H], planes=D, directions=args.directions, variants={})
    pixels, P = H * Wp, args.directions
    variants = [v for v in VARIANTS if _group_of(v) == 1 or (device.is_cuda and (D // 4) % _group_of(v) == 0)]
    for variant in variants:
        kernel = ak.sgm_paths(D) if variant == "int32" else kp.sgm_paths_packed(D, group=_group_of(variant))
        wp.load_module(kernel.module, device=device)
        seconds = _median(lambda v=variant: run(v), args.repeats, device)
        sums[variant] = S.numpy().copy()
        width = 4 if variant == "int32" else 2
        per_pixel = P * (2 * D + 8 + 2 * width * D) + width * D + (6 * D if variant == "int32" else 0)
        report["variants"][variant] = dict(seconds=seconds, bytes_per_pixel=per_pixel)
    for variant in variants:
        report["variants"][variant]["equal"] = bool(np.array_equal(sums[variant], sums["int32"]))
    for variant, row in report["variants"].items():
        nbytes = row["bytes_per_pixel"] * pixels
        # a copy reads and writes: half the bytes each (16 B words: under Warp's 2³¹ elements)
        src = wp.empty(nbytes // 32, dtype=wp.vec4i, device=device)
        dst = wp.empty_like(src)
        copy = _median(lambda a=dst, b=src: wp.copy(a, b), args.repeats, device)
        row.update(copy_seconds=copy, gb_s=nbytes / row["seconds"] / 1e9, copy_gb_s=nbytes / copy / 1e9,
                   time_over_copy=row["seconds"] / copy)  # fmt: skip
        flag = "" if row["equal"] else "  WRONG: its sum differs from the int32 one"
        print(
            f"{variant:17s} {row['seconds'] * 1e3:8.2f} ms  {row['bytes_per_pixel']:5d} B/px  "
            f"{row['gb_s']:7.1f} GB/s  copy of the same bytes {copy * 1e3:6.2f} ms ({row['time_over_copy']:.1f}×){flag}"
        )
    wrong = [v for v, row in report["variants"].items() if not row["equal"]]
    print(
        f"sums {'equal' if not wrong else 'DIFFER: ' + ', '.join(wrong)}; {W}×{H}, {D} candidates, {P} paths on {device}"
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)
    if wrong:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
