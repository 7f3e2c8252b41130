"""bpfsim view: a run file converts to a Rerun recording in which the joints are Points3D, the
calibrations Pinhole and /tf Transform3D.  Needs the optional extra 'rerun' (rerun-sdk)."""

import subprocess

import pytest

from bpfsim.commands.view import rerun_program

pytestmark = [pytest.mark.osmesa,
              pytest.mark.skipif(rerun_program() is None,
                                 reason="needs rerun-sdk, the optional extra 'rerun' (uv sync --extra rerun)")]


def test_a_run_file_becomes_a_rerun_recording_with_points_and_cameras(regress_seq, tmp_path, capsys):
    from bpfsim.cli import main
    from bpfsim.commands.track import run_tracking

    run = tmp_path / "apf.mcap"
    run_tracking(regress_seq.path, run, method="apf", particles=10, layers=2, seed=2, frames=4, sequence=regress_seq)
    assert main(["view", str(run), "-o", str(tmp_path / "apf.rrd")]) == 0
    text = subprocess.run([rerun_program(), "rrd", "print", str(tmp_path / "apf.rrd")], capture_output=True,
                          text=True, check=True).stdout
    chunks = [line for line in text.splitlines() if "Chunk(" in line]
    def columns(entity):
        return " ".join(line for line in chunks if f" - {entity} - " in line)
    assert "Points3D:positions" in columns("/run/joints") and "Points3D:positions" in columns("/run/truth_joints")
    assert "Pinhole:image_from_camera" in columns("/cam0/calibration")
    assert "Transform3D:translation" in columns("/tf")
