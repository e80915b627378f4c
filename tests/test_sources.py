"""The table of A∞ sources: what each needs, which planes it uses, which the cues support."""

import numpy as np
import pytest

from vsynth import InvalidInput
from vsynth.cues import check_cues
from vsynth.frame import Frame
from vsynth.sources import METHODS, SOURCES, source_for


def _cues(obs, **drop):
    args = {k: v for k, v in obs.fit_arguments().items() if k != "reference"}
    args.update(drop)
    f = Frame.of(obs.x_i, obs.x_j)
    return check_cues(len(obs.x_i), f, args["plane"], args["parallel"], args["vp_i"], args["vp_j"],
                      args["vp_segments_i"], args["vp_segments_j"], args["P_i"], args["P_j"])  # fmt: skip


def test_the_table(paper):
    assert METHODS == ("ppm", "pln", "plnvp", "vp3") == tuple(SOURCES)  # strongest first
    cues = _cues(paper.observe(0.0))
    assert [s.name for s in SOURCES.values() if s.available(cues)] == list(METHODS)
    assert SOURCES["pln"].planes(cues) == [0, 1, 2, 3] and SOURCES["plnvp"].planes(cues) == [0, 1]
    assert SOURCES["ppm"].planes(cues) == [] == SOURCES["vp3"].planes(cues)
    assert SOURCES["pln"].parallel_test and not SOURCES["plnvp"].parallel_test and not SOURCES["ppm"].refinable
    assert SOURCES["plnvp"].vanishing and SOURCES["vp3"].vanishing and not SOURCES["pln"].vanishing


def test_choosing_a_source(paper):
    obs = paper.observe(0.0)
    assert source_for(None, _cues(obs)).name == "ppm"
    assert source_for(None, _cues(obs, P_i=None, P_j=None)).name == "pln"
    one_pair = _cues(obs, P_i=None, P_j=None, parallel=np.array([[0, 1]]))
    assert source_for(None, one_pair).name == "plnvp"
    with pytest.raises(InvalidInput, match="'pln' needs cues that were not given"):
        source_for("pln", one_pair)
    with pytest.raises(InvalidInput, match="method: expected one of"):
        source_for("best", one_pair)
