"""The Monte-Carlo engine: its tallies, and the two ways of transferring the points."""

import numpy as np

from vsynth.demo import synthetic_errors
from vsynth.errors import NoPrincipalLogarithm
from vsynth.montecarlo import Config, Tally, device_transfer, host_transfer, run_trials


def test_tally_sums_and_merges():
    a, b = Tally.zeros(2), Tally.zeros(2)
    a.record(np.array([[3.0, 4.0], [0.0, 0.0]]))  # (K=2, M=2)
    a.trials = 1
    b.fail(NoPrincipalLogarithm("x"))
    b.trials = 1
    a.add(b)
    assert a.trials == 2 and a.failed == 1 and a.failures == {"NoPrincipalLogarithm": 1}
    assert np.allclose(a.rmse, [np.sqrt(12.5), 0.0]) and np.allclose(a.mean, [3.5, 0.0])
    assert np.isnan(Tally.zeros(3).rmse).all()


def test_host_and_device_transfer_agree(paper, rng):
    """The twins in float64 against the kernels in float32: the same errors to the float32
    rounding of the inputs (worst seen 2e-4 px RMSE)."""
    observations = [(k, paper.observe(1.0, rng)) for k in range(2)]
    configs = [Config("pln", "closed"), Config("plnvp", "correspondences")]
    t = np.linspace(0, 1, 3)
    host = run_trials(paper, observations, configs, t, transfer=host_transfer)
    device = run_trials(paper, observations, configs, t, transfer=device_transfer("cpu"))
    for c in configs:
        assert host[c].points == device[c].points == 2 * 11
        assert np.abs(host[c].rmse - device[c].rmse).max() < 1e-3


def test_the_demo_is_the_engine(paper):
    """synthetic_errors draws its observations from one generator in turn: the same numbers
    as the engine fed with those observations."""
    t = [0.0, 0.5, 1.0]
    demo = synthetic_errors(paper, ["pln", "vp3"], t, 1.0, 3, np.random.default_rng(4), progress=False)
    gen = np.random.default_rng(4)
    observations = [(0, paper.observe(1.0, gen)) for _ in range(3)]
    configs = [Config("pln", "closed"), Config("vp3", "closed")]
    engine = run_trials(paper, observations, configs, t, transfer=device_transfer(None))
    for c in configs:
        assert np.array_equal(demo[c.method].sq, engine[c].sq) and demo[c.method].trials == 3
