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


def _read_table(path: str) -> np.ndarray:
    """An n-view table: one row per 3D entity, ``*`` → -1."""
    rows = [[-1 if tok == "*" else int(tok) for tok in line.split()] for line in open(path) if line.strip()]
    return np.array(rows, dtype=np.int64)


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
        cams = sorted(glob.glob(os.path.join(self.path, "3D", "*.P")))
        if not cams:
            raise InvalidInput(f"{path}: no 3D/*.P camera files; not a VGG multi-view set folder")
        names = [os.path.basename(c)[:-2] for c in cams]
        match = re.fullmatch(r"(.*?)(\d+)", names[0])
        self.prefix = match.group(1)
        self.views = [n[len(self.prefix) :] for n in names]
        self.name = os.path.basename(self.path.rstrip("/"))

    def _file(self, folder: str, name: str) -> str:
        return os.path.join(self.path, folder, self.prefix + name)

    def index(self, view: str) -> int:
        view = str(view).zfill(len(self.views[0]))
        if view not in self.views:
            raise InvalidInput(f"views: {view!r} is not a view of {self.name} (views {self.views})")
        return self.views.index(view)

    # ------------------------------------------------------------------ raw tables

    @cached_property
    def cameras(self) -> list[np.ndarray]:
        """(3, 4) camera matrices as stored (projectively accurate, any scale)."""
        return [np.loadtxt(self._file("3D", f"{v}.P")) for v in self.views]

    @cached_property
    def points3d(self) -> np.ndarray:
        """(M, 3) 3D points (row i ↔ row i of the n-view corner table)."""
        return np.loadtxt(self._file("3D", "p3d"))

    @cached_property
    def lines3d(self) -> np.ndarray:
        """(L, 6) 3D segments ``X0 Y0 Z0 X1 Y1 Z1``."""
        return np.loadtxt(self._file("3D", "l3d"))

    @cached_property
    def corner_table(self) -> np.ndarray:
        """(M, V) corner id of each 3D point in each view, -1 where unseen."""
        return _read_table(self._file("2D", "nview-corners"))

    @cached_property
    def line_table(self) -> np.ndarray:
        """(L, V) segment id of each 3D line in each view, -1 where unseen."""
        return _read_table(self._file("2D", "nview-lines"))

    def corners(self, view) -> np.ndarray:
        """(n, 2) interest points of a view (row = corner id)."""
        return np.loadtxt(self._file("2D", f"{self.views[self.index(view)]}.corners"))

    def lines(self, view) -> np.ndarray:
        """(m, 2, 2) line segments of a view (two endpoints each)."""
        table = np.loadtxt(self._file("2D", f"{self.views[self.index(view)]}.lines"), ndmin=2)
        return table[:, :4].reshape(-1, 2, 2)  # Model House adds two unexplained columns

    def image(self, view) -> np.ndarray | None:
        """The grey image of a view as a 2-D array, or None where the set has no images."""
        found = glob.glob(os.path.join(self.path, "images", f"{self.prefix}{self.views[self.index(view)]}.*"))
        if not found:
            return None
        from PIL import Image

        return np.asarray(Image.open(found[0]).convert("L"))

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
        ia, ib = self.index(a), self.index(b)
        table = self.corner_table
        both = (table[:, ia] >= 0) & (table[:, ib] >= 0)
        ids = np.flatnonzero(both)
        return Correspondences(self.corners(a)[table[ids, ia]], self.corners(b)[table[ids, ib]], ids)

    def line_matches(self, a, b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Segments matched between views a and b → (segments_a (L, 2, 2), segments_b, 3D ids)."""
        ia, ib = self.index(a), self.index(b)
        table = self.line_table
        ids = np.flatnonzero((table[:, ia] >= 0) & (table[:, ib] >= 0))
        return self.lines(a)[table[ids, ia]], self.lines(b)[table[ids, ib]], ids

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
