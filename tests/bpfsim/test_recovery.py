"""The blackout degradation and the tracker's recovery from it (bpfsim/degrade.py, tracker/health.py).

Real data: scenes/regress-s16.toml (40 frames, half resolution) with the person hidden
from every camera in frames 15-24, rendered once per module; the plain scene is the
session fixture ``regress_seq``.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import SCENES

START, FRAMES = 15, 10


@pytest.fixture(scope="module")
def blackout_seq(tmp_path_factory):
    """(path, sequence) of regress-s16 with ``[degradations.blackout] start = 15, frames = 10``."""
    from bpfsim.generate import generate
    from bpfsim.render.pyrender_backend import osmesa_library_available
    from bpfsim.scene import parse_scene
    from bpfsim.seqio import read_sequence

    ok, why = osmesa_library_available()
    if not ok:
        pytest.skip(why)
    text = (SCENES / "regress-s16.toml").read_text() + f"\n[degradations.blackout]\nstart = {START}\nframes = {FRAMES}\n"
    spec = parse_scene(text, SCENES / "regress-s16-blackout.toml")
    path = tmp_path_factory.mktemp("blackout") / "regress-s16-blackout.mcap"
    generate(spec, path)
    return path, read_sequence(path)


def test_blackout_hides_the_person_in_its_frames_only(blackout_seq, regress_seq):
    from bpfsim.render.base import BACKGROUND

    _, seq = blackout_seq
    hidden = np.arange(START, START + FRAMES)
    assert not seq.silhouettes[hidden].any()
    assert not seq.edges[hidden].any()
    shown = np.setdiff1d(np.arange(seq.silhouettes.shape[0]), hidden)
    np.testing.assert_array_equal(seq.silhouettes[shown], regress_seq.silhouettes[shown])
    np.testing.assert_array_equal(seq.edges[shown], regress_seq.edges[shown])
    from bpfsim.degrade import blackout

    img, sil = blackout(np.full((4, 5, 3), 200, np.uint8), np.ones((4, 5), bool))
    assert (img == BACKGROUND).all() and not sil.any()


def test_blackout_table_is_checked():
    from bpfsim.scene import parse_scene

    base = (SCENES / "regress-s16.toml").read_text()
    for extra, key in (("start = 3\nframes = 0\n", "frames"), ("start = 3\nframes = 2\nlength = 4\n", "length"),
                       ("frames = 2\n", "start")):
        with pytest.raises(ValueError, match=f"blackout.{key}"):
            parse_scene(base + "\n[degradations.blackout]\n" + extra, SCENES / "x.toml")


def test_blackout_triggers_exactly_one_reinitialisation_logged_in_the_run_file(blackout_seq, tmp_path, capsys):
    """With --recover, the 10 hidden frames are held (health 'absent') and the frame the person
    reappears on re-initialises, once; the run file logs both, and inspect shows them.  Without
    it, nothing re-starts."""
    from bpfsim.commands.track import run_tracking
    from bpfsim.runlog import read_run, summarise

    path, seq = blackout_seq
    out = tmp_path / "run.mcap"
    summary = run_tracking(path, out, method="apf", particles=20, layers=3, seed=1, sequence=seq, recover=True)
    assert summary["reinit_frames"] == [START + FRAMES]
    log = read_run(out)
    s = summarise(log)
    assert s["reinit_frames"] == [START + FRAMES] and s["absent_frames"] == FRAMES
    states = [f["health"]["state"] for f in log.frames]
    assert states[START:START + FRAMES] == ["absent"] * FRAMES
    assert states[START + FRAMES] == "reappeared"
    event = log.frames[START + FRAMES]["reinit"]
    assert event["last_good_frame"] == START - 1 and event["after"] == "reappeared"
    assert log.frames[START + FRAMES]["reinit_seconds"] > 0
    # the re-initialised estimate is on the person again (measured 40-60 mm at 20 x 3)
    assert log.frames[START + FRAMES]["error_mm"] < 100.0
    # held while hidden: the estimate does not wander (measured < 80 mm; unheld > 150 mm)
    assert max(f["error_mm"] for f in log.frames[START:START + FRAMES]) < 120.0

    from bpfsim.cli import main

    assert main(["inspect", str(out)]) == 0
    shown = capsys.readouterr().out
    assert f"re-initialised at frame {START + FRAMES}" in shown and f"{FRAMES} frames absent" in shown

    plain = run_tracking(path, tmp_path / "plain.mcap", method="apf", particles=20, layers=3, seed=1, sequence=seq)
    assert "reinit_frames" not in plain
    assert not any(f.get("reinit") for f in read_run(tmp_path / "plain.mcap").frames)


def test_recovery_check_stays_under_is_stricter_than_the_first_good_frame():
    """tools/recovery_check.py: ``stays_s`` is the time from which the error stays under the limit to
    the end of the activity, ``recovered_s`` only the first frame under it."""
    import sys

    from tests.conftest import ROOT

    sys.path.insert(0, str(ROOT / "tools"))
    try:
        from recovery_check import activity_end, stays_under
    finally:
        sys.path.remove(str(ROOT / "tools"))
    e = np.array([50, 10, 40, 12, 11, 10, 60.0])
    assert stays_under(e, 30.0, 1, 6, 10.0) == pytest.approx(0.2)       # frames 3-5 under: from 0.2 s
    assert stays_under(e, 30.0, 1, 7, 10.0) is None                       # the last frame is over
    assert stays_under(e, 30.0, 3, 6, 10.0) == 0.0
    lim = np.array([0, 0, 50, 10, 20, 20, 0.0])                           # per-frame limits (a reference)
    assert stays_under(e, lim, 1, 6, 10.0) == pytest.approx(0.3)
    assert activity_end(["walk"] * 4 + ["jog"] * 3, 1) == 4
    assert activity_end(["walk"] * 4, 0) == 4


def test_recovery_check_reports_both_figures_and_a_reference(blackout_seq, tmp_path, capsys):
    import sys

    from bpfsim.commands.track import run_tracking
    from tests.conftest import ROOT

    path, seq = blackout_seq
    run_tracking(path, tmp_path / "apf-recover-seed1.mcap", method="apf", particles=20, layers=3, seed=1,
                 sequence=seq, recover=True)
    ref = tmp_path / "ref"
    ref.mkdir()
    run_tracking(path, ref / "apf-gt-seed1.mcap", method="apf", particles=20, layers=3, seed=1, sequence=seq)
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import recovery_check
    finally:
        sys.path.remove(str(ROOT / "tools"))
    r = recovery_check.check(str(tmp_path / "apf-recover-seed1.mcap"), reference=str(ref))
    assert r["reinit_frames"] == [START + FRAMES]
    assert r["walk_end"] == recovery_check.activity_end(list(seq.labels), START - 1) > START + FRAMES
    for k in ("pre_mm", "recovered_s", "stays_s", "post_mm", "ref_post_mm", "post_ratio", "stays_ref_s"):
        assert k in r
    if r["stays_s"] is not None:
        assert r["recovered_s"] is not None and r["stays_s"] >= r["recovered_s"]
    assert recovery_check.main([str(tmp_path / "apf-recover-seed1.mcap"), "--reference", str(ref), "--table"]) == 0
    out = capsys.readouterr().out
    assert "stays_s=" in out and "apf: runs=1" in out and "stays_ref_1s=" in out
