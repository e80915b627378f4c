"""Every experiment spec runs: a trial at its lowest level (noise-free where the level is σ:
exact) and one at its highest; and the outputs of one experiment end to end."""

import numpy as np
import pytest

from vsynth.experiments import EXPERIMENTS, SPECS, run_experiment, spec_trials
from vsynth.montecarlo import Config
from vsynth.specs import NOISE


@pytest.mark.parametrize("name", list(SPECS))
def test_each_spec_runs_a_few_trials(name):
    spec = SPECS[name]
    assert spec.noise in NOISE and name in EXPERIMENTS
    refined = [Config(c.method, c.motion, True) for c in spec.configs]
    low = spec_trials(spec, list(spec.configs) + refined, 0, range(1), seed=0)
    for c, tally in low.items():
        assert tally.trials == 1 and tally.failed == 0, (c, tally.failures)
        assert tally.rmse.shape == (len(spec.t),)
        if name != "outliers":  # σ = 0: every configuration is exact (float64 twins)
            assert tally.rmse.max() < 1e-6, (c, tally.rmse)
        else:  # 1 px noise and no outlier yet: the noise level
            assert 0.1 < tally.rmse.max() < 5.0, (c, tally.rmse)
    last = len(spec.levels) - 1
    high = spec_trials(spec, refined if spec.always_refined else spec.configs, last, range(1), seed=0)
    for c, tally in high.items():
        assert tally.trials == 1 and (tally.failed == 1 or np.all(np.isfinite(tally.rmse)))
        if spec.always_refined:  # 40 % outliers: the refined pipeline holds (measured 1.24, 1.27 px)
            assert tally.rmse.max() < 3.0, (c, tally.rmse)


def test_outliers_experiment_writes_its_outputs(tmp_path):
    text = run_experiment("outliers", trials=1, seed=0, out=str(tmp_path), workers=1, progress=False)
    assert text.startswith("# Gross outliers") and "| pln/closed refined |" in text
    rows = (tmp_path / "outliers.csv").read_text().splitlines()
    assert rows[0].startswith("experiment,method") and len(rows) == 1 + 4 * 5 * 11  # configs × levels × t
    assert (tmp_path / "outliers.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "outliers.md").read_text() == text
