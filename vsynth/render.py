"""Entry points for render loops: Warp-native, preallocated, asynchronous, capturable.

:class:`TransferPlan` keeps what a t-sweep needs between steps: the logarithm of M
(computed once), a pinned host buffer and a device buffer for up to ``capacity`` matrices
``[A_t | b_t]``. Per step it allocates no device memory and never synchronises the host:

* :meth:`TransferPlan.write_times` fills a pinned buffer on the host (``M^t`` by
  ``expm(t·L)``, ~30 µs per t);
* :meth:`TransferPlan.upload` enqueues one asynchronous host→device copy of it;
* :meth:`TransferPlan.launch` enqueues the transfer kernel into a preallocated output, for
  all written times or a range of them.

:func:`launch_structure` enqueues the μ kernel likewise. Everything runs on the device and
current stream of the inputs (or a given stream), so the upload and the launches can be
captured in a CUDA graph (``wp.ScopedCapture``) and replayed. On the CPU, where Warp runs a kernel on one thread and releases the GIL
while it runs, ``threads`` splits a launch into contiguous chunks run concurrently.

Inputs may be Warp arrays, PyTorch tensors (zero-copy through ``wp.from_torch``) or any
DLPack exporter (``wp.from_dlpack``); see :func:`as_warp`.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import scipy.linalg
import warp as wp

from vsynth import kernels

from ._checks import check_matrix, check_times
from .errors import InvalidInput
from .motion import principal_logarithm

_VECTORS = {wp.float32: wp.vec2f, wp.float64: wp.vec2d}
_POOLS: dict[int, ThreadPoolExecutor] = {}


def as_warp(value, vector: bool, name: str = "array"):
    """A zero-copy Warp view of a Warp array, a PyTorch tensor or a DLPack exporter.

    ``vector``: an (N, 2) float tensor becomes N vec2; else the array keeps its shape.
    """
    if isinstance(value, wp.array):
        return value
    if type(value).__module__.startswith("torch"):
        dtype = None
        if vector:
            dtype = {"torch.float32": wp.vec2f, "torch.float64": wp.vec2d}.get(str(value.dtype))
            if dtype is None or value.ndim < 2 or value.shape[-1] != 2:
                raise InvalidInput(
                    f"{name}: expected a float32/float64 tensor of shape (..., 2), got {tuple(value.shape)} {value.dtype}"
                )
        return wp.from_torch(value.contiguous() if not value.is_contiguous() else value, dtype=dtype)
    if hasattr(value, "__dlpack__"):  # NumPy (zero-copy on the CPU), CuPy, JAX…
        a = wp.from_dlpack(value)
        if vector:
            if a.ndim < 2 or a.shape[-1] != 2 or a.dtype not in _VECTORS:
                raise InvalidInput(f"{name}: expected float32/float64 data of shape (..., 2), got {a.shape} {a.dtype}")
            a = wp.array(ptr=a.ptr, dtype=_VECTORS[a.dtype], shape=a.shape[:-1], device=a.device, copy=False)
        return a
    raise InvalidInput(
        f"{name}: expected a Warp array, a PyTorch tensor or a DLPack exporter, got {type(value).__name__}"
    )


def _pool(threads: int) -> ThreadPoolExecutor:
    if threads not in _POOLS:
        _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="vsynth-cpu")
    return _POOLS[threads]


def _chunks(n: int, threads: int):
    edges = np.linspace(0, n, threads + 1).astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def _run(kernel, n: int, device, stream, threads, arguments) -> None:
    """Launch ``kernel`` over n points; on the CPU with ``threads`` > 1 as concurrent chunks.

    ``arguments(start, stop)`` returns (inputs, outputs) for the chunk [start, stop)."""
    if device.is_cpu and threads and threads > 1 and n >= 2 * threads:
        futures = []
        for a, b in _chunks(n, threads):
            inputs, outputs = arguments(a, b)
            futures.append(
                _pool(threads).submit(wp.launch, kernel, dim=b - a, inputs=inputs, outputs=outputs, device=device)
            )
        for f in futures:
            f.result()
        return
    inputs, outputs = arguments(0, n)
    wp.launch(kernel, dim=n, inputs=inputs, outputs=outputs, device=device, stream=stream)


def _same_device(*arrays):
    device = arrays[0].device
    for a in arrays[1:]:
        if a.device != device:
            raise InvalidInput(f"arrays: on {device} and {a.device}; all must share one device")
    return device


def launch_structure(A_inf, e_ji, x_i, x_j, mu, *, stream=None, threads: int | None = None) -> None:
    """Enqueue the μ kernel (Eq. 11) writing into the preallocated ``mu``.

    x_i, x_j : N vec2f / vec2d (Warp, PyTorch or DLPack); mu : N scalars of the same precision.
    No allocation, no synchronisation; device and stream of the inputs unless ``stream``.
    """
    A = wp.mat33d(*check_matrix(A_inf, "A_inf", (3, 3)).ravel())
    e = wp.vec3d(*check_matrix(e_ji, "e_ji", (3,)))
    x_i, x_j = as_warp(x_i, True, "x_i"), as_warp(x_j, True, "x_j")
    mu = as_warp(mu, False, "mu")
    n = x_i.shape[0]
    if x_j.shape != (n,) or mu.shape != (n,) or x_j.dtype != x_i.dtype:
        raise InvalidInput(
            f"x_j, mu: expected {n} points of {x_i.dtype.__name__} and {n} scalars, got {x_j.shape}, {mu.shape}"
        )
    device = _same_device(x_i, x_j, mu)
    _run(kernels.relative_affine_structure, n, device, stream, threads,
         lambda a, b: ([x_i[a:b], x_j[a:b], A, e], [mu[a:b]]))  # fmt: skip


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
        if self.device.is_cpu:  # the kernel reads the host buffer itself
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
        written times (default: all), into ``x_t[:count]``.

        x_i : N vec2 (Warp, PyTorch or DLPack); mu : N scalars; x_t : (>= count, N) vec2.
        """
        if self.count == 0:
            raise InvalidInput("t: no times written; call write_times or set_times first")
        count = self.count - first if count is None else count
        if first < 0 or count < 1 or first + count > self.count:
            raise InvalidInput(
                f"first, count: views {first}…{first + count - 1} are not among the {self.count} written"
            )
        x_i, mu = as_warp(x_i, True, "x_i"), as_warp(mu, False, "mu")
        x_t = as_warp(x_t, True, "x_t")
        n = x_i.shape[0]
        if mu.shape != (n,) or x_t.ndim != 2 or x_t.shape[0] < count or x_t.shape[1] != n or x_t.dtype != x_i.dtype:
            raise InvalidInput(
                f"mu, x_t: expected ({n},) and (>= {count}, {n}) of {x_i.dtype.__name__}, got {mu.shape} and {x_t.shape}"
            )
        device = _same_device(x_i, mu, x_t)
        if device != self.device:
            raise InvalidInput(f"x_i: on {device}, but the plan's matrices are on {self.device}")
        mats = self.matrices[first : first + count]
        _run(kernels.transfer_points, n, device, stream, threads,
             lambda a, b: ([x_i[a:b], mu[a:b], mats], [x_t[:count, a:b]]))  # fmt: skip
