"""Tests for bpfsim.calib (calibration files, OpenCV YAML import) and bpfsim.rig (synthetic rigs)."""

from __future__ import annotations

import json
import math
import os

import cv2
import numpy as np
import pytest

from bpfsim.calib import (calibration_from_dict, calibration_to_dict, import_opencv_yaml, load_calibration,
                          save_calibration)
from bpfsim.rig import HUMANEVA_FPS, RigSpec, check_rig, coverage, humaneva_rig, rig_from_spec
from tracker.camera import Camera, look_at


def same_camera(a: Camera, b: Camera, exact: bool = True) -> bool:
    """Camera has ndarray fields, so its dataclass == cannot compare two cameras."""
    cmp = np.array_equal if exact else (lambda x, y: np.allclose(x, y, rtol=0, atol=1e-12))
    return (a.name == b.name and a.width == b.width and a.height == b.height
            and all(cmp(getattr(a, k), getattr(b, k)) for k in ("K", "dist", "R", "t")))


@pytest.fixture()
def cams():
    c = humaneva_rig()
    # one camera with every intrinsic non-trivial, to make the round trip meaningful
    R, t = look_at([1.234567891, -3.3, 2.2], [0.1, 0.2, 0.95])
    c.append(Camera("odd/cam", K=[[612.123456789, 0.25, 320.4], [0, 610.98765, 241.7], [0, 0, 1]],
                    dist=[-0.1234567, 0.0456, 0.00123, -0.00045, -0.0078], R=R, t=t, width=640, height=480))
    return c


# --------------------------------------------------------------------------- JSON format
def test_round_trip_is_exact(tmp_path, cams):
    path = tmp_path / "calib.json"
    save_calibration(cams, path)
    back = load_calibration(path)
    assert len(back) == len(cams)
    assert all(same_camera(a, b) for a, b in zip(cams, back))
    data = json.loads(path.read_text())
    assert data["format"] == "bpfsim-calibration" and data["version"] == 1
    assert set(data["cameras"][0]) == {"name", "width", "height", "K", "dist", "R", "t"}


def test_save_is_atomic(tmp_path, cams, monkeypatch):
    path = tmp_path / "calib.json"
    save_calibration(cams[:1], path)
    before = path.read_bytes()

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        save_calibration(cams, path)
    monkeypatch.undo()
    assert path.read_bytes() == before            # old file untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["calib.json"]  # no temp file left
    save_calibration(cams, path)                  # and a normal save replaces it
    assert len(load_calibration(path)) == len(cams)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["calib.json"]


def _write(tmp_path, data, name="calib.json"):
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else json.dumps(data))
    return p


def _raises(path, *words):
    with pytest.raises(ValueError) as err:
        load_calibration(path)
    msg = str(err.value)
    assert msg.startswith(str(path)), msg
    for w in words:
        assert w in msg, msg
    return msg


@pytest.mark.parametrize("mutate, words", [
    (lambda c: c.pop("K"), ["cameras[1].K", "missing"]),
    (lambda c: c.update(K=[[1, 0, 0], [0, 1, 0]]), ["cameras[1].K", "3 x 3"]),
    (lambda c: c.update(dist=[0.1, 0.2]), ["cameras[1].dist", "5 numbers"]),
    (lambda c: c.update(t="up"), ["cameras[1].t"]),
    (lambda c: c.update(width=0), ["cameras[1].width", "positive"]),
    (lambda c: c.update(height=480.5), ["cameras[1].height", "integer"]),
    (lambda c: c.update(R=[[1, 0, 0], [0, 1, 0], [0, 0, -1]]), ["cameras[1]", "rotation"]),
    (lambda c: c.update(K=[[-5, 0, 1], [0, 5, 1], [0, 0, 1]]), ["cameras[1]", "focal"]),
    (lambda c: c.update(colour="red"), ["cameras[1].colour", "unknown key"]),
    (lambda c: c.update(name=""), ["cameras[1].name"]),
    (lambda c: c.update(name="C1"), ["cameras[1].name", "duplicate"]),
    (lambda c: c.update(K=[[float("nan"), 0, 1], [0, 5, 1], [0, 0, 1]]), ["cameras[1].K", "non-finite"]),
])
def test_errors_name_file_and_key(tmp_path, cams, mutate, words):
    data = calibration_to_dict(cams)
    mutate(data["cameras"][1])
    _raises(_write(tmp_path, data), *words)


def test_top_level_errors(tmp_path, cams):
    good = calibration_to_dict(cams)
    _raises(_write(tmp_path, {**good, "version": 2}), "version")
    _raises(_write(tmp_path, {**good, "format": "other"}), "format")
    _raises(_write(tmp_path, {**good, "extra": 1}), "extra", "unknown key")
    _raises(_write(tmp_path, {"cameras": []}), "cameras", "non-empty")
    _raises(_write(tmp_path, {"version": 1}), "cameras", "missing")
    _raises(_write(tmp_path, [1, 2]), "object")
    msg = _raises(_write(tmp_path, '{\n  "cameras": [\n  ,]\n}'), "not valid JSON")
    assert msg.startswith(f"{tmp_path / 'calib.json'}:3:"), msg
    with pytest.raises(FileNotFoundError, match="nope.json"):
        load_calibration(tmp_path / "nope.json")
    with pytest.raises(ValueError, match="unique"):
        save_calibration([cams[0], cams[0]], tmp_path / "x.json")
    with pytest.raises(ValueError, match="scene.toml: rig: cameras"):
        calibration_from_dict({"cameras": 3}, source="scene.toml: rig")


# --------------------------------------------------------------------------- OpenCV YAML
def _fs_write(path, entries: dict):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for k, v in entries.items():
        fs.write(k, v)
    fs.release()
    return path


def test_opencv_yaml_imports_equal(tmp_path, cams):
    cam = cams[-1]
    path = _fs_write(tmp_path / "cam4.yml", {
        "image_width": cam.width, "image_height": cam.height,
        "camera_matrix": cam.K, "distortion_coefficients": cam.dist.reshape(1, 5),
        "rotation": cam.R, "translation": cam.t.reshape(3, 1)})
    got = import_opencv_yaml(path, name=cam.name)
    assert same_camera(got, cam)
    assert import_opencv_yaml(path).name == "cam4"   # default: the file's stem


def test_opencv_yaml_key_variants(tmp_path, cams):
    cam = cams[-1]
    rvec = cv2.Rodrigues(cam.R)[0].ravel()
    dist4 = cam.dist.copy()
    dist4[4] = 0.0
    path = _fs_write(tmp_path / "alt.yaml", {
        "camera_name": "side", "image_size": np.array([cam.width, cam.height], np.int32),
        "K": cam.K, "D": dist4[:4], "rvec": rvec, "tvec": cam.t * 1000.0})
    got = import_opencv_yaml(path, t_scale=0.001)
    assert got.name == "side" and (got.width, got.height) == (cam.width, cam.height)
    assert np.allclose(got.R, cam.R, atol=1e-12) and np.allclose(got.t, cam.t, atol=1e-12)
    assert np.array_equal(got.K, cam.K) and np.array_equal(got.dist, dist4)
    # 8 coefficients with a zero rational part are fine; R as a 3-vector is a Rodrigues vector
    path2 = _fs_write(tmp_path / "c8.yml", {
        "cameraMatrix": cam.K, "distCoeffs": np.concatenate([cam.dist, np.zeros(3)]), "R": rvec,
        "T": cam.t, "width": cam.width, "height": cam.height})
    got2 = import_opencv_yaml(path2, name=cam.name)
    assert np.array_equal(got2.dist, cam.dist) and np.allclose(got2.R, cam.R, atol=1e-12)


def test_opencv_yaml_errors_name_file_and_key(tmp_path, cams):
    cam = cams[0]
    base = {"camera_matrix": cam.K, "distortion_coefficients": cam.dist, "rotation": cam.R,
            "translation": cam.t, "image_width": cam.width, "image_height": cam.height}

    def check(entries, *words):
        path = _fs_write(tmp_path / "bad.yml", entries)
        with pytest.raises(ValueError) as err:
            import_opencv_yaml(path)
        msg = str(err.value)
        assert msg.startswith(str(path)), msg
        for w in words:
            assert w in msg, msg

    check({k: v for k, v in base.items() if k != "camera_matrix"}, "camera_matrix", "K")
    check({k: v for k, v in base.items() if k != "translation"}, "translation", "tvec")
    check({k: v for k, v in base.items() if k != "image_height"}, "image_height")
    check({**base, "camera_matrix": np.eye(2)}, "camera_matrix", "3 x 3")
    check({**base, "distortion_coefficients": np.array([0.1, 0, 0, 0, 0, 0.5, 0, 0])},
          "distortion_coefficients", "rational")
    check({**base, "distortion_coefficients": np.array([0.1, 0.2, 0.3])}, "distortion_coefficients")
    check({**base, "rotation": np.eye(2)}, "rotation", "Rodrigues")
    check({**base, "rotation": np.diag([1.0, 1.0, -1.0])}, "rotation matrix")
    check({**base, "image_width": -3}, "image_width", "positive")
    with pytest.raises(FileNotFoundError, match="missing.yml"):
        import_opencv_yaml(tmp_path / "missing.yml")
    junk = tmp_path / "junk.yml"
    junk.write_text("this: [is not: opencv\n")
    with pytest.raises(ValueError, match="junk.yml"):
        import_opencv_yaml(junk)


# --------------------------------------------------------------------------- rigs
def test_humaneva_rig_geometry():
    cams = humaneva_rig()
    assert [c.name for c in cams] == ["C1", "C2", "C3", "C4"] and HUMANEVA_FPS == 60.0
    for c in cams:
        assert (c.width, c.height) == (656, 490)
        centre = c.centre
        assert math.isclose(np.hypot(*centre[:2]), 4.5) and 2.0 <= centre[2] <= 2.5
        hfov = 2 * math.degrees(math.atan(c.width / 2 / c.K[0, 0]))
        assert 50 <= hfov <= 60.0001
        assert -0.2 <= c.dist[0] <= -0.1
        uv, z = c.project(np.array([0.0, 0.0, 1.0]))      # looks at the centre, 1 m up
        assert z > 0 and np.allclose(uv, [(c.width - 1) / 2, (c.height - 1) / 2], atol=1e-6)
        # image up is world up: a point above the target is higher in the image
        uv2, _ = c.project(np.array([0.0, 0.0, 1.5]))
        assert uv2[1] < uv[1]


def test_rig_covers_the_capture_area():
    cov = coverage(humaneva_rig())
    assert cov.min() >= 2                  # every point of the 4 x 4 m area seen whole by >= 2 cameras
    assert (cov >= 3).mean() > 0.7
    assert cov[cov.shape[0] // 2, cov.shape[1] // 2] == 4


def test_rig_from_spec_variants():
    cams = rig_from_spec({"n_cameras": 3, "width": 320, "height": 240, "mount_height_m": 2.0, "radius_m": 4.0})
    assert len(cams) == 3 and cams[0].width == 320
    assert all(math.isclose(c.centre[2], 2.0) for c in cams)
    moved = humaneva_rig(centre_xy=(1.0, -2.0))
    assert np.allclose(moved[0].centre[:2], [5.5, -2.0])
    assert RigSpec.from_dict(RigSpec().to_dict()) == RigSpec()


@pytest.mark.parametrize("kw, words", [
    ({"width": 0}, "width"),
    ({"height": -490}, "height"),
    ({"n_cameras": 0}, "n_cameras"),
    ({"hfov_deg": 0.0}, "hfov_deg"),
    ({"hfov_deg": 180.0}, "hfov_deg"),
    ({"radius_m": 1.5}, "inside"),
    ({"radius_m": -4.0}, "radius_m"),
    ({"mount_height_m": 0.0}, "mount_height_m"),
    ({"k1": 3.0}, "k1"),
    ({"k1": -0.3}, "folds over"),
    ({"centre_xy": (1.0,)}, "centre_xy"),
])
def test_rig_rejects_impossible_cameras(kw, words):
    with pytest.raises(ValueError, match=words):
        humaneva_rig(**kw)


def test_rig_spec_errors_name_source_and_key():
    with pytest.raises(ValueError, match=r"scene.toml: rig.colour: unknown key"):
        RigSpec.from_dict({"colour": 1}, source="scene.toml: rig")
    with pytest.raises(ValueError, match=r"scene.toml: rig.width"):
        RigSpec.from_dict({"width": "wide"}, source="scene.toml: rig")


def test_check_rig_rejects_cameras_that_cannot_see_the_target():
    R, t = look_at([4.0, 0.0, 2.0], [8.0, 0.0, 1.0])   # looking away from the centre
    away = Camera("away", K=[[500, 0, 320], [0, 500, 240], [0, 0, 1]], dist=np.zeros(5), R=R, t=t,
                  width=640, height=480)
    with pytest.raises(ValueError, match="away.*behind"):
        check_rig([away], [0.0, 0.0, 1.0])
    R, t = look_at([4.0, 0.0, 2.0], [0.0, 3.0, 1.0])   # target far outside the 640 x 480 image
    aside = Camera("aside", K=[[2000, 0, 320], [0, 2000, 240], [0, 0, 1]], dist=np.zeros(5), R=R, t=t,
                   width=640, height=480)
    with pytest.raises(ValueError, match="aside.*does not see"):
        check_rig([aside], [0.0, 0.0, 1.0])
