import json
import sys
import subprocess

import numpy as np
import pytest

from tracker import body as B
from bpfsim import bodyfit
from bpfsim.mocap import first_clean_frame, load_clip

from tests.conftest import CMU


def test_forward_shapes_and_connectivity(walk16):
    _, model, x = walk16
    pose = B.forward(model, x[:7])
    assert pose.joints.shape == (7, 15, 3)
    assert pose.start.shape == pose.end.shape == (7, 10, 3)
    # each cone's length is its segment length, in every pose
    L = np.linalg.norm(pose.end - pose.start, axis=-1)
    np.testing.assert_allclose(L, np.broadcast_to(model.lengths, L.shape), atol=1e-9)
    # single configuration works too and agrees with the batch
    np.testing.assert_allclose(B.joint_centres(model, x[3])[0], pose.joints[3])


def test_rest_pose_stands_upright_facing_x(walk16):
    _, model, _ = walk16
    j = B.joint_centres(model, np.zeros(31))[0]
    names = {n: j[i] for i, n in enumerate(B.JOINTS)}
    assert names["head"][2] > names["thorax"][2] > names["pelvis"][2] > names["lknee"][2] > names["lankle"][2]
    assert names["lhip"][1] > 0 > names["rhip"][1]          # left is +y
    assert names["lwrist"][2] < names["lelbow"][2] < names["lshoulder"][2]  # arms hang


@pytest.mark.parametrize("clip_name", ["16_15", "16_35", "35_01", "35_17", "07_01"])
def test_representation_floor_is_small(clip_name):
    clip = load_clip(CMU / f"{clip_name}.amc")
    clip = clip.slice(first_clean_frame(clip), clip.n_frames).resample(60.0)
    floor = bodyfit.representation_floor(clip)
    assert floor["mean_mm"] < 25.0
    x = bodyfit.clip_configurations(clip)
    assert B.within_limits(x).all(), "ground truth must respect the documented joint limits"
    assert not B.intersecting(bodyfit.fit_body_model(clip), x).any(), "real motion never interpenetrates"


def test_intersection_detects_crossed_legs_and_arm_through_torso(walk16):
    _, model, x = walk16
    x0 = x[10]
    crossed = x0.copy()
    crossed[23:31] = 0.0                 # legs straight down side by side ...
    crossed[24] = np.deg2rad(-30)        # ... then each thigh swung across the other
    crossed[28] = np.deg2rad(30)
    arm = x0.copy()
    arm[12] = np.deg2rad(-45)            # left upper arm adducted into the body
    arm[14] = np.deg2rad(120)            # elbow bent: forearm through the torso
    flags = B.intersecting(model, np.stack([x0, crossed, arm]))
    assert flags.tolist() == [False, True, True]


def test_body_model_round_trips_json(walk16):
    _, model, x = walk16
    m2 = B.BodyModel.from_dict(json.loads(json.dumps(model.to_dict())))
    np.testing.assert_allclose(B.joint_centres(m2, x[:3]), B.joint_centres(model, x[:3]))
    with pytest.raises(ValueError, match="unknown keys"):
        B.BodyModel.from_dict({**model.to_dict(), "colour": 1})


def test_bad_configuration_shape_is_rejected(walk16):
    _, model, _ = walk16
    with pytest.raises(ValueError, match=r"\(N, 31\)"):
        B.forward(model, np.zeros((4, 30)))


def test_tracker_never_imports_bpfsim():
    code = ("import sys, tracker.apf, tracker.weighting, tracker.body, tracker.camera, tracker.dynamics; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('bpfsim', 'pyrender', 'mcap', 'cv2')]; "
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_compiled_kinematics_and_possibility_test_match_numpy(walk16, rng):
    """tracker.body.forward_points (the fused kernel's parts) against forward / within_limits / intersecting."""
    _, model, x = walk16
    X = x[rng.integers(0, len(x), 3000)] + rng.choice([0.0, 0.05, 0.3], 3000)[:, None] * rng.standard_normal((3000, 31))
    X[:50, 3:] += 2 * np.pi * rng.integers(-2, 3, (50, 28))      # wrapped angles: same poses
    start, end, possible = B.forward_points(model, X)
    pose = B.forward(model, X)
    np.testing.assert_allclose(start, pose.start, rtol=0, atol=1e-12)
    np.testing.assert_allclose(end, pose.end, rtol=0, atol=1e-12)
    expected = B.within_limits(X) & ~B.intersecting(model, pose=pose)
    assert 0.2 < expected.mean() < 0.9                            # both kinds are well represented
    np.testing.assert_array_equal(possible, expected)
    bad = X[:3].copy()
    bad[0, 5] = np.nan                                            # NaN is never a possible angle
    bad[1, 26] = np.deg2rad(-90)                                  # knee bent backwards
    bad[2, 4] = np.deg2rad(61)                                    # torso pitched past the limit
    assert not B.forward_points(model, bad)[2].any()
