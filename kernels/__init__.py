"""Warp kernels of vsynth (installed as ``vsynth.kernels``): per-point and per-pixel work.

Points are structures of arrays: one 1-D array per coordinate. Every kernel has a float64
NumPy twin of the same name in :mod:`vsynth.twins`, and a thin host wrapper in
:mod:`vsynth.dense` (or :mod:`vsynth.render`) that validates, allocates and launches.
"""

from .correction import sampson_correction as sampson_correction
from .splatting import colour_kernels as colour_kernels
from .splatting import merge_depth as merge_depth
from .splatting import splat_depth as splat_depth
from .splatting import transform_pixels as transform_pixels
from .structure import relative_affine_structure as relative_affine_structure
from .transfer import transfer_points as transfer_points
from .transfer import transfer_view as transfer_view
