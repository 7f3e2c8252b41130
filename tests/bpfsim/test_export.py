"""bpfsim export and BVH out: calibrations read back by OpenCV, tomllib and EasyMocap's layout
give the sequence's cameras; image folders hold the stored images; BVH files re-read by an
independent parser (bvhio) give the run's joints."""

import json
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest

from bpfsim.cli import main

CMU = Path(__file__).resolve().parents[2] / "scenes" / "cmu"


@pytest.fixture(scope="module")
def exported(regress_seq, tmp_path_factory):
    out = tmp_path_factory.mktemp("export")
    assert main(["export", str(regress_seq.path), "-o", str(out), "--format", "opencv,easymocap,pose2sim,images"]) == 0
    return out


def _mat(fs, key):
    node = fs.getNode(key)
    assert not node.empty(), key
    return node.mat()


@pytest.mark.osmesa
def test_opencv_yaml_reads_back_with_cv2_filestorage(regress_seq, exported):
    from bpfsim.calib import import_opencv_yaml

    for cam in regress_seq.cameras:
        path = exported / "opencv" / f"{cam.name}.yml"
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        # FileStorage writes 17 significant digits: doubles come back bit-identical
        np.testing.assert_array_equal(_mat(fs, "camera_matrix"), cam.K)
        np.testing.assert_array_equal(_mat(fs, "distortion_coefficients").ravel(), cam.dist)
        np.testing.assert_array_equal(_mat(fs, "rotation"), cam.R)
        np.testing.assert_array_equal(_mat(fs, "translation").ravel(), cam.t)
        np.testing.assert_allclose(cv2.Rodrigues(_mat(fs, "rvec"))[0], cam.R, rtol=0, atol=1e-12)
        assert (int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real())) == (cam.width, cam.height)
        assert fs.getNode("camera_name").string() == cam.name
        fs.release()
        back = import_opencv_yaml(path)       # and our own importer takes it as it is
        X = np.array([[0.3, -0.2, 1.1], [0.0, 0.5, 0.1]])
        np.testing.assert_allclose(back.project(X)[0], cam.project(X)[0], rtol=0, atol=1e-9)


@pytest.mark.osmesa
def test_pose2sim_calib_toml_parses_to_the_same_cameras(regress_seq, exported):
    calib = tomllib.loads((exported / "Calib.toml").read_text())
    assert set(calib) == {c.name for c in regress_seq.cameras} | {"metadata"}
    for cam in regress_seq.cameras:
        c = calib[cam.name]
        assert c["name"] == cam.name and c["size"] == [cam.width, cam.height] and c["fisheye"] is False
        np.testing.assert_array_equal(c["matrix"], cam.K)
        d = cam.dist if cam.dist[4] != 0 else cam.dist[:4]
        np.testing.assert_array_equal(c["distortions"], d)
        R = cv2.Rodrigues(np.array(c["rotation"], float))[0]
        np.testing.assert_allclose(R, cam.R, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(c["translation"], cam.t)


@pytest.mark.osmesa
def test_easymocap_intri_extri_hold_every_camera(regress_seq, exported):
    intri = cv2.FileStorage(str(exported / "intri.yml"), cv2.FILE_STORAGE_READ)
    extri = cv2.FileStorage(str(exported / "extri.yml"), cv2.FILE_STORAGE_READ)
    names = intri.getNode("names")
    assert [names.at(i).string() for i in range(names.size())] == [c.name for c in regress_seq.cameras]
    for cam in regress_seq.cameras:
        np.testing.assert_array_equal(_mat(intri, f"K_{cam.name}"), cam.K)
        np.testing.assert_array_equal(_mat(intri, f"dist_{cam.name}").ravel(), cam.dist)
        np.testing.assert_array_equal(_mat(extri, f"Rot_{cam.name}"), cam.R)
        np.testing.assert_array_equal(_mat(extri, f"T_{cam.name}").ravel(), cam.t)
        np.testing.assert_allclose(cv2.Rodrigues(_mat(extri, f"R_{cam.name}"))[0], cam.R, rtol=0, atol=1e-12)


@pytest.mark.osmesa
def test_image_folders_hold_every_frame_as_stored(regress_seq, exported):
    F = regress_seq.n_frames
    for i, cam in enumerate(regress_seq.cameras):
        for kind in ("images", "silhouettes", "edges"):
            files = sorted((exported / kind / cam.name).iterdir())
            assert [f.name for f in files] == [f"{k:06d}.png" for k in range(F)]
        f = 17
        sil = cv2.imread(str(exported / "silhouettes" / cam.name / f"{f:06d}.png"), cv2.IMREAD_UNCHANGED)
        edg = cv2.imread(str(exported / "edges" / cam.name / f"{f:06d}.png"), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(sil, regress_seq.silhouettes[f, i])
        np.testing.assert_array_equal(edg, regress_seq.edges[f, i])
    assert not list(exported.glob(".*")), "a temporary file or folder was left behind"


@pytest.mark.osmesa
def test_ground_truth_joints_csv_and_json_agree_with_the_sequence(regress_seq, exported):
    from bpfsim.score import read_predictions

    for name in ("joints.csv", "joints.json"):
        pred = read_predictions(exported / name, regress_seq.n_frames)
        np.testing.assert_array_equal(pred.joints, regress_seq.gt_joints)
        np.testing.assert_array_equal(pred.config, regress_seq.gt_config)
    assert json.loads((exported / "joints.json").read_text())["joint_names"][:3] == ["pelvis", "thorax", "head"]


def _bvhio():
    import warnings

    with warnings.catch_warnings():       # bvhio imports PyGLM the old way
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        import bvhio
    return bvhio


def _bvhio_positions(path, names, frames):
    """World positions (len(frames), len(names), 3) m, z up, from the independent parser bvhio."""
    bvhio = _bvhio()

    from bpfsim.bodyfit import Y_UP_TO_WORLD

    root = bvhio.readAsHierarchy(str(path))
    nodes = {n: root.filter(n)[0] for n in names}
    out = []
    for f in frames:
        root.loadPose(f)
        out.append([Y_UP_TO_WORLD @ (np.array(nodes[n].PositionWorld, float) / 100.0) for n in names])
    return np.array(out)


@pytest.mark.osmesa
def test_bvh_of_a_run_gives_its_joints_in_bvhio(regress_seq, tmp_path):
    from bpfsim.commands.track import run_tracking
    from bpfsim.runlog import read_run
    from tracker.body import JOINTS

    run = tmp_path / "apf.mcap"
    run_tracking(regress_seq.path, run, method="apf", particles=10, layers=2, seed=3, frames=10, sequence=regress_seq)
    out = tmp_path / "exp"
    assert main(["export", str(run), "-o", str(out), "--bvh"]) == 0
    joints = read_run(run).array("joints")
    got = _bvhio_positions(out / "motion.bvh", JOINTS, range(10))
    # measured: 0.8 um (BVH keeps 1e-6 cm and 1e-6 degrees); the issue asks for 1 mm
    assert np.abs(got - joints).max() < 1e-5
    # the frame count and rate of the run
    text = (out / "motion.bvh").read_text()
    assert "Frames: 10" in text and f"Frame Time: {1 / regress_seq.fps:.10g}" in text


@pytest.mark.osmesa
def test_sequence_bvh_is_the_ground_truth_motion(regress_seq, exported):
    from tracker.body import JOINTS, joint_centres

    frames = list(range(0, regress_seq.n_frames, 9))
    got = _bvhio_positions(exported / "motion.bvh", JOINTS, frames)
    # the cone body at the true configurations (the MoCap joints in joints.csv differ by the fit floor)
    assert np.abs(got - joint_centres(regress_seq.body, regress_seq.gt_config[frames])).max() < 1e-5


@pytest.mark.osmesa
def test_a_run_of_joints_only_has_no_bvh_and_says_why(regress_seq, tmp_path, capsys):
    pred = tmp_path / "pred.npz"
    np.savez(pred, joints=np.asarray(regress_seq.gt_joints))
    run = tmp_path / "scored.mcap"
    assert main(["score", str(regress_seq.path), str(pred), "-o", str(run)]) == 0
    capsys.readouterr()
    assert main(["export", str(run), "-o", str(tmp_path / "exp"), "--bvh"]) == 2
    assert "no 31-D configuration" in capsys.readouterr().err
    assert not (tmp_path / "exp" / "motion.bvh").exists()


def test_mocap_export_writes_a_clip_as_bvh(tmp_path, capsys):
    from bpfsim.mocap import load_clip, read_bvh

    out = tmp_path / "16_15.bvh"
    assert main(["mocap", "export", str(CMU / "16_15.amc"), "-o", str(out), "--fps", "30"]) == 0
    clip = load_clip(CMU / "16_15.amc").resample(30.0)
    back = read_bvh(out)
    assert back.n_frames == clip.n_frames and back.fps == 30.0
    assert back.names[:5] == clip.names[:5]
    # 1e-6 cm and 1e-6 degrees of print precision over a 38-joint chain
    assert np.abs(back.global_positions() - clip.global_positions()).max() < 1e-5
    frames = [0, clip.n_frames // 2, clip.n_frames - 1]
    root = _bvhio().readAsHierarchy(str(out))
    names = ["lfemur", "ltibia", "rhumerus", "head"]
    for f in frames:
        root.loadPose(f)
        got = np.array([np.array(root.filter(n)[0].PositionWorld, float) / 100.0 for n in names])
        np.testing.assert_allclose(got, clip.global_positions()[f, [clip.index(n) for n in names]], rtol=0, atol=1e-5)


def test_export_and_contact_sheet_do_not_overwrite_without_force(regress_seq, tmp_path):
    out = tmp_path / "exp"
    assert main(["export", str(regress_seq.path), "-o", str(out), "--format", "opencv"]) == 0
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert main(["export", str(regress_seq.path), "-o", str(out), "--format", "opencv"]) == 2
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert main(["export", str(regress_seq.path), "-o", str(out), "--format", "opencv", "--force"]) == 0
    sheet = tmp_path / "sheet.png"
    sheet.write_bytes(b"keep")
    assert main(["contact-sheet", str(regress_seq.path), "-o", str(sheet)]) == 2
    assert sheet.read_bytes() == b"keep"
    assert main(["contact-sheet", str(regress_seq.path), "-o", str(sheet), "--force"]) == 0
    assert sheet.read_bytes()[:4] == b"\x89PNG"
