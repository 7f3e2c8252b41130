"""Leave-one-subject-out sweeps (bpfsim.sweep) from the shipped experiment files: who is swept,
the scenes generated for them, and training without them.  No rendering or training here."""

from __future__ import annotations

import pytest

from bpfsim.experiment import _training_clips, held_out_subjects, load_experiment, parse_experiment
from bpfsim.scene import parse_scene
from bpfsim.sweep import subject_scene_text, sweep_subjects
from bpfsim.training import clip_subject

from tests.conftest import SCENES


def test_loso_walk_sweeps_every_walking_subject_with_a_scene_from_the_template():
    exp = load_experiment(SCENES / "loso-walk.toml")
    subjects = sweep_subjects(exp.sweep)
    assert subjects == ["35", "07", "16", "12", "55", "32", "06", "10"]      # 09 only runs
    assert subject_scene_text(exp.sweep, "16", "x") is None                  # the template itself
    spec = parse_scene(subject_scene_text(exp.sweep, "32", "loso-walk-s32"), exp.scene)
    template = parse_scene(exp.scene.read_text(), exp.scene)
    assert spec.name == "loso-walk-s32" and [c.path.name for c in spec.clips] == ["32_01.bvh"]
    assert spec.clips[0].stop - 2 == 480                                      # 4 s at 120 Hz from frame 2
    assert (spec.rig, spec.placement, spec.render, spec.seed) == (template.rig, template.placement,
                                                                template.render, template.seed)
    # each subject is trained without itself, on every other subject's walks
    for subj in ("32", "16"):
        sub = dataclasses_replace(exp, subj)
        clips = _training_clips(exp.models, held_out_subjects(sub), drop=True)
        assert set(clips) == {"walk"}
        owners = {clip_subject(p) for p in clips["walk"]}
        assert subj not in owners and len(owners) == 7


def dataclasses_replace(exp, subj):
    import dataclasses

    return dataclasses.replace(exp, hold_out=(subj,), sweep=None)


def test_sweep_experiments_one_per_subject_trained_without_it(tmp_path):
    import dataclasses

    from bpfsim.sweep import sweep_experiments

    exp = dataclasses.replace(load_experiment(SCENES / "loso-walk.toml"), output=tmp_path)
    subs = sweep_experiments(exp)
    assert [s for s, _ in subs] == ["35", "07", "16", "12", "55", "32", "06", "10"]
    for subj, sub in subs:
        assert (sub.name, sub.output, sub.hold_out, sub.sweep, sub.runs) == \
            (f"loso-walk-s{subj}", tmp_path / f"s{subj}", (subj,), None, exp.runs)
        assert (sub.scene_text is None) == (subj == "16")
        if subj != "16":        # the generated scene, kept for the record
            assert (tmp_path / "scenes" / f"loso-walk-s{subj}.toml").read_text().endswith(sub.scene_text)


def test_loso_combo_sweeps_the_subjects_that_walk_and_jog():
    exp = load_experiment(SCENES / "loso-combo.toml")
    assert sweep_subjects(exp.sweep) == ["35", "16"]
    assert [a for a, _ in exp.sweep.slots] == ["walk", "jog", "jog"]
    spec = parse_scene(subject_scene_text(exp.sweep, "35", "loso-combo-s35"), exp.scene)
    assert [(c.path.stem, c.activity, c.stop) for c in spec.clips] == [
        ("35_01", "walk", 181), ("35_17", "jog", 133), ("35_18", "jog", 61)]   # 1.5 s, 1.1 s, 0.5 s
    clips = _training_clips(exp.models, ("35",), drop=True)
    assert {clip_subject(p) for p in clips["jog"]} == {"16"}                   # the only other jogger


def test_a_plain_experiment_trains_without_the_subject_it_tracks():
    exp = load_experiment(SCENES / "fig23-combo.toml")
    assert held_out_subjects(exp) == ("16",)
    clips = _training_clips(exp.models, held_out_subjects(exp))
    assert "16" not in {clip_subject(p) for ps in clips.values() for p in ps}


@pytest.mark.parametrize("extra, needle", [
    ('[sweep]\nsubjects = ["99"]\n', "sweep.subjects: no clips in the index"),
    ('[sweep]\nsubject = "all"\n', "unknown key 'sweep.subject'"),
])
def test_bad_sweeps_name_the_key(extra, needle):
    text = f'name = "x"\nscene = "walk-s16.toml"\nseeds = [1]\n{extra}\n[[run]]\nlabel = "a"\nmethod = "apf"\n'
    with pytest.raises(ValueError, match=needle):
        parse_experiment(text, SCENES / "x.toml")
