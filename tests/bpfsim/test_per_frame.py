"""Per-frame work outside the filter step, made cheaper, gives what it gave: the run file's cone
orientations (closed-form shortest arc) are scipy's ``Rotation.align_vectors`` to float precision,
a cone scene from precomputed segments equals the one computed from the configuration, and the
health monitor's foreground counts are the per-camera counts of silhouette pixels >= 128."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from bpfsim.runlog import ESTIMATE_RGBA, cone_scene, shortest_arc_z
from tests.conftest import standing_body


def test_shortest_arc_is_align_vectors():
    rng = np.random.default_rng(0)
    d = rng.normal(size=(500, 3))
    d = np.concatenate([d, [[0, 0, 1.0], [0, 0, -1.0], [1e-9, 0, -1.0], [1.0, 0, 0], [0, -1.0, 1e-12]]])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    q = shortest_arc_z(d)
    z = np.array([0.0, 0.0, 1.0])
    old = np.array([Rotation.align_vectors([v], [z])[0].as_quat() for v in d])
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    assert np.allclose(Rotation.from_quat(q).apply(z), d, atol=1e-9)      # +z turned onto d
    assert np.abs(q - old).max() < 1e-9                                    # and the same quaternion, same sign


def test_cone_scene_from_segments_equals_the_one_from_the_configuration():
    from tracker import body as B

    model, x = standing_body(swing=True)
    pose = B.forward(model, x)
    a = cone_scene(model, x, "estimate", ESTIMATE_RGBA, 123)
    b = cone_scene(model, x, "estimate", ESTIMATE_RGBA, 123, pose=(pose.start[0], pose.end[0]))
    assert a.SerializeToString() == b.SerializeToString()
    assert len(a.cylinders) == len(B.SEGMENTS)
    c = a.cylinders[2]
    q = [c.pose.orientation.x, c.pose.orientation.y, c.pose.orientation.z, c.pose.orientation.w]
    axis = Rotation.from_quat(q).apply([0, 0, 1.0])
    seg = pose.end[0, 2] - pose.start[0, 2]
    assert np.allclose(axis, seg / np.linalg.norm(seg)) and np.isclose(c.size.z, np.linalg.norm(seg))


def test_foreground_counts_are_per_camera_pixel_counts():
    from tracker.camera import Camera, look_at
    from tracker.health import HealthMonitor, foreground_counts
    from tracker.weighting import Evidence

    rng = np.random.default_rng(3)
    K = np.array([[50.0, 0, 20], [0, 50.0, 15], [0, 0, 1]])
    cams = [Camera(f"C{i}", K, np.zeros(5), *look_at([4.0 * (i + 1), 0, 1], [0, 0, 1]), 40, 30) for i in range(3)]
    sil = rng.integers(120, 136, (3, 30, 40)).astype(np.uint8)           # around the 128 threshold
    ev = Evidence(cams, sil, np.zeros_like(sil))
    expect = np.count_nonzero(sil.reshape(3, -1) >= 128, axis=1)
    assert np.array_equal(foreground_counts(ev), expect)
    mon = HealthMonitor(60.0)
    mon.start(ev)
    present, share = mon.presence(ev)
    assert present and share == 1.0 and np.array_equal(mon.fg_level, np.maximum(expect, 1.0))
