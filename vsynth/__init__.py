"""vsynth — physically valid in-between views from two uncalibrated photographs.

Canclini, Malapelle, Marcon, Tubaro, Fusiello, *View-synthesis from Uncalibrated Cameras
and Parallel planes*. Conventions: :mod:`vsynth.conventions`; errors: :mod:`vsynth.errors`.
"""

from .dense import relative_affine_structure as relative_affine_structure
from .dense import sampson_correction as sampson_correction
from .dense import transfer_points as transfer_points
from .errors import DegenerateConfiguration as DegenerateConfiguration
from .errors import InvalidInput as InvalidInput
from .errors import NoPrincipalLogarithm as NoPrincipalLogarithm
from .errors import NotParallel as NotParallel
from .errors import VSynthError as VSynthError
from .exposure import estimate_exposure as estimate_exposure
from .fields import DenseStructure as DenseStructure
from .fields import dense_structure as dense_structure
from .frontend import from_images as from_images
from .pipeline import ViewSynthesis as ViewSynthesis
from .splat import RenderPlan as RenderPlan
from .splat import render_view as render_view

__version__ = "0.1.0"
