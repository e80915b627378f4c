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

Every array of SCENE.npz holds real numbers (integers or floating point) but ``method`` (a
string) and ``refine`` (a boolean); an optional key whose array is empty is absent.
"""

from __future__ import annotations

import os
import re

import numpy as np

from ._checks import check_seed
from ._io import atomic_path
from .errors import DegenerateConfiguration, InvalidInput
from .npzfile import read_npz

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


#: Optional keys whose empty array (no element) means "absent".
OPTIONAL_KEYS = tuple(k for k in SCENE_KEYS if k not in REQUIRED_KEYS)
#: The most one SCENE.npz member may declare (bytes).
MAX_MEMBER_BYTES = 1 << 32
#: Keys of the cues ``vsynth fit`` found, kept beside the scene for inspection; ``synth``
#: neither reads nor checks them.
CUE_PREFIX = "cue_"
_PER_VP = re.compile(r"vp_segments_([ij])_(\d+)")
#: The non-number keys ``vsynth fit`` writes: dtype kinds allowed.
_KINDS = {"method": "U", "refine": "b"}


def load_scene(path: str) -> dict:
    """Read SCENE.npz into keyword arguments of :meth:`vsynth.ViewSynthesis.fit`.

    The file is read by :func:`vsynth.npzfile.read_npz` (real-number members only, each
    header checked against the bytes it holds before its data is read). Unknown keys and
    missing required keys are refused; an empty optional array is dropped (absent); the
    ``reference`` becomes an int. ``fit`` validates the values and names the key in its
    errors."""
    name = os.path.basename(path) or path
    arrays = read_npz(path, kinds=_KINDS, max_bytes=MAX_MEMBER_BYTES, skip=lambda key: key.startswith(CUE_PREFIX))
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
    arrays = {k: v for k, v in arrays.items() if k in REQUIRED_KEYS or isinstance(v, list) or v.size > 0}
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
    if "seed" in arrays:
        arrays["seed"] = check_seed(arrays["seed"])
    return arrays


def fit_options(scene: dict, *, method=None, refine=None, seed=None, threshold=None) -> tuple[str | None, dict]:
    """The fit a scene asks for — its ``method``, ``refine`` and ``seed`` keys (as ``vsynth fit``
    writes them; popped from ``scene``) — with each given argument (not None) in its place →
    (method, options) for :meth:`vsynth.ViewSynthesis.fit` (``options``: refine, seed and
    threshold if refined, else empty)."""
    stored = {key: scene.pop(key) for key in ("method", "refine", "seed") if key in scene}
    method = method or stored.get("method")
    if not (stored.get("refine", False) if refine is None else refine):
        return method, {}
    return method, dict(refine=True, seed=stored.get("seed", 0) if seed is None else seed, threshold=threshold)


def load_points(path: str) -> tuple[np.ndarray, np.ndarray]:
    """x_i, x_j of PTS.npz (``vsynth synth --points``): two (N, 2) correspondence sets, checked."""
    from ._checks import check_correspondences

    try:
        arrays = read_npz(path, max_bytes=MAX_MEMBER_BYTES)
    except InvalidInput as exc:
        raise InvalidInput(f"--points: {exc}") from None
    for key in ("x_i", "x_j"):
        if key not in arrays:
            raise InvalidInput(f"--points: {os.path.basename(path) or path}: missing key '{key}'")
    return check_correspondences(arrays["x_i"], arrays["x_j"], names=("--points x_i", "--points x_j"))


def require_finite_outputs(arrays: dict) -> None:
    """DegenerateConfiguration naming the first output array holding a NaN or inf (nothing
    non-finite is ever written)."""
    for key, a in arrays.items():
        a = np.asarray(a)
        if a.dtype.kind in "fc" and not np.isfinite(a).all():
            raise DegenerateConfiguration(f"{key}: the result is not finite (the input does not determine it)")


def save_atomically(path: str, **arrays) -> None:
    """Write an .npz that appears whole or not at all."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez(f, **arrays)
