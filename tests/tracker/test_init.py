"""The evidence-only start (tracker/init.py) on the first frames of the shipped scenes.

Real data: the first 16 frames (0.25 s, what the heading needs) of scenes/walk-s16.toml
and scenes/combo-s16.toml, rendered once per module.  combo-s16's first frame is the
hard one: the person stands in a corner of the capture area, half outside two of the
four images.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import SCENES

HEAD_FRAMES = 16


@pytest.fixture(scope="module", params=["walk-s16", "combo-s16"])
def head(request, tmp_path_factory):
    """(sequence, evidences) of the first HEAD_FRAMES frames of a shipped scene."""
    from bpfsim.generate import generate
    from bpfsim.render.pyrender_backend import osmesa_library_available
    from bpfsim.scene import load_scene
    from bpfsim.seqio import read_sequence
    from tracker.weighting import Evidence

    ok, why = osmesa_library_available()
    if not ok:
        pytest.skip(why)
    path = tmp_path_factory.mktemp("init") / f"{request.param}.mcap"
    generate(load_scene(SCENES / f"{request.param}.toml"), path, frames=HEAD_FRAMES)
    seq = read_sequence(path)
    return seq, [Evidence(seq.cameras, seq.silhouettes[t], seq.edges[t]) for t in range(HEAD_FRAMES)]


def test_hull_finds_the_person_and_nobody_in_an_empty_frame(head):
    from tracker.init import locate
    from tracker.weighting import Evidence

    seq, evs = head
    hull = locate(evs[0])
    # measured: 4 mm (walk-s16), 110 mm (combo-s16: only two cameras see all of the person)
    assert np.linalg.norm(hull.xy - seq.gt_config[0, :2]) < 0.15
    # the hull's top is the top of the head (measured within 15 mm)
    from tracker.body import JOINTS, joint_centres

    head_z = joint_centres(seq.body, seq.gt_config[0])[0, JOINTS.index("head"), 2]
    assert abs(hull.top_m - head_z) < 0.03
    empty = Evidence(seq.cameras, np.zeros_like(seq.silhouettes[0]), seq.edges[0])
    assert locate(empty) is None


def test_auto_start_places_the_root_within_100_mm(head):
    """The issue's requirement: ``auto`` places the root within 100 mm of the truth on frame 0
    (measured 7-49 mm over seeds 0-4 with the neutral bank of plain APF)."""
    from tracker.init import auto_start

    seq, evs = head
    for seed in (0, 1):
        r = auto_start(seq.body, evs, np.random.default_rng(seed))
        assert np.linalg.norm(r.estimate[:2] - seq.gt_config[0, :2]) < 0.100
        assert abs(r.estimate[2] - seq.gt_config[0, 2]) < 0.06          # pelvis height, m
        # the heading comes from the motion of the first 0.25 s (measured within 0.06 rad)
        assert r.yaw_prior is not None and abs(r.yaw_prior - seq.gt_config[0, 3]) < 0.15
        assert r.seconds > 0 and r.evaluations == 400 * 24


def test_auto_start_is_deterministic_and_refuses_no_frames(head):
    from tracker.init import auto_start

    seq, evs = head
    a = auto_start(seq.body, evs[:3], np.random.default_rng(7))
    b = auto_start(seq.body, evs[:3], np.random.default_rng(7))
    np.testing.assert_array_equal(a.estimate, b.estimate)
    with pytest.raises(ValueError, match="at least one frame"):
        auto_start(seq.body, [], np.random.default_rng(0))


def test_heading_from_motion():
    from tracker.init import heading_from_motion

    t = np.arange(15)[:, None]
    assert heading_from_motion(0.02 * t * np.array([[0.0, 1.0]])) == pytest.approx(np.pi / 2)
    assert heading_from_motion(0.001 * t * np.array([[1.0, 1.0]])) is None      # standing still
