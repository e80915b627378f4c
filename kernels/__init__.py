"""Warp kernels of vsynth (installed as ``vsynth.kernels``): per-point work only.

Points are structures of arrays: one 1-D array per coordinate. Every kernel has a float64
NumPy twin of the same name in :mod:`vsynth.twins`, and a thin host wrapper in
:mod:`vsynth.dense` (or :mod:`vsynth.render`) that validates, allocates and launches.
"""

from .correction import sampson_correction as sampson_correction
from .structure import relative_affine_structure as relative_affine_structure
from .transfer import transfer_points as transfer_points
from .transfer import transfer_view as transfer_view
