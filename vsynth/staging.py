"""Copies between NumPy memory and a CUDA device through pinned staging buffers.

A copy between a CUDA device and pageable (ordinary NumPy) memory goes through the
driver's own bounce buffer, one piece at a time: the matcher's six 4K fields (200 MB)
took 202 ms to download that way on an H200 (about 1 GB/s; bench/gpu-h200). Into pinned
memory the copy is a DMA at the bus's rate, and a host ``memcpy`` moves each piece between
the pinned buffer and the NumPy array. Two buffers of :data:`STAGE_BYTES` alternate, so
that the DMA of one piece overlaps the ``memcpy`` of the other; they are allocated once
per process, on first use, and shared under a lock (one copy at a time).

Off by default (:data:`ENABLED`), as measured on an H200 (request 138, bench/RESULTS.md):
the 4K match took 231 ms staged against 247 ms with plain copies (its download 60 vs 73 ms),
but the NumPy API at 16e6 points was no faster staged (μ 10-20 % slower). The paths are
tested bit-exact on every device (on the CPU backend they fall back to plain copies);
``vsynth.staging.ENABLED = True`` turns them on, and ``bash bench/gpu_check.sh`` measures
both (``--copies pinned|pageable``).
"""

from __future__ import annotations

import threading

import numpy as np
import warp as wp

from ._layout import host_alias

#: Bytes of each of the two pinned buffers (a piece of a copy).
STAGE_BYTES = 16 << 20
#: Through the staging buffers (True), or plain copies into pageable memory (False: the
#: default until measured on a GPU, see above).
ENABLED = False
#: Smaller copies are plain ones: a lock, an event and a synchronisation per piece buy
#: nothing on a few pages (a choice, not a measurement; the benchmarks copy megabytes).
MIN_BYTES = 256 << 10

_LOCK = threading.Lock()
_STAGES: list = []  # two pinned uint8 buffers, made on first use


def _stages() -> list:
    """The two buffers, (re)made when :data:`STAGE_BYTES` differs from their size (under the lock)."""
    if not _STAGES or _STAGES[0].size != STAGE_BYTES:
        _STAGES[:] = [wp.empty(STAGE_BYTES, dtype=wp.uint8, device="cpu", pinned=True) for _ in range(2)]
    return _STAGES


def _pieces(src: wp.array):
    """(element offset, elements) of each piece of ``src``'s elements."""
    per = max(1, STAGE_BYTES // wp.types.type_size_in_bytes(src.dtype))
    return [(lo, min(per, src.size - lo)) for lo in range(0, src.size, per)]


def _host_bytes(host: np.ndarray) -> np.ndarray:
    return host.reshape(-1).view(np.uint8)


def _worth_staging(device, nbytes: int) -> bool:
    """Whether a copy of ``nbytes`` (at least one) to or from ``device`` is staged."""
    return bool(ENABLED and device.is_cuda and nbytes >= max(MIN_BYTES, 1))


def _staged(device_array: wp.array, host: np.ndarray) -> bool:
    """Whether this copy goes through the staging buffers (a CUDA array, both contiguous)."""
    return _worth_staging(device_array.device, host.nbytes) and device_array.is_contiguous and host.flags.c_contiguous


def download(host: np.ndarray, src: wp.array) -> np.ndarray:
    """Copy the device array ``src`` into the NumPy array ``host`` (the same bytes) and wait
    for it → ``host``."""
    if not _staged(src, host):
        if src.size:
            wp.copy(host_alias(host.reshape(src.shape), src.dtype), src)
        if src.device.is_cuda:
            wp.synchronize_stream(wp.get_stream(src.device))  # the copy into pageable memory is done
        return host
    flat, out, esize = src.reshape(-1), _host_bytes(host), wp.types.type_size_in_bytes(src.dtype)
    stream = wp.get_stream(src.device)
    with _LOCK:
        stages, events = _stages(), [None, None]

        def start(k, lo, n):
            view = wp.array(ptr=stages[k % 2].ptr, dtype=src.dtype, shape=(n,), device="cpu")
            wp.copy(view, flat, src_offset=lo, count=n, stream=stream)
            events[k % 2] = stream.record_event()

        pieces = _pieces(src)  # after _stages(): of the buffers' size
        start(0, *pieces[0])
        for k, (lo, n) in enumerate(pieces):
            if k + 1 < len(pieces):
                start(k + 1, *pieces[k + 1])  # its DMA runs while this piece is copied on the host
            wp.synchronize_event(events[k % 2])
            out[lo * esize : (lo + n) * esize] = stages[k % 2].numpy()[: n * esize]
    return host


def to_device(host: np.ndarray, dtype, device) -> wp.array:
    """A new array of the scalar ``dtype`` on ``device``, of ``host``'s shape, holding its
    values: on the CPU and with :data:`ENABLED` False ``wp.array(host)``, else staged; it
    returns when the host memory may be reused."""
    host = np.ascontiguousarray(host)
    if not _worth_staging(device, host.nbytes):
        return wp.array(host, dtype=dtype, device=device)
    dst = wp.empty(host.shape, dtype=dtype, device=device)
    flat, data, esize = dst.reshape(-1), _host_bytes(host), wp.types.type_size_in_bytes(dtype)
    stream = wp.get_stream(device)
    with _LOCK:
        stages, events = _stages(), [None, None]
        for k, (lo, n) in enumerate(_pieces(dst)):
            if events[k % 2] is not None:
                wp.synchronize_event(events[k % 2])  # the DMA out of this buffer is done
            stages[k % 2].numpy()[: n * esize] = data[lo * esize : (lo + n) * esize]
            view = wp.array(ptr=stages[k % 2].ptr, dtype=dtype, shape=(n,), device="cpu")
            wp.copy(flat, view, dest_offset=lo, count=n, stream=stream)
            events[k % 2] = stream.record_event()
        for e in events:  # the buffers are free again when the lock is released
            if e is not None:
                wp.synchronize_event(e)
    return dst


def to_numpy(src: wp.array) -> np.ndarray:
    """A new NumPy array holding the array ``src`` of a scalar dtype (``src.numpy()``,
    staged from a CUDA device)."""
    if not src.device.is_cuda:
        return src.numpy().copy()
    return download(np.empty(src.shape, dtype=wp.dtype_to_numpy(src.dtype)), src)


__all__ = ["ENABLED", "MIN_BYTES", "STAGE_BYTES", "download", "to_device", "to_numpy"]
