"""The one exception hierarchy of vsynth.

``VSynthError``
 ├── ``InvalidInput`` (also a ``ValueError``): the caller passed something wrong — a shape,
 │    a count, a NaN, a label that names nothing. The message names the argument.
 │    └── ``vsynth.cliargs.UsageError``: the command line itself is wrong (an unknown
 │         option, a missing or malformed value).
 └── ``DegenerateConfiguration``: the input is well formed, but the geometry cannot
      determine the quantity asked for (collinear points, a vanishing point on the planes of
      its pair, two "parallel" pairs whose pencils do not meet, a point at the epipole…).
      ├── ``NoPrincipalLogarithm``: the motion matrix has an eigenvalue on the closed
      │    negative real axis, so ``M**t`` is not defined.
      ├── ``NotParallel``: a plane labelled parallel to others does not fit them (refined
      │    mode): its ``label`` says which.
      └── ``vsynth.confidence.UnreliableFit``: a fit refused by its necessary conditions or
           its predicted error (``vsynth.confidence.assess``); its ``assessment`` says why.

The two defined elsewhere live beside what raises them (the argument parser, the assessment).
"""


class VSynthError(Exception):
    """Base class of every error vsynth raises on purpose."""


class InvalidInput(VSynthError, ValueError):
    """An argument has the wrong shape, type, size or value; the message names it."""


class DegenerateConfiguration(VSynthError):
    """The data are well formed but do not determine the requested quantity."""


class NoPrincipalLogarithm(DegenerateConfiguration):
    """``M`` has an eigenvalue on the closed negative real axis: ``M**t`` does not exist."""


class NotParallel(DegenerateConfiguration):
    """A plane given as parallel to others fits far worse with them than alone."""

    def __init__(self, message: str, label: int):
        super().__init__(message)
        self.label = label
