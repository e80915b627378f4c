"""SCENE.npz (input of ``vsynth synth``) and OUT.npz (its output).

SCENE.npz keys (NumPy ``.npz``, no pickled objects):

========== ============ ==========================================================
key        shape        meaning
========== ============ ==========================================================
x_i, x_j   (N, 2) float pixel correspondences, view i and view j (required)
plane      (N,) int     plane label per correspondence, -1 for none
parallel   (P, 2) int   pairs of labels of parallel planes
vp_i, vp_j (V, 3) float homogeneous vanishing points
reference  () int       index of the reference correspondence (off the planes)
P_i, P_j   (3, 4) float camera matrices (method ``ppm``)
vp_segments_i, vp_segments_j
           (V, L, 2, 2) image segments meeting in each vanishing point (optional)
vp_segments_i_K, vp_segments_j_K
           (L_K, 2, 2)  the same, one key per vanishing point K = 0, 1, … (any L_K)
method     () str       source of A∞ (the CLI's ``--method`` overrides it)
refine     () bool      the refined mode (as ``--refine``)
seed       () int       refine: seed of the random sampling (``--seed`` overrides it)
cue_*      any          what ``vsynth fit`` found (matches, segments, vanishing points,
                        predicted error…); not read by ``synth``
========== ============ ==========================================================

OUT.npz keys: ``t`` (K,), ``x_t`` (K, N, 2), ``mu`` (N,), ``A_inf`` (3, 3), ``M`` (4, 4),
``F`` (3, 3), ``e_ij``, ``e_ji``, ``epipole`` (3,), ``reference`` (), ``method`` and
``motion`` (strings), ``inliers`` (N,) bool (inliers of F; all True without ``--refine``).
"""

from __future__ import annotations

import os
import re
import zipfile

import numpy as np

from ._io import atomic_path
from .errors import InvalidInput

SCENE_KEYS = (
    "x_i",
    "x_j",
    "plane",
    "parallel",
    "vp_i",
    "vp_j",
    "reference",
    "P_i",
    "P_j",
    "vp_segments_i",
    "vp_segments_j",
    "method",
    "refine",
    "seed",
)
REQUIRED_KEYS = ("x_i", "x_j")
#: Keys of the cues ``vsynth fit`` found, kept beside the scene for inspection; ``synth`` skips them.
CUE_PREFIX = "cue_"
_PER_VP = re.compile(r"vp_segments_([ij])_(\d+)")


def load_scene(path: str) -> dict:
    """Read SCENE.npz into keyword arguments of :meth:`vsynth.ViewSynthesis.fit` (unchecked
    values; ``fit`` validates them and names the key in its errors)."""
    name = os.path.basename(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except FileNotFoundError:
        raise InvalidInput(f"{path}: no such file") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise InvalidInput(f"{path}: not a readable .npz file without pickled objects ({exc})") from None
    arrays = {k: v for k, v in arrays.items() if not k.startswith(CUE_PREFIX)}
    per_vp = {k: _PER_VP.fullmatch(k) for k in arrays}
    for side in "ij":
        keys = sorted((int(m.group(2)), k) for k, m in per_vp.items() if m and m.group(1) == side)
        if keys:
            if [n for n, _ in keys] != list(range(len(keys))):
                raise InvalidInput(f"{name}: vp_segments_{side}_K keys must number 0 … K-1, got {[k for _, k in keys]}")
            if f"vp_segments_{side}" in arrays:
                raise InvalidInput(f"{name}: give vp_segments_{side} or vp_segments_{side}_K keys, not both")
            arrays[f"vp_segments_{side}"] = [arrays.pop(k) for _, k in keys]
    unknown = sorted(set(arrays) - set(SCENE_KEYS))
    if unknown:
        raise InvalidInput(f"{name}: unknown key(s) {unknown}; expected some of {list(SCENE_KEYS)}")
    for key in REQUIRED_KEYS:
        if key not in arrays:
            raise InvalidInput(f"{name}: missing key '{key}'")
    if "reference" in arrays:
        ref = arrays["reference"]
        if ref.shape not in ((), (1,)) or ref.dtype.kind not in "iu":
            raise InvalidInput(f"reference: expected one integer index, got shape {ref.shape} dtype {ref.dtype}")
        arrays["reference"] = int(ref.reshape(()))
    for key, kind, what in (("method", "U", "a string"), ("refine", "b", "a boolean"), ("seed", "iu", "an integer")):
        if key in arrays:
            value = arrays[key]
            if value.shape != () or value.dtype.kind not in kind:
                raise InvalidInput(f"{key}: expected {what}, got shape {value.shape} dtype {value.dtype}")
            arrays[key] = value.item()
    return arrays


def save_atomically(path: str, **arrays) -> None:
    """Write an .npz that appears whole or not at all."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)
