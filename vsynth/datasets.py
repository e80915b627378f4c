"""Loader for the VGG Oxford multi-view data format (images, corners, n-view matches,
camera matrices, 3D points, line segments and their matches).

A set folder holds ``2D/`` (``<p>NNN.corners``, ``<p>NNN.lines``, ``<p>nview-corners``,
``<p>nview-lines``), ``3D/`` (``<p>NNN.P``, ``<p>p3d``, ``<p>l3d``) and optionally
``images/``, where the prefix ``<p>`` is e.g. ``bt.`` (Corridor), ``house.`` (Model House) or
empty (Merton, Library, Wadham). Corner and line ids in the n-view tables are 0-based row
numbers; ``*`` means "not seen in that view".

Some sets (Corridor, Model House) use a mirrored, left-handed world frame; :meth:`VGGSet.
metric_cameras` returns cameras ``K [R | t]`` with ``det R = +1`` and points in front of
them, the frame flipped where needed (``P diag(1, 1, -1, 1)``, ``X (1, 1, -1)``).
"""

from __future__ import annotations

import glob
import os
import re
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.linalg

from .conventions import homogeneous
from .errors import InvalidInput
from .imagefile import read_image


def _open(path: str, root: str):
    try:
        return open(path, encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise InvalidInput(f"{_rel(path, root)}: missing (a VGG set needs it)") from None
    except OSError as exc:
        raise InvalidInput(f"{_rel(path, root)}: cannot be read ({exc.strerror or exc})") from None


def _rel(path: str, root: str) -> str:
    return os.path.relpath(path, os.path.dirname(root))


def _read_table(path: str, root: str, views: int) -> np.ndarray:
    """An n-view table: one row per 3D entity, one column per view, ids ``>= 0`` or ``*`` → -1."""
    rows = []
    try:
        with _open(path, root) as f:
            for number, line in enumerate(f, 1):
                tokens = line.split()
                if not tokens:
                    continue
                if len(tokens) != views:
                    raise InvalidInput(f"{_rel(path, root)}: line {number} has {len(tokens)} entries, expected one per "
                                       f"view ({views})")  # fmt: skip
                if not all(tok == "*" or tok.isdigit() for tok in tokens):
                    bad = next(tok for tok in tokens if not (tok == "*" or tok.isdigit()))
                    raise InvalidInput(f"{_rel(path, root)}: line {number}: {bad[:20]!r} is neither an id nor '*'")
                rows.append([-1 if tok == "*" else int(tok) for tok in tokens])
    except UnicodeDecodeError:
        raise InvalidInput(f"{_rel(path, root)}: not a text table") from None
    if not rows:
        raise InvalidInput(f"{_rel(path, root)}: empty table")
    table = np.array(rows, dtype=np.int64) if max(max(r) for r in rows) < 2**62 else None
    if table is None:
        raise InvalidInput(f"{_rel(path, root)}: an id is out of range")
    return table


def _read_numbers(path: str, root: str, columns, what: str) -> np.ndarray:
    """A whitespace-separated table of finite numbers, ``columns`` per row (an int, or a
    minimum given as ``(k, None)``) → (rows, columns) float64."""
    with _open(path, root) as f:
        try:
            a = np.loadtxt(f, ndmin=2)
        except (ValueError, UnicodeDecodeError) as exc:
            first = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
            raise InvalidInput(f"{_rel(path, root)}: not a table of numbers ({what}): {first}") from None
    low, high = columns if isinstance(columns, tuple) else (columns, columns)
    if a.size == 0 or a.shape[1] < low or (high is not None and a.shape[1] != high):
        want = f"{low}" if high == low else f"at least {low}"
        raise InvalidInput(f"{_rel(path, root)}: expected {want} numbers per row ({what}), got shape {a.shape}")
    if not np.isfinite(a).all():
        raise InvalidInput(f"{_rel(path, root)}: contains NaN or inf ({what})")
    return a


def decompose_camera(P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``P ≅ K [R | t]``: K upper triangular with positive diagonal and ``K[2, 2] = 1``.

    R may have determinant −1 for a mirrored frame; the caller fixes the frame.
    """
    K, R = scipy.linalg.rq(P[:, :3])
    signs = np.diag(np.sign(np.diag(K)))
    K, R = K @ signs, signs @ R
    scale = K[2, 2]
    t = np.linalg.solve(K, P[:, 3])
    return K / scale, R, t


@dataclass(frozen=True)
class Correspondences:
    """Points seen in two views: pixel positions and their 3D point ids."""

    x_a: np.ndarray  # (N, 2)
    x_b: np.ndarray  # (N, 2)
    ids: np.ndarray  # (N,) rows of the 3D point table


class VGGSet:
    """One VGG multi-view set, read lazily from its folder."""

    def __init__(self, path: str):
        self.path = os.path.abspath(path)
        if not os.path.isdir(self.path):
            raise InvalidInput(f"{path}: not a folder (a VGG multi-view set has 2D/ and 3D/)")
        cams = sorted(glob.glob(os.path.join(glob.escape(self.path), "3D", "*.P")))
        names = [os.path.basename(c)[:-2] for c in cams]
        matches = [re.fullmatch(r"(.*?)(\d+)", n) for n in names]
        if not cams or not all(matches) or len({m.group(1) for m in matches}) != 1:
            raise InvalidInput(f"{path}: no 3D/<prefix>NNN.P camera files; not a VGG multi-view set folder")
        self.prefix = matches[0].group(1)
        self.views = [n[len(self.prefix) :] for n in names]
        if len({len(v) for v in self.views}) != 1:
            raise InvalidInput(f"{path}: camera files numbered with different widths ({self.views})")
        self.name = os.path.basename(self.path.rstrip("/"))

    def _file(self, folder: str, name: str) -> str:
        return os.path.join(self.path, folder, self.prefix + name)

    def index(self, view: str, name: str = "views") -> int:
        """The position of ``view`` (e.g. "3" or "003") among the set's views; InvalidInput
        naming ``name`` if it is none of them."""
        view = str(view).zfill(len(self.views[0]))
        if view not in self.views:
            raise InvalidInput(f"{name}: {view!r} is not a view of {self.name} (views {self.views})")
        return self.views.index(view)

    # ------------------------------------------------------------------ raw tables

    @cached_property
    def cameras(self) -> list[np.ndarray]:
        """(3, 4) camera matrices as stored (projectively accurate, any scale)."""
        cams = []
        for v in self.views:
            path = self._file("3D", f"{v}.P")
            P = _read_numbers(path, self.path, 4, "a 3×4 camera matrix")
            if P.shape != (3, 4) or not np.linalg.matrix_rank(P[:, :3]) == 3:
                raise InvalidInput(f"{_rel(path, self.path)}: expected a 3×4 camera matrix with an invertible left 3×3 "
                                   f"block, got shape {P.shape}")  # fmt: skip
            cams.append(P)
        return cams

    @cached_property
    def points3d(self) -> np.ndarray:
        """(M, 3) 3D points (row i ↔ row i of the n-view corner table)."""
        return _read_numbers(self._file("3D", "p3d"), self.path, 3, "3D points X Y Z")

    @cached_property
    def lines3d(self) -> np.ndarray:
        """(L, 6) 3D segments ``X0 Y0 Z0 X1 Y1 Z1``."""
        return _read_numbers(self._file("3D", "l3d"), self.path, 6, "3D segments")

    @cached_property
    def corner_table(self) -> np.ndarray:
        """(M, V) corner id of each 3D point in each view, -1 where unseen."""
        path = self._file("2D", "nview-corners")
        table = _read_table(path, self.path, len(self.views))
        if len(table) != len(self.points3d):
            raise InvalidInput(f"{_rel(path, self.path)}: {len(table)} rows, but 3D/{self.prefix}p3d has "
                               f"{len(self.points3d)} points (one row per point)")  # fmt: skip
        return table

    @cached_property
    def line_table(self) -> np.ndarray:
        """(L, V) segment id of each 3D line in each view, -1 where unseen."""
        path = self._file("2D", "nview-lines")
        table = _read_table(path, self.path, len(self.views))
        if len(table) != len(self.lines3d):
            raise InvalidInput(f"{_rel(path, self.path)}: {len(table)} rows, but 3D/{self.prefix}l3d has "
                               f"{len(self.lines3d)} segments (one row per segment)")  # fmt: skip
        return table

    def _ids(self, table: np.ndarray, column: int, count: int, what: str, table_name: str) -> np.ndarray:
        ids = table[:, column]
        if ids.max(initial=-1) >= count:
            raise InvalidInput(f"2D/{self.prefix}{table_name}: view {self.views[column]} refers to {what} "
                               f"{int(ids.max())}, but that view has {count}")  # fmt: skip
        return ids

    def corner_ids(self, view) -> np.ndarray:
        """(M,) the corner id of each 3D point in ``view`` (-1 unseen), checked against its corners."""
        k = self.index(view)
        return self._ids(self.corner_table, k, len(self.corners(view)), "corner", "nview-corners")

    def corners(self, view) -> np.ndarray:
        """(n, 2) interest points of a view (row = corner id)."""
        return _read_numbers(self._file("2D", f"{self.views[self.index(view)]}.corners"), self.path, 2, "corners u v")

    def lines(self, view) -> np.ndarray:
        """(m, 2, 2) line segments of a view (two endpoints each)."""
        path = self._file("2D", f"{self.views[self.index(view)]}.lines")
        table = _read_numbers(path, self.path, (4, None), "segments u0 v0 u1 v1")
        return table[:, :4].reshape(-1, 2, 2)  # Model House adds two unexplained columns

    def image_path(self, view) -> str | None:
        """The image file of a view (``images/<prefix><view>.*``, the first by name), or None
        where the set has none."""
        pattern = f"{glob.escape(self.prefix)}{glob.escape(self.views[self.index(view)])}.*"
        found = sorted(glob.glob(os.path.join(glob.escape(self.path), "images", pattern)))
        return found[0] if found else None

    def image(self, view) -> np.ndarray | None:
        """The grey image of a view as a 2-D array, or None where the set has no images."""
        path = self.image_path(view)
        return None if path is None else read_image(path, _rel(path, self.path), grey=True)

    def image_size(self, view) -> tuple[int, int]:
        """(width, height): of the image, or bounding the corners where there is none."""
        img = self.image(view)
        if img is not None:
            return img.shape[1], img.shape[0]
        c = self.corners(view)
        return int(np.ceil(c[:, 0].max() + 1)), int(np.ceil(c[:, 1].max() + 1))

    # ------------------------------------------------------------------ pairs

    def correspondences(self, a, b) -> Correspondences:
        """Corners of the 3D points seen in views a and b."""
        id_a, id_b = self.corner_ids(a), self.corner_ids(b)
        ids = np.flatnonzero((id_a >= 0) & (id_b >= 0))
        return Correspondences(self.corners(a)[id_a[ids]], self.corners(b)[id_b[ids]], ids)

    def line_matches(self, a, b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Segments matched between views a and b → (segments_a (L, 2, 2), segments_b, 3D ids)."""
        ia, ib = self.index(a), self.index(b)
        table = self.line_table
        l_a, l_b = self.lines(a), self.lines(b)
        self._ids(table, ia, len(l_a), "segment", "nview-lines")
        self._ids(table, ib, len(l_b), "segment", "nview-lines")
        ids = np.flatnonzero((table[:, ia] >= 0) & (table[:, ib] >= 0))
        return l_a[table[ids, ia]], l_b[table[ids, ib]], ids

    # ------------------------------------------------------------------ metric frame

    @cached_property
    def mirrored(self) -> bool:
        """True where the world frame is left-handed (``det P[:, :3] < 0`` with points in front)."""
        P = self.cameras[0]
        seen = self.corner_table[:, 0] >= 0
        depth = (homogeneous(self.points3d[seen]) @ P.T)[:, 2]
        return bool(np.linalg.det(P[:, :3]) * np.sign(np.median(depth)) < 0)

    @cached_property
    def metric_points(self) -> np.ndarray:
        """3D points in a right-handed frame (the z axis flipped for mirrored sets)."""
        return self.points3d * (1, 1, -1) if self.mirrored else self.points3d.copy()

    @cached_property
    def metric_lines(self) -> np.ndarray:
        """3D segments in the right-handed frame (see :attr:`metric_points`)."""
        return self.lines3d * (1, 1, -1, 1, 1, -1) if self.mirrored else self.lines3d.copy()

    @cached_property
    def metric_cameras(self) -> list[np.ndarray]:
        """``P = K [R | t]`` per view, ``K[2, 2] = 1``, ``det R = +1``, points in front."""
        out = []
        flip = np.diag([1.0, 1.0, -1.0, 1.0]) if self.mirrored else np.eye(4)
        for P in self.cameras:
            K, R, t = decompose_camera(P @ flip)
            if np.linalg.det(R) < 0:  # overall sign of P: −P has the same projections
                R, t = -R, -t
            out.append(K @ np.column_stack([R, t]))
        return out

    def centre(self, view) -> np.ndarray:
        """Camera centre of a view in the metric frame."""
        P = self.metric_cameras[self.index(view)]
        return -np.linalg.solve(P[:, :3], P[:, 3])
