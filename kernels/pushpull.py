"""Push–pull hole filling over an image pyramid (Gortler et al. 1996), for the splatting
renderer (:mod:`kernels.splatting`, whose ``normalise`` writes level 1 and whose
``fill_holes`` reads it back).

Level k + 1 has half the width and height of level k (rounded up); a pixel of every level is
a ``vector(C + 1)``: C colour channels and a weight in [0, 1].

* ``pull``: each coarse pixel the weighted mean colour of its 2 × 2 children, weight
  min(1, Σ of theirs) — reads 4 fine pixels, writes 1 coarse one (S = 4(C + 1) bytes each);
* ``push``: each fine pixel of weight w < 1 becomes w · its colour + (1 − w) · the coarse
  level bilinearly interpolated at it (``sample``), weight 1 — reads 1 fine pixel and, where
  w < 1, 4 coarse ones; writes that fine pixel.

Twins: ``push_pull`` in :mod:`vsynth.splat_twins`.
"""

import functools

import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: halves compile time


@functools.cache
def pushpull_kernels(channels: int):
    """The pyramid's ``vec`` (``vector(C + 1)``, float32), its bilinear ``sample`` and the
    ``pull`` and ``push`` kernels, for ``channels`` = C ≥ 1."""
    C = channels
    vec = wp.types.vector(length=C + 1, dtype=wp.float32)

    @wp.func
    def sample(level: wp.array(dtype=vec), w: int, h: int, x: float, y: float):
        """Bilinear value of a level at (x, y) in its pixels, clamped to its border."""
        x = wp.clamp(x, 0.0, float(w - 1))
        y = wp.clamp(y, 0.0, float(h - 1))
        x0 = wp.min(int(x), w - 2)
        y0 = wp.min(int(y), h - 2)
        x0 = wp.max(x0, 0)
        y0 = wp.max(y0, 0)
        x1 = wp.min(x0 + 1, w - 1)
        y1 = wp.min(y0 + 1, h - 1)
        ax = x - float(x0)
        ay = y - float(y0)
        top = (1.0 - ax) * level[y0 * w + x0] + ax * level[y0 * w + x1]
        bottom = (1.0 - ax) * level[y1 * w + x0] + ax * level[y1 * w + x1]
        return (1.0 - ay) * top + ay * bottom

    @wp.kernel(module="unique", enable_backward=False)
    def pull(
        fine: wp.array(dtype=vec),  # (hf·wf,) colour, weight in [0, 1]
        wf: int,
        hf: int,
        wc: int,
        first: int,  # coarse pixel of thread 0
        coarse: wp.array(dtype=vec),  # (hc·wc,) out: weighted mean colour, min(1, Σ weight)
    ):
        n = first + wp.tid()
        r = n / wc
        c = n - r * wc
        total = vec()
        for dy in range(2):
            for dx in range(2):
                x = 2 * c + dx
                y = 2 * r + dy
                if x < wf and y < hf:
                    a = fine[y * wf + x]
                    w = a[C]
                    a[C] = 1.0
                    total = total + w * a
        out = vec()
        if total[C] > 0.0:
            out = total / total[C]
        out[C] = wp.min(total[C], 1.0)
        coarse[n] = out

    @wp.kernel(module="unique", enable_backward=False)
    def push(
        coarse: wp.array(dtype=vec),  # (hc·wc,) filled
        wc: int,
        hc: int,
        wf: int,
        first: int,  # fine pixel of thread 0
        fine: wp.array(dtype=vec),  # (hf·wf,) in/out: w·colour + (1 − w)·coarse, weight 1
    ):
        n = first + wp.tid()
        a = fine[n]
        w = a[C]
        if w < 1.0:  # (most pixels of level 1 and below have weight 1: nothing to do)
            r = n / wf
            c = n - r * wf
            up = sample(coarse, wc, hc, 0.5 * float(c) - 0.25, 0.5 * float(r) - 0.25)
            a = w * a + (1.0 - w) * up
            a[C] = 1.0
            fine[n] = a

    return type(f"PushPullKernels{C}", (), dict(vec=vec, sample=sample, pull=pull, push=push))
