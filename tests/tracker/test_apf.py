"""The filter on real rendered evidence: determinism, survival rate, tracking."""

import numpy as np
import pytest

from bpfsim.runlog import read_run
from bpfsim.commands.track import run_tracking
from bpfsim.tracking import RunConfig, track_sequence
from tracker.apf import AnnealedPF
from tracker.dynamics import GaussianDynamics

pytestmark = pytest.mark.osmesa


@pytest.fixture(scope="module")
def P():
    from bpfsim.training import default_dispersion

    return default_dispersion()


def test_each_layer_keeps_the_asked_survival_rate(regress_seq, P):
    from functools import partial
    from tracker.weighting import Evidence, log_weights

    seq = regress_seq
    pf = AnnealedPF(GaussianDynamics(P), 60, 4, 0.5, "systematic", np.random.default_rng(3))
    pf.start(seq.gt_config[0])
    for t in range(1, 6):
        res = pf.step(partial(log_weights, seq.body, evidence=Evidence(seq.cameras, seq.silhouettes[t], seq.edges[t])))
        np.testing.assert_allclose(res.ess / 60, 0.5, atol=0.01)
        assert np.all(np.diff(res.beta) > 0) or res.beta.size == 1   # the weighting sharpens layer by layer


def test_apf_follows_the_walk(regress_seq, P):
    res = track_sequence(regress_seq, RunConfig(method="apf", particles=60, layers=5, seed=7), P=P)
    s = res.summary()
    assert s["frames"] == regress_seq.n_frames - 1
    assert s["mean_mm"] < 60 and s["lost_frames"] == 0


def test_same_seed_gives_an_identical_run_file(regress_seq, tmp_path):
    seq = regress_seq
    a, b, c = (tmp_path / f"{k}.mcap" for k in "abc")
    for path, seed in ((a, 11), (b, 11), (c, 12)):
        run_tracking(seq.path, path, method="apf", particles=20, layers=3, seed=seed, frames=15, sequence=seq)
    fa, fb, fc = (read_run(p).frames for p in (a, b, c))
    strip = lambda fr: [{k: v for k, v in f.items() if k != "seconds"} for f in fr]
    assert strip(fa) == strip(fb)
    assert strip(fa) != strip(fc)


def test_run_file_reports_progress_and_completeness(regress_seq, tmp_path):
    seq = regress_seq
    out = tmp_path / "run.mcap"
    summary = run_tracking(seq.path, out, method="apf", particles=20, layers=3, seed=1, frames=12, sequence=seq)
    log = read_run(out)
    assert log.complete and len(log.frames) == 12
    assert log.run["config"]["seed"] == 1 and log.run["software"].startswith("bpf ")
    f = log.frames[5]
    assert len(f["estimate"]) == 31 and np.shape(f["joints"]) == (15, 3) and len(f["ess"]) == 3
    # a killed run: cut the file in half; it stays readable and says it is incomplete
    data = out.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    part = read_run(cut)
    assert not part.complete and 0 < len(part.frames) < 12
    assert summary["frames"] == 11


def test_weighting_terms_reach_the_filter_and_the_run_file(regress_seq, tmp_path, P):
    """--terms: the coverage term changes the run, and the run file records the terms used."""
    seq = regress_seq
    runs = {}
    for terms in (None, ["edge", "silhouette", "coverage"]):
        out = tmp_path / f"{'default' if terms is None else 'cov'}.mcap"
        run_tracking(seq.path, out, method="apf", particles=20, layers=3, seed=5, frames=10, sequence=seq, terms=terms)
        runs[out.stem] = read_run(out)
    assert runs["default"].run["config"]["terms"] == ["edge", "silhouette"]
    assert runs["cov"].run["config"]["terms"] == ["edge", "silhouette", "coverage"]
    assert runs["default"].array("estimate").tolist() != runs["cov"].array("estimate").tolist()
    # a config read back from JSON (terms as a list) is the same config
    assert RunConfig(terms=["edge", "silhouette"]) == RunConfig()
    with pytest.raises(ValueError, match="unknown weighting terms"):
        RunConfig(terms=("edge", "shading"))


def test_per_joint_and_pelvis_aligned_errors(regress_seq, tmp_path):
    """inspect's breakdown: per-joint means average to the run's mean; a pure shift is no pelvis-aligned error."""
    import dataclasses

    from bpfsim.runlog import joint_errors, summarise

    seq = regress_seq
    out = tmp_path / "run.mcap"
    run_tracking(seq.path, out, method="apf", particles=20, layers=3, seed=2, frames=10, sequence=seq)
    log = read_run(out)
    s = summarise(log)
    assert list(s["per_joint_mm"]) == ["pelvis", "thorax", "head", "lshoulder", "lelbow", "lwrist", "rshoulder",
                                       "relbow", "rwrist", "lhip", "lknee", "lankle", "rhip", "rknee", "rankle"]
    # the run file keeps joints to the micrometre, hence the 1e-3 mm tolerance
    assert np.mean(list(s["per_joint_mm"].values())) == pytest.approx(s["mean_mm"], abs=1e-3)
    assert 0 < s["pelvis_aligned_mm"]
    shifted = [dict(f, joints=(np.array(f["truth_joints"]) + [0.1, -0.05, 0.0]).tolist()) for f in log.frames]
    e = joint_errors(dataclasses.replace(log, frames=shifted))
    assert e["pelvis_aligned_mm"] == pytest.approx(0.0, abs=1e-6)
    assert all(v == pytest.approx(1000 * np.hypot(0.1, 0.05)) for v in e["per_joint_mm"].values())


def test_track_command_passes_its_settings(regress_seq, tmp_path, capsys):
    import json

    from bpfsim.cli import main

    out = tmp_path / "cli.mcap"
    assert main(["track", str(regress_seq.path), "--method", "apf", "--particles", "6", "--layers", "2",
                 "--frames", "4", "--seed", "3", "--noise-cov", "diagonal", "--terms", "edge,coverage",
                 "--quiet", "-o", str(out)]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["frames"] == 3
    cfg = read_run(out).run["config"]
    assert (cfg["noise_cov"], cfg["terms"], cfg["seed"], cfg["particles"]) == ("diagonal", ["edge", "coverage"], 3, 6)
    assert main(["track", str(regress_seq.path), "--terms", "edge,shading", "-o", str(tmp_path / "bad.mcap")]) == 2
    assert "unknown weighting terms ['shading']" in capsys.readouterr().err
    assert not (tmp_path / "bad.mcap").exists()


def test_same_seed_same_run_whatever_the_thread_count(regress_seq, P, tmp_path):
    """The filter's particles are split across numba's threads; 1 and 2 threads give the same bits,
    and the same run file."""
    from functools import partial

    import numba

    from tracker.weighting import Evidence, log_weights

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one CPU: numba has one thread")
    seq = regress_seq
    evs = [Evidence(seq.cameras, seq.silhouettes[t], seq.edges[t]) for t in range(1, 9)]
    before = numba.get_num_threads()
    runs = {}
    try:
        for k in (1, 2):
            numba.set_num_threads(k)
            pf = AnnealedPF(GaussianDynamics(P), 40, 5, 0.5, "systematic", np.random.default_rng(9))
            pf.start(seq.gt_config[0])
            runs[k] = [pf.step(partial(log_weights, seq.body, evidence=ev)) for ev in evs]
            run_tracking(seq.path, tmp_path / f"{k}.mcap", method="apf", particles=30, layers=4, seed=4, frames=8,
                         sequence=seq, terms=["edge", "silhouette", "coverage"])
    finally:
        numba.set_num_threads(before)
    strip = lambda fr: [{k: v for k, v in f.items() if k != "seconds"} for f in fr]
    assert strip(read_run(tmp_path / "1.mcap").frames) == strip(read_run(tmp_path / "2.mcap").frames)
    for a, b in zip(runs[1], runs[2]):
        for key in ("estimate", "ess", "beta", "max_loglik", "share"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
