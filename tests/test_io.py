"""Output files (vsynth._io): whole or not at all, temporaries that never outlive their
process, staged folders, output paths checked before the work."""

import os
import subprocess
import sys

import pytest
from conftest import leftovers

from vsynth._io import (
    TMP_PREFIX,
    atomic_path,
    check_output_dir,
    check_output_file,
    remove_stale_temporaries,
    staged_outputs,
    staged_paths,
)
from vsynth.errors import InvalidInput


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_atomic_path_publishes_whole_or_removes(tmp_path):
    target = tmp_path / "o.npz"
    with atomic_path(str(target)) as tmp:
        assert os.path.basename(tmp).startswith(f"{TMP_PREFIX}{os.getpid()}-") and tmp.endswith(".npz")
        open(tmp, "w").write("whole")
    assert target.read_text() == "whole" and leftovers(tmp_path) == []
    with pytest.raises(KeyboardInterrupt), atomic_path(str(target)) as tmp:
        open(tmp, "w").write("partial")
        raise KeyboardInterrupt
    assert target.read_text() == "whole" and leftovers(tmp_path) == []


def test_stale_temporaries_of_dead_processes_only_are_removed(tmp_path):
    dead = tmp_path / f"{TMP_PREFIX}{_dead_pid()}-abc.npz"
    mine = tmp_path / f"{TMP_PREFIX}{os.getpid()}-abc.npz"
    alive = tmp_path / f"{TMP_PREFIX}1-abc.npz"  # pid 1 runs
    other = tmp_path / ".vsynth-demo.npz"
    for p in (dead, mine, alive, other):
        p.write_text("x")
    assert remove_stale_temporaries(str(tmp_path)) == [str(dead)]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in (mine, alive, other))
    assert remove_stale_temporaries(str(tmp_path / "missing")) == []


def test_a_later_write_cleans_the_folder(tmp_path):
    dead = tmp_path / f"{TMP_PREFIX}{_dead_pid()}-abc.npz"
    dead.write_text("left by a killed run")
    with atomic_path(str(tmp_path / "o.npz")) as tmp:
        open(tmp, "w").write("x")
    assert not dead.exists()


def test_staged_outputs_appear_together_or_not_at_all(tmp_path):
    folder = tmp_path / "new" / "out"
    with pytest.raises(RuntimeError), staged_outputs(str(folder)) as stage:
        open(stage("a.csv"), "w").write("a")
        raise RuntimeError("the plot failed")
    assert not (tmp_path / "new").exists() and leftovers(tmp_path) == []
    with staged_outputs(str(folder)) as stage:
        open(stage("a.csv"), "w").write("a")
        with atomic_path(stage("b.png")) as tmp:  # writers that are atomic themselves
            open(tmp, "w").write("b")
        assert not folder.exists()
    assert sorted(os.listdir(folder)) == ["a.csv", "b.png"] and leftovers(tmp_path) == []


def test_staged_paths_of_several_folders_appear_together_or_not_at_all(tmp_path):
    """A file and a new folder's files (vsynth fit: SCENE.npz and its report) published at
    the end, all of them, or none on a failure."""
    scene, report = tmp_path / "scene.npz", tmp_path / "new" / "report"
    with pytest.raises(KeyboardInterrupt), staged_paths() as stage:
        open(stage(scene), "w").write("s")
        open(stage(report / "report.md"), "w").write("r")
        raise KeyboardInterrupt
    assert sorted(os.listdir(tmp_path)) == [] and leftovers(tmp_path) == []
    with staged_paths() as stage:
        open(stage(scene), "w").write("s")
        open(stage(report / "report.md"), "w").write("r")
        assert not scene.exists() and not (tmp_path / "new").exists()
    assert scene.read_text() == "s" and (report / "report.md").read_text() == "r" and leftovers(tmp_path) == []


def test_output_checks(tmp_path):
    (tmp_path / "f").write_text("x")
    assert check_output_file(tmp_path / "o.npz", "out") == str(tmp_path / "o.npz")
    assert check_output_file(str(tmp_path / "f"), "out") == str(tmp_path / "f")  # replaced atomically
    cases = {"": "empty", str(tmp_path): "is a directory", str(tmp_path / "x" / "o"): "does not exist",
             os.devnull: "not a regular file", str(tmp_path / "o\0"): "NUL", 3: "expected a path"}  # fmt: skip
    for path, message in cases.items():
        with pytest.raises(InvalidInput, match=f"^out: .*{message}"):
            check_output_file(path, "out")
    assert check_output_dir(tmp_path / "a" / "b", "out") == str(tmp_path / "a" / "b")
    with pytest.raises(InvalidInput, match="^out: .* cannot be created: .* is not a directory"):
        check_output_dir(tmp_path / "f" / "b", "out")
    assert sorted(os.listdir(tmp_path)) == ["f"]
