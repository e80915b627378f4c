"""Warp kernels of vsynth (installed as ``vsynth.kernels``): per-point and per-pixel work.

Each kernel comes in two layouts of one ``@wp.func``: columns (one 1-D array per
coordinate) and rows (the flat view of contiguous ``(N, 2)`` points, suffix ``_rows``).
Every kernel has a float64 NumPy twin of the same name in :mod:`vsynth.twins` (the
correction kernels come from :func:`sampson_correction_kernels`, one pair per iteration
count), and a thin
host wrapper in :mod:`vsynth.dense` (NumPy and device arrays, one layout) or
:mod:`vsynth.render` (render loops, either layout) that validates, allocates and launches.
The image splatting kernels (``splatting.py``: per-pixel, the host side in
:mod:`vsynth.splat`) have their twins in :mod:`vsynth.splat_twins`, the gathering kernels
(``gathering.py``, the same renderer's default) theirs in :mod:`vsynth.gather_twins`.
"""

from .correction import sampson_correction_kernels as sampson_correction_kernels
from .gathering import gather_kernels as gather_kernels
from .gathering import mat44d as mat44d
from .gathering import splat_inverse_depth as splat_inverse_depth
from .splatting import Vignetting as Vignetting
from .splatting import colour_kernels as colour_kernels
from .splatting import merge_depth as merge_depth
from .splatting import splat_depth as splat_depth
from .splatting import transform_pixels as transform_pixels
from .structure import relative_affine_structure as relative_affine_structure
from .structure import relative_affine_structure_rows as relative_affine_structure_rows
from .transfer import transfer_points as transfer_points
from .transfer import transfer_points_rows as transfer_points_rows
from .transfer import transfer_view as transfer_view
from .transfer import transfer_view_pair as transfer_view_pair
from .transfer import transfer_view_pair_rows as transfer_view_pair_rows
from .transfer import transfer_view_rows as transfer_view_rows
