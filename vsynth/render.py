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
launched concurrently; there the transfer runs one vectorised launch per view (see
``kernels/transfer.py``), on a GPU one launch writes all K views.

Inputs: Warp arrays, PyTorch tensors (``wp.from_torch``) or any DLPack exporter, NumPy on the
CPU included — zero-copy. Points as N vec2, (N, 2) or (2, N); views as (K, 2, N) (the
contiguous, fastest layout), (K, N, 2) or (K, N) vec2. See :mod:`vsynth._layout`.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.linalg
import warp as wp

from vsynth import kernels

from ._checks import check_matrix, check_times
from ._layout import as_warp, point_columns, same_device, scalar_column, view_columns
from .errors import InvalidInput
from .motion import principal_logarithm

_POOLS: dict[int, ThreadPoolExecutor] = {}


def _pool(threads: int) -> ThreadPoolExecutor:
    if threads not in _POOLS:
        _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="vsynth-cpu")
    return _POOLS[threads]


def _split(n: int, device, threads) -> list[tuple[int, int]]:
    """Contiguous chunks of the points: one per thread on the CPU, else one."""
    if device.is_cpu and threads and threads > 1 and n >= 2 * threads:
        edges = np.linspace(0, n, threads + 1).astype(int)
        return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]
    return [(0, n)]


def _run(chunks, work) -> None:
    """``work(start, stop)`` for each chunk: concurrently if there are several.

    One point is first done on this thread: Warp builds a kernel's overload for the argument
    types and loads its module lazily at the first such launch, and two threads doing that at
    once race (a KeyError in its kernel hashes). The point is done again, identically, below."""
    if len(chunks) == 1:
        work(*chunks[0])
        return
    work(chunks[0][0], chunks[0][0] + 1)
    for f in [_pool(len(chunks)).submit(work, a, b) for a, b in chunks]:
        f.result()


def launch_structure(A_inf, e_ji, x_i, x_j, mu, *, stream=None, threads: int | None = None) -> None:
    """Enqueue the μ kernel (Eq. 11) writing into the preallocated ``mu`` (N,)."""
    A = wp.mat33d(*check_matrix(A_inf, "A_inf", (3, 3)).ravel())
    e = wp.vec3d(*check_matrix(e_ji, "e_ji", (3,)))
    u_i, v_i = point_columns(x_i, "x_i")
    u_j, v_j = point_columns(x_j, "x_j")
    n = u_i.shape[0]
    if u_j.shape[0] != n or u_j.dtype != u_i.dtype:
        raise InvalidInput(
            f"x_j: expected {n} points of {u_i.dtype.__name__} like x_i, got {u_j.shape[0]} of {u_j.dtype.__name__}"
        )
    mu = scalar_column(mu, "mu", n, u_i.dtype)
    device = same_device(u_i, u_j, mu)

    def work(a, b):
        inputs = [u_i[a:b], v_i[a:b], u_j[a:b], v_j[a:b], A, e]
        wp.launch(
            kernels.relative_affine_structure, dim=b - a, inputs=inputs, outputs=[mu[a:b]], device=device, stream=stream
        )

    _run(_split(n, device, threads), work)


def launch_correction(F, x_i, x_j, y_i, y_j, iterations: int = 3, *, stream=None, threads: int | None = None) -> None:
    """Enqueue the Sampson correction of (x_i, x_j) onto F into the preallocated (y_i, y_j)."""
    F64 = wp.mat33d(*check_matrix(F, "F", (3, 3)).ravel())
    if not isinstance(iterations, (int, np.integer)) or iterations < 1:
        raise InvalidInput(f"iterations: expected a positive integer, got {iterations!r}")
    cols = [point_columns(a, name) for a, name in ((x_i, "x_i"), (x_j, "x_j"), (y_i, "y_i"), (y_j, "y_j"))]
    n, dtype = cols[0][0].shape[0], cols[0][0].dtype
    for (u, _), name in zip(cols[1:], ("x_j", "y_i", "y_j")):
        if u.shape[0] != n or u.dtype != dtype:
            raise InvalidInput(
                f"{name}: expected {n} points of {dtype.__name__} like x_i, got {u.shape[0]} of {u.dtype.__name__}"
            )
    device = same_device(*(c[0] for c in cols))
    (u_i, v_i), (u_j, v_j), (cu_i, cv_i), (cu_j, cv_j) = cols

    def work(a, b):
        inputs = [u_i[a:b], v_i[a:b], u_j[a:b], v_j[a:b], F64, int(iterations)]
        outputs = [cu_i[a:b], cv_i[a:b], cu_j[a:b], cv_j[a:b]]
        wp.launch(kernels.sampson_correction, dim=b - a, inputs=inputs, outputs=outputs, device=device, stream=stream)

    _run(_split(n, device, threads), work)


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
        if int(capacity) < 1:
            raise InvalidInput(f"capacity: expected a positive count, got {capacity}")
        try:
            self.device = wp.get_device(device)
        except Exception as exc:  # Warp raises RuntimeError/ValueError for unknown devices
            raise InvalidInput(f"device: {device!r} is not available ({exc})") from None
        self.capacity = int(capacity)
        balanced, (self._d, _) = scipy.linalg.matrix_balance(M, permute=False, separate=True)
        self._log = principal_logarithm(balanced)  # raises NoPrincipalLogarithm once, here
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
        powers = scipy.linalg.expm(t[:, None, None] * self._log)
        self._slot = (self._slot + 1) % len(self._host)
        if self._copied[self._slot] is not None:  # its previous copy must have read it
            wp.synchronize_event(self._copied[self._slot])
            self._copied[self._slot] = None
        self._views[self._slot][: t.size] = (self._d[:, None] * powers / self._d)[:, :3, :]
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
        count = self.count - first if count is None else count
        if first < 0 or count < 1 or first + count > self.count:
            raise InvalidInput(
                f"first, count: views {first}…{first + count - 1} are not among the {self.count} written"
            )
        u_i, v_i = point_columns(x_i, "x_i")
        n, dtype = u_i.shape[0], u_i.dtype
        mu = scalar_column(mu, "mu", n, dtype)
        u_t, v_t = view_columns(x_t, "x_t", count, n, dtype)
        device = same_device(u_i, mu, u_t)
        if device != self.device:
            raise InvalidInput(f"x_i: on {device}, but the plan's matrices are on {self.device}")
        if device.is_cpu:
            rows = self._views[0][first : first + count]  # the CPU kernels read host matrices

            def work(a, b):
                for k, m in enumerate(rows):
                    inputs = [u_i[a:b], v_i[a:b], mu[a:b], kernels.transfer.mat34d(*m.ravel())]
                    wp.launch(
                        kernels.transfer_view,
                        dim=b - a,
                        inputs=inputs,
                        outputs=[u_t[k, a:b], v_t[k, a:b]],
                        device=device,
                    )

            _run(_split(n, device, threads), work)
            return
        inputs = [u_i, v_i, mu, self.matrices[first : first + count]]
        wp.launch(
            kernels.transfer_points,
            dim=n,
            inputs=inputs,
            outputs=[u_t[:count], v_t[:count]],
            device=device,
            stream=stream,
        )


__all__ = ["TransferPlan", "as_warp", "launch_correction", "launch_structure"]
