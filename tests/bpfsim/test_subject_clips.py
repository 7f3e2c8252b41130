"""The tracked subject's reference clips: scene [subject] reference_clips -> the tracker's mean pose."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from bpfsim.scene import SceneError, parse_scene
from bpfsim.tracking import RunConfig, sequence_reference_clips, subject_mean_for

from tests.conftest import CMU, SCENES


def _scene(extra: str):
    return parse_scene((SCENES / "walk-s16.toml").read_text() + extra, SCENES / "walk-s16.toml")


def test_scene_reference_clips_reach_the_tracker(small_models):
    from tracker.activity import ActivityModels

    spec = _scene('\n[subject]\nreference_clips = ["cmu/16_21.amc"]\n')
    assert spec.subject.reference_clips == (CMU / "16_21.amc",)
    assert spec.to_dict()["subject"] == {"reference_clips": ["cmu/16_21.amc"]}
    seq = SimpleNamespace(scene=spec.to_dict())                    # what a sequence file keeps of its scene
    assert sequence_reference_clips(seq) == [str(SCENES / "cmu" / "16_21.amc")]
    models = ActivityModels.load(small_models)
    from_scene, src = subject_mean_for(RunConfig(), seq, models, with_source=True)
    assert src == "reference clips 16_21"
    # the run's own clips come first; the population's mean is another pose again
    from_run = subject_mean_for(RunConfig(subject_clips=(str(CMU / "16_22.amc"),)), seq, models)
    pop = subject_mean_for(RunConfig(subject_mean="population"), seq, models)
    assert not np.allclose(from_scene, from_run) and not np.allclose(from_scene, pop)
    np.testing.assert_allclose(pop, models.space.population_mean())


@pytest.mark.parametrize("extra, needle", [
    ('\n[subject]\nreference_clips = ["cmu/16_15.amc"]\n', "is rendered in this scene"),
    ('\n[subject]\nreference_clips = ["cmu/16_99.amc"]\n', r"subject.reference_clips\[0\]: no such file"),
    ('\n[subject]\nclips = ["cmu/16_16.amc"]\n', "unknown key 'subject.clips'"),
])
def test_bad_reference_clips_name_the_key(extra, needle):
    with pytest.raises(SceneError, match=needle):
        _scene(extra)


def test_unknown_subject_mean_mode_is_refused():
    with pytest.raises(ValueError, match="unknown subject mean"):
        RunConfig(subject_mean="mine")


def test_scene_clips_are_found_from_another_folder(tmp_path, monkeypatch):
    """A sequence generated from the project root records 'scenes/walk-s16.toml'; tracking it from
    elsewhere must still find its clips (else the subject's mean silently becomes the population's)."""
    from bpfsim.tracking import sequence_clips, sequence_reference_clips

    seq = SimpleNamespace(scene={"path": "scenes/walk-s16.toml", "clips": [{"path": "cmu/16_15.amc"}],
                                 "subject": {"reference_clips": ["cmu/16_16.amc", "walk=cmu/16_21.amc"]}})
    monkeypatch.chdir(tmp_path)
    (clip,) = sequence_clips(seq)
    assert Path(clip).is_file() and Path(clip).name == "16_15.amc"
    refs = sequence_reference_clips(seq)
    assert Path(refs[0]).is_file() and refs[1].startswith("walk=") and Path(refs[1][5:]).is_file()
