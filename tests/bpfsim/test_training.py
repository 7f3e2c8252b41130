"""The clip index drives training (bpfsim.clipindex, bpfsim.training) on the bundled CMU clips."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from bpfsim.clipindex import load_indexed_clip, read_index
from bpfsim.training import (default_training_set, load_index, subject_clips, tracked_subject_mean,
                             train_activity_models, load_training_clip)

from tests.conftest import CMU


def _folder(tmp_path, entries: str, files):
    """A clip folder with ``files`` copied from scenes/cmu and an index of ``entries``."""
    d = tmp_path / "cmu"
    d.mkdir()
    for f in files:
        shutil.copy(CMU / f, d / f)
    (d / "index.toml").write_text(entries)
    return d


ENTRY = '[[clip]]\nname = "{n}"\nfile = "{n}.amc"\nsubject = "{s}"\nactivity = "{a}"\n\n'


def test_default_training_set_is_every_indexed_walk_and_jog_but_the_held_out_subject():
    sets = default_training_set()
    names = {a: [p.stem for p in ps] for a, ps in sets.items()}
    assert set(names) == {"walk", "jog"}
    walk_subjects = {n[:2] for n in names["walk"]}
    assert walk_subjects == {"35", "07", "12", "32", "06", "10", "55"}        # every subject but 16
    assert {n[:2] for n in names["jog"]} == {"35"}
    assert not any(n.startswith("09") for ps in names.values() for n in ps)   # runs are not jogs
    assert {p.suffix for p in sets["walk"]} == {".amc", ".bvh"}
    held35 = default_training_set(exclude_subjects=("35",))
    assert "35_01" not in [p.stem for p in held35["walk"]] and "16_15" in [p.stem for p in held35["walk"]]
    assert [p.stem for p in held35["jog"]] == ["16_35", "16_36", "16_45", "16_46", "16_56"]


def test_a_clip_missing_from_the_index_is_not_used(tmp_path):
    d = _folder(tmp_path, ENTRY.format(n="35_01", s="35", a="walk") + ENTRY.format(n="35_17", s="35", a="jog"),
                ["35.asf", "35_01.amc", "35_02.amc", "35_17.amc", "16.asf", "16_16.amc"])
    sets = default_training_set(d, exclude_subjects=())
    assert {a: [p.name for p in ps] for a, ps in sets.items()} == {"walk": ["35_01.amc"], "jog": ["35_17.amc"]}
    assert subject_clips("35", d) == [d / "35_01.amc", d / "35_17.amc"]
    assert subject_clips("16", d) == []                 # 16_16.amc is there, but not listed
    (d / "index.toml").unlink()
    with pytest.raises(FileNotFoundError, match="no clip index"):
        default_training_set(d)


def test_index_errors_name_the_file_and_the_key(tmp_path):
    d = _folder(tmp_path, ENTRY.format(n="35_01", s="35", a="walk").replace("activity", "activty"),
                ["35.asf", "35_01.amc"])
    with pytest.raises(ValueError, match=r"index.toml: unknown key 'clip\[0\].activty'"):
        read_index(d / "index.toml")
    (d / "index.toml").write_text(ENTRY.format(n="35_02", s="35", a="walk"))
    with pytest.raises(FileNotFoundError, match=r"clip\[0\].file: no such file"):
        read_index(d / "index.toml")
    (d / "index.toml").write_text(ENTRY.format(n="35_01", s="35", a="walk") + "unit_m = 0.05\n")
    with pytest.raises(ValueError, match=r"clip\[0\].unit_m: only BVH"):
        read_index(d / "index.toml")


def test_bvh_clips_load_in_metres_without_their_t_pose_frame():
    clip = load_indexed_clip(CMU / "32_01.bvh")
    assert clip.first_frame == 2 and clip.n_frames == 482      # frame 1 (the converter's T-pose) skipped
    assert clip.subject == "32" and "lfemur" in clip.names     # cgspeed joint names -> ASF names
    hip_height = clip.global_positions()[:, 0, 1]
    assert 0.85 < np.median(hip_height) < 1.05                 # metres (the file is in ASF units)
    # 16_15's reset-pose frames are skipped by the index too
    assert load_indexed_clip(CMU / "16_15.amc").first_frame == 3
    assert load_training_clip(CMU / "06_01.bvh").fps == 60.0


def test_tracked_subject_mean_sources(small_models):
    """Reference clips, the subject's other indexed clips, or the population's mean."""
    from tracker.activity import ActivityModels

    models = ActivityModels.load(small_models)
    own, src = tracked_subject_mean(models, [CMU / "16_15.amc"], with_source=True)
    assert "16_16" in src and "16_15" not in src and "16_35" not in src       # walking clips only
    named = tracked_subject_mean(models, [CMU / "16_15.amc"], reference_clips=[CMU / "16_16.amc"])
    assert not np.allclose(named, own)
    pop, src = tracked_subject_mean(models, [CMU / "06_01.bvh"], with_source=True)   # 06 has no other clip
    assert src.startswith("population")
    np.testing.assert_allclose(pop, models.space.population_mean())
    with pytest.raises(FileNotFoundError, match="no reference clips"):
        tracked_subject_mean(models, [CMU / "06_01.bvh"], mode="clips")
    with pytest.raises(ValueError, match="ACTIVITY=PATH"):
        tracked_subject_mean(models, [CMU / "16_15.amc"], reference_clips=[CMU / "README.md"])


def test_training_refuses_a_held_out_subject():
    clips = {"walk": [load_training_clip(CMU / "16_16.amc")]}
    with pytest.raises(ValueError, match="test subject 16"):
        train_activity_models(clips, random_state=0, n_iter=2)
    assert load_index().get("16_16").activity == "walk"
