"""Render-loop entry points: preallocated, capturable, zero-copy interop."""

import numpy as np
import pytest
import warp as wp
from conftest import CUDA, DEVICES

import vsynth
from vsynth import InvalidInput, twins
from vsynth._layout import points
from vsynth.motion import transfer_matrices
from vsynth.render import TransferPlan, launch_structure


@pytest.fixture(scope="module")
def fitted(paper):
    obs = paper.observe(0.0)
    return vsynth.ViewSynthesis.fit(obs.x_i, obs.x_j, method="pln", **obs.fit_arguments())


def dense(rng, n, vs):
    """Consistent dense correspondences: x_j the exact transfer of x_i with μ in [0.8, 1.2]."""
    x_i = rng.uniform((300, 250), (1300, 950), (n, 2))
    mu = rng.uniform(0.8, 1.2, n)
    y = x_i @ vs.A_inf[:, :2].T + vs.A_inf[:, 2] + mu[:, None] * vs.epipole
    return x_i.astype(np.float32), (y[:, :2] / y[:, 2:]).astype(np.float32), mu


def assert_close(actual, expected):
    # float32 storage of pixel coordinates: ~1e-4 px (see TRANSFER_TOL)
    np.testing.assert_allclose(actual, expected, rtol=0, atol=1e-3)


@pytest.mark.parametrize("device", DEVICES)
def test_plan_matches_twin_and_reuses_its_buffers(rng, fitted, device):
    x_i, x_j, mu = dense(rng, 20000, fitted)
    plan = TransferPlan(fitted.M, capacity=3, device=device)
    wi, wj = wp.array(x_i, dtype=wp.vec2f, device=device), wp.array(x_j, dtype=wp.vec2f, device=device)
    wmu = wp.empty(len(x_i), dtype=wp.float32, device=device)
    out = wp.zeros((3, len(x_i)), dtype=wp.vec2f, device=device)
    launch_structure(fitted.A_inf, fitted.epipole, wi, wj, wmu)
    np.testing.assert_allclose(wmu.numpy(), mu, rtol=1e-5)
    matrices = plan.matrices.ptr
    for t in ([0.0, 0.5, 1.0], [0.25, 1.5]):
        plan.set_times(t)
        plan.launch(wi, wmu, out)
        expected = twins.transfer_points(transfer_matrices(fitted.M, t), x_i, mu)
        assert_close(out.numpy()[: len(t)], expected)
    assert plan.matrices.ptr == matrices  # no reallocation between steps


@pytest.mark.parametrize("device", DEVICES)
def test_a_launch_writes_only_the_views_asked_for(rng, fitted, device):
    """first/count select views of the written times; the views of x_t beyond count keep
    their values (on a GPU the one launch of all views once wrote every matrix from first on)."""
    x_i, _, mu = dense(rng, 5000, fitted)
    t = [0.1, 0.4, 0.6, 0.9]
    plan = TransferPlan(fitted.M, capacity=4, device=device)
    plan.set_times(t)
    wi, wmu = wp.array(x_i, dtype=wp.vec2f, device=device), wp.array(mu, dtype=wp.float32, device=device)
    out = wp.array(np.full((4, len(x_i), 2), 7.0, np.float32), dtype=wp.vec2f, device=device)
    plan.launch(wi, wmu, out, first=1, count=2)
    got = out.numpy()
    assert_close(got[:2], twins.transfer_points(transfer_matrices(fitted.M, t[1:3]), x_i, mu))
    assert np.all(got[2:] == 7.0)


def test_cpu_threads_split_the_launch_exactly(rng, fitted):
    x_i, x_j, mu = dense(rng, 100_001, fitted)
    plan = TransferPlan(fitted.M, capacity=2, device="cpu")
    plan.set_times([0.3, 0.9])
    results = []
    for threads in (None, 2, 3):
        out = wp.zeros((2, len(x_i)), dtype=wp.vec2f)
        mu_out = wp.zeros(len(x_i), dtype=wp.float32)
        launch_structure(fitted.A_inf, fitted.epipole, x_i, x_j, mu_out, threads=threads)
        plan.launch(x_i, mu_out, out, threads=threads)
        results.append((mu_out.numpy(), out.numpy()))
    for mu_t, out_t in results[1:]:
        assert np.array_equal(mu_t, results[0][0]) and np.array_equal(out_t, results[0][1])


@pytest.mark.parametrize("device", DEVICES)
def test_a_captured_sweep_replays(rng, fitted, device):
    """A known sweep: matrices uploaded once, one launch per step captured into one graph."""
    x_i, x_j, mu = dense(rng, 5000, fitted)
    t = np.linspace(0, 1, 5)
    plan = TransferPlan(fitted.M, capacity=len(t), device=device)
    plan.set_times(t)
    wi = wp.array(x_i, dtype=wp.vec2f, device=device)
    wmu = wp.array(mu.astype(np.float32), device=device)
    out = wp.zeros((len(t), len(x_i)), dtype=wp.vec2f, device=device)
    wp.load_module(vsynth.kernels.transfer, device=device)
    with wp.ScopedCapture(device=device) as capture:
        for k in range(len(t)):
            plan.launch(wi, wmu, out[k : k + 1], first=k, count=1)
    out.zero_()
    wp.capture_launch(capture.graph)
    wp.synchronize_device(device)
    assert_close(out.numpy(), twins.transfer_points(transfer_matrices(fitted.M, t), x_i, mu))


@pytest.mark.parametrize("device", DEVICES)
def test_interactive_times_without_synchronising(rng, fitted, device):
    """set_times per step, two pinned slots: the host never waits on a finished copy."""
    x_i, x_j, mu = dense(rng, 3000, fitted)
    plan = TransferPlan(fitted.M, capacity=1, device=device)
    wi = wp.array(x_i, dtype=wp.vec2f, device=device)
    wmu = wp.array(mu.astype(np.float32), device=device)
    steps = np.linspace(0, 1, 7)
    outs = [wp.zeros((1, len(x_i)), dtype=wp.vec2f, device=device) for _ in steps]
    for tk, out in zip(steps, outs):
        plan.set_times(tk)
        plan.launch(wi, wmu, out)
    wp.synchronize_device(device)
    expected = twins.transfer_points(transfer_matrices(fitted.M, steps), x_i, mu)
    for k, out in enumerate(outs):
        assert_close(out.numpy()[0], expected[k])


def test_numpy_and_dlpack_views_are_zero_copy(rng, fitted):
    x_i, x_j, mu = dense(rng, 1000, fitted)
    p = points(x_i, "x_i")  # (N, 2) rows: their flat view, and two strided columns
    assert p.rows.ptr == x_i.ctypes.data and p.rows.shape == (2000,)
    assert p.u.ptr == x_i.ctypes.data and p.v.ptr == x_i.ctypes.data + 4 and p.u.strides == (8,)
    out = np.zeros((1, 1000, 2), np.float32)
    plan = TransferPlan(fitted.M, device="cpu")
    plan.set_times(0.5)
    plan.launch(x_i, mu.astype(np.float32), out)  # NumPy arrays in and out, through DLPack
    assert_close(out, twins.transfer_points(transfer_matrices(fitted.M, 0.5), x_i, mu))


@pytest.mark.parametrize("device", DEVICES)
def test_torch_tensors_in_and_out(rng, fitted, device):
    torch = pytest.importorskip("torch")
    if device == "cuda" and not torch.cuda.is_available():
        pytest.skip("PyTorch has no CUDA here")
    x_i, x_j, mu = dense(rng, 3000, fitted)
    dev = "cuda" if device == "cuda" else "cpu"
    ti, tj = torch.tensor(x_i, device=dev), torch.tensor(x_j, device=dev)
    tmu = torch.empty(3000, device=dev)
    out = torch.empty(2, 3000, 2, device=dev)
    with wp.ScopedStream(wp.stream_from_torch()) if dev == "cuda" else _nothing():
        launch_structure(fitted.A_inf, fitted.epipole, ti, tj, tmu)
        plan = TransferPlan(fitted.M, capacity=2, device=device)
        plan.set_times([0.5, 1.0])
        plan.launch(ti, tmu, out)
    if dev == "cuda":
        torch.cuda.synchronize()
    np.testing.assert_allclose(tmu.cpu().numpy(), mu, rtol=1e-5)
    assert_close(out.cpu().numpy(), twins.transfer_points(transfer_matrices(fitted.M, [0.5, 1.0]), x_i, mu))
    # and back: a Warp result seen by PyTorch without a copy
    w = wp.from_torch(out.reshape(-1, 2), dtype=wp.vec2f)
    assert wp.to_torch(w).data_ptr() == out.data_ptr()


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


@pytest.mark.parametrize("device", DEVICES)
def test_every_layout_gives_the_same_bits(rng, fitted, device):
    """Rows, columns and mixed layouts run different kernels (or strides) on one arithmetic."""
    x_i, x_j, mu = dense(rng, 4099, fitted)
    plan = TransferPlan(fitted.M, capacity=3, device=device)
    plan.set_times([0.0, 0.4, 1.3])
    rows_in, cols_in = wp.array(x_i, device=device), wp.array(np.ascontiguousarray(x_i.T), device=device)
    rows_j, cols_j = wp.array(x_j, device=device), wp.array(np.ascontiguousarray(x_j.T), device=device)
    results = []
    for x, xj, out in [
        (rows_in, rows_j, wp.zeros((3, 4099, 2), dtype=wp.float32, device=device)),
        (cols_in, cols_j, wp.zeros((3, 2, 4099), dtype=wp.float32, device=device)),
        (rows_in, cols_j, wp.zeros((3, 2, 4099), dtype=wp.float32, device=device)),
        (cols_in, rows_j, wp.zeros((3, 4099, 2), dtype=wp.float32, device=device)),
    ]:
        m = wp.zeros(4099, dtype=wp.float32, device=device)
        launch_structure(fitted.A_inf, fitted.epipole, x, xj, m)
        plan.launch(x, m, out)
        views = out.numpy()
        results.append((m.numpy(), views if views.shape[1] == 4099 else views.transpose(0, 2, 1)))
    for m, views in results[1:]:
        assert np.array_equal(m, results[0][0]) and np.array_equal(views, results[0][1])


def test_bad_input(fitted):
    plan = TransferPlan(fitted.M, capacity=2, device="cpu")
    x = wp.zeros(10, dtype=wp.vec2f)
    with pytest.raises(InvalidInput, match="no times written"):
        plan.launch(x, wp.zeros(10, dtype=wp.float32), wp.zeros((2, 10), dtype=wp.vec2f))
    with pytest.raises(InvalidInput, match="capacity 2"):
        plan.write_times([0.1, 0.2, 0.3])
    plan.write_times([0.1, 0.2])
    with pytest.raises(InvalidInput, match="x_t"):
        plan.launch(x, wp.zeros(10, dtype=wp.float32), wp.zeros((1, 10), dtype=wp.vec2f))
    with pytest.raises(InvalidInput, match="x_i: expected"):
        plan.launch(np.zeros((10, 3), np.float32), wp.zeros(10, dtype=wp.float32), wp.zeros((2, 10), dtype=wp.vec2f))
    with pytest.raises(InvalidInput, match="x_j: expected 10 points"):
        launch_structure(fitted.A_inf, fitted.epipole, x, wp.zeros(9, dtype=wp.vec2f), wp.zeros(10, dtype=wp.float32))
    with pytest.raises(InvalidInput, match="threads"):
        plan.launch(x, wp.zeros(10, dtype=wp.float32), wp.zeros((2, 10), dtype=wp.vec2f), threads=0)
    with pytest.raises(InvalidInput, match="first: expected an integer"):
        plan.launch(x, wp.zeros(10, dtype=wp.float32), wp.zeros((2, 10), dtype=wp.vec2f), first=0.5)
    with pytest.raises(InvalidInput, match="count: expected an integer"):
        plan.launch(x, wp.zeros(10, dtype=wp.float32), wp.zeros((2, 10), dtype=wp.vec2f), count="1")
    for capacity in (0, 2.7, "2", None):
        with pytest.raises(InvalidInput, match="capacity: expected an integer"):
            TransferPlan(fitted.M, capacity=capacity)
    with pytest.raises(vsynth.NoPrincipalLogarithm):
        TransferPlan(np.diag([-1.0, -1.0, 1.0, 1.0]))
    if not CUDA:
        with pytest.raises(InvalidInput, match="device"):
            TransferPlan(fitted.M, device="cuda")


def test_threaded_first_launch_in_a_fresh_process(tmp_path):
    """The first launches of a process split over threads: Warp loads a module at its first
    launch, and two threads doing it at once raced (KeyError in its kernel hashes)."""
    import subprocess
    import sys

    script = """
import numpy as np, warp as wp
wp.config.quiet = True
from vsynth.render import TransferPlan, launch_correction, launch_structure
n = 100_000
x = wp.array(np.random.default_rng(0).uniform(0, 500, (2, n)).astype(np.float32), device="cpu")
y = wp.array(np.random.default_rng(1).uniform(0, 500, (2, n)).astype(np.float32), device="cpu")
mu = wp.empty(n, dtype=wp.float32, device="cpu")
launch_structure(np.eye(3), np.array([1.0, 2.0, 1.0]), x, y, mu, threads=4)
launch_correction(np.array([[0, -1, 2], [1, 0, -3], [-2, 3, 0.0]]), x, y, wp.empty_like(x), wp.empty_like(y), threads=4)
plan = TransferPlan(np.eye(4), capacity=2)
plan.set_times([0.0, 1.0])
plan.launch(x, mu, wp.empty((2, 2, n), dtype=wp.float32, device="cpu"), threads=4)
print("ok")
"""
    for _ in range(3):  # a race: give it a few chances
        # cwd outside the checkout, so that the installed vsynth (with vsynth.kernels) is the one imported
        run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, cwd=tmp_path)
        assert run.returncode == 0 and run.stdout.strip().endswith("ok"), run.stderr[-2000:]
