"""Scene cues of one observation — plane labels, parallel pairs, vanishing points, cameras —
validated once and moved into the normalising frame.

:func:`check_cues` is the pipeline's edge for everything beside the correspondences; what
it returns (:class:`Cues`) is trusted by every later stage.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import (
    as_array,
    as_integer_array,
    check_homogeneous,
    check_labels,
    check_matrix,
    check_nonsingular,
    check_segments,
    describe,
    is_empty,
    rescaled,
)
from .errors import InvalidInput
from .frame import Frame
from .vanishing import intersect_segments


@dataclass(frozen=True, eq=False)
class Cues:
    """Validated scene cues, in the normalising frame.

    plane : (N,) int64 labels, -1 off the planes, or None.
    parallel : (P, 2) int64 pairs of labels of parallel planes, or None.
    vp_i, vp_j : (V, 3) homogeneous vanishing points, or None.
    segments_i, segments_j : V arrays (L, 2, 2) of segments meeting in each vanishing point, or None.
    P_i, P_j : (3, 4) cameras, or None.
    """

    plane: np.ndarray | None
    parallel: np.ndarray | None
    vp_i: np.ndarray | None
    vp_j: np.ndarray | None
    segments_i: list | None
    segments_j: list | None
    P_i: np.ndarray | None
    P_j: np.ndarray | None

    @property
    def n_pairs(self) -> int:
        return 0 if self.parallel is None else len(self.parallel)

    @property
    def n_vanishing(self) -> int:
        return 0 if self.vp_i is None else len(self.vp_i)


def check_cues(n: int, frame: Frame, plane, parallel, vp_i, vp_j, seg_i, seg_j, P_i, P_j) -> Cues:
    """Validate the cues of N correspondences (pixels) and map them into ``frame``.

    An empty cue (None, or an array or list with no element: ``parallel`` (0, 2), ``vp_i``
    (0, 3), segments (0, L, 2, 2)…) is absent. Vanishing points absent but segments given:
    each vanishing point is the intersection of its segments (in the frame)."""
    plane, parallel, vp_i, vp_j, seg_i, seg_j, P_i, P_j = (
        None if is_empty(v) else v for v in (plane, parallel, vp_i, vp_j, seg_i, seg_j, P_i, P_j)
    )
    labels = None if plane is None else check_labels(plane, "plane", n)
    pairs = None if parallel is None else _check_pairs(parallel, labels)
    if (seg_i is None) != (seg_j is None):
        raise InvalidInput("vp_segments_i, vp_segments_j: give the segments of both views, or neither")
    if seg_i is not None:
        seg_i = [frame.points(s) for s in _segment_sets(seg_i, "vp_segments_i")]
        seg_j = [frame.points(s) for s in _segment_sets(seg_j, "vp_segments_j")]
        if len(seg_j) != len(seg_i):
            raise InvalidInput(
                f"vp_segments_j: expected {len(seg_i)} sets of segments to match vp_segments_i, got {len(seg_j)}"
            )
    if (vp_i is None) != (vp_j is None):
        raise InvalidInput("vp_i, vp_j: give the vanishing points of both views, or neither")
    if vp_i is not None:
        vp_i = frame.vectors(check_homogeneous(vp_i, "vp_i"))
        vp_j = frame.vectors(check_homogeneous(vp_j, "vp_j", n=len(vp_i)))
        if seg_i is not None and len(seg_i) != len(vp_i):
            raise InvalidInput(
                f"vp_segments_i: expected {len(vp_i)} sets of segments, one per vanishing point, got {len(seg_i)}"
            )
    elif seg_i is not None:
        vp_i = np.array([intersect_segments(s) for s in seg_i])
        vp_j = np.array([intersect_segments(s) for s in seg_j])
    if (P_i is None) != (P_j is None):
        raise InvalidInput("P_i, P_j: give both camera matrices, or neither")
    if P_i is not None:
        P_i, P_j = (frame.camera(_check_camera(P, name)) for P, name in ((P_i, "P_i"), (P_j, "P_j")))
    return Cues(labels, pairs, vp_i, vp_j, seg_i, seg_j, P_i, P_j)


def _check_camera(P, name: str) -> np.ndarray:
    P = rescaled(check_matrix(P, name, (3, 4)))  # a camera's scale does not matter
    check_nonsingular(P[:, :3], f"{name}[:, :3]")
    return P


def _segment_sets(segments, name: str) -> list:
    """V segment sets: a (V, L, 2, 2) array, or a list or tuple of V (L_v, 2, 2) arrays."""
    if isinstance(segments, np.ndarray) and (segments.ndim == 4 or (segments.ndim == 1 and segments.dtype.kind == "O")):
        segments = list(segments)
    if not isinstance(segments, (list, tuple)):
        raise InvalidInput(
            f"{name}: expected V sets of (L, 2, 2) segments (a (V, L, 2, 2) array or a list of V arrays), "
            f"got {describe(segments)}"
        )
    return [check_segments(s, f"{name}[{k}]") for k, s in enumerate(segments)]


def _check_pairs(parallel, labels) -> np.ndarray:
    pairs = as_array(parallel, "parallel")
    if pairs.ndim == 1 and pairs.size == 2:
        pairs = pairs[None, :]
    if pairs.ndim != 2 or pairs.shape[1] != 2:
        raise InvalidInput(f"parallel: expected (P, 2) pairs of plane labels, got shape {pairs.shape}")
    pairs = as_integer_array(pairs, "parallel")
    if labels is None:
        raise InvalidInput("parallel: given without plane labels (plane)")
    if np.any(pairs < 0):
        row, col = (int(i) for i in np.argwhere(pairs < 0)[0])
        raise InvalidInput(
            f"parallel[{row}, {col}]: label {int(pairs[row, col])} is no plane (plane labels are >= 0; -1 marks "
            "correspondences off the planes)"
        )
    present = sorted(set(labels[labels >= 0].tolist()))
    for (row, col), label in np.ndenumerate(pairs):
        count = int(np.sum(labels == label))
        if count == 0:
            raise InvalidInput(f"parallel[{row}, {col}]: label {int(label)} names no plane (labels present: {present})")
        if count < 4:
            raise InvalidInput(
                f"parallel[{row}, {col}]: plane {int(label)} has {count} correspondences, at least 4 are needed"
            )
    for row, (a, b) in enumerate(pairs):
        if a == b:
            raise InvalidInput(f"parallel[{row}]: a plane cannot be parallel to itself (label {int(a)} twice)")
    if len(pairs) >= 2 and len(set(pairs[:2].ravel().tolist())) < 4:
        raise InvalidInput(f"parallel: the two pairs must name four different planes, got {pairs[:2].tolist()}")
    return pairs.astype(np.int64)
