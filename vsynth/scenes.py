"""The textured ground-truth scenes: a corridor with pillars, and the paper's cube in a room.

Both are closed (every ray from inside hits a surface) and textured on every surface, each
surface with its own material (kind, feature size, colours, seed), drawn from a seeded
generator so a scene is the same on every call. Units are metres, world y is up.

* :func:`corridor_scene` — a corridor 2.4 m wide, 2.6 m high, 17 m long (x ∈ [−1.2, 1.2],
  y ∈ [0, 2.6], z ∈ [−2, 15]), four floor-to-ceiling pillars of 0.3 × 0.3 m and a
  0.5 m crate on the floor.
* :func:`cube_scene` — the box of :func:`vsynth.synthetic.paper_scene` (the cube [−1, 1]³,
  same frame), its four vertical faces carrying the surface ids of ``synthetic``'s face
  labels (0: x = +1, 1: x = −1, 2: z = +1, 3: z = −1), 4 its top; standing on the floor
  (y = −1) of a 16 × 16 × 8 m room.
"""

from __future__ import annotations

import colorsys

import numpy as np

from .raycast import Material, Surface, TexturedScene
from .synthetic import paper_scene

_KIND_CYCLE = ("noise", "bricks", "checker", "tiles", "marble")


def _colours(rng: np.random.Generator) -> np.ndarray:
    """A dark and a light colour of one random hue, and a tint of another: (3, 3) RGB."""
    hue = rng.uniform()
    sat = rng.uniform(0.35, 0.8)
    dark = colorsys.hsv_to_rgb(hue, sat, rng.uniform(0.15, 0.35))
    light = colorsys.hsv_to_rgb((hue + rng.uniform(-0.08, 0.08)) % 1.0, sat * 0.6, rng.uniform(0.7, 0.95))
    tint = colorsys.hsv_to_rgb((hue + 0.5) % 1.0, 0.7, 0.6)
    return np.array([dark, light, tint])


def _material(rng: np.random.Generator, kind: str, scale: float) -> Material:
    return Material(kind, scale * rng.uniform(0.8, 1.25), _colours(rng), int(rng.integers(1, 2**30)))


def box_surfaces(name: str, lo, hi, materials: dict, faces=("x+", "x-", "z+", "z-", "y+", "y-")) -> list[Surface]:
    """The faces of the axis-aligned box [lo, hi] as surfaces, in the order of ``faces``.

    ``materials`` maps each face name ("x+", "x-", "y+", "y-", "z+", "z-") to its Material.
    Texture axes: on vertical faces a is horizontal and b is up; on y faces a is x, b is z.
    """
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    ex, ey, ez = np.diag(hi - lo)
    out = []
    for f in faces:
        o = lo.copy()
        axis = "xyz".index(f[0])
        if f[1] == "+":
            o[axis] = hi[axis]
        a, b = {"x": (ez, ey), "y": (ex, ez), "z": (ex, ey)}[f[0]]
        out.append(Surface(f"{name} {f}", o, a, b, materials[f]))
    return out


def corridor_scene(seed: int = 10) -> TexturedScene:
    """A corridor with pillars (see the module docstring); ``seed`` draws the materials."""
    rng = np.random.default_rng(seed)
    walls = {
        "x-": _material(rng, "bricks", 0.32),  # on the right as the cameras look down +z
        "x+": _material(rng, "marble", 0.6),  # on the left
        "y-": _material(rng, "tiles", 0.45),  # floor
        "y+": _material(rng, "noise", 0.6),  # ceiling
        "z+": _material(rng, "checker", 0.35),  # far end
        "z-": _material(rng, "noise", 0.5),  # behind the start
    }
    surfaces = box_surfaces("corridor", (-1.2, 0.0, -2.0), (1.2, 2.6, 15.0), walls)
    pillars = ((-0.75, 2.6), (0.65, 4.4), (-0.55, 7.0), (0.75, 9.6))
    for k, (x, z) in enumerate(pillars):
        kinds = {f: _KIND_CYCLE[(k + i) % len(_KIND_CYCLE)] for i, f in enumerate(("x+", "x-", "z+", "z-"))}
        materials = {f: _material(rng, kind, 0.12) for f, kind in kinds.items()}
        lo, hi = (x - 0.15, 0.0, z - 0.15), (x + 0.15, 2.6, z + 0.15)
        surfaces += box_surfaces(f"pillar {k}", lo, hi, materials, faces=("x+", "x-", "z+", "z-"))
    crate = {f: _material(rng, "checker", 0.1) for f in ("x+", "x-", "z+", "z-", "y+")}
    surfaces += box_surfaces("crate", (0.15, 0.0, 5.6), (0.65, 0.5, 6.1), crate, faces=("x+", "x-", "z+", "z-", "y+"))
    return TexturedScene(surfaces)


def cube_scene(seed: int = 11) -> TexturedScene:
    """The paper's cube in a room (see the module docstring); ``seed`` draws the materials.

    Surfaces 0-3 are the cube's vertical faces with ``vsynth.synthetic``'s face labels (0:
    x = +1, 1: x = −1, 2: z = +1, 3: z = −1), 4 its top; the room follows.
    """
    rng = np.random.default_rng(seed)
    vertices = paper_scene().vertices
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    faces = ("x+", "x-", "z+", "z-", "y+")  # the order of synthetic's labels 0-3, then the top
    cube = {f: _material(rng, kind, 0.35) for f, kind in zip(faces, ("bricks", "checker", "marble", "tiles", "noise"))}
    surfaces = box_surfaces("cube", lo, hi, cube, faces=faces)
    room = {
        "x+": _material(rng, "bricks", 0.6),
        "x-": _material(rng, "marble", 1.5),
        "z+": _material(rng, "noise", 1.2),
        "z-": _material(rng, "checker", 0.8),
        "y-": _material(rng, "tiles", 0.7),  # the floor the cube stands on
        "y+": _material(rng, "noise", 1.5),
    }
    surfaces += box_surfaces("room", (-8.0, lo[1], -8.0), (8.0, lo[1] + 8.0, 8.0), room)
    return TexturedScene(surfaces)
