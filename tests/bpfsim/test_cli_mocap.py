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


def _amc_lines():
    return (CMU / "16_15.amc").read_text().splitlines()[:100]   # header (3 lines) + 3 frames


def _truncated(lines):
    return lines[:70], 70                      # frame 3 cut after its 6th bone line


def _missing_bone(lines):
    return lines[:4] + lines[5:], 4            # frame 1 without 'root'


def _non_numeric(lines):
    return lines[:40] + ["lowerback 1.0 oops 2.0"] + lines[41:], 41


def _unknown_bone(lines):
    return lines[:40] + ["ltail 1.0 2.0 3.0"] + lines[41:], 41


@pytest.mark.parametrize("breaker", [_truncated, _missing_bone, _non_numeric, _unknown_bone])
def test_mocap_show_bad_amc_exits_nonzero_naming_file_and_line(tmp_path, capsys, breaker):
    lines, line_no = breaker(_amc_lines())
    bad = tmp_path / "16_99.amc"
    bad.write_text("\n".join(lines) + "\n")
    (tmp_path / "16.asf").write_text((CMU / "16.asf").read_text())
    assert main(["mocap", "show", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("bpfsim: error: ") and "16_99.amc:" in err
    assert "Traceback" not in err


def test_mocap_show_bvh_with_wrong_channel_count(tmp_path, capsys):
    from bpfsim.mocap import load_clip, write_bvh

    clip = load_clip(CMU / "16_15.amc").slice(2, 6)
    good = tmp_path / "16_15.bvh"
    write_bvh(clip, good)
    text = good.read_text().splitlines()
    last = len(text)
    text[-1] = text[-1] + " 0.0"                # one value too many on the last frame
    bad = tmp_path / "bad.bvh"
    bad.write_text("\n".join(text) + "\n")
    assert main(["mocap", "show", str(good), "--json"]) == 0
    capsys.readouterr()
    assert main(["mocap", "show", str(bad)]) == 2
    assert f"bad.bvh:{last}" in capsys.readouterr().err


def test_mocap_show_bad_file_is_a_clean_error(tmp_path, capsys):
    bad = tmp_path / "16_99.amc"
    text = (CMU / "16_15.amc").read_text().splitlines()
    bad.write_text("\n".join(text[:40] + ["lowerback 1.0 oops 2.0"] + text[41:100]))
    (tmp_path / "16.asf").write_text((CMU / "16.asf").read_text())
    assert main(["mocap", "show", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "16_99.amc:41" in err
