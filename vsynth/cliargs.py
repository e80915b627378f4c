"""The command line's arguments: a parser whose errors are one line, and the option types
every subcommand shares, each checked while the arguments are parsed — before any work.

A subcommand plugs in with :class:`ArgumentParser` (``add_subparsers`` makes its parsers of
the same class) and these types::

    sub.add_argument("-o", "--out", type=output_file, required=True)
    sub.add_argument("--trials", type=count(MAX_TRIALS), default=200)
    sub.add_argument("--seed", type=seed, default=0)
    add_device_option(sub)                       # --device, checked once Warp is up

A bad value ends the run as ``vsynth: error: argument --seed: …`` (exit status 2, see
:mod:`vsynth.cliruntime`); ``--help`` still prints the usage.
"""

from __future__ import annotations

import argparse
import math
import re

from ._checks import MAX_SEED
from ._io import output_dir_problem, output_file_problem
from .errors import InvalidInput

#: Most noise realisations / trials a command runs.
MAX_TRIALS = 1_000_000
#: Most worker processes.
MAX_WORKERS = 256
#: Most values of t in one ``synth`` run.
MAX_TIMES = 10_000
#: Largest noise σ (pixels) the demo accepts: beyond it the points leave any image.
MAX_SIGMA = 1000.0

# argparse takes "-1e-3" and "-inf" for options (its own pattern knows only "-1" and
# "-.5"): every spelling float() accepts is a value.
_NUMBER = re.compile(r"^-(?:(?:\d[\d_]*(?:\.[\d_]*)?|\.\d[\d_]*)(?:e[-+]?\d+)?|inf|infinity|nan)$", re.IGNORECASE)


class UsageError(InvalidInput):
    """The command line itself is wrong (an unknown option, a missing or malformed value)."""

    def __init__(self, message: str, prog: str):
        super().__init__(f"{message} (see {prog} --help)")


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors raise :class:`UsageError` (one line; the
    runner prints it) and which takes negative numbers in any spelling as option values."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NUMBER

    def error(self, message: str):
        raise UsageError(" ".join(message.split()), self.prog)


def _text(value) -> str:
    return value.strip() if isinstance(value, str) else str(value)


def count(maximum: int, minimum: int = 1):
    """Type of a count: a whole number from ``minimum`` to ``maximum`` (digits only)."""

    def parse(value: str) -> int:
        text = _text(value)
        if not re.fullmatch(r"\+?\d+", text) or not minimum <= int(text) <= maximum:
            raise argparse.ArgumentTypeError(f"expected a whole number from {minimum} to {maximum:,}, got {value!r}")
        return int(text)

    parse.__name__ = "count"
    return parse


def seed(value: str) -> int:
    """Type of a seed: a non-negative whole number (digits only), at most 2⁶⁴ − 1."""
    text = _text(value)
    if not re.fullmatch(r"\+?\d+", text) or int(text) > MAX_SEED:
        raise argparse.ArgumentTypeError(f"expected a non-negative whole number (at most 2**64 - 1), got {value!r}")
    return int(text)


def finite_float(value: str) -> float:
    """Type of a finite real number (``-1e-3``, ``0.5``…; not inf or nan)."""
    try:
        v = float(_text(value))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {value!r}")
    return v


def positive_float(maximum: float = math.inf):
    """Type of a finite number in ``(0, maximum]``."""

    def parse(value: str) -> float:
        v = finite_float(value)
        if not 0 < v <= maximum:
            bound = f" at most {maximum:g}" if math.isfinite(maximum) else ""
            raise argparse.ArgumentTypeError(f"expected a positive number{bound}, got {value!r}")
        return v

    parse.__name__ = "positive"
    return parse


def device_name(value: str) -> str:
    """Type of a Warp device name: ``cpu``, ``cuda`` or ``cuda:N`` (whether it exists is
    checked once Warp is initialised, :func:`vsynth.cliruntime.start_warp`)."""
    text = _text(value)
    if not re.fullmatch(r"cpu|cuda(:\d{1,3})?", text):
        raise argparse.ArgumentTypeError(f"expected cpu, cuda or cuda:N, got {value!r}")
    return text


def add_device_option(parser: argparse.ArgumentParser) -> None:
    """``--device`` (default: Warp's default device)."""
    parser.add_argument("--device", type=device_name, default=None,
                        help="Warp device: cpu, cuda or cuda:N (default: Warp's default)")  # fmt: skip


def output_file(value: str) -> str:
    """Type of an output file: see :func:`vsynth._io.check_output_file` (checked at parse time)."""
    problem = output_file_problem(value)
    if problem:
        raise argparse.ArgumentTypeError(problem)
    return value


def output_dir(*files: str):
    """Type of an output folder that will receive ``files``: see :func:`vsynth._io.check_output_dir`."""

    def parse(value: str) -> str:
        problem = output_dir_problem(value, files)
        if problem:
            raise argparse.ArgumentTypeError(problem)
        return value

    parse.__name__ = "folder"
    return parse


def check_values(values: list, option: str, maximum: int) -> list:
    """At most ``maximum`` values of a ``nargs`` option (UsageError-free: InvalidInput)."""
    if len(values) > maximum:
        raise InvalidInput(f"{option}: at most {maximum:,} values, got {len(values):,}")
    return values
