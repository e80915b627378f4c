"""The table of A∞ sources: what each needs, which planes it uses, which the cues support."""

import numpy as np
import pytest
from conftest import TRANSFER_TOL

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


def _minimal_cues(obs, method: str, form: str) -> dict:
    """The cues ``method`` needs and nothing else; ``form``: vanishing points as points
    (``vp``) or as the segments meeting in them (``segments``)."""
    if form == "vp":
        vanishing = dict(vp_i=obs.vp_i, vp_j=obs.vp_j)
    else:  # SCENE.npz holds (V, L, 2, 2): the same number of segments per vanishing point
        L = min(len(s) for s in obs.segments_i)
        vanishing = {f"vp_segments_{v}": np.array([s[:L] for s in segs])
                     for v, segs in (("i", obs.segments_i), ("j", obs.segments_j))}  # fmt: skip
    return {
        "ppm": dict(P_i=obs.P_i, P_j=obs.P_j),
        "pln": dict(plane=obs.plane, parallel=obs.parallel),
        "plnvp": dict(plane=obs.plane, parallel=obs.parallel[:1], **vanishing),
        "vp3": vanishing,
    }[method]


MINIMAL = [(m, f) for m in METHODS for f in (("vp", "segments") if m in ("plnvp", "vp3") else ("-",))]


@pytest.mark.parametrize("refine", [False, True], ids=["algebraic", "refine"])
@pytest.mark.parametrize(("method", "form"), MINIMAL)
def test_every_source_fits_from_only_the_cues_it_needs(tmp_path, paper, method, form, refine):
    """Issue 13, item 5: every source × {algebraic, refine} on a noise-free scene carrying only
    its own cues, through the API and through ``vsynth synth`` (vp3 + refine once crashed on
    the absent parallel pairs). Tolerance: TRANSFER_TOL[float64]; worst error seen 2.8e-11 px
    algebraic (vp3 from segments), 3.9e-12 px refined."""
    from vsynth import ViewSynthesis
    from vsynth.cli import main

    obs = paper.observe(0.0)
    cues = _minimal_cues(obs, method, form)
    options = dict(refine=True, seed=0) if refine else {}
    vs = ViewSynthesis.fit(obs.x_i, obs.x_j, method=method, **options, **cues)
    t = np.array([0.0, 0.5, 1.0])
    truth = paper.ground_truth(t)
    assert vs.method == method and vs.refine == refine
    assert np.abs(vs.transfer(t, dtype=np.float64) - truth).max() < TRANSFER_TOL[np.float64]
    np.savez(tmp_path / "scene.npz", x_i=obs.x_i, x_j=obs.x_j, **cues)
    out = tmp_path / "out.npz"
    argv = ["synth", str(tmp_path / "scene.npz"), "-t", "0", "0.5", "1", "-o", str(out), "--dtype", "float64"]
    assert main(argv + (["--refine"] if refine else [])) == 0
    with np.load(out) as r:
        assert str(r["method"]) == method and np.abs(r["x_t"] - truth).max() < TRANSFER_TOL[np.float64]
