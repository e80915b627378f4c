"""The one-launch semi-global aggregation on packed words: the matcher's on every device.

The recursion of :func:`kernels.aggregation.sgm_paths` (every path in one launch, L in
registers), with the cost volume and the sum over paths read as int64 words of :data:`LANES`
uint16 candidates: candidate d in bits 16·(d mod 4) of word d // 4, the uint16 layout on a
little-endian machine (:func:`as_words` views a uint16 volume so, no copy). A pixel costs
Dp/4 loads and Dp/4 int64 atomic adds instead of Dp of each, straight into the uint16 sum
(no int32 scratch, no narrowing). Exact: a lane's sum over paths fits 16 bits (the host
checks), so no carry crosses lanes, and integer sums do not depend on their order. Twins:
:mod:`vsynth.matching_twins`; the benchmark of all forms: ``python -m bench.aggregation``.
"""

import warp as wp

from .aggregation import BIG, path_scanline, scan_p2, sgm_value

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time

#: Candidates per word: 4 uint16 lanes of an int64.
LANES = 4

_BIG = wp.constant(BIG)
_PACKED: dict = {}


@wp.func_native("""
#if defined(__CUDA_ARCH__)
return __shfl_up_sync(mask, v, 1, width);
#else
return v;
#endif
""")
def _from_lane_before(v: wp.int32, mask: wp.uint32, width: wp.int32) -> wp.int32: ...


@wp.func_native("""
#if defined(__CUDA_ARCH__)
return __shfl_down_sync(mask, v, 1, width);
#else
return v;
#endif
""")
def _from_lane_after(v: wp.int32, mask: wp.uint32, width: wp.int32) -> wp.int32: ...


@wp.func_native("""
#if defined(__CUDA_ARCH__)
for (int offset = 1; offset < width; offset <<= 1)
    v = min(v, __shfl_xor_sync(mask, v, offset, width));
#endif
return v;
""")
def _group_min(v: wp.int32, mask: wp.uint32, width: wp.int32) -> wp.int32: ...


def sgm_paths_packed(planes: int, group: int = 1):
    """The kernel of every aggregation path at once on packed words, for Dp = ``planes``
    candidates (a multiple of 4, at most 64; compile-time).

    ``group`` consecutive threads of a warp work on one scanline, each on Dp/group candidates
    (a whole number of words); the L(d ± 1) across a thread's range and the minimum over d
    come from the group's other threads by warp shuffles (CUDA only beyond 1: on the CPU a
    shuffle returns the thread's own value). ``group`` (a power of two ≤ 16) times the threads
    and a ``group``-th of the serial chain per pixel; a group's loads and atomic adds of a
    pixel fall in one 2·Dp-byte run. Bytes per pixel and path: 2·Dp of cost and 8 of image
    read, 2·Dp read and written by the atomics. Measured at 4K, 16 candidates, 8 paths (one
    NVIDIA H200, ``python -m bench.aggregation``, bench/RESULTS.md): group 1 7.9 ms, group 4
    2.8 ms (1.6× a copy of its bytes), against 33.0 ms for the int32 form
    (:func:`kernels.aggregation.sgm_paths`); loading the next pixel's words ahead, and
    storing each path's L apart for a separate sum, gained nothing there and were removed.

    Launched over ``group`` × the scanlines of all paths (thread n: scanline n // group, its
    part n mod group); ``paths[k] = (dr, dc, first scanline)``, in order."""
    words = planes // LANES
    if planes % LANES or group < 1 or group > 16 or group & (group - 1) or words % group:
        raise ValueError(
            f"sgm_paths_packed: group {group} must be a power of two ≤ 16 dividing {words} words "
            f"({planes} candidates, a multiple of {LANES})"
        )
    key = (planes, group)
    if key not in _PACKED:
        own = words // group  # words of one thread
        span = own * LANES  # candidates of one thread
        vec = wp.types.vector(length=span, dtype=wp.int32)
        block = wp.types.vector(length=own, dtype=wp.int64)
        lanes_mask = (1 << group) - 1

        @wp.kernel(module="unique", module_options={"enable_backward": False, "max_unroll": planes})
        def sgm_paths_packed_kernel(
            cost: wp.array(dtype=wp.int64),  # (H*Wp*Dp/4,) the cost volume, 4 uint16 lanes a word
            image: wp.array(dtype=wp.float32),  # (Hp*Wp,) grey view a, padded
            width: int,  # W
            height: int,  # H
            pad: int,  # R
            paths: wp.array(dtype=wp.vec3i),  # (P,) (dr, dc, first scanline) of each path
            p1: int,
            p2: int,
            tau: wp.float64,
            S: wp.array(dtype=wp.int64),  # (H*Wp*Dp/4,) in/out: the sum over paths, 4 uint16 lanes a word
        ):
            n = wp.tid()
            t = n / group  # the scanline
            part = n - t * group  # this thread's range: candidates part·span …
            mask = wp.uint32(lanes_mask) << wp.uint32((n % 32) - part)  # the group's lanes in its warp
            dr, dc, r, c = path_scanline(t, paths, width, height)
            wpad = width + 2 * pad
            word0 = part * own  # this thread's first word of a pixel
            bits = wp.int64(0xFFFF)
            L = vec()
            m = wp.int32(0)
            first = wp.int32(1)  # (wp.int32: a dynamic variable; ruff rewrites int(1) as the constant 1)
            while r >= 0 and r < height and c >= 0 and c < width:
                p = r * wpad + c + pad
                here = block()
                for q in range(own):
                    here[q] = cost[p * words + word0 + q]
                jump = int(p1)
                if first == 0:
                    jump = scan_p2(image, p + pad * wpad, dr * wpad + dc, p1, p2, tau)
                # the previous pixel's L just outside this thread's range (BIG beyond the candidates)
                left = wp.int32(BIG)
                right_edge = wp.int32(BIG)
                if wp.static(group > 1):
                    left = wp.where(part == 0, _BIG, _from_lane_before(L[span - 1], mask, group))
                    right_edge = wp.where(part == group - 1, _BIG, _from_lane_after(L[0], mask, group))
                lowest = wp.int32(BIG)
                for q in range(own):
                    word = here[q]
                    packed = wp.int64(0)
                    for lane in range(LANES):
                        d = q * LANES + lane
                        C = wp.int32((word >> wp.int64(16 * lane)) & bits)
                        value = int(C)
                        old = L[d]
                        if first == 0:
                            right = right_edge
                            if d < span - 1:
                                right = L[wp.min(d + 1, span - 1)]
                            value = sgm_value(C, old, left, right, m, jump, p1)
                        left = old
                        L[d] = value
                        lowest = wp.min(lowest, value)
                        packed = packed | (wp.int64(value) << wp.int64(16 * lane))
                    wp.atomic_add(S, p * words + word0 + q, packed)
                m = lowest
                if wp.static(group > 1):
                    m = _group_min(lowest, mask, group)
                first = wp.int32(0)
                r = r + dr
                c = c + dc

        _PACKED[key] = sgm_paths_packed_kernel
    return _PACKED[key]


def as_words(a: wp.array) -> wp.array:
    """The uint16 array ``a`` read as int64 words of 4 lanes (no copy; ``a`` must outlive it
    and hold a multiple of 4 entries)."""
    if a.dtype != wp.uint16 or a.size % LANES:
        raise ValueError(f"as_words: expected uint16 entries in multiples of {LANES}, got {a.size} of {a.dtype}")
    return wp.array(ptr=a.ptr, dtype=wp.int64, shape=(a.size // LANES,), device=a.device)


__all__ = ["LANES", "as_words", "sgm_paths_packed"]
