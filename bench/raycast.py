"""Ray-cast rendering time and antialiasing of the ground-truth scenes (not a test).

``python -m bench.raycast [--repeats 9] [--hd]``

For the corridor's view i (:func:`vsynth.groundtruth.corridor_pair`, 3.7°) at 512×384 (and
1920×1080 with ``--hd``), for supersampling s = 1, 2, 3 and 1 or all CPU threads: the median
and the minimum wall time of ``TexturedScene.render`` after a warm-up (the machine is
shared: the minimum is the least disturbed run), megapixels per second at the median, and
the PSNR of the image against s = 8 (the aliasing left: textures are band-limited to the
pixel, so this is the silhouettes, where s × s rays are cast).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import warp as wp

from vsynth.groundtruth import corridor_cameras
from vsynth.scenes import corridor_scene


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    return float(10 * np.log10(1.0 / np.mean((a.astype(np.float64) - b) ** 2)))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--hd", action="store_true", help="also 1920×1080")
    args = parser.parse_args(argv)
    wp.config.quiet = True
    scene = corridor_scene()
    sizes = [(512, 384)] + ([(1920, 1080)] if args.hd else [])
    cores = os.cpu_count() or 1
    print(f"{'size':>10} {'s':>2} {'threads':>7} {'median s':>9} {'min s':>7} {'Mpx/s':>6} {'PSNR vs s=8':>11}")
    for size in sizes:
        P, _ = corridor_cameras(3.7, size)
        reference = scene.render(P, size, supersample=8).image
        for s in (1, 2, 3):
            for threads in sorted({1, cores}):
                image = scene.render(P, size, supersample=s, threads=threads).image  # warm-up
                times = []
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    scene.render(P, size, supersample=s, threads=threads)
                    wp.synchronize_device()
                    times.append(time.perf_counter() - t0)
                med = statistics.median(times)
                print(
                    f"{size[0]}×{size[1]:<4} {s:>2} {threads:>7} {med:>9.3f} {min(times):>7.3f} "
                    f"{size[0] * size[1] / med / 1e6:>6.2f} {psnr(image, reference):>11.1f}"
                )


if __name__ == "__main__":
    main()
