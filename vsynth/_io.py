"""Output files appear whole or not at all, and never outlive the process that wrote them.

Every output is written to a temporary beside its target, then renamed into place
(:func:`atomic_path`); a folder of outputs is staged the same way and moved in at the end
(:func:`staged_outputs`, :func:`staged_paths` for files of several folders). Temporaries are named ``.vsynth-tmp-<pid>-<random><suffix>``:
an interrupted run (SIGINT, SIGTERM: any exception) removes its own; one killed outright
(SIGKILL) leaves them, and the next run that writes into that folder removes every
temporary whose process is gone (:func:`remove_stale_temporaries`).

Output paths are checked before any work (:func:`check_output_file`,
:func:`check_output_dir`): not empty, not a directory where a file is meant (nor a file where
a folder is), in a folder that exists (or can be created) and can be written — probed by
creating and removing a temporary there.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile

from .errors import InvalidInput

#: Prefix of every temporary vsynth writes (followed by ``<pid>-``).
TMP_PREFIX = ".vsynth-tmp-"
_TMP_NAME = re.compile(re.escape(TMP_PREFIX) + r"(\d+)-")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # someone else's process (or not a pid we can ask about): leave it
    return True


def remove_stale_temporaries(directory: str) -> list[str]:
    """Remove the temporaries in ``directory`` left by processes that no longer run; return
    their paths. Never raises (an unreadable folder has nothing this run can clean)."""
    removed = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    me = os.getpid()
    for entry in entries:
        m = _TMP_NAME.match(entry.name)
        if m is None or int(m.group(1)) == me or _alive(int(m.group(1))):
            continue
        with contextlib.suppress(OSError):
            os.unlink(entry.path)
            removed.append(entry.path)
    return removed


def _temporary(directory: str, suffix: str = "") -> str:
    fd, tmp = tempfile.mkstemp(prefix=f"{TMP_PREFIX}{os.getpid()}-", suffix=suffix, dir=directory)
    os.close(fd)
    return tmp


def _publish(tmp: str, path: str) -> None:
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp made it private; give it the usual mode
    os.replace(tmp, path)


@contextlib.contextmanager
def atomic_path(path: str):
    """Yield a temporary path beside ``path``; on success rename it to ``path``, on any
    failure (interrupts included) remove it."""
    directory = os.path.dirname(os.path.abspath(path))
    remove_stale_temporaries(directory)
    tmp = _temporary(directory, os.path.splitext(path)[1])
    try:
        yield tmp
        _publish(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _existing_ancestor(path: str) -> str:
    path = os.path.abspath(path)
    while not os.path.lexists(path):
        parent = os.path.dirname(path)
        if parent == path:
            break
        path = parent
    return path


@contextlib.contextmanager
def staged_paths():
    """Stage files for any paths: yields ``stage(path) -> temporary path``; on success every
    staged file is moved to its path (its folder created if needed), all at the end; on any
    failure every staged file is removed and nothing is created. Each temporary lives in the
    nearest existing folder on the way to its path (the same file system)."""
    staged: dict[str, str] = {}
    cleaned: set[str] = set()

    def stage(path) -> str:
        path = os.path.abspath(os.fspath(path))
        if path not in staged:
            home = _existing_ancestor(os.path.dirname(path))
            if home not in cleaned:
                remove_stale_temporaries(home)
                cleaned.add(home)
            staged[path] = _temporary(home, os.path.splitext(path)[1])
        return staged[path]

    try:
        yield stage
        for path, tmp in list(staged.items()):
            os.makedirs(os.path.dirname(path), exist_ok=True)
            _publish(tmp, path)
            del staged[path]
    except BaseException:
        for tmp in staged.values():
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        raise


@contextlib.contextmanager
def staged_outputs(folder: str):
    """Stage files for ``folder``: yields ``stage(name) -> temporary path``; on success the
    folder is created if needed and every staged file moved into it; on any failure every
    staged file is removed and nothing is created (:func:`staged_paths`)."""
    with staged_paths() as stage:
        yield lambda name: stage(os.path.join(folder, name))
        os.makedirs(folder, exist_ok=True)


def _path_problem(path) -> tuple[str | None, str]:
    if not isinstance(path, (str, os.PathLike)):
        return f"expected a path, got {type(path).__name__}", ""
    path = os.fspath(path)
    if not isinstance(path, str):
        return "expected a str path", ""
    if path == "":
        return "expected a path, got an empty one", path
    if "\0" in path:
        return "the path contains a NUL character", path
    return None, path


def _unwritable(directory: str) -> str | None:
    try:
        os.unlink(_temporary(directory))
    except OSError as exc:
        return f"cannot write in {directory} ({exc.strerror or exc})"
    return None


def output_file_problem(path) -> str | None:
    """What makes ``path`` unusable as an output file (see :func:`check_output_file`), or None."""
    problem, path = _path_problem(path)
    if problem:
        return problem
    if path.endswith((os.sep, "/")) or os.path.isdir(path):
        return f"{path} is a directory; expected a file name"
    if os.path.lexists(path) and not os.path.isfile(path):
        return f"{path} exists and is not a regular file"
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        return f"the folder {os.path.dirname(path) or directory} of {path} does not exist"
    return _unwritable(directory)


def output_dir_problem(path, files=()) -> str | None:
    """What makes ``path`` unusable as an output folder (see :func:`check_output_dir`), or None."""
    problem, path = _path_problem(path)
    if problem:
        return problem
    if os.path.lexists(path) and not os.path.isdir(path):
        return f"{path} exists and is not a directory"
    home = _existing_ancestor(path)
    if not os.path.isdir(home):
        return f"{path} cannot be created: {home} is not a directory"
    problem = _unwritable(home)
    if problem:
        return problem
    for file in files:
        target = os.path.join(path, file)
        if os.path.lexists(target) and not os.path.isfile(target):
            return f"{target} exists and is not a regular file"
    return None


def check_not_an_input(path, name: str, inputs) -> None:
    """``InvalidInput`` naming ``name`` if the output ``path`` is one of the ``inputs`` (the same
    file by its resolved path): writing it would replace what was read."""
    out = os.path.realpath(os.fspath(path))
    for given in inputs:
        if given is not None and os.path.realpath(os.fspath(given)) == out:
            raise InvalidInput(f"{name}: {path} is also an input ({given}); write the output elsewhere")


def check_output_file(path, name: str) -> str:
    """An output file path that can be written — not empty, not a directory (nor ending in a
    separator), not a special file, in an existing, writable folder — as a str; else
    ``InvalidInput`` naming ``name``. Creates nothing."""
    problem = output_file_problem(path)
    if problem:
        raise InvalidInput(f"{name}: {problem}")
    return os.fspath(path)


def check_output_dir(path, name: str, files=()) -> str:
    """An output folder — an existing writable directory, or one that can be created under an
    existing writable one; none of ``files`` (the names to be written in it) a directory or a
    special file — as a str; else ``InvalidInput`` naming ``name``. Creates nothing."""
    problem = output_dir_problem(path, files)
    if problem:
        raise InvalidInput(f"{name}: {problem}")
    return os.fspath(path)
