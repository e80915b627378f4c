"""``python -m bench.finite_check``: why the public functions check their outputs by a sum
after each launch instead of a flag the kernel raises.

Times, on the CPU at N = 4·10⁶ float32 points (one thread, medians), the one-view row
transfer kernel as shipped (``kernels.transfer_view_rows``), the same kernel raising a flag
when an output is not finite (a branch, or a branch-free select into a small flag array),
and the shipped kernel followed by the host's sum over its outputs.
"""

import time
from typing import Any

import numpy as np
import warp as wp
from vsynth.kernels.transfer import mat34d, project

from vsynth import kernels

wp.set_module_options({"enable_backward": False})


@wp.func
def transfer_stored(x_i: wp.array(dtype=Any), mu: wp.array(dtype=Any), m: mat34d, x_t: wp.array(dtype=Any), n: int):
    """Point n transferred and stored as ``kernels.transfer_view_rows`` does → the stored values."""
    x = project(m, wp.float64(x_i[2 * n]), wp.float64(x_i[2 * n + 1]), wp.float64(mu[n]))
    a = x_t.dtype(x[0])
    b = x_t.dtype(x[1])
    x_t[2 * n] = a
    x_t[2 * n + 1] = b
    return wp.vec2d(wp.float64(a), wp.float64(b))


@wp.kernel
def flag_branch(x_i: wp.array(dtype=Any), mu: wp.array(dtype=Any), m: mat34d, x_t: wp.array(dtype=Any),
                bad: wp.array(dtype=wp.int32)):  # fmt: skip
    n = wp.tid()
    y = transfer_stored(x_i, mu, m, x_t, n)
    if not (wp.isfinite(y[0]) and wp.isfinite(y[1])):
        bad[0] = 1


@wp.kernel
def flag_select(x_i: wp.array(dtype=Any), mu: wp.array(dtype=Any), m: mat34d, x_t: wp.array(dtype=Any),
                bad: wp.array(dtype=wp.int32)):  # fmt: skip
    n = wp.tid()
    y = transfer_stored(x_i, mu, m, x_t, n)
    s = y[0] * wp.float64(0.0) + y[1] * wp.float64(0.0)  # NaN iff a stored value is not finite
    bad[n % 64] = wp.where(s == s, bad[n % 64], 1)


def main(n: int = 4_000_000, repeats: int = 40) -> None:
    wp.config.quiet = True
    rng = np.random.default_rng(0)
    x_i = rng.uniform(0, 500, 2 * n).astype(np.float32)
    mu = np.ones(n, np.float32)
    x_t = np.empty(2 * n, np.float32)
    wrap = lambda a: wp.array(ptr=a.ctypes.data, dtype=wp.float32, shape=a.shape, device="cpu")  # noqa: E731
    wx, wm, wo = wrap(x_i), wrap(mu), wrap(x_t)
    bad = wp.zeros(64, dtype=wp.int32, device="cpu")
    M = np.eye(4)[:3].copy()
    M[:, 3] = [1.0, 2.0, 0.1]
    m = mat34d(*M.ravel())
    runs = {
        "shipped kernel": lambda: wp.launch(
            kernels.transfer_view_rows, n, inputs=[wx, wm, m], outputs=[wo], device="cpu"
        ),
        "kernel raising a flag (branch)": lambda: wp.launch(
            flag_branch, n, inputs=[wx, wm, m], outputs=[wo, bad], device="cpu"
        ),  # fmt: skip
        "kernel raising a flag (select)": lambda: wp.launch(
            flag_select, n, inputs=[wx, wm, m], outputs=[wo, bad], device="cpu"
        ),  # fmt: skip
        "shipped kernel, then the host's sum": lambda: (runs["shipped kernel"](), np.isfinite(x_t.sum())),
    }
    for f in runs.values():
        f()  # warm-up: load the modules
    print(f"finiteness check, one-view row transfer, N = {n:,} float32, 1 thread (medians of {repeats}):")
    for name, f in runs.items():
        seconds = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            f()
            seconds.append(time.perf_counter() - t0)
        print(f"  {name:38s} {np.median(seconds) * 1e3:8.3f} ms")


if __name__ == "__main__":
    main()
