"""How a command runs: one line on stderr and a known exit status, whatever happens.

:func:`run` executes a subcommand's body and turns every way it can end into an exit status
and at most one line on stderr:

====================================== ======= =============================================
how it ended                           status  stderr
====================================== ======= =============================================
normally                               0       (nothing from vsynth)
``VSynthError`` (bad input, a          2       ``vsynth: error: <message naming the key or
degenerate configuration), a usage             option>``
error, an OS error on a file, no memory
SIGINT (Ctrl-C)                        130     ``vsynth: interrupted``
SIGTERM                                143     ``vsynth: terminated``
anything else (a bug)                  1       ``vsynth: internal error: …`` (the traceback
                                               with ``VSYNTH_TRACEBACK=1``)
====================================== ======= =============================================

Interrupts are raised in the main thread as exceptions (SIGTERM as :class:`Terminated`), so
every ``finally`` and every temporary's cleanup (:mod:`vsynth._io`) runs; a second signal
during the cleanup is ignored. Warnings (NumPy's numeric RuntimeWarnings above all) are not
printed: an invalid result they announce is refused by the checks of the results (non-finite
outputs raise), and the rest are harmless; ``python -W`` / ``PYTHONWARNINGS`` still show
them. Warp's native start-up lines ("Warp CUDA warning: Could not find or load the NVIDIA
CUDA driver…") are kept off stderr by :func:`start_warp` unless the command asked for a
CUDA device, in which case they explain why it is missing.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import sys
import tempfile
import threading
import traceback
import warnings
from collections.abc import Callable

from .errors import InvalidInput, VSynthError

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT, EXIT_SIGINT, EXIT_SIGTERM = 0, 1, 2, 130, 143


class Terminated(BaseException):
    """SIGTERM, raised where the main thread was (a BaseException: nothing catches it by
    accident on the way out)."""


def one_line(text: str) -> str:
    """``text`` on one line (inner line breaks become spaces)."""
    return re.sub(r"\s*[\r\n]+\s*", " ", str(text)).strip()


def error_line(exc: BaseException) -> tuple[int, str]:
    """The exit status and stderr line for an exception that ended a command."""
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_SIGINT, "vsynth: interrupted"
    if isinstance(exc, Terminated):
        return EXIT_SIGTERM, "vsynth: terminated"
    if isinstance(exc, VSynthError):
        return EXIT_INPUT, f"vsynth: error: {one_line(exc)}"
    if isinstance(exc, MemoryError):
        return EXIT_INPUT, "vsynth: error: not enough memory for this input"
    if isinstance(exc, OSError):
        where = exc.filename if exc.filename is not None else ""
        return EXIT_INPUT, f"vsynth: error: {where}{': ' if where else ''}{one_line(exc.strerror or exc)}"
    return EXIT_INTERNAL, f"vsynth: internal error: {type(exc).__name__}: {one_line(exc)[:300]}"


@contextlib.contextmanager
def handled_signals():
    """SIGINT → KeyboardInterrupt, SIGTERM → :class:`Terminated`, in the main thread; after
    the first, further SIGINT/SIGTERM are ignored (the cleanup runs undisturbed). The previous
    handlers come back on exit. Elsewhere than the main thread: nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise KeyboardInterrupt if signum == signal.SIGINT else Terminated()

    previous = {s: signal.signal(s, interrupt) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


@contextlib.contextmanager
def quiet_warnings():
    """Warnings recorded, not printed (unless the user chose a filter with -W/PYTHONWARNINGS)."""
    with warnings.catch_warnings(record=True) as caught:
        if not sys.warnoptions:
            warnings.simplefilter("ignore")
        yield caught


def run(body: Callable[[], None]) -> int:
    """Run ``body`` (parse and execute one command) → exit status; see the module docstring."""
    with handled_signals():
        try:
            with quiet_warnings():
                body()
            return EXIT_OK
        except SystemExit as exc:  # --help, or a body that exits itself
            code = exc.code
            return code if isinstance(code, int) else (EXIT_OK if code is None else EXIT_INPUT)
        except BaseException as exc:  # noqa: BLE001 — every ending becomes one line and a status
            status, line = error_line(exc)
            if status == EXIT_INTERNAL and os.environ.get("VSYNTH_TRACEBACK"):
                traceback.print_exception(exc, file=sys.stderr)
            with contextlib.suppress(Exception):
                sys.stdout.flush()
            print(line, file=sys.stderr, flush=True)
            return status


def _captured_stderr(fn: Callable[[], object]) -> str:
    """Run ``fn`` with file descriptor 2 sent to an anonymous file; return what it wrote."""
    with contextlib.suppress(Exception):
        sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no fd 2 at all
        fn()
        return ""
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            fn()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        sink.seek(0)
        return sink.read().decode("utf-8", "replace")


_warp_chatter: str | None = None


def start_warp(device: str | None = None):
    """Initialise Warp without its native start-up lines on stderr and check that ``device``
    exists → the Warp device (or None for Warp's default). A missing device raises
    InvalidInput naming ``--device``, with Warp's own reason (its native lines, kept aside)."""
    global _warp_chatter
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING  # no greeting, no module-load lines
    if _warp_chatter is None:
        _warp_chatter = _captured_stderr(wp.init)
    if device is None:
        return None
    found = []
    try:
        chatter = _captured_stderr(lambda: found.append(wp.get_device(device)))
    except Exception as exc:  # Warp raises RuntimeError/ValueError for unknown devices
        native = [one_line(line.split(":", 1)[-1]) for line in _warp_chatter.splitlines() if "CUDA" in line]
        reason = native[0] if native else one_line(exc)
        raise InvalidInput(f"--device: {device!r} is not available here ({reason})") from None
    if chatter.strip():  # the device exists, but Warp had something to say: the user asked for it
        print(one_line(chatter), file=sys.stderr)
    return found[0]
