"""Tests for bpfsim.seqio: MCAP sequence files written atomically and read back exactly."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bpfsim.seqio import (SOFTWARE, JsonDecoderFactory, SequenceWriter, encode_frame, read_frame,
                          read_sequence)

F, C, H, W = 4, 2, 30, 40


@pytest.fixture(scope="module")
def body():
    from bpfsim.bodyfit import fit_body_model
    from bpfsim.mocap import load_clip

    root = Path(__file__).resolve().parents[2]
    return fit_body_model(load_clip(root / "scenes" / "cmu" / "16_15.amc").slice(2, 60))


@pytest.fixture
def cameras():
    from tracker.camera import Camera, look_at

    cams = []
    for i, eye in enumerate(([4.0, 0.0, 2.0], [0.0, -4.0, 2.4])):
        R, t = look_at(eye, [0.0, 0.0, 1.0])
        K = np.array([[50.0, 0.0, (W - 1) / 2], [0.0, 50.0, (H - 1) / 2], [0.0, 0.0, 1.0]])
        cams.append(Camera(f"C{i + 1}", K, np.array([-0.1, 0.01, 0.0, 0.0, 0.0]), R, t, W, H))
    return cams


@pytest.fixture
def content():
    rng = np.random.default_rng(7)
    return dict(images=rng.integers(0, 256, (F, C, H, W, 3), dtype=np.uint8),
                sils=np.where(rng.random((F, C, H, W)) > 0.5, 255, 0).astype(np.uint8),
                edges=rng.integers(0, 256, (F, C, H, W), dtype=np.uint8),
                config=rng.normal(size=(F, 31)), joints=rng.normal(size=(F, 15, 3)),
                labels=["walk", "walk", "jog", "jog"])


def write(path, body, cameras, c, frames=F):
    with SequenceWriter(path, scene_toml='name = "t"\n', scene={"name": "t", "seed": 1}, body=body,
                        cameras=cameras, fps=60.0) as w:
        for f in range(frames):
            w.write_frame(f, encode_frame(c["images"][f], c["sils"][f], c["edges"][f]), c["config"][f],
                          c["joints"][f], c["labels"][f])
    return path


def test_round_trip_exact(tmp_path, body, cameras, content):
    path = write(tmp_path / "s.mcap", body, cameras, content)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.mcap"]
    seq = read_sequence(path, load_images=True, threads=2)
    assert seq.n_frames == F and seq.n_cameras == C and seq.fps == 60.0
    assert seq.labels == content["labels"] and seq.software == SOFTWARE == "bpf 0.1.0"
    np.testing.assert_array_equal(seq.gt_config, content["config"])
    np.testing.assert_array_equal(seq.gt_joints, content["joints"])
    np.testing.assert_array_equal(seq.silhouettes, content["sils"])
    np.testing.assert_array_equal(seq.edges, content["edges"])
    np.testing.assert_array_equal(seq.images, content["images"])
    assert seq.scene == {"name": "t", "seed": 1} and seq.scene_toml == 'name = "t"\n'
    assert seq.body.to_dict() == body.to_dict()
    for a, b in zip(seq.cameras, cameras):
        assert a.to_dict() == b.to_dict()
    assert read_sequence(path).images is None


def test_foxglove_readable(tmp_path, body, cameras, content):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
    from scipy.spatial.transform import Rotation

    path = write(tmp_path / "s.mcap", body, cameras, content)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), JsonDecoderFactory()])
        summary = reader.get_summary()
        topics = {ch.topic: (summary.schemas[ch.schema_id], ch.message_encoding) for ch in summary.channels.values()}
        assert topics["/cam0/image"][0].name == "foxglove.CompressedImage"
        assert topics["/cam1/calibration"][0].name == "foxglove.CameraCalibration"
        assert topics["/tf"][0].name == "foxglove.FrameTransforms"
        assert topics["/gt/config"][0].encoding == "jsonschema" and topics["/gt/config"][1] == "json"
        assert json.loads(topics["/gt/joints"][0].data)["type"] == "object"
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert set(meta) >= {"scene", "body_model", "cameras", "sequence"}
        assert json.loads(meta["sequence"]["labels"]) == content["labels"]
        assert meta["sequence"]["frame_count"] == str(F) and meta["sequence"]["software"] == "bpf 0.1.0"
        msgs = list(reader.iter_decoded_messages(topics=["/cam1/calibration", "/tf", "/cam0/silhouette",
                                                         "/gt/activity"]))
    cal = [d for _, ch, _, d in msgs if ch.topic == "/cam1/calibration"][0]
    cam = cameras[1]
    assert (cal.width, cal.height, cal.frame_id, cal.distortion_model) == (W, H, "cam1", "plumb_bob")
    np.testing.assert_allclose(np.reshape(cal.K, (3, 3)), cam.K)
    np.testing.assert_allclose(np.reshape(cal.P, (3, 4)), np.hstack([cam.K, np.zeros((3, 1))]))
    np.testing.assert_allclose(np.reshape(cal.R, (3, 3)), np.eye(3))
    np.testing.assert_allclose(cal.D, cam.dist)
    tfs = [d for _, ch, _, d in msgs if ch.topic == "/tf"][0]
    tf = {t.child_frame_id: t for t in tfs.transforms}["cam1"]
    assert tf.parent_frame_id == "world"
    # child (camera) frame -> world: X_world = R_tf @ X_cam + t_tf
    R_tf = Rotation.from_quat([tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w]).as_matrix()
    t_tf = np.array([tf.translation.x, tf.translation.y, tf.translation.z])
    X = np.array([0.3, -0.2, 1.1])
    np.testing.assert_allclose(R_tf @ (cam.R @ X + cam.t) + t_tf, X, atol=1e-9)
    sil = [(m, d) for _, ch, m, d in msgs if ch.topic == "/cam0/silhouette"]
    assert [m.log_time for m, _ in sil] == [round(f / 60.0 * 1e9) for f in range(F)]
    assert all(d.format == "png" and d.frame_id == "cam0" for _, d in sil)
    assert [d["label"] for _, ch, _, d in msgs if ch.topic == "/gt/activity"] == content["labels"]


def test_read_frame(tmp_path, body, cameras, content):
    path = write(tmp_path / "s.mcap", body, cameras, content)
    fr = read_frame(path, 2)
    assert fr.index == 2 and fr.label == "jog"
    np.testing.assert_array_equal(fr.images, content["images"][2])
    np.testing.assert_array_equal(fr.silhouettes, content["sils"][2])
    np.testing.assert_array_equal(fr.gt_joints, content["joints"][2])
    with pytest.raises(ValueError, match=r"frame must be in 0\.\.3"):
        read_frame(path, 4)


def test_exception_leaves_no_file(tmp_path, body, cameras, content):
    with pytest.raises(RuntimeError):
        with SequenceWriter(tmp_path / "s.mcap", scene_toml="", scene={}, body=body, cameras=cameras,
                            fps=60.0) as w:
            w.write_frame(0, encode_frame(content["images"][0], content["sils"][0], content["edges"][0]),
                          content["config"][0], content["joints"][0], "walk")
            raise RuntimeError("renderer died")
    assert list(tmp_path.iterdir()) == []


def test_writer_checks(tmp_path, body, cameras, content):
    enc = encode_frame(content["images"][0], content["sils"][0], content["edges"][0])
    with pytest.raises(ValueError, match="in order"):
        with SequenceWriter(tmp_path / "s.mcap", scene_toml="", scene={}, body=body, cameras=cameras, fps=60) as w:
            w.write_frame(1, enc, content["config"][0], content["joints"][0], "walk")
    with pytest.raises(ValueError, match="2 cameras"):
        with SequenceWriter(tmp_path / "s.mcap", scene_toml="", scene={}, body=body, cameras=cameras, fps=60) as w:
            w.write_frame(0, encode_frame(content["images"][0][:1], content["sils"][0][:1], content["edges"][0][:1]),
                          content["config"][0], content["joints"][0], "walk")
    assert list(tmp_path.iterdir()) == []


def test_read_errors_name_the_file(tmp_path, body, cameras, content):
    bad = tmp_path / "notes.mcap"
    bad.write_text("hello, this is not an MCAP file\n")
    with pytest.raises(ValueError, match=f"{bad}: not an MCAP"):
        read_sequence(bad)
    good = write(tmp_path / "s.mcap", body, cameras, content)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ValueError, match=f"{cut}: truncated"):
        read_sequence(cut)
    with pytest.raises(FileNotFoundError, match="nothing.mcap"):
        read_sequence(tmp_path / "nothing.mcap")


def test_missing_channel(tmp_path, body, cameras, content):
    from mcap.writer import CompressionType, Writer

    path = tmp_path / "partial.mcap"
    with open(path, "wb") as f:  # a sequence without /gt/joints
        w = Writer(f, compression=CompressionType.NONE)
        w.start()
        sid = w.register_schema("bpf.GtConfig", "jsonschema", b"{}")
        w.register_channel("/gt/config", "json", sid)
        w.add_metadata("scene", {"toml": "", "json": "{}"})
        w.add_metadata("body_model", {"json": json.dumps(body.to_dict())})
        w.add_metadata("cameras", {"json": json.dumps([c.to_dict() for c in cameras])})
        w.add_metadata("sequence", {"fps": "60.0", "frame_count": "0", "labels": "[]"})
        w.finish()
    with pytest.raises(ValueError, match=f"{path}: missing channel.*/gt/joints"):
        read_sequence(path)
