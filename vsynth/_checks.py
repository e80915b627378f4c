"""Validation at the edge: every public function checks its arguments here, once.

Each helper returns a float64 NumPy copy (or view) of a valid argument and raises
``InvalidInput`` naming the argument, what was expected and what came. Every array check
converts through :func:`as_float_array` exactly once, so counting its calls counts the
validation passes (``tests/test_architecture.py`` does). Degenerate *data* (well-formed but
not determining the answer) is :mod:`vsynth._guards`' business, not this module's.

The input rules (README, "Input rules"): arrays hold real numbers (integer or floating
point; booleans, complex numbers, strings, bytes, datetimes and objects are refused);
indices and seeds are genuine non-negative integers (not booleans, not floats, not strings)
in range; pixel coordinates are finite and at most :data:`MAX_COORDINATE` in magnitude;
an empty optional array means the cue is absent (:func:`is_empty`).
"""

from __future__ import annotations

import reprlib
from collections.abc import Sequence

import numpy as np

from .errors import InvalidInput

#: dtype kinds of an array of real numbers: signed and unsigned integers, floating point.
REAL_KINDS = "iuf"
#: Largest pixel coordinate accepted (|u|, |v|): beyond it squares of coordinates lose all
#: precision in float64 (and no camera images that far).
MAX_COORDINATE = 1e8
#: Smallest spread (RMS distance from the centroid, pixels) of a view's correspondences.
MIN_SPREAD = 1e-6
#: Largest seed: NumPy's generators take any non-negative integer; 2**64 - 1 keeps seeds
#: storable in one uint64.
MAX_SEED = 2**64 - 1

_KIND_NAMES = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "bytes", "O": "Python objects",
               "M": "datetimes", "m": "time deltas", "V": "raw or structured records"}  # fmt: skip


def describe(value) -> str:
    """A short description of what came (for error messages)."""
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape} dtype {value.dtype}"
    return _REPR.repr(value)


_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 40


def as_array(value, name: str) -> np.ndarray:
    """``value`` as a NumPy array of real numbers (no copy when it already is one)."""
    try:
        a = np.asarray(value)
    except (TypeError, ValueError, OverflowError) as exc:  # ragged sequences, odd objects
        first = str(exc).splitlines()[0][:100] if str(exc) else type(exc).__name__
        raise InvalidInput(f"{name}: expected a numeric array, got {type(value).__name__} ({first})") from None
    if a.dtype.kind not in REAL_KINDS:
        what = _KIND_NAMES.get(a.dtype.kind, f"dtype {a.dtype}")
        raise InvalidInput(f"{name}: expected real numbers (integers or floating point), got {what}")
    return a


def as_float_array(value, name: str) -> np.ndarray:
    """``value`` as a float64 NumPy array (no copy when it already is one); anything but real
    numbers refused (:func:`as_array`)."""
    return as_array(value, name).astype(np.float64, copy=False)


def is_empty(value) -> bool:
    """Whether an optional argument is absent: None, or an array-like with no element."""
    if value is None:
        return True
    if isinstance(value, np.ndarray):
        return value.size == 0
    if isinstance(value, (list, tuple)):
        try:
            return np.asarray(value).size == 0
        except (TypeError, ValueError, OverflowError):
            return False  # ragged: not empty, refused by its check
    return False


def require_finite(a: np.ndarray, name: str) -> None:
    """Raise ``InvalidInput`` naming the first NaN or inf of ``a``."""
    bad = ~np.isfinite(a)
    if bad.any():
        where = np.argwhere(bad)[0]
        raise InvalidInput(f"{name}: contains NaN or inf (first at index {tuple(int(i) for i in where)})")


def require_coordinates(a: np.ndarray, name: str) -> None:
    """Raise ``InvalidInput`` naming the first coordinate of ``a`` that is NaN, inf or beyond
    :data:`MAX_COORDINATE` (one pass)."""
    bad = ~(np.abs(a) <= MAX_COORDINATE)
    if bad.any():
        where = np.argwhere(bad)[0]
        index = tuple(int(i) for i in where)
        if not np.isfinite(a[tuple(where)]):
            raise InvalidInput(f"{name}: contains NaN or inf (first at index {index})")
        raise InvalidInput(
            f"{name}: coordinate {a[tuple(where)]:.3g} at index {index} is beyond ±{MAX_COORDINATE:.0e} pixels"
        )


def check_points(x, name: str, *, min_n: int = 1, n: int | None = None, distinct: int | None = None) -> np.ndarray:
    """``(N, 2)`` finite pixel points (coordinates within ±:data:`MAX_COORDINATE`) with
    ``N >= min_n`` (``N == n`` if given) and at least ``distinct`` distinct rows."""
    a = as_float_array(x, name)
    if a.ndim != 2 or a.shape[1] != 2:
        raise InvalidInput(f"{name}: expected shape (N, 2), got {a.shape}")
    if n is not None and a.shape[0] != n:
        raise InvalidInput(f"{name}: expected {n} points to match the other view, got {a.shape[0]}")
    if a.shape[0] < min_n:
        raise InvalidInput(f"{name}: at least {min_n} points are needed, got {a.shape[0]}")
    require_coordinates(a, name)
    if distinct is not None:
        k = len(np.unique(a, axis=0))
        if k < distinct:
            raise InvalidInput(f"{name}: at least {distinct} distinct points are needed, got {k} (coincident points)")
    return a


def check_correspondences(x_i, x_j, *, min_n: int = 1, names: Sequence[str] = ("x_i", "x_j")):
    """Two ``(N, 2)`` point sets of the same N, each with ``min_n`` distinct points spread
    over at least :data:`MIN_SPREAD` pixels (RMS distance from their centroid)."""
    a = check_points(x_i, names[0], min_n=min_n, distinct=min_n)
    b = check_points(x_j, names[1], min_n=min_n, n=a.shape[0], distinct=min_n)
    for p, name in ((a, names[0]), (b, names[1])):
        spread = float(np.sqrt(np.mean(np.sum((p - p.mean(axis=0)) ** 2, axis=1)))) if len(p) else 0.0
        if len(p) and not spread >= MIN_SPREAD:
            raise InvalidInput(f"{name}: the points spread over {spread:.3g} px only, at least {MIN_SPREAD:g} needed")
    return a, b


def check_matrix(A, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """A finite float64 array of exactly ``shape``."""
    a = as_float_array(A, name)
    if a.shape != tuple(shape):
        raise InvalidInput(f"{name}: expected shape {tuple(shape)}, got {a.shape}")
    require_finite(a, name)
    return a


def check_nonsingular(A: np.ndarray, name: str, rcond: float = 1e-12) -> np.ndarray:
    """``A`` itself if its condition number is below ``1 / rcond`` (a caller's matrix, e.g. the
    left 3×3 block of a camera)."""
    s = np.linalg.svd(A, compute_uv=False)
    if not s[-1] > rcond * s[0]:
        raise InvalidInput(f"{name}: matrix is singular (condition number {s[0] / max(s[-1], 1e-300):.3g})")
    return A


def rescaled(a: np.ndarray, axis=None) -> np.ndarray:
    """A projective quantity (homogeneous rows, a camera) divided by its largest entry where
    that is beyond 1e±150, so that products of its entries neither overflow nor underflow
    (scale does not matter to it)."""
    m = np.abs(a).max(axis=axis, keepdims=True)
    extreme = (m > 1e150) | (m < 1e-150)
    return np.where(extreme & (m > 0), a / np.where(m > 0, m, 1.0), a) if extreme.any() else a


def check_homogeneous(v, name: str, *, min_n: int = 1, n: int | None = None) -> np.ndarray:
    """``(V, 3)`` finite, non-zero homogeneous vectors (a single ``(3,)`` becomes ``(1, 3)``);
    rows of extreme magnitude are rescaled (:func:`rescaled`)."""
    a = as_float_array(v, name)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3:
        raise InvalidInput(f"{name}: expected shape (V, 3) homogeneous vectors, got {a.shape}")
    if n is not None and a.shape[0] != n:
        raise InvalidInput(f"{name}: expected {n} vectors to match the other view, got {a.shape[0]}")
    if a.shape[0] < min_n:
        raise InvalidInput(f"{name}: at least {min_n} vectors are needed, got {a.shape[0]}")
    require_finite(a, name)
    zero = ~np.any(a != 0, axis=1)
    if zero.any():
        raise InvalidInput(f"{name}: row {int(np.argmax(zero))} is the zero vector, which is no point")
    return rescaled(a, axis=1)


def check_times(t, name: str = "t") -> np.ndarray:
    """A finite scalar or 1-D sequence of t values → ``(K,)`` float64, K >= 1."""
    a = as_float_array(t, name)
    if a.ndim == 0:
        a = a[None]
    if a.ndim != 1 or a.size == 0:
        raise InvalidInput(f"{name}: expected a scalar or a non-empty 1-D sequence, got shape {a.shape}")
    require_finite(a, name)
    return a


def check_integer(value, name: str, *, low: int = 0, high: int | None = None, what: str = "integer") -> int:
    """A genuine integer in ``[low, high]``: a Python or NumPy integer, or a one-element integer
    array (booleans, floats, strings refused)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer, np.ndarray)):
        raise InvalidInput(f"{name}: expected an {what}, got {describe(value)}")
    if isinstance(value, np.ndarray):
        if value.size != 1 or value.ndim > 1 or value.dtype.kind not in "iu":
            raise InvalidInput(f"{name}: expected an {what}, got {describe(value)}")
        value = value.reshape(())[()]
    k = int(value)
    if k < low or (high is not None and k > high):
        bound = f"{low} to {high}" if high is not None else f">= {low}"
        raise InvalidInput(f"{name}: expected an {what} {bound}, got {k}")
    return k


def check_seed(seed, name: str = "seed") -> int:
    """A non-negative integer seed, at most :data:`MAX_SEED`."""
    return check_integer(seed, name, low=0, high=MAX_SEED, what="integer seed")


def check_index(i, name: str, n: int) -> int:
    """An integer index into ``n`` items."""
    k = check_integer(i, name, low=-(2**63), what="integer index")
    if not 0 <= k < n:
        raise InvalidInput(f"{name}: index {k} is out of range for {n} correspondences")
    return k


def check_flag(value, name: str) -> bool:
    """A boolean (Python or NumPy)."""
    if not isinstance(value, (bool, np.bool_)):
        raise InvalidInput(f"{name}: expected True or False, got {describe(value)}")
    return bool(value)


def check_choice(value, name: str, choices: Sequence[str]) -> str:
    """One of the strings ``choices``."""
    if not isinstance(value, str) or value not in choices:
        raise InvalidInput(f"{name}: expected one of {tuple(choices)}, got {describe(value)}")
    return value


def check_segments(s, name: str, *, min_n: int = 2, n: int | None = None) -> np.ndarray:
    """``(L, 2, 2)`` finite image segments (two endpoints each, pixels within
    ±:data:`MAX_COORDINATE`) of non-zero length, ``L >= min_n`` (``L == n`` if given)."""
    a = as_float_array(s, name)
    if min_n == 0 and a.ndim >= 1 and a.shape[0] == 0:
        a = a.reshape(0, 2, 2)
    if a.ndim != 3 or a.shape[1:] != (2, 2) or a.shape[0] < min_n:
        raise InvalidInput(f"{name}: expected finite (L >= {min_n}, 2, 2) segment endpoints, got shape {a.shape}")
    if n is not None and a.shape[0] != n:
        raise InvalidInput(f"{name}: expected {n} segments to match the other view, got {a.shape[0]}")
    require_coordinates(a, name)
    length = np.linalg.norm(a[:, 1] - a[:, 0], axis=1)
    if np.any(length == 0):
        raise InvalidInput(f"{name}: segment {int(np.argmin(length))} has zero length")
    return a


def as_integer_array(value, name: str) -> np.ndarray:
    """An array of integers → int64: integer dtypes within int64, or floating point holding
    whole numbers below 2⁵³ in magnitude."""
    a = as_array(value, name)
    if a.dtype.kind == "u" and a.size and a.max() > np.iinfo(np.int64).max:
        raise InvalidInput(f"{name}: expected integers within int64, got {int(a.max())}")
    if a.dtype.kind == "f":
        whole = np.isfinite(a) & (np.abs(a) < 2.0**53)
        whole[whole] = a[whole] == np.round(a[whole])
        if not whole.all():
            bad = tuple(int(i) for i in np.argwhere(~whole)[0])
            raise InvalidInput(f"{name}: expected integers, got {float(a[bad]):.6g} at index {bad}")
    return a.astype(np.int64, copy=False)


def check_labels(labels, name: str, n: int) -> np.ndarray:
    """``(n,)`` integer plane labels, ``>= 0`` or ``-1`` for none → int64."""
    a = as_array(labels, name)
    if a.shape != (n,):
        raise InvalidInput(f"{name}: expected shape ({n},) to match x_i, got {a.shape}")
    a = as_integer_array(a, name)
    if np.any(a < -1):
        raise InvalidInput(f"{name}: labels are >= 0, or -1 for none; got {int(a.min())}")
    return a


def check_real(value, name: str, unit: str = "") -> float:
    """A finite real number: a Python or NumPy number or a one-element array of one
    (booleans, strings, complex numbers refused)."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
    if isinstance(value, np.ndarray) and value.size == 1 and value.ndim <= 1 and value.dtype.kind in REAL_KINDS:
        value, ok = value.reshape(())[()], True
    try:
        v = float(value) if ok else np.nan
    except OverflowError:  # a Python integer beyond float64
        v = np.nan
    if not np.isfinite(v):
        raise InvalidInput(f"{name}: expected a finite number{unit and ' of ' + unit}, got {describe(value)}")
    return v


def check_positive(value, name: str, unit: str = "") -> float:
    """A finite positive number."""
    try:
        v = check_real(value, name, unit)
    except InvalidInput:
        v = np.nan
    if not v > 0:
        raise InvalidInput(f"{name}: expected a positive number{unit and ' of ' + unit}, got {describe(value)}")
    return v


def check_grey(image, name: str) -> np.ndarray:
    """A grey 8-bit image (H, W) uint8 of at least 32 × 32 pixels, as the detectors (SIFT, LSD)
    take it (:func:`vsynth.features.load_image` makes one); else InvalidInput naming ``name``."""
    if not isinstance(image, np.ndarray) or image.ndim != 2 or image.dtype != np.uint8:
        raise InvalidInput(f"{name}: expected a grey uint8 image (H, W) (vsynth.features.load_image makes one), "
                           f"got {describe(image)}")  # fmt: skip
    if min(image.shape) < 32:
        raise InvalidInput(f"{name}: image of {image.shape[1]}×{image.shape[0]} pixels is too small (at least 32×32)")
    return image


def check_generator(rng, name: str = "rng") -> np.random.Generator:
    """A NumPy ``Generator`` (seeded by the caller: results are reproducible given it)."""
    if not isinstance(rng, np.random.Generator):
        raise InvalidInput(f"{name}: expected a numpy.random.Generator, got {type(rng).__name__}")
    return rng
