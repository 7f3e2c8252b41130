import json

import pytest

from bpfsim.cli import main
from tests.conftest import CMU


def test_mocap_show_json_reports_clip_and_floor(capsys):
    assert main(["mocap", "show", str(CMU / "16_15.amc"), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["frames"] == 469 and s["fps"] == 120.0       # 471 minus the two reset-pose frames
    assert s["duration_s"] == pytest.approx(469 / 120.0)
    assert 0.0 < s["floor_mean_mm"] < 25.0 and s["floor_mean_mm"] <= s["floor_max_mm"]


def test_mocap_show_text_and_explicit_asf(capsys):
    assert main(["mocap", "show", str(CMU / "16_35.amc"), "--asf", str(CMU / "16.asf")]) == 0
    out = capsys.readouterr().out
    assert "subject     16" in out and "floor" in out


def test_mocap_show_bad_file_is_a_clean_error(tmp_path, capsys):
    bad = tmp_path / "16_99.amc"
    text = (CMU / "16_15.amc").read_text().splitlines()
    bad.write_text("\n".join(text[:40] + ["lowerback 1.0 oops 2.0"] + text[41:100]))
    (tmp_path / "16.asf").write_text((CMU / "16.asf").read_text())
    assert main(["mocap", "show", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "16_99.amc:41" in err
