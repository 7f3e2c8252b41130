"""The harness's state-drift tables (bpfsim.training.state_drift_tables): computed from the clips
the models' manifest names, cached on disk, and refused clearly when a clip is missing; the
setting is refused where it does not apply."""

from __future__ import annotations

import numpy as np
import pytest

from tracker.activity import DRIFT_INDEX, N_OMEGA


def test_the_harness_finds_the_training_clips_and_caches_the_tables(small_models, tmp_path):
    """bpfsim.training.state_drift_tables: the clips the models' manifest names, a table per model
    (the same from the disk cache), and a clear error when a clip is missing."""
    import json
    import shutil

    from bpfsim.training import state_drift_tables
    from tracker.activity import ActivityModels

    models = ActivityModels.load(small_models)
    first = state_drift_tables(small_models, cache=tmp_path / "cache")
    assert set(first) == set(models.hmms)
    for name, h in models.hmms.items():
        assert first[name].shape == (h.n_states, N_OMEGA) and np.abs(first[name][:, DRIFT_INDEX]).max() > 0
    again = state_drift_tables(small_models, cache=tmp_path / "cache")
    assert all(np.array_equal(first[n], again[n]) for n in first) and any((tmp_path / "cache").iterdir())
    bad = tmp_path / "bad"
    shutil.copytree(small_models, bad)
    man = json.loads((bad / "manifest.json").read_text())
    act = next(iter(man["clips"]))
    man["clips"][act] = ["99_99"]
    (bad / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(ValueError, match="99_99"):
        state_drift_tables(bad, cache=False)



def test_state_drift_is_refused_for_plain_apf():
    from bpfsim.tracking import RunConfig

    with pytest.raises(ValueError, match="state_drift"):
        RunConfig(method="apf", state_drift=True)


def test_inspect_names_the_settings_beyond_the_paper():
    from bpfsim.commands.inspect import beyond_the_paper
    from bpfsim.experiment import with_defaults

    assert beyond_the_paper(with_defaults({"method": "hmm"})) == []       # the paper's method, as recorded
    assert beyond_the_paper({"method": "hybrid", "root_velocity_s": 0.33, "residual_decay": 0.95,
                             "state_drift": True}) == ["root velocity over 0.33 s", "residual decay 0.95",
                                                       "state drift"]
