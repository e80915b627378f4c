"""Reading ``.npz`` files that may be anything: every member checked before it is read.

``np.load`` trusts a file: a ``.npy`` given for an ``.npz`` comes back as an array, a corrupt
member header raises whatever the tokenizer raises, and a header declaring a shape far
beyond the file makes it allocate that much. :func:`read_npz` instead opens the zip itself,
parses each member's ``.npy`` header (:mod:`numpy.lib.format`), and refuses, with one
:class:`~vsynth.errors.InvalidInput` line naming the member, anything that is not a
C- or Fortran-ordered array of real numbers whose declared size fits the bytes the member
holds — before any array data is read into memory.
"""

from __future__ import annotations

import os
import tokenize
import zipfile

import numpy as np
import numpy.lib.format as npy

from ._checks import _KIND_NAMES, REAL_KINDS
from .errors import InvalidInput


def read_npz(
    path: str, *, kinds: dict[str, str] | None = None, max_bytes: int = 1 << 34, skip=None
) -> dict[str, np.ndarray]:
    """Every member of the ``.npz`` at ``path``, validated as described in the module.

    Parameters
    ----------
    path : the file.
    kinds : key → allowed dtype kinds (default :data:`REAL_KINDS` for every key).
    max_bytes : the most one member may declare (16 GiB by default).
    skip : a predicate of the key; members it holds for are neither read nor checked.
    """
    name = os.path.basename(path) or path
    if not os.path.exists(path):
        raise InvalidInput(f"{path}: no such file")
    if os.path.isdir(path):
        raise InvalidInput(f"{path}: is a directory, not an .npz file")
    try:
        archive = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        what = "a .npy array, not an .npz archive" if _is_npy(path) else "not an .npz archive (not a zip file)"
        raise InvalidInput(f"{path}: {what}") from None
    except OSError as exc:
        raise InvalidInput(f"{path}: cannot be read ({exc.strerror or exc})") from None
    arrays = {}
    with archive:
        for info in archive.infolist():
            key = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            if skip is not None and skip(key):
                continue
            if key in arrays:  # a zip may hold one name twice: which is meant is not for us to guess
                raise InvalidInput(f"{name}: {key}: appears twice in the archive")
            allowed = (kinds or {}).get(key, REAL_KINDS)
            arrays[key] = _member(archive, info, f"{name}: {key}", allowed, max_bytes)
    return arrays


def _is_npy(path: str) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(6) == b"\x93NUMPY"
    except OSError:
        return False


def _member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, name: str, kinds: str, max_bytes: int) -> np.ndarray:
    try:
        with archive.open(info) as f:
            try:
                version = npy.read_magic(f)
                read_header = {(1, 0): npy.read_array_header_1_0, (2, 0): npy.read_array_header_2_0}.get(version)
                if read_header is None:
                    raise ValueError(f"unsupported .npy format version {version}")
                shape, fortran, dtype = read_header(f, max_header_size=10_000)
            except (
                ValueError,
                SyntaxError,
                tokenize.TokenError,
                TypeError,
                EOFError,
                MemoryError,
                RecursionError,
            ) as exc:
                raise InvalidInput(f"{name}: not a valid .npy member ({_short(exc)})") from None
            if any(not isinstance(d, int) or d < 0 for d in shape):
                raise InvalidInput(f"{name}: not a valid .npy member (shape {shape} has a negative dimension)")
            if dtype.kind not in kinds or dtype.hasobject or dtype.fields is not None or dtype.subdtype is not None:
                raise InvalidInput(f"{name}: expected {_describe(kinds)}, got {_KIND_NAMES.get(dtype.kind, dtype.str)}")
            count = int(np.prod(shape, dtype=object))
            declared = count * dtype.itemsize
            available = info.file_size - f.tell()
            if declared > max_bytes:
                raise InvalidInput(
                    f"{name}: declares shape {shape} ({declared:,} bytes), over the {max_bytes:,} allowed"
                )
            if declared > available:
                raise InvalidInput(f"{name}: declares shape {shape} ({declared:,} bytes) but holds {available:,}")
            data = f.read(declared)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, NotImplementedError) as exc:
        raise InvalidInput(f"{name}: the archive member cannot be read ({_short(exc)})") from None
    if len(data) != declared:
        raise InvalidInput(f"{name}: truncated ({len(data):,} of {declared:,} bytes)")
    array = np.frombuffer(data, dtype=dtype, count=count)
    return array.reshape(shape, order="F" if fortran else "C").astype(dtype.newbyteorder("="), copy=True)


def _describe(kinds: str) -> str:
    names = {"i": "integers", "u": "integers", "f": "floating point numbers", "b": "booleans", "U": "strings"}
    return "an array of " + " or ".join(dict.fromkeys(names[k] for k in kinds))


def _short(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text[:120]
