"""The public kernel wrappers: against their float64 NumPy twins, one layout, in place."""

import tracemalloc

import numpy as np
import pytest
import warp as wp
from conftest import CUDA, DEVICES

import vsynth
from vsynth import DegenerateConfiguration, InvalidInput, dense, twins
from vsynth.motion import transfer_matrices
from vsynth.render import TransferPlan, launch_correction, launch_structure

SIZES = (500, 20000)  # the twins' host path and the kernels' path of every function
assert not dense._small_transfer(20000, 1) and dense._small_transfer(500, 4)
assert 500 < min(dense.SMALL_N.values()) and max(dense.SMALL_N[k] for k in ("structure", "correction")) <= 20000


def random_problem(rng, n):
    x_i = rng.uniform((0, 0), (1600, 1200), (n, 2))
    x_j = x_i + rng.normal(0, 40, (n, 2))
    A = np.eye(3) + rng.normal(0, 0.05, (3, 3)) * [[1, 1, 300], [1, 1, 300], [1e-4, 1e-4, 1]]
    e = np.array([rng.uniform(-3000, 3000), rng.uniform(-3000, 3000), rng.uniform(0.2, 1)])
    M = np.eye(4)
    M[:3, :3] = A
    M[:3, 3] = e
    F = rng.normal(size=(3, 3)) * [[1e-6, 1e-6, 1e-3], [1e-6, 1e-6, 1e-3], [1e-3, 1e-3, 1]]
    return x_i, x_j, A, e, M, F


def as_stored(x, dtype):
    return np.asarray(x, dtype=dtype).astype(np.float64)  # what the kernel actually reads


def assert_matches(actual, twin, dtype):
    """float32 results are the float64 result of the stored inputs, rounded once: within one
    ulp (2⁻²³ relative). float64 results differ from the twin by the operation order: a few
    ulps of the terms, which cancel where μ is small (worst seen 6e-17 absolute)."""
    if dtype == np.float32:
        np.testing.assert_allclose(actual, twin, rtol=2.0**-23, atol=0)
    else:
        np.testing.assert_allclose(actual, twin, rtol=1e-12, atol=1e-14 * np.abs(twin).max())


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("n", SIZES)
def test_structure_matches_twin(rng, device, dtype, n):
    x_i, x_j, A, e, *_ = random_problem(rng, n)
    x_i, x_j = x_i.astype(dtype), x_j.astype(dtype)  # read as given: no conversion
    mu = vsynth.relative_affine_structure(A, e, x_i, x_j, device=device, dtype=dtype)
    assert mu.dtype == dtype and mu.shape == (n,)
    assert_matches(mu, twins.relative_affine_structure(A, e, as_stored(x_i, dtype), as_stored(x_j, dtype)), dtype)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("t", [[0.0, 0.3, 1.0, 1.7], [0.5]])  # the box bound (K >= 2) and the output test
def test_transfer_matches_twin(rng, device, dtype, n, t):
    x_i, *_, M, _ = random_problem(rng, n)
    x_i, mu = x_i.astype(dtype), rng.uniform(0.5, 1.5, n).astype(dtype)
    x_t = vsynth.transfer_points(M, x_i, mu, t, device=device, dtype=dtype)
    assert x_t.dtype == dtype and x_t.shape == (len(t), n, 2)
    assert_matches(x_t, twins.transfer_points(transfer_matrices(M, t), as_stored(x_i, dtype), mu), dtype)
    if t[0] == 0.0:
        assert np.array_equal(x_t[0], x_i)  # t = 0 is the identity, exactly


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("n", SIZES)
def test_correction_matches_twin(rng, device, dtype, n):
    x_i, x_j, *_, F = random_problem(rng, n)
    y_i, y_j = vsynth.sampson_correction(F, x_i.astype(dtype), x_j.astype(dtype), 3, device=device, dtype=dtype)
    assert y_i.shape == y_j.shape == (n, 2) and y_i.dtype == dtype
    t_i, t_j = twins.sampson_correction(F, as_stored(x_i, dtype), as_stored(x_j, dtype), 3)
    rtol = 2.0**-23 if dtype == np.float32 else 1e-12  # one ulp of float32; a few of float64
    np.testing.assert_allclose(y_i, t_i, rtol=rtol, atol=1e-9 if dtype == np.float64 else 0)
    np.testing.assert_allclose(y_j, t_j, rtol=rtol, atol=1e-9 if dtype == np.float64 else 0)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_numpy_path_gives_the_column_kernels_bits(rng, dtype):
    """The row kernels the NumPy path runs compute what the column kernels (the path before
    them, and render loops' layout) compute, bit for bit."""
    x_i, x_j, A, e, M, F = random_problem(rng, 7001)
    x_i, x_j = x_i.astype(dtype), x_j.astype(dtype)
    cols = [wp.array(np.ascontiguousarray(x.T), device="cpu") for x in (x_i, x_j)]
    mu_cols = wp.empty(7001, dtype=wp.dtype_from_numpy(dtype), device="cpu")
    launch_structure(A, e, *cols, mu_cols)
    mu = vsynth.relative_affine_structure(A, e, x_i, x_j, device="cpu", dtype=dtype)
    assert np.array_equal(mu, mu_cols.numpy())
    plan = TransferPlan(M, 2, "cpu")
    plan.set_times([0.25, 0.75])
    views_cols = wp.empty((2, 2, 7001), dtype=wp.dtype_from_numpy(dtype), device="cpu")
    plan.launch(cols[0], mu_cols, views_cols)
    x_t = vsynth.transfer_points(M, x_i, mu, [0.25, 0.75], device="cpu", dtype=dtype)
    assert np.array_equal(x_t, views_cols.numpy().transpose(0, 2, 1))
    y_cols = [wp.empty((2, 7001), dtype=wp.dtype_from_numpy(dtype), device="cpu") for _ in range(2)]
    launch_correction(F, *cols, *y_cols)
    y_i, y_j = vsynth.sampson_correction(F, x_i, x_j, device="cpu", dtype=dtype)
    assert np.array_equal(y_i, y_cols[0].numpy().T) and np.array_equal(y_j, y_cols[1].numpy().T)


def test_the_kernel_reads_and_writes_the_callers_buffers(rng, monkeypatch):
    """NumPy float32 (N, 2) in: no copy — the kernel's input is the caller's buffer — and the
    NumPy array returned is the buffer the kernel wrote."""
    x_i, x_j, A, e, M, F = random_problem(rng, 20000)
    x_i, x_j, mu = x_i.astype(np.float32), x_j.astype(np.float32), np.ones(20000, np.float32)
    seen = []
    launch = wp.launch

    def recording(kernel, dim, inputs=(), outputs=(), **kw):
        seen.append((kernel.key, [a.ptr for a in (*inputs, *outputs) if isinstance(a, wp.array)]))
        return launch(kernel, dim, inputs=inputs, outputs=outputs, **kw)

    monkeypatch.setattr(wp, "launch", recording)
    out = vsynth.relative_affine_structure(A, e, x_i, x_j, device="cpu", threads=1)
    assert seen[-1][1] == [x_i.ctypes.data, x_j.ctypes.data, out.ctypes.data]
    x_t = vsynth.transfer_points(M, x_i, mu, [0.2, 0.8, 0.9], device="cpu", threads=1)
    assert [ptrs for _, ptrs in seen[-2:]] == [  # two views a launch, the odd one alone
        [x_i.ctypes.data, mu.ctypes.data, x_t.ctypes.data, x_t.ctypes.data + x_t[0].nbytes],
        [x_i.ctypes.data, mu.ctypes.data, x_t.ctypes.data + 2 * x_t[0].nbytes],
    ]
    y_i, y_j = vsynth.sampson_correction(F, x_i, x_j, device="cpu", threads=1)
    assert seen[-1][1] == [x_i.ctypes.data, x_j.ctypes.data, y_i.ctypes.data, y_j.ctypes.data]
    assert {key.rsplit("__", 1)[-1] for key, _ in seen} == {
        "relative_affine_structure_rows",
        "transfer_view_pair_rows",
        "transfer_view_rows",
        "sampson_correction_rows",
    }  # the row kernels (the correction's made per iteration count)


@pytest.mark.parametrize("n", SIZES)
def test_numpy_out_is_written_in_place(rng, n):
    x_i, x_j, A, e, M, F = random_problem(rng, n)
    mu = np.empty(n, np.float64)
    assert vsynth.relative_affine_structure(A, e, x_i, x_j, out=mu) is mu  # its dtype is the storage's
    assert np.array_equal(mu, vsynth.relative_affine_structure(A, e, x_i, x_j, dtype=np.float64))
    views = np.empty((2, n, 2), np.float32)
    assert vsynth.transfer_points(M, x_i, mu, [0.1, 0.6], out=views) is views
    assert np.array_equal(views, vsynth.transfer_points(M, x_i, mu, [0.1, 0.6]))
    pair = (np.empty((n, 2), np.float32), np.empty((n, 2), np.float32))
    got = vsynth.sampson_correction(F, x_i, x_j, out=pair)
    assert got[0] is pair[0] and got[1] is pair[1]
    with pytest.raises(InvalidInput, match=r"out: expected a NumPy float32/float64 array of shape \(1, \d+, 2\)"):
        vsynth.transfer_points(M, x_i, mu, 0.5, out=views)
    with pytest.raises(InvalidInput, match="out: expected a writeable C-contiguous array"):
        vsynth.transfer_points(M, x_i, mu, [0.0, 1.0], out=np.empty((2, 2, n), np.float32).transpose(0, 2, 1))


def test_memory_beyond_inputs_and_outputs_is_constant(rng):
    """Peak traced allocations of a call: its output plus O(1), at two sizes."""
    extra = []
    for n in (200_000, 800_000):
        x_i, x_j, A, e, M, F = random_problem(rng, n)
        x_i, x_j, mu = x_i.astype(np.float32), x_j.astype(np.float32), np.ones(n, np.float32)
        calls = (
            (lambda: vsynth.relative_affine_structure(A, e, x_i, x_j, device="cpu"), 4 * n),  # noqa: B023
            (lambda: vsynth.transfer_points(M, x_i, mu, np.linspace(0, 1, 5), device="cpu"), 40 * n),  # noqa: B023
            (lambda: vsynth.transfer_points(M, x_i, mu, 0.5, device="cpu"), 8 * n),  # noqa: B023
            (lambda: vsynth.sampson_correction(F, x_i, x_j, device="cpu"), 16 * n),  # noqa: B023
        )  # called in this iteration only
        for call, out_bytes in calls:
            call()  # warm-up: kernels loaded, thread pool made
            tracemalloc.start()
            result = call()
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            del result
            extra.append(peak - out_bytes)
    assert max(extra) < 64 * 1024, extra  # independent of N: a few small matrices


@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_input_anywhere_is_named(rng, n, bad):
    x_i, x_j, A, e, M, F = random_problem(rng, n)
    mu = np.ones(n)
    for where in (0, n // 2, n - 1):
        for column in (0, 1):
            for name in ("x_i", "x_j", "mu"):
                args = {"x_i": x_i.copy(), "x_j": x_j.copy(), "mu": mu.copy()}
                if name == "mu":
                    args["mu"][where] = bad
                    calls = [lambda a=args: vsynth.transfer_points(M, a["x_i"], a["mu"], [0.0, 0.5, 1.0])]
                    calls.append(lambda a=args: vsynth.transfer_points(M, a["x_i"], a["mu"], 0.5))
                else:
                    args[name][where, column] = bad
                    calls = [
                        lambda a=args: vsynth.relative_affine_structure(A, e, a["x_i"], a["x_j"]),
                        lambda a=args: vsynth.sampson_correction(F, a["x_i"], a["x_j"]),
                    ]
                    if name == "x_i":
                        calls += [
                            lambda a=args, t=t: vsynth.transfer_points(M, a["x_i"], a["mu"], t)
                            for t in (0.5, [0, 1, 2])
                        ]
                for call in calls:
                    index = rf"\({where}, {column}\)" if name != "mu" else rf"\({where},\)"
                    with pytest.raises(InvalidInput, match=rf"{name}: contains NaN or inf \(first at index {index}"):
                        call()


def test_device_arrays_in_device_arrays_out_one_layout(rng):
    x_i, x_j, A, e, M, F = random_problem(rng, 1000)
    wi = wp.array(x_i.astype(np.float32), dtype=wp.vec2f)
    wj = wp.array(x_j.astype(np.float32), dtype=wp.vec2f)
    mu = wp.empty(1000, dtype=wp.float32)
    assert vsynth.relative_affine_structure(A, e, wi, wj, out=mu) is mu
    out = wp.empty((2, 1000), dtype=wp.vec2f)  # (K, N) vec2 is the (K, N, 2) layout
    assert vsynth.transfer_points(M, wi, mu, [0.2, 0.9], out=out) is out
    expected = vsynth.transfer_points(M, x_i.astype(np.float32), mu.numpy(), [0.2, 0.9], device="cpu")
    assert np.array_equal(out.numpy(), expected)
    fresh = vsynth.transfer_points(M, wi, mu, 0.5)
    assert isinstance(fresh, wp.array) and fresh.shape == (1, 1000, 2)  # views (K, N, 2), as for NumPy
    y_i, y_j = vsynth.sampson_correction(F, wi, wj)
    assert y_i.shape == (1000, 2) and np.array_equal(
        y_i.numpy(), vsynth.sampson_correction(F, wi.numpy(), wj.numpy())[0]
    )
    columns = wp.array(np.ascontiguousarray(x_i.T, dtype=np.float32))  # (2, N): the render loops' layout
    with pytest.raises(InvalidInput, match=r"x_i: expected N points as \(N, 2\)"):
        vsynth.relative_affine_structure(A, e, columns, wj)
    with pytest.raises(InvalidInput, match=r"out: expected \(>= 1, 1000, 2\)"):
        vsynth.transfer_points(M, wi, mu, 0.5, out=wp.empty((1, 2, 1000), dtype=wp.float32))


def test_torch_tensors_get_tensors_of_the_same_layout(rng):
    torch = pytest.importorskip("torch")
    x_i, x_j, A, e, M, F = random_problem(rng, 500)
    ti, tj = torch.tensor(x_i, dtype=torch.float32), torch.tensor(x_j, dtype=torch.float32)
    mu = vsynth.relative_affine_structure(A, e, ti, tj)
    x_t = vsynth.transfer_points(M, ti, mu, [0.0, 1.0])
    assert isinstance(x_t, torch.Tensor) and x_t.shape == (2, 500, 2)
    assert torch.equal(x_t[0], ti)


def test_mixed_numpy_and_device_arrays_are_refused(rng):
    x_i, x_j, A, e, M, F = random_problem(rng, 10)
    wi = wp.array(x_i.astype(np.float32), dtype=wp.vec2f)
    with pytest.raises(InvalidInput, match=r"x_j: NumPy arrays beside device arrays \(x_i\)"):
        vsynth.relative_affine_structure(A, e, wi, x_j)
    with pytest.raises(InvalidInput, match=r"mu: NumPy arrays beside device arrays"):
        vsynth.transfer_points(M, wi, np.ones(10), 0.5)
    with pytest.raises(InvalidInput, match=r"x_i: NumPy arrays beside device arrays \(x_j\)"):
        vsynth.sampson_correction(F, x_i, wp.array(x_j, dtype=wp.vec2d))


def test_bad_input(rng):
    x_i, x_j, A, e, M, F = random_problem(rng, 10)
    with pytest.raises(InvalidInput, match=r"x_j: expected 10 points"):
        vsynth.relative_affine_structure(A, e, x_i, x_j[:9])
    with pytest.raises(InvalidInput, match=r"A_inf.*\(3, 3\)"):
        vsynth.relative_affine_structure(A[:2], e, x_i, x_j)
    for singular in (np.zeros((3, 3)), np.outer([1.0, 2.0, 3.0], [1.0, 0.0, 1.0])):
        with pytest.raises(InvalidInput, match="A_inf: expected an invertible homography"):
            vsynth.relative_affine_structure(singular, e, x_i, x_j)
    with pytest.raises(InvalidInput, match="dtype"):
        vsynth.relative_affine_structure(A, e, x_i, x_j, dtype=np.int32)
    with pytest.raises(InvalidInput, match="mu"):
        vsynth.transfer_points(M, x_i, np.ones(9), 0.5)
    with pytest.raises(InvalidInput, match=r"x_i: expected shape \(N, 2\)"):
        vsynth.transfer_points(M, x_i.T, np.ones(10), 0.5)
    with pytest.raises(InvalidInput, match="x_i: expected real numbers"):
        vsynth.relative_affine_structure(A, e, x_i.astype(complex), x_j)
    with pytest.raises(InvalidInput, match="iterations"):
        vsynth.sampson_correction(F, x_i, x_j, 0)
    with pytest.raises(InvalidInput, match="threads"):
        vsynth.relative_affine_structure(A, e, x_i.repeat(500, 0), x_j.repeat(500, 0), device="cpu", threads=0)
    wi = wp.array(x_i.astype(np.float32), dtype=wp.vec2f)
    wj64 = wp.array(x_j, dtype=wp.vec2d)
    assert vsynth.relative_affine_structure(A, e, wi, wj64).dtype == wp.float32  # mixed precisions: read as given
    with pytest.raises(InvalidInput, match="x_j: expected 10 points like x_i, got 9"):
        vsynth.relative_affine_structure(A, e, wi, wj64[:9])
    if not CUDA:
        with pytest.raises(InvalidInput, match="device"):
            vsynth.relative_affine_structure(A, e, x_i, x_j, device="cuda")


def test_out_arguments_are_checked(rng):
    """out= must be of the documented form and may not overlap an input or the other output."""
    x_i, x_j, A, e, M, F = random_problem(rng, 100)
    y = np.empty((100, 2))
    for bad, what in [(y, "got ndarray"), ((y,), "got tuple of length 1"), ([y, y, y], "got list of length 3")]:
        with pytest.raises(InvalidInput, match=rf"out: expected a pair \(y_i, y_j\) of arrays, {what}"):
            vsynth.sampson_correction(F, x_i, x_j, out=bad)
    with pytest.raises(InvalidInput, match="out\\[1\\]: shares memory with out\\[0\\]"):
        vsynth.sampson_correction(F, x_i, x_j, out=(y, y))
    with pytest.raises(InvalidInput, match="out\\[0\\]: shares memory with x_i"):
        vsynth.sampson_correction(F, x_i, x_j, out=(x_i, y))
    with pytest.raises(InvalidInput, match="out: shares memory with x_i"):
        vsynth.relative_affine_structure(A, e, x_i, x_j, out=x_i.reshape(-1)[:100])  # the first 50 points
    mu = np.ones(200)
    with pytest.raises(InvalidInput, match="out: shares memory with mu"):
        vsynth.transfer_points(M, x_i, mu[:100], 0.5, out=mu.reshape(1, 100, 2))
    wi, mu = wp.array(x_i.astype(np.float32), dtype=wp.vec2f), wp.ones(100, dtype=wp.float32)
    with pytest.raises(InvalidInput, match=r"out: expected \(1, 100, 2\) views, got \(2, 100, 2\)"):
        vsynth.transfer_points(M, wi, mu, 0.5, out=wp.empty((2, 100, 2), dtype=wp.float32))


@pytest.mark.parametrize("n", SIZES)
def test_point_at_the_epipole_raises(rng, n):
    x_i, x_j, A, e, *_ = random_problem(rng, n)
    e[2] = 0.5  # so that e₃ x_j − e₁₂ vanishes exactly
    x_j[4] = e[:2] / e[2]  # in float64 storage (float32 rounding moves it off)
    with pytest.raises(DegenerateConfiguration, match=r"x_j\[4\].*epipole"):
        vsynth.relative_affine_structure(A, e, x_i, x_j, dtype=np.float64)


@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("t", [[1.0], [0.0, 0.5, 1.0]])
def test_a_point_sent_to_infinity_raises(rng, n, t):
    x_i, *_ = random_problem(rng, n)
    M = np.eye(4)
    M[2, 3] = -1.0  # w = 1 − t μ, exactly (M − I is nilpotent: its logarithm and powers are exact)
    mu = np.full(n, 0.5)
    mu[7] = 1.0  # w = 0 at t = 1
    with pytest.raises(DegenerateConfiguration, match=r"x_i\[7\].*infinity.*at t = 1$"):
        vsynth.transfer_points(M, x_i, mu, t, dtype=np.float64)
