"""The implementations a benchmark compares: vsynth's Warp kernels and what a user would
otherwise write — vectorised NumPy, PyTorch eager, CuPy (array code and a hand-written
CUDA kernel), OpenCV — plus a plain copy of the same bytes (the roofline).

Each factory takes the problem (host NumPy arrays) and returns ``run()`` with all inputs
and outputs already on the device, or None where the peer is not installed or does not
apply. Bytes each point must move (float32): μ reads x_i, x_j (16 B) and writes μ (4 B);
transfer reads x_i, μ (12 B) and writes K points (8K B); the Sampson correction reads x_i,
x_j (16 B) and writes both corrected (16 B).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

from vsynth.render import TransferPlan, cpu_threads, launch_correction, launch_structure  # noqa: F401 (re-export)


def bytes_per_point(op: str, k: int) -> int:
    return {"mu": 20, "correction": 32}.get(op, 12 + 8 * k)


# ------------------------------------------------------------------- vsynth (Warp)


def _points(x, device, columns: bool):
    """(N, 2) points on the device as rows (the layout users hold) or (2, N) columns; on the
    CPU a NumPy buffer the Warp array aliases, as the public functions read users' arrays
    (Warp's own CPU allocations made the row kernel up to 3× slower here, measured)."""
    a = np.ascontiguousarray(x.T if columns else x)
    if device != "cpu":
        return wp.array(a, device=device)
    w = wp.array(ptr=a.ctypes.data, dtype=wp.dtype_from_numpy(a.dtype), shape=a.shape, device="cpu")
    w._numpy_owner = a  # keep the buffer alive with its view
    return w


def warp_mu(p, device, threads=1, columns=False):
    xi, xj = _points(p.x_i, device, columns), _points(p.x_j, device, columns)
    mu = wp.empty(len(p.x_i), dtype=wp.float32, device=device)
    return lambda: launch_structure(p.A, p.e, xi, xj, mu, threads=threads)


def warp_transfer(p, device, threads=1, columns=False):
    plan = TransferPlan(p.M, capacity=len(p.t), device=device)
    plan.set_times(p.t)
    xi = _points(p.x_i, device, columns)
    mu = wp.array(p.mu, dtype=wp.float32, device=device)
    shape = (len(p.t), 2, len(p.x_i)) if columns else (len(p.t), len(p.x_i), 2)
    out = wp.empty(shape, dtype=wp.float32, device=device)
    return lambda: plan.launch(xi, mu, out, threads=threads)


def warp_correction(p, device, threads=1, columns=False):
    xi, xj = _points(p.x_i, device, columns), _points(p.x_j, device, columns)
    y_i, y_j = wp.empty_like(xi), wp.empty_like(xj)
    return lambda: launch_correction(p.F, xi, xj, y_i, y_j, 3, threads=threads)


# ------------------------------------------------------------------- NumPy


def _mu_terms(xi, xj, A, e):
    """Eq. 11 as a user writes it in array code (NumPy, PyTorch and CuPy alike): the
    numerator and denominator of μ."""
    u, v = xj[:, 0], xj[:, 1]
    y = xi @ A[:, :2].T + A[:, 2]  # (N,3) = A x_i
    ax, ay = e[2] * u - e[0], e[2] * v - e[1]
    bx, by = y[:, 0] - y[:, 2] * u, y[:, 1] - y[:, 2] * v
    return ax * bx + ay * by, ax * ax + ay * ay


def _stacked(p, dtype):
    """The transfer as one matrix product: X (N,4) = [x_i; 1; μ] and Mt (4, 3K), host arrays."""
    X = np.column_stack([p.x_i, np.ones(len(p.x_i)), p.mu]).astype(dtype)
    return X, p.mats.reshape(-1, 4).T.astype(dtype)


def numpy_mu(p, dtype):
    A, e = p.A.astype(dtype), p.e.astype(dtype)
    xi, xj = p.x_i.astype(dtype), p.x_j.astype(dtype)
    out = np.empty(len(xi), dtype)
    return lambda: np.divide(*_mu_terms(xi, xj, A, e), out=out)


def numpy_transfer(p, dtype):
    X, Mt = _stacked(p, dtype)
    out = np.empty((len(p.t), len(X), 2), dtype)

    def run():
        Y = (X @ Mt).reshape(len(X), -1, 3)  # (N,K,3)
        np.divide(Y[..., :2], Y[..., 2:], out=out.transpose(1, 0, 2))

    return run


def _sampson(xi, xj, F, iterations: int, out_i, out_j):
    """Iterated Sampson correction as a user writes it in array code (NumPy and PyTorch
    alike): 3 iterations of the linearised constraint, the arithmetic of the arrays' dtype."""
    f = [[float(F[r, c]) for c in range(3)] for r in range(3)]
    ui, vi, uj, vj = xi[:, 0], xi[:, 1], xj[:, 0], xj[:, 1]
    ci, di, cj, dj = ui, vi, uj, vj
    for _ in range(iterations):
        p0, p1, p2 = (f[r][0] * ci + f[r][1] * di + f[r][2] for r in range(3))  # F (c_i, d_i, 1)
        q0, q1 = (f[0][c] * cj + f[1][c] * dj + f[2][c] for c in range(2))  # Fᵀ (c_j, d_j, 1)
        lin = cj * p0 + dj * p1 + p2 + q0 * (ui - ci) + q1 * (vi - di) + p0 * (uj - cj) + p1 * (vj - dj)
        k = lin / (q0 * q0 + q1 * q1 + p0 * p0 + p1 * p1)
        ci, di, cj, dj = ui - k * q0, vi - k * q1, uj - k * p0, vj - k * p1
    out_i[:, 0], out_i[:, 1], out_j[:, 0], out_j[:, 1] = ci, di, cj, dj
    return out_i, out_j


def numpy_correction(p, dtype):
    xi, xj = p.x_i.astype(dtype), p.x_j.astype(dtype)
    out_i, out_j = np.empty_like(xi), np.empty_like(xj)
    return lambda: _sampson(xi, xj, p.F, 3, out_i, out_j)


# ------------------------------------------------------------------- PyTorch


def _torch():
    try:
        import torch
    except ImportError:
        return None
    return torch


def torch_mu(p, device):
    torch = _torch()
    if torch is None:
        return None
    dev = "cuda" if device.startswith("cuda") else "cpu"
    A, e = (torch.tensor(a, dtype=torch.float32, device=dev) for a in (p.A, p.e))
    xi, xj = (torch.tensor(a, device=dev) for a in (p.x_i, p.x_j))

    def run():
        num, den = _mu_terms(xi, xj, A, e)
        return num / den

    return run


def torch_transfer(p, device):
    torch = _torch()
    if torch is None:
        return None
    dev = "cuda" if device.startswith("cuda") else "cpu"
    X, Mt = (torch.tensor(a, device=dev) for a in _stacked(p, np.float32))

    def run():
        Y = (X @ Mt).reshape(len(X), -1, 3)
        return (Y[..., :2] / Y[..., 2:]).permute(1, 0, 2).contiguous()  # (K,N,2) like the others

    return run


def torch_correction(p, device):
    torch = _torch()
    if torch is None:
        return None
    dev = "cuda" if device.startswith("cuda") else "cpu"
    xi, xj = (torch.tensor(a, device=dev) for a in (p.x_i, p.x_j))
    out_i, out_j = torch.empty_like(xi), torch.empty_like(xj)
    return lambda: _sampson(xi, xj, p.F, 3, out_i, out_j)


# ------------------------------------------------------------------- CuPy


def _cupy():
    try:
        import cupy
    except ImportError:
        return None
    return cupy


def cupy_mu(p, device):
    cp = _cupy()
    if cp is None or not device.startswith("cuda"):
        return None
    A, e = cp.asarray(p.A.astype(np.float32)), p.e.astype(np.float32)  # A on the device once, not per run
    xi, xj = cp.asarray(p.x_i), cp.asarray(p.x_j)

    def run():
        num, den = _mu_terms(xi, xj, A, e)
        return num / den

    return run


_RAW_TRANSFER = r"""
extern "C" __global__ void transfer(const float2* x, const float* mu, const float* m, int k, int n, float2* out) {
    int i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= n) return;
    float2 p = x[i];
    float s = mu[i];
    for (int j = 0; j < k; ++j) {
        const float* a = m + 12 * j;
        float w = 1.0f / (a[8] * p.x + a[9] * p.y + a[10] + a[11] * s);
        out[(size_t)j * n + i] = make_float2((a[0] * p.x + a[1] * p.y + a[2] + a[3] * s) * w,
                                             (a[4] * p.x + a[5] * p.y + a[6] + a[7] * s) * w);
    }
}
"""

_RAW_MU = r"""
extern "C" __global__ void mu(const float2* xi, const float2* xj, const float* c, int n, float* out) {
    int i = blockIdx.x * blockDim.x + threadIdx.x;
    if (i >= n) return;
    float2 p = xi[i], q = xj[i];
    float y0 = c[0] * p.x + c[1] * p.y + c[2], y1 = c[3] * p.x + c[4] * p.y + c[5], y2 = c[6] * p.x + c[7] * p.y + c[8];
    float ax = c[11] * q.x - c[9], ay = c[11] * q.y - c[10], bx = y0 - y2 * q.x, by = y1 - y2 * q.y;
    out[i] = (ax * bx + ay * by) / (ax * ax + ay * ay);
}
"""


def cupy_raw_mu(p, device):
    """A hand-written float32 CUDA kernel of the same arithmetic (the best a user could do)."""
    cp = _cupy()
    if cp is None or not device.startswith("cuda"):
        return None
    kernel = cp.RawKernel(_RAW_MU, "mu")
    n = len(p.x_i)
    xi, xj = cp.asarray(p.x_i), cp.asarray(p.x_j)
    c = cp.asarray(np.concatenate([p.A.ravel(), p.e]).astype(np.float32))
    out = cp.empty(n, cp.float32)
    blocks = (n + 255) // 256
    return lambda: kernel((blocks,), (256,), (xi, xj, c, np.int32(n), out))


def cupy_raw_transfer(p, device):
    cp = _cupy()
    if cp is None or not device.startswith("cuda"):
        return None
    kernel = cp.RawKernel(_RAW_TRANSFER, "transfer")
    n, k = len(p.x_i), len(p.t)
    xi, mu = cp.asarray(p.x_i), cp.asarray(p.mu)
    m = cp.asarray(p.mats.astype(np.float32).ravel())
    out = cp.empty((k, n, 2), cp.float32)
    blocks = (n + 255) // 256
    return lambda: kernel((blocks,), (256,), (xi, mu, m, np.int32(k), np.int32(n), out))


def cupy_transfer(p, device):
    cp = _cupy()
    if cp is None or not device.startswith("cuda"):
        return None
    X, Mt = (cp.asarray(a) for a in _stacked(p, np.float32))

    def run():
        Y = (X @ Mt).reshape(len(X), -1, 3)
        return cp.ascontiguousarray((Y[..., :2] / Y[..., 2:]).transpose(1, 0, 2))

    return run


# ------------------------------------------------------------------- OpenCV


def opencv_transfer(p, device):
    try:
        import cv2
    except ImportError:
        return None
    if not device == "cpu":
        return None
    X = np.column_stack([p.x_i, np.ones(len(p.x_i)), p.mu]).astype(np.float32).reshape(-1, 1, 4)
    mats = p.mats.astype(np.float32)
    out = np.empty((len(p.t), len(p.x_i), 2), np.float32)

    def run():
        for k, m in enumerate(mats):
            y = cv2.transform(X, m).reshape(-1, 3)  # (N,3)
            np.divide(y[:, :2], y[:, 2:], out=out[k])

    return run


# ------------------------------------------------------------------- copy (roofline)


def copy_same_bytes(nbytes: int, device: str, threads: int = 1):
    """Copy of ``nbytes / 2`` bytes: it reads and writes ``nbytes`` in all, like the kernel."""
    half = max(nbytes // 2, 1)
    if device == "cpu":
        src = np.ones(half, np.uint8)
        dst = np.empty_like(src)
        if threads <= 1:
            return lambda: np.copyto(dst, src)
        pool = ThreadPoolExecutor(threads)
        edges = np.linspace(0, half, threads + 1).astype(int)
        parts = [(dst[a:b], src[a:b]) for a, b in zip(edges[:-1], edges[1:])]
        return lambda: list(pool.map(lambda ds: np.copyto(*ds), parts))
    src = wp.ones(half, dtype=wp.uint8, device=device)
    dst = wp.empty_like(src)
    return lambda: wp.copy(dst, src)


def torch_copy_same_bytes(nbytes: int, device: str):
    torch = _torch()
    if torch is None or not device.startswith("cuda"):
        return None
    src = torch.ones(max(nbytes // 2, 1), dtype=torch.uint8, device="cuda")
    dst = torch.empty_like(src)
    return lambda: dst.copy_(src)


def cupy_correction(p, device):
    cp = _cupy()
    if cp is None or not device.startswith("cuda"):
        return None
    xi, xj = cp.asarray(p.x_i), cp.asarray(p.x_j)
    out_i, out_j = cp.empty_like(xi), cp.empty_like(xj)
    return lambda: _sampson(xi, xj, p.F, 3, out_i, out_j)
