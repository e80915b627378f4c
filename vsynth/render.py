"""Entry points for render loops: Warp-native, preallocated, asynchronous, capturable.

* :func:`launch_structure` enqueues the μ kernel, :func:`launch_correction` the Sampson
  correction, each into preallocated outputs.
* :class:`TransferPlan` keeps what a t-sweep needs between steps: the logarithm of M
  (computed once), pinned host buffers and a device buffer for up to ``capacity`` matrices
  ``[A_t | b_t]``; :meth:`TransferPlan.launch` enqueues the transfer into a preallocated
  output.

None of them allocates device memory or synchronises the host; they run on the device of
their inputs and on its current stream (or the given one), so they can be captured in a
CUDA graph (``wp.ScopedCapture``) and replayed. On the CPU, where Warp runs a launch on one
thread and releases the GIL meanwhile, ``threads`` splits the points into contiguous chunks
launched concurrently (default: every core from :data:`THREADS_MIN_N` points up, or
:data:`CORRECTION_THREADS_MIN_N` for the correction, where the split pays; measured in
bench/RESULTS.md); there the transfer runs one vectorised launch per
two views (see ``kernels/transfer.py``), on a GPU one launch writes all K views.

Inputs: Warp arrays, PyTorch tensors (``wp.from_torch``) or any DLPack exporter, NumPy on the
CPU included — zero-copy, in either layout of :mod:`vsynth._layout`: points as N vec2,
``(N, 2)`` rows or ``(2, N)`` columns; views as ``(K, N, 2)`` rows (or ``(K, N)`` vec2) or
``(K, 2, N)`` columns. The row kernels run when every array is contiguous rows, the column
kernels otherwise (unit-stride columns vectorise on the CPU; mixed layouts run strided).
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor, wait

import numpy as np
import warp as wp

from vsynth import kernels

from ._checks import check_integer, check_matrix, check_times
from ._layout import part, points, same_device, scalar_column, views
from .errors import InvalidInput
from .motion import balanced_logarithm, powers_of_logarithm
from .workers import available

#: Fewest points for which a CPU launch is split over the cores by default: a hand-off to
#: the pool costs ~0.25 ms here, which μ and the transfer (≈1 ns a point) win back from
#: ~6·10⁵ points, the Sampson correction (≈8 ns a point) from ~10⁵ (bench/RESULTS.md).
THREADS_MIN_N = 1 << 20
CORRECTION_THREADS_MIN_N = 1 << 17

_POOLS: dict[int, ThreadPoolExecutor] = {}
_LOCK = threading.RLock()  # the pools and the warmed keys, shared by the caller's threads


def cpu_threads() -> int:
    """Cores this process may run on (:func:`vsynth.workers.available`)."""
    return available()


def cpu_pool(threads: int) -> ThreadPoolExecutor:
    with _LOCK:
        if threads not in _POOLS:
            _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="vsynth-cpu")
        return _POOLS[threads]


def split_points(n: int, device, threads, min_n: int = THREADS_MIN_N) -> list[tuple[int, int]]:
    """Contiguous chunks of the points: one per thread on the CPU (``threads``; None: every
    core from ``min_n`` points), else one."""
    if not device.is_cpu:
        return [(0, n)]
    if threads is None:
        threads = cpu_threads() if n >= min_n else 1
    if threads > 1 and n >= 2 * threads:
        edges = np.linspace(0, n, threads + 1).astype(int)
        return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]
    return [(0, n)]


_WARMED: set = set()


def run_chunks(chunks, work, key=None) -> list:
    """``work(start, stop)`` for each chunk → their results in chunk order: concurrently if
    there are several, the first
    on this thread (one hand-off fewer: ~0.35 ms a split with every chunk in the pool, measured).

    Before the first split of each ``key`` (the kernels and argument types ``work`` launches;
    None: every time) one point is done on this thread: Warp builds a kernel's overload for
    the argument types and loads its module lazily at the first such launch, and two threads
    doing that at once race (a KeyError in its kernel hashes). The point is done again,
    identically, below."""
    if len(chunks) == 1:
        return [work(*chunks[0])]
    if key is None or key not in _WARMED:
        with _LOCK:  # one warm-up at a time: two callers' threads racing to load a module is the race itself
            if key is None or key not in _WARMED:
                work(chunks[0][0], chunks[0][0] + 1)
                if key is not None:
                    _WARMED.add(key)
    others = [cpu_pool(len(chunks) - 1).submit(work, a, b) for a, b in chunks[1:]]
    try:
        first = work(*chunks[0])
    finally:
        wait(others)  # no chunk still writes the caller's output once this returns or raises
    return [first] + [f.result() for f in others]


def check_threads(threads) -> None:
    if threads is not None and (not isinstance(threads, (int, np.integer)) or isinstance(threads, bool) or threads < 1):
        raise InvalidInput(f"threads: expected a positive integer or None, got {threads!r}")


def _like(first, other, name: str) -> None:
    if other.n != first.n:
        raise InvalidInput(f"{name}: expected {first.n} points like x_i, got {other.n}")


def launch_structure(A_inf, e_ji, x_i, x_j, mu, *, stream=None, threads: int | None = None) -> None:
    """Enqueue the μ kernel (Eq. 11) writing into the preallocated ``mu`` (N,)."""
    A = check_matrix(A_inf, "A_inf", (3, 3))
    e = check_matrix(e_ji, "e_ji", (3,))
    check_threads(threads)
    p_i, p_j = points(x_i, "x_i"), points(x_j, "x_j")
    _like(p_i, p_j, "x_j")
    mu = scalar_column(mu, "mu", p_i.n)
    same_device(p_i, p_j, mu)
    enqueue_structure(A, e, p_i, p_j, mu, stream=stream, threads=threads)


def enqueue_structure(A, e, p_i, p_j, mu, *, stream=None, threads=None, after=None) -> list:
    """Worker of :func:`launch_structure` (arguments checked: A (3, 3), e (3,), Points,
    ``mu`` (N,)) → per chunk, ``after(start, stop)`` run on the chunk's thread once its
    launch returns (CPU; e.g. a check of that part of the output while it is in cache)."""
    A, e = wp.mat33d(*np.ravel(A)), wp.vec3d(*e)
    device, n = p_i.device, p_i.n
    rows = p_i.rows is not None and p_j.rows is not None

    def work(a, b):
        if rows:
            kernel, inputs = kernels.relative_affine_structure_rows, [part(q.rows, a, b, n, 2) for q in (p_i, p_j)]
        else:
            kernel, inputs = (
                kernels.relative_affine_structure,
                [part(c, a, b, n) for q in (p_i, p_j) for c in (q.u, q.v)],
            )
        wp.launch(kernel, dim=b - a, inputs=[*inputs, A, e], outputs=[part(mu, a, b, n)], device=device, stream=stream)
        return after(a, b) if after is not None else None

    return run_chunks(split_points(n, device, threads), work, ("structure", rows, p_i.dtype, p_j.dtype, mu.dtype))


def check_iterations(iterations) -> int:
    """1-10 iterations (each count compiles its own unrolled kernels; 3 reach the optimum)."""
    if not isinstance(iterations, (int, np.integer)) or isinstance(iterations, bool) or not 1 <= iterations <= 10:
        raise InvalidInput(f"iterations: expected an integer from 1 to 10, got {iterations!r}")
    return int(iterations)


def launch_correction(F, x_i, x_j, y_i, y_j, iterations: int = 3, *, stream=None, threads: int | None = None) -> None:
    """Enqueue the Sampson correction of (x_i, x_j) onto F into the preallocated (y_i, y_j)."""
    F = check_matrix(F, "F", (3, 3))
    iterations = check_iterations(iterations)
    check_threads(threads)
    arrays = [points(a, name) for a, name in ((x_i, "x_i"), (x_j, "x_j"), (y_i, "y_i"), (y_j, "y_j"))]
    for p, name in zip(arrays[1:], ("x_j", "y_i", "y_j")):
        _like(arrays[0], p, name)
    same_device(*arrays)
    enqueue_correction(F, *arrays, iterations, stream=stream, threads=threads)


def enqueue_correction(F, p_i, p_j, q_i, q_j, iterations: int, *, stream=None, threads=None, after=None) -> list:
    """Worker of :func:`launch_correction` (arguments checked: F (3, 3), four Points);
    ``after`` as in :func:`enqueue_structure`."""
    F64 = wp.mat33d(*np.ravel(F))
    arrays = (p_i, p_j, q_i, q_j)
    device, n = p_i.device, p_i.n
    rows = all(p.rows is not None for p in arrays)
    columns_kernel, rows_kernel = kernels.sampson_correction_kernels(iterations)

    def work(a, b):
        if rows:
            kernel, cut = rows_kernel, [part(p.rows, a, b, n, 2) for p in arrays]
        else:
            kernel, cut = columns_kernel, [part(c, a, b, n) for p in arrays for c in (p.u, p.v)]
        half = len(cut) // 2
        wp.launch(kernel, dim=b - a, inputs=[*cut[:half], F64], outputs=cut[half:], device=device, stream=stream)
        return after(a, b) if after is not None else None

    chunks = split_points(n, device, threads, CORRECTION_THREADS_MIN_N)
    return run_chunks(chunks, work, ("correction", iterations, rows, *(p.dtype for p in arrays)))


def enqueue_transfer(rows_host, matrices, p, mu, out, count: int, *, stream=None, threads=None, after=None) -> list:
    """Worker of :meth:`TransferPlan.launch` and :func:`vsynth.transfer_points` (arguments
    already checked: ``p`` Points, ``mu`` (N,), ``out`` Views): the transfer of the points
    ``p`` with μ into the first ``count`` views of ``out``; ``after`` as in
    :func:`enqueue_structure`.

    On the CPU: vectorised launches of two views each (the last alone if K is odd) reading
    the host matrices ``rows_host`` (K, 3, 4); elsewhere one launch of all K views reading the
    device array ``matrices`` (K,) of ``mat34d``."""
    device, n = p.device, p.n
    rows = p.rows is not None and out.rows is not None
    if not device.is_cpu:
        if rows:
            kernel, inputs, outputs = kernels.transfer_points_rows, [p.rows, mu, matrices[:count]], [out.rows[:count]]
        else:
            kernel, inputs = kernels.transfer_points, [p.u, p.v, mu, matrices[:count]]  # the kernel does every matrix
            outputs = [out.u[:count], out.v[:count]]
        wp.launch(kernel, dim=n, inputs=inputs, outputs=outputs, device=device, stream=stream)
        return [None]
    mats = [kernels.transfer.mat34d(*m.ravel()) for m in rows_host[:count]]

    def work(a, b):
        for k in range(0, count, 2):
            pair = mats[k : k + 2]
            if rows:
                inputs = [part(p.rows, a, b, n, 2), part(mu, a, b, n), *pair]
                outputs = [part(out.rows[j], a, b, n, 2) for j in range(k, k + len(pair))]
                kernel = kernels.transfer_view_pair_rows if len(pair) == 2 else kernels.transfer_view_rows
            else:
                inputs = [part(p.u, a, b, n), part(p.v, a, b, n), part(mu, a, b, n), *pair]
                outputs = [part(c[j], a, b, n) for j in range(k, k + len(pair)) for c in (out.u, out.v)]
                kernel = kernels.transfer_view_pair if len(pair) == 2 else kernels.transfer_view
            wp.launch(kernel, dim=b - a, inputs=inputs, outputs=outputs, device=device)
        return after(a, b) if after is not None else None

    key = ("transfer", rows, p.dtype, mu.dtype, out.scalars.dtype, count >= 2, count % 2)
    return run_chunks(split_points(n, device, threads), work, key)


class TransferPlan:
    """Matrices ``[A_t | b_t]`` of one M for up to ``capacity`` values of t, and the launch.

    Two ways to drive it in a loop:

    * a known sweep: :meth:`set_times` with all its t once, then per step
      ``launch(..., first=k, count=1)`` — no host work and no copy per step; the launches
      can be captured into one CUDA graph and replayed per sweep;
    * interactive t: :meth:`set_times` per step. The host writes into one of two pinned
      slots while the copy from the other may still be in flight; it waits only when the
      device is two steps behind (back-pressure, not a synchronisation per call).

    Parameters
    ----------
    M : (4, 4) motion matrix (e.g. ``ViewSynthesis.M``).
    capacity : most values of t held at once (K of one launch).
    device : where the points live ("cpu", "cuda:0"…).
    """

    _SLOTS = 2

    def __init__(self, M, capacity: int = 1, device=None):
        M = check_matrix(M, "M", (4, 4))
        capacity = check_integer(capacity, "capacity", low=1)
        try:
            self.device = wp.get_device(device)
        except Exception as exc:  # Warp raises RuntimeError/ValueError for unknown devices
            raise InvalidInput(f"device: {device!r} is not available ({exc})") from None
        self.capacity = capacity
        self._log, self._d = balanced_logarithm(M)  # raises NoPrincipalLogarithm once, here
        mat34d = kernels.transfer.mat34d
        if self.device.is_cpu:  # the kernels read the host buffer itself
            self._host = [wp.zeros(self.capacity, dtype=mat34d, device="cpu")]
            self.matrices = self._host[0]
        else:
            self._host = [wp.zeros(self.capacity, dtype=mat34d, device="cpu", pinned=True) for _ in range(self._SLOTS)]
            self.matrices = wp.zeros(self.capacity, dtype=mat34d, device=self.device)
        self._views = [h.numpy() for h in self._host]  # (capacity, 3, 4) views of the host buffers
        self._copied = [None] * len(self._host)  # event after each slot's last upload
        self._slot = 0
        self.count = 0

    def write_times(self, t) -> None:
        """Compute ``[A_t | b_t]`` for each t into a pinned host slot (host work only)."""
        t = check_times(t)
        if t.size > self.capacity:
            raise InvalidInput(f"t: {t.size} values exceed the plan's capacity {self.capacity}")
        powers = powers_of_logarithm(self._log, self._d, t)
        self._slot = (self._slot + 1) % len(self._host)
        if self._copied[self._slot] is not None:  # its previous copy must have read it
            wp.synchronize_event(self._copied[self._slot])
            self._copied[self._slot] = None
        self._views[self._slot][: t.size] = powers[:, :3, :]
        self.count = t.size

    def upload(self, stream=None) -> None:
        """Enqueue the copy of the written matrices to the device (asynchronous, capturable)."""
        if self.device.is_cpu:
            return
        wp.copy(self.matrices, self._host[self._slot], count=self.capacity, stream=stream)
        if not self.device.is_capturing:
            self._copied[self._slot] = (stream or wp.get_stream(self.device)).record_event()

    def set_times(self, t, stream=None) -> None:
        """:meth:`write_times` then :meth:`upload`."""
        self.write_times(t)
        self.upload(stream)

    def launch(
        self, x_i, mu, x_t, *, first: int = 0, count: int | None = None, stream=None, threads: int | None = None
    ) -> None:
        """Enqueue the transfer of N points to views ``first … first + count − 1`` of the
        written times (default: all) into ``x_t[:count]``.

        x_i : N points; mu : (N,) of their precision; x_t : views, (>= count, 2, N) or
        (>= count, N, 2).
        """
        if self.count == 0:
            raise InvalidInput("t: no times written; call write_times or set_times first")
        first = check_integer(first, "first")
        count = self.count - first if count is None else check_integer(count, "count")
        if first < 0 or count < 1 or first + count > self.count:
            raise InvalidInput(
                f"first, count: views {first}…{first + count - 1} are not among the {self.count} written"
            )
        check_threads(threads)
        p = points(x_i, "x_i")
        mu = scalar_column(mu, "mu", p.n)
        out = views(x_t, "x_t", count, p.n)
        device = same_device(p, mu, out.u)
        if device != self.device:
            raise InvalidInput(f"x_i: on {device}, but the plan's matrices are on {self.device}")
        enqueue_transfer(
            self._views[0][first:], self.matrices[first:], p, mu, out, count, stream=stream, threads=threads
        )


__all__ = ["THREADS_MIN_N", "TransferPlan", "cpu_threads", "launch_correction", "launch_structure"]
