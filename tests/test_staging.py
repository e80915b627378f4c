"""Copies through the pinned staging buffers (vsynth.staging): bit-exact both ways, in
pieces that do not divide the array, and the plain copies they replace."""

import numpy as np
import pytest
import warp as wp
from conftest import DEVICES

from vsynth import staging


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("enabled", [True, False])
@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.uint8, np.uint16])
def test_round_trip_is_exact_in_pieces(device, enabled, dtype, monkeypatch):
    monkeypatch.setattr(staging, "ENABLED", enabled)
    monkeypatch.setattr(staging, "STAGE_BYTES", 1000)  # 125 float64, 250 float32: pieces end mid-row
    monkeypatch.setattr(staging, "MIN_BYTES", 0)
    rng = np.random.default_rng()
    for shape in [(0,), (7,), (333, 3), (40, 71)]:
        host = (rng.random(shape) * 200).astype(dtype)
        on_device = staging.to_device(host, wp.dtype_from_numpy(np.dtype(dtype)), wp.get_device(device))
        assert on_device.shape == host.shape and on_device.device == wp.get_device(device)
        back = staging.to_numpy(on_device)
        assert back.dtype == host.dtype and np.array_equal(back, host)
        assert not np.shares_memory(back, host)
        into = np.empty_like(host)
        assert staging.download(into, on_device) is into and np.array_equal(into, host)


def test_to_numpy_is_a_new_array_on_the_cpu():
    a = wp.array(np.arange(5.0, dtype=np.float32), device="cpu")
    out = staging.to_numpy(a)
    a.fill_(0.0)
    assert np.array_equal(out, np.arange(5.0))
