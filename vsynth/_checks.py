"""Validation at the edge: every public function checks its arguments here, once.

Each helper returns a float64 NumPy copy (or view) of a valid argument and raises
``InvalidInput`` naming the argument, what was expected and what came. Every array check
converts through :func:`as_float_array` exactly once, so counting its calls counts the
validation passes (``tests/test_architecture.py`` does). Degenerate *data* (well-formed but
not determining the answer) is :mod:`vsynth._guards`' business, not this module's.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import InvalidInput


def as_float_array(value, name: str) -> np.ndarray:
    """``value`` as a float64 NumPy array (no copy when it already is one)."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"{name}: expected a numeric array, got {type(value).__name__} ({exc})") from None
    return a


def require_finite(a: np.ndarray, name: str) -> None:
    """Raise ``InvalidInput`` naming the first NaN or inf of ``a``."""
    bad = ~np.isfinite(a)
    if bad.any():
        where = np.argwhere(bad)[0]
        raise InvalidInput(f"{name}: contains NaN or inf (first at index {tuple(int(i) for i in where)})")


def check_points(x, name: str, *, min_n: int = 1, n: int | None = None, distinct: int | None = None) -> np.ndarray:
    """``(N, 2)`` finite pixel points with ``N >= min_n`` (``N == n`` if given) and at least
    ``distinct`` distinct rows."""
    a = as_float_array(x, name)
    if a.ndim != 2 or a.shape[1] != 2:
        raise InvalidInput(f"{name}: expected shape (N, 2), got {a.shape}")
    if n is not None and a.shape[0] != n:
        raise InvalidInput(f"{name}: expected {n} points to match the other view, got {a.shape[0]}")
    if a.shape[0] < min_n:
        raise InvalidInput(f"{name}: at least {min_n} points are needed, got {a.shape[0]}")
    require_finite(a, name)
    if distinct is not None:
        k = len(np.unique(a, axis=0))
        if k < distinct:
            raise InvalidInput(f"{name}: at least {distinct} distinct points are needed, got {k} (coincident points)")
    return a


def check_correspondences(x_i, x_j, *, min_n: int = 1, names: Sequence[str] = ("x_i", "x_j")):
    """Two ``(N, 2)`` point sets of the same N, each with ``min_n`` distinct points."""
    a = check_points(x_i, names[0], min_n=min_n, distinct=min_n)
    b = check_points(x_j, names[1], min_n=min_n, n=a.shape[0], distinct=min_n)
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
    if s[-1] <= rcond * s[0]:
        raise InvalidInput(f"{name}: matrix is singular (condition number {s[0] / max(s[-1], 1e-300):.3g})")
    return A


def check_homogeneous(v, name: str, *, min_n: int = 1, n: int | None = None) -> np.ndarray:
    """``(V, 3)`` finite, non-zero homogeneous vectors (a single ``(3,)`` becomes ``(1, 3)``)."""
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
    zero = np.linalg.norm(a, axis=1) == 0
    if zero.any():
        raise InvalidInput(f"{name}: row {int(np.argmax(zero))} is the zero vector, which is no point")
    return a


def check_times(t, name: str = "t") -> np.ndarray:
    """A finite scalar or 1-D sequence of t values → ``(K,)`` float64, K >= 1."""
    a = as_float_array(t, name)
    if a.ndim == 0:
        a = a[None]
    if a.ndim != 1 or a.size == 0:
        raise InvalidInput(f"{name}: expected a scalar or a non-empty 1-D sequence, got shape {a.shape}")
    require_finite(a, name)
    return a


def check_index(i, name: str, n: int) -> int:
    """An integer index into ``n`` items."""
    try:
        k = int(np.asarray(i).item())
    except (TypeError, ValueError):
        raise InvalidInput(f"{name}: expected an integer index, got {i!r}") from None
    if np.asarray(i).dtype.kind not in "iu" and float(np.asarray(i)) != k:
        raise InvalidInput(f"{name}: expected an integer index, got {i!r}")
    if not 0 <= k < n:
        raise InvalidInput(f"{name}: index {k} is out of range for {n} correspondences")
    return k


def check_segments(s, name: str, *, min_n: int = 2, n: int | None = None) -> np.ndarray:
    """``(L, 2, 2)`` finite image segments (two endpoints each, pixels) of non-zero length,
    ``L >= min_n`` (``L == n`` if given)."""
    a = as_float_array(s, name)
    if a.ndim == 3 and a.shape[0] == 0 and min_n == 0:
        a = a.reshape(0, 2, 2)
    if a.ndim != 3 or a.shape[1:] != (2, 2) or a.shape[0] < min_n:
        raise InvalidInput(f"{name}: expected finite (L >= {min_n}, 2, 2) segment endpoints, got shape {a.shape}")
    if n is not None and a.shape[0] != n:
        raise InvalidInput(f"{name}: expected {n} segments to match the other view, got {a.shape[0]}")
    require_finite(a, name)
    length = np.linalg.norm(a[:, 1] - a[:, 0], axis=1)
    if np.any(length == 0):
        raise InvalidInput(f"{name}: segment {int(np.argmin(length))} has zero length")
    return a


def check_labels(labels, name: str, n: int) -> np.ndarray:
    """``(n,)`` integer plane labels, ``>= 0`` or ``-1`` for none → int64."""
    a = np.asarray(labels)
    if a.shape != (n,):
        raise InvalidInput(f"{name}: expected shape ({n},) to match x_i, got {a.shape}")
    if a.dtype.kind not in "iu":
        if a.dtype.kind != "f" or not np.all(np.isfinite(a)) or np.any(a != np.round(a)):
            raise InvalidInput(f"{name}: expected integer labels, got dtype {a.dtype}")
    a = a.astype(np.int64)
    if np.any(a < -1):
        raise InvalidInput(f"{name}: labels are >= 0, or -1 for none; got {int(a.min())}")
    return a


def check_positive(value, name: str, unit: str = "") -> float:
    """A finite positive number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInput(f"{name}: expected a positive number{unit and ' of ' + unit}, got {value!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise InvalidInput(f"{name}: expected a positive number{unit and ' of ' + unit}, got {value!r}")
    return v


def check_generator(rng, name: str = "rng") -> np.random.Generator:
    """A NumPy ``Generator`` (seeded by the caller: results are reproducible given it)."""
    if not isinstance(rng, np.random.Generator):
        raise InvalidInput(f"{name}: expected a numpy.random.Generator, got {type(rng).__name__}")
    return rng
