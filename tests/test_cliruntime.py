"""How a command ends (vsynth.cliruntime): exit statuses, one stderr line, interrupts
(SIGINT, SIGTERM, SIGKILL) while the output is being written and while the experiment's
process pool runs, and Warp's native start-up lines. Interrupts need their own processes."""

import os
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest
from conftest import CUDA, leftovers, write_scene

from vsynth.cliruntime import EXIT_INPUT, EXIT_INTERNAL, EXIT_OK, run
from vsynth.errors import InvalidInput

VSYNTH = os.path.join(os.path.dirname(sys.executable), "vsynth")

# A vsynth process whose output write stalls half-way (a partial temporary on disk) until it
# is signalled: it marks the moment in READY (outside the output folder).
STALLED_WRITE = """
import sys, time
import numpy as np
ready, argv = sys.argv[1], sys.argv[2:]
def stalled(f, **arrays):
    f.write(b"partial" * 100_000)
    f.flush()
    open(ready, "w").close()
    time.sleep(60)
np.savez = stalled
from vsynth.cli import main
sys.exit(main(argv))
"""


def _wait_for(path, proc, seconds=60.0):
    deadline = time.monotonic() + seconds
    while not os.path.exists(path):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"never got there: {proc.communicate()}")
        time.sleep(0.05)


def _stalled_synth(tmp_path, paper):
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    scene = write_scene(tmp_path / "scene.npz", paper.observe(0.0))
    ready = str(tmp_path / "ready")
    argv = ["synth", scene, "-t", "0.5", "-o", str(out_dir / "o.npz")]
    # cwd outside the checkout: `python -c` puts the working directory first on sys.path, and
    # the checkout's vsynth/ has no kernels/ (kernels/ is vsynth.kernels only once installed)
    proc = subprocess.Popen(
        [sys.executable, "-c", STALLED_WRITE, ready, *argv], stderr=subprocess.PIPE, text=True, cwd=tmp_path
    )
    _wait_for(ready, proc)
    assert len(leftovers(out_dir)) == 1  # the partial temporary, named .vsynth-tmp-<pid>-…
    return proc, out_dir, argv


@pytest.mark.parametrize(("signum", "status", "line"), [(signal.SIGINT, 130, "vsynth: interrupted"),
                                                        (signal.SIGTERM, 143, "vsynth: terminated")])  # fmt: skip
def test_an_interrupted_write_leaves_nothing(tmp_path, paper, signum, status, line):
    proc, out_dir, _ = _stalled_synth(tmp_path, paper)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == status and err.splitlines() == [line], err
    assert os.listdir(out_dir) == []


def test_a_killed_write_is_cleaned_by_the_next_run(tmp_path, paper):
    proc, out_dir, argv = _stalled_synth(tmp_path, paper)
    proc.kill()
    proc.wait(timeout=60)
    (stale,) = leftovers(out_dir)
    assert stale.startswith(f".vsynth-tmp-{proc.pid}-")
    (out_dir / ".vsynth-tmp-notapid-x.npz").write_bytes(b"not ours")  # not a temporary of ours: kept
    r = subprocess.run([VSYNTH, *argv], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert sorted(os.listdir(out_dir)) == [".vsynth-tmp-notapid-x.npz", "o.npz"]
    with np.load(out_dir / "o.npz") as z:
        assert z["x_t"].shape == (1, 411, 2)


def _experiment(tmp_path, **popen):
    out = tmp_path / "exp"
    argv = [VSYNTH, "experiment", "fig6", "--trials", "1000", "--workers", "2", "--out", str(out)]
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen), out


def _children(pid) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(c) for c in f.read().split()]
    except OSError:
        return []


def _wait_for_workers(proc, count=2, seconds=90.0):
    deadline = time.monotonic() + seconds
    while len(_children(proc.pid)) < count:  # the pool's workers (spawned processes)
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.1)
    time.sleep(0.3)  # mid-import, or already working: either way no traceback
    return _children(proc.pid)


def _gone(pids, seconds=30.0) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if not any(os.path.exists(f"/proc/{p}") and open(f"/proc/{p}/stat").read().split()[2] != "Z" for p in pids):
            return True
        time.sleep(0.1)
    return False


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs /proc to find the pool's workers")
def test_ctrl_c_stops_the_experiment_pool_with_one_line(tmp_path):
    """Ctrl-C signals the whole process group: the workers ignore it, the parent terminates
    them — no KeyboardInterrupt traceback from any process, status 130, nothing written."""
    proc, out = _experiment(tmp_path, start_new_session=True)
    workers = _wait_for_workers(proc)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and err.splitlines() == ["vsynth: interrupted"], err
    assert _gone(workers) and not out.exists() and leftovers(tmp_path) == []


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs /proc to find the pool's workers")
def test_sigterm_stops_the_experiment_pool_with_one_line(tmp_path):
    proc, out = _experiment(tmp_path)
    workers = _wait_for_workers(proc)
    proc.terminate()
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and err.splitlines() == ["vsynth: terminated"], err
    assert _gone(workers) and not out.exists() and leftovers(tmp_path) == []


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs /proc to find the bootstrap's workers")
@pytest.mark.parametrize(("signum", "status", "line"), [(signal.SIGINT, 130, "vsynth: interrupted"),
                                                        (signal.SIGTERM, 143, "vsynth: terminated")])  # fmt: skip
def test_an_interrupted_fit_stops_its_bootstrap_workers_with_one_line(tmp_path, signum, status, line):
    """``vsynth fit`` fits its replicates in forked workers, which inherit the CLI's signal
    handlers: Ctrl-C to the process group or SIGTERM to the parent ends all with one line."""
    import imageio.v3 as iio

    from vsynth.texscene import render_room

    room, images = render_room(), [str(tmp_path / "i.png"), str(tmp_path / "j.png")]
    iio.imwrite(images[0], room.image_i), iio.imwrite(images[1], room.image_j)
    out = tmp_path / "scene.npz"
    proc = subprocess.Popen([VSYNTH, "fit", *images, "-o", str(out), "--workers", "2"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip
    workers = _wait_for_workers(proc)
    os.killpg(proc.pid, signal.SIGINT) if signum == signal.SIGINT else proc.terminate()
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == status and err.splitlines() == [line], err
    assert _gone(workers) and not out.exists() and leftovers(tmp_path) == []


def test_no_native_warp_lines_unless_cuda_is_asked_for(tmp_path, paper):
    """A fresh process (Warp not yet initialised): nothing on stderr on success; asking for
    a CUDA device that is not there is one line, Warp's reason in it."""
    scene = write_scene(tmp_path / "scene.npz", paper.observe(0.0))
    r = subprocess.run([VSYNTH, "synth", scene, "-t", "0.5", "-o", str(tmp_path / "o.npz")], capture_output=True,
                       text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0 and r.stderr == "", r.stderr
    if CUDA:
        pytest.skip("this machine has a CUDA device")
    r = subprocess.run([VSYNTH, "synth", scene, "-t", "0.5", "-o", str(tmp_path / "p.npz"), "--device", "cuda"],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
    assert r.stderr.startswith("vsynth: error: --device: 'cuda' is not available here (")
    assert not (tmp_path / "p.npz").exists()


# ------------------------------------------------------------------ the runner, in process


def _ends(body, capsys):
    status = run(body)
    return status, capsys.readouterr().err.splitlines()


def test_numeric_warnings_then_an_error_give_one_line(capsys):
    def body():
        with np.errstate(all="warn"):
            np.log(np.zeros(3))  # RuntimeWarning: divide by zero
        warnings.warn("something", UserWarning, stacklevel=1)
        raise InvalidInput("x_i: the error they announced")

    assert _ends(body, capsys) == (EXIT_INPUT, ["vsynth: error: x_i: the error they announced"])


def test_every_ending_has_its_status_and_one_line(capsys, monkeypatch):
    assert _ends(lambda: None, capsys) == (EXIT_OK, [])
    assert _ends(lambda: open("/nonexistent/file"), capsys) == (
        EXIT_INPUT, ["vsynth: error: /nonexistent/file: No such file or directory"])  # fmt: skip

    def memory():
        raise MemoryError

    assert _ends(memory, capsys) == (EXIT_INPUT, ["vsynth: error: not enough memory for this input"])

    def bug():
        raise ZeroDivisionError("a\nmultiline\nmessage")

    assert _ends(bug, capsys) == (EXIT_INTERNAL, ["vsynth: internal error: ZeroDivisionError: a multiline message"])
    monkeypatch.setenv("VSYNTH_TRACEBACK", "1")
    status, lines = _ends(bug, capsys)
    assert status == EXIT_INTERNAL and lines[0] == "Traceback (most recent call last):"

    def interrupted():
        raise KeyboardInterrupt

    assert _ends(interrupted, capsys) == (130, ["vsynth: interrupted"])


def test_a_signal_in_process_becomes_its_exception_and_handlers_come_back(capsys):
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    assert _ends(lambda: (os.kill(os.getpid(), signal.SIGTERM), time.sleep(5)), capsys) == (143, ["vsynth: terminated"])
    assert _ends(lambda: (os.kill(os.getpid(), signal.SIGINT), time.sleep(5)), capsys) == (130, ["vsynth: interrupted"])
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before


def test_help_keeps_the_usage(capsys):
    from vsynth.cli import main

    assert main(["synth", "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: vsynth synth") and "-t T [T ...]" in out
