"""vsynth — physically valid in-between views from two uncalibrated photographs.

Canclini, Malapelle, Marcon, Tubaro, Fusiello, *View-synthesis from Uncalibrated Cameras
and Parallel planes*. Conventions: :mod:`vsynth.conventions`; errors: :mod:`vsynth.errors`.
"""

import os as _os

# In a source checkout kernels/ sits beside vsynth/ (installed, it is vsynth/kernels): let a
# `python -m …` run from the repository root find it as vsynth.kernels too.
if not _os.path.isdir(_os.path.join(__path__[0], "kernels")):
    __path__.append(_os.path.dirname(_os.path.abspath(__path__[0])))

from .dense import relative_affine_structure as relative_affine_structure  # noqa: E402
from .dense import sampson_correction as sampson_correction  # noqa: E402
from .dense import transfer_points as transfer_points  # noqa: E402
from .errors import DegenerateConfiguration as DegenerateConfiguration  # noqa: E402
from .errors import InvalidInput as InvalidInput  # noqa: E402
from .errors import NoPrincipalLogarithm as NoPrincipalLogarithm  # noqa: E402
from .errors import NotParallel as NotParallel  # noqa: E402
from .errors import VSynthError as VSynthError  # noqa: E402
from .pipeline import ViewSynthesis as ViewSynthesis  # noqa: E402

__version__ = "0.1.0"
