"""CI regression check of the tracker (see bpfsim/regression.py for the runs, the rule check, the
tolerances from the seeds' spread, and how to refresh the baseline: tools/run python tools/regress_baseline.py).

The check passes on the real method, and fails on broken settings and on each deliberately broken
variant of the HMM method's rules."""

import pytest

from bpfsim import regression

pytestmark = pytest.mark.osmesa


@pytest.fixture(scope="module")
def sequences(regress_seq, tmp_path_factory):
    """Both scenes of the check: regress-s16 (40 frames walking) and regress-combo-s16 (60 frames, walk then jog)."""
    from bpfsim.generate import generate
    from bpfsim.scene import load_scene
    from bpfsim.seqio import read_sequence

    path = tmp_path_factory.mktemp("seq") / "regress-combo-s16.mcap"
    generate(load_scene(regression.SCENES["combo"]), path)
    return {"walk": regress_seq, "combo": read_sequence(path)}


@pytest.fixture(scope="module")
def real_results(sequences, small_models, tmp_path_factory):
    return regression.run_check(sequences, tmp_path_factory.mktemp("regress-ok"), models=small_models)


def test_tracking_and_rules_match_the_committed_baseline(real_results):
    baseline = regression.load_baseline()
    assert set(real_results["runs"]) == set(baseline["runs"])
    problems = regression.compare(real_results, baseline)
    assert not problems, "\n".join(problems)
    combo = real_results["runs"]["hmm-combo-40x5"]
    # the activity classifier is checked: the combo scene's runs say walk, then jog
    assert all(a is not None and a > 0.9 for a in combo["activity_accuracy"]), combo
    assert all(d is not None for d in combo["switch_delay_s"]), combo


def test_the_tolerance_comes_from_the_seeds_spread():
    """Each group's tolerance is SIGMAS standard errors of its seeds (or a floor), not a round number."""
    import numpy as np

    base = regression.load_baseline()
    for label, g in base["runs"].items():
        assert len(g["seeds"]) >= 2, label
        b = np.asarray(g["mean_mm"])
        tol = max(regression.SIGMAS * b.std(ddof=1) / np.sqrt(len(b)), regression.FLOOR["mean_mm"])
        moved = dict(g, mean_mm=list(b + 1.01 * tol))
        problems = regression.compare({"runs": {label: moved}}, base)
        assert any("mean_mm" in p for p in problems), (label, tol)
        assert not regression.compare({"runs": {label: dict(g, mean_mm=list(b + 0.99 * tol))}}, base)
    # a lost frame beyond the baseline's worst seed fails the check
    g = base["runs"]["hmm-combo-40x5"]
    lost = dict(g, lost_frames=[max(g["lost_frames"]) + 1] + g["lost_frames"][1:])
    assert any("lost" in p for p in regression.compare({"runs": {"hmm-combo-40x5": lost}}, base))


@pytest.mark.parametrize("broken", [{"layers": 1}, {"terms": ("edge",)}],
                         ids=["annealing-off", "silhouette-term-dropped"])
def test_the_check_bites_on_a_broken_setting(sequences, small_models, tmp_path, broken):
    results = regression.run_check(sequences, tmp_path, models=small_models, groups=("apf-40x5",),
                                   rules=False, **broken)
    assert regression.compare(results, regression.load_baseline()), \
        f"the regression check did not notice {broken}: {results}"


@pytest.mark.parametrize("variant", list(regression.BROKEN))
def test_the_check_fails_on_a_broken_variant_of_the_method(small_models, variant):
    """history-t1, emission-at-state-mean, uniform-allocation, no-alpha-scaling, no-transition."""
    with regression.broken_variant(variant):
        results = {"runs": {}, "rules": regression.run_rule_check(small_models)}
    problems = regression.compare(results, regression.load_baseline())
    assert problems, f"the regression check passed {variant}: {regression.BROKEN[variant][0]}"


def test_broken_variants_are_put_back():
    from tracker.activity import HMMDynamics

    before = {k: getattr(HMMDynamics, k) for k in ("_predict", "_anneal", "disperse")}
    with pytest.raises(RuntimeError):
        with regression.broken_variant("no-transition"):
            assert HMMDynamics._predict is not before["_predict"]
            raise RuntimeError
    assert {k: getattr(HMMDynamics, k) for k in before} == before
