"""The ray-cast ground-truth scenes for docs/images.md: figures, the set-up table and the
rendering figures.

``python docs/images_scenes.py [--size 512 384] [--write]``

For each set-up (corridor at 3.7° and 7.4°, the paper's cube) it renders view i, view j and
the ground truth at t = 0.5, writes ``docs/images/<name>.png`` (the three side by side,
downscaled to 320 px wide each, 256-colour palette to stay small), and makes one markdown
table row of the set-up: rotation and camera step, the exact flow i → j and i → t = 0.5 over
the pixels of view i seen in the other (median, 95th percentile, max), the share of pixels
seen, the depth range, the epipole in view i, and the PSNR of t = 0.5 against view i
resampled bilinearly (``cv2.remap``) with the exact geometry, on the pixels of t = 0.5 seen
in view i: what resampling alone costs. Then, on the corridor's view i (3.7°): the share of
pixels supersampled (those whose s = 3 colour differs from s = 1), the PSNR of s = 3 against
s = 8 (``bench.raycast``'s measure), and for the corridor's and the cube's view i the share of
pixels whose 7 × 7 patch has a grey standard deviation above 5/255
(``tests/test_raycast.py``'s measure). It prints all that; ``--write`` puts it in
docs/images.md between the ``images_scenes`` markers. Last, the render times of one view
(printed only: they depend on the machine).
"""

from __future__ import annotations

import argparse
import pathlib
import statistics
import time

import cv2
import numpy as np
import warp as wp
from PIL import Image

from vsynth.groundtruth import corridor_cameras, corridor_pair, cube_pair, pixel_grid
from vsynth.scenes import corridor_scene

OUT = pathlib.Path(__file__).resolve().parent / "images"
DOC = pathlib.Path(__file__).resolve().parent / "images.md"
BEGIN, END = "<!-- images_scenes:begin -->", "<!-- images_scenes:end -->"
PANEL_WIDTH = 320


def stats(v: np.ndarray) -> str:
    return f"{np.median(v):.1f} / {np.percentile(v, 95):.1f} / {v.max():.1f}"


def strip(images, labels) -> Image.Image:
    panels = []
    for image, label in zip(images, labels):
        h, w = image.shape[:2]
        small = cv2.resize(image, (PANEL_WIDTH, round(h * PANEL_WIDTH / w)), interpolation=cv2.INTER_AREA)
        small = np.round(small * 255).astype(np.uint8)
        cv2.putText(small, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(small, label, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        panels.append(small)
    return Image.fromarray(np.concatenate(panels, axis=1)).quantize(256, dither=Image.Dither.NONE)


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    return float(10 * np.log10(1.0 / np.mean((a.astype(np.float64) - b) ** 2)))


def contrast_share(view) -> float:
    """The share of pixels whose 7 × 7 patch has a grey standard deviation above 5/255."""
    grey = view.grey()
    mean = cv2.blur(grey, (7, 7))
    std = np.sqrt(np.maximum(cv2.blur(grey * grey, (7, 7)) - mean * mean, 0))
    return float(np.mean(std > 0.02))


def setup_table(size) -> tuple[list[str], dict]:
    """The set-up table (markdown lines) and the contrast share of the corridor's and the
    cube's view i; writes the figures docs/images/<name>.png."""
    setups = {
        "corridor_3.7": lambda: corridor_pair(3.7, size),
        "corridor_7.4": lambda: corridor_pair(7.4, size),
        "cube": lambda: cube_pair(size),
    }
    lines = [
        "| set-up | rotation | step (m) | flow i→j px (median / 95 % / max) | flow i→t=0.5 px | "
        "seen in j | depth (m) | epipole in i | resampling PSNR t=0.5 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    contrast = {}
    for name, make in setups.items():
        pair = make()
        mid = pair.render_at(0.5)
        grid = pixel_grid(size)
        flow_ij = np.linalg.norm(pair.x_i2j - grid, axis=-1)[pair.visible_i2j]
        x_half, seen_half = pair.correspondences(pair.view_i, pair.camera(0.5))
        flow_half = np.linalg.norm(x_half - grid, axis=-1)[seen_half]
        C_i, C_j = (-np.linalg.solve(P[:, :3], P[:, 3]) for P in (pair.P_i, pair.P_j))
        e = pair.view_synthesis().fit.e_ij
        # t = 0.5 from view i alone, by bilinear resampling at the exact positions
        x_i, seen_i = pair.correspondences(mid, pair.P_i)
        warped = cv2.remap(pair.view_i.image, *(x_i[..., k].astype(np.float32) for k in (0, 1)), cv2.INTER_LINEAR)
        depth = pair.view_i.depth
        lines.append(
            f"| {name} | {pair.rotation_deg():.1f}° | {np.linalg.norm(C_j - C_i):.3f} | {stats(flow_ij)} | "
            f"{stats(flow_half)} | {pair.visible_i2j.mean():.0%} | {depth.min():.2f}–{depth.max():.1f} | "
            f"({e[0] / e[2]:.0f}, {e[1] / e[2]:.0f}) | {psnr(warped[seen_i], mid.image[seen_i]):.1f} dB |"
        )
        image = strip([pair.view_i.image, pair.view_j.image, mid.image], ["view i", "view j", "t = 0.5"])
        image.save(OUT / f"{name}.png", optimize=True)
        if name in ("corridor_3.7", "cube"):
            contrast[name.split("_")[0]] = contrast_share(pair.view_i)
    return lines, contrast


def rendering_figures(size, contrast) -> str:
    """Supersampling share, s = 3 against s = 8, contrast: one paragraph."""
    scene = corridor_scene()
    P, _ = corridor_cameras(3.7, size)
    one, three, eight = (scene.render(P, size, supersample=s).image for s in (1, 3, 8))
    changed = float(np.mean(np.any(one != three, axis=-1)))
    return (
        f"Measured at {size[0]} × {size[1]} on the corridor's view i (3.7°): {changed:.1%} of the pixels are "
        f"supersampled (their s = 3 colour differs from s = 1); s = 3 against s = 8: {psnr(three, eight):.1f} dB "
        f"PSNR. A 7 × 7 patch has a grey-level standard deviation above 5/255 at {contrast['corridor']:.1%} "
        f"(corridor) and {contrast['cube']:.1%} (cube) of the pixels of view i."
    ).replace("%", " %")


def write_between_markers(text: str) -> None:
    doc = DOC.read_text()
    if BEGIN not in doc or END not in doc:
        raise SystemExit(f"{DOC}: the markers {BEGIN} … {END} are missing")
    head, rest = doc.split(BEGIN, 1)
    DOC.write_text(f"{head}{BEGIN}\n{text}\n{END}{rest.split(END, 1)[1]}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, nargs=2, default=(512, 384), metavar=("W", "H"))
    parser.add_argument("--write", action="store_true", help="update docs/images.md between its markers")
    args = parser.parse_args(argv)
    wp.config.quiet = True
    size = tuple(args.size)
    OUT.mkdir(exist_ok=True)
    lines, contrast = setup_table(size)
    text = "\n".join([*lines, "", rendering_figures(size, contrast)])
    print(text)
    if args.write:
        write_between_markers(text)
    pair_size = corridor_pair(3.7, size, supersample=1)  # warm-up of the kernels
    for s in (1, 2, 3):
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            pair_size.render(pair_size.P_i, supersample=s)
            times.append(time.perf_counter() - t0)
        print(f"render {size[0]}×{size[1]}, supersample {s}: {statistics.median(times):.3f} s (median of 5)")


if __name__ == "__main__":
    main()
