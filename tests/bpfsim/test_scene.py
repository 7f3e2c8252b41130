"""Tests for bpfsim.scene (TOML scenes) and bpfsim.mocap.splice, on the shipped scenes and CMU data."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bpfsim.mocap import first_clean_frame, load_clip
from bpfsim.mocap.splice import SplicedClip, heading, splice
from bpfsim.scene import (SceneError, build_cameras, build_motion, load_scene, parse_scene, scale_camera)

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "scenes"
CMU = SCENES / "cmu"

MINIMAL = f'''
name = "t"
seed = 3
[[clip]]
path = "{(CMU / '16_15.amc').as_posix()}"
activity = "walk"
'''


def scene_text(extra: str = "", clips: str | None = None) -> str:
    return (MINIMAL if clips is None else 'name = "t"\nseed = 3\n' + clips) + extra


def error_of(text: str, tmp_path: Path, name: str = "x.toml") -> str:
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(SceneError) as err:
        load_scene(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: "), msg
    return msg


@pytest.fixture(scope="module")
def clips60():
    out = {}
    for n in ("16_15", "16_35", "16_36"):
        c = load_clip(CMU / f"{n}.amc")
        out[n] = c.slice(first_clean_frame(c), None).resample(60.0)
    return out


@pytest.fixture(scope="module")
def combo():
    spec = load_scene(SCENES / "combo-s16.toml")
    return spec, build_motion(spec)


# --------------------------------------------------------------------- parsing
def test_shipped_scenes_parse():
    walk = load_scene(SCENES / "walk-s16.toml")
    assert walk.name == "walk-s16" and walk.fps == 60.0 and len(walk.clips) == 1
    assert walk.clips[0].activity == "walk" and walk.clips[0].start is None
    assert (walk.rig.preset, walk.rig.width, walk.rig.height, walk.rig.cameras) == ("humaneva", 656, 490, 4)
    assert walk.render.backend == "pyrender"
    combo = load_scene(SCENES / "combo-s16.toml")
    assert [c.activity for c in combo.clips] == ["walk", "jog", "jog"]
    assert combo.splice.blend_frames == 10
    regress = load_scene(SCENES / "regress-s16.toml")
    assert (regress.rig.width, regress.rig.height) == (328, 245)
    deg = load_scene(SCENES / "walk-s16-degraded.toml")           # walk-s16 through imperfect cameras
    assert deg.clips == walk.clips and deg.placement == walk.placement and deg.seed == walk.seed
    assert deg.degradations.active and deg.degradations.noise_sigma > 0 and deg.degradations.shadow
    assert deg.evidence.pre_blur > 0 and deg.render.image_format == "jpeg"
    d = combo.to_dict()
    assert d["clips"][1]["path"] == "cmu/16_35.amc" and d["seed"] == combo.seed
    assert isinstance(combo.rng(), np.random.Generator)
    assert combo.rng().random() == combo.rng().random()


def test_defaults(tmp_path):
    p = tmp_path / "x.toml"
    p.write_text(MINIMAL)
    s = load_scene(p)
    assert s.fps == 60.0 and s.splice.blend_frames == 0 and s.render.backend == "pyrender"
    assert (s.rig.preset, s.rig.width, s.rig.height, s.rig.cameras) == ("humaneva", 656, 490, 4)
    assert not s.degradations.active and not s.placement.centre and s.placement.heading_deg is None


@pytest.mark.parametrize("extra, key", [
    ("[rig]\ncolour = 'red'\n", "rig.colour"),
    ("[render]\nbackend = 'fake'\nsamples = 4\n", "render.samples"),
    ("[splice]\nblend = 3\n", "splice.blend"),
    ("[degradations]\nnoise = 2.0\n", "degradations.noise"),
    ("[placement]\ncenter = true\n", "placement.center"),
])
def test_unknown_key_names_file_and_key(tmp_path, extra, key):
    msg = error_of(scene_text(extra), tmp_path)
    assert f"unknown key '{key}'" in msg


def test_unknown_top_level_key(tmp_path):
    assert "unknown key 'colour'" in error_of("colour = 1\n" + MINIMAL, tmp_path)


def test_unknown_clip_key(tmp_path):
    clips = (f'[[clip]]\npath = "{(CMU / "16_15.amc").as_posix()}"\nactivity = "walk"\n'
             f'[[clip]]\npath = "{(CMU / "16_35.amc").as_posix()}"\nactivity = "jog"\nspeed = 2\n')
    assert "unknown key 'clip[1].speed'" in error_of(scene_text(clips=clips), tmp_path)


def test_missing_clip_file_names_file_and_key(tmp_path):
    (tmp_path / "cmu").mkdir()
    clips = (f'[[clip]]\npath = "{(CMU / "16_15.amc").as_posix()}"\nactivity = "walk"\n'
             '[[clip]]\npath = "cmu/16_99.amc"\nactivity = "jog"\n')
    msg = error_of(scene_text(clips=clips), tmp_path, "scene.toml")
    assert "clip[1].path" in msg and "16_99.amc" in msg


def test_relative_clip_path_resolves_against_scene_file(tmp_path):
    # the shipped scenes use paths relative to their folder; a copy elsewhere does not find them
    text = (SCENES / "walk-s16.toml").read_text()
    msg = error_of(text, tmp_path, "walk.toml")
    assert "clip[0].path" in msg and "cmu/16_15.amc" in msg


@pytest.mark.parametrize("extra, key", [
    ("[rig]\nwidth = 0\nheight = 490\n", "rig.width"),
    ("[rig]\nwidth = 656\nheight = -4\n", "rig.height"),
    ("[rig]\nwidth = 656\n", "rig.height"),
    ("[rig]\ncameras = 0\n", "rig.cameras"),
    ("[rig]\ncameras = 5\n", "rig.cameras"),
    ("[rig]\ncameras = 2.5\n", "rig.cameras"),
    ("[rig]\nwidth = 656\nheight = 100\n", "rig.width"),
    ("[rig]\npreset = 'vicon'\n", "rig.preset"),
    ("[rig]\ncalibration = 'nowhere.json'\n", "rig.calibration"),
    ("[degradations]\ndrop_cameras = ['C9']\n", "degradations.drop_cameras"),
    ("[degradations]\ndrop_random = 4\n", "degradations.drop_random"),
    ("[rig]\nhfov_deg = 200.0\n", "rig.hfov_deg"),
    ("[rig]\nhfov_deg = 'wide'\n", "rig.hfov_deg"),
    ("[rig]\nk1 = 0.9\n", "rig.k1"),
    ("[rig]\ncentre_xy = [1.0]\n", "rig.centre_xy"),
    ("[rig]\nn_cameras = 0\n", "rig.n_cameras"),
    ("[rig]\nradius_m = 1.0\n", "rig.radius_m"),             # cameras inside the capture area
    ("[rig]\nn_cameras = 3\ncameras = 4\n", "rig.cameras"),
])
def test_impossible_camera_names_key(tmp_path, extra, key):
    msg = error_of(scene_text(extra), tmp_path)
    assert f": {key}: " in msg, msg


def test_calibration_rig(tmp_path):
    from bpfsim.calib import save_calibration
    from bpfsim.rig import humaneva_rig

    save_calibration(humaneva_rig()[:2], tmp_path / "calib.json")
    msg = error_of(scene_text("[rig]\ncalibration = 'calib.json'\ncameras = 3\n"), tmp_path)
    assert ": rig.cameras: " in msg and "1..2" in msg
    p = tmp_path / "ok.toml"
    p.write_text(scene_text("[rig]\ncalibration = 'calib.json'\nwidth = 328\nheight = 245\n"))
    spec = load_scene(p)
    assert spec.rig.calibration == tmp_path / "calib.json" and spec.rig.cameras == 2
    cams = build_cameras(spec.rig)
    ref = humaneva_rig(width=328, height=245)[:2]
    for c, r in zip(cams, ref):  # scaling a calibration = building the preset at that size
        assert (c.width, c.height) == (328, 245)
        np.testing.assert_allclose(c.K, r.K, atol=1e-9)
        np.testing.assert_array_equal(c.R, r.R)


def test_preset_geometry_from_the_scene(tmp_path):
    """[rig] keys of bpfsim.rig.RigSpec reshape the preset: here a wider, higher ring of 6 cameras."""
    from bpfsim.rig import RigSpec, humaneva_rig

    p = tmp_path / "six.toml"
    p.write_text(scene_text("[rig]\nn_cameras = 6\nradius_m = 5.5\nmount_height_m = 3.0\nhfov_deg = 50.0\n"
                            "width = 328\nheight = 245\ncameras = 5\n"))
    spec = load_scene(p)
    assert spec.rig.geometry == {"n_cameras": 6, "radius_m": 5.5, "mount_height_m": 3.0, "hfov_deg": 50.0}
    cams = build_cameras(spec.rig)
    assert [c.name for c in cams] == ["C1", "C2", "C3", "C4", "C5"]
    f = RigSpec(width=328, height=245, hfov_deg=50.0).focal_px
    for c in cams:
        np.testing.assert_allclose(c.K[0, 0], f)
        np.testing.assert_allclose(np.hypot(*c.centre[:2]), 5.5)
        np.testing.assert_allclose(c.centre[2], 3.0)
    assert spec.to_dict()["rig"]["geometry"]["hfov_deg"] == 50.0      # recorded in the sequence
    # no geometry: exactly the preset
    plain = load_scene(SCENES / "walk-s16.toml")
    assert plain.rig.geometry == {}
    np.testing.assert_array_equal(build_cameras(plain.rig)[0].K, humaneva_rig()[0].K)
    # a calibration file fixes its cameras: geometry keys are refused
    from bpfsim.calib import save_calibration

    save_calibration(humaneva_rig()[:2], tmp_path / "calib.json")
    msg = error_of(scene_text("[rig]\ncalibration = 'calib.json'\nhfov_deg = 50.0\n"), tmp_path)
    assert ": rig.hfov_deg: " in msg and "calibration file" in msg


def test_scale_camera_keeps_projection():
    from bpfsim.rig import humaneva_rig

    cam = humaneva_rig()[0]
    half = scale_camera(cam, 328, 245)
    X = np.array([[0.3, -0.2, 1.0], [0.0, 0.0, 0.1]])
    uv, _ = cam.project(X)
    uv2, _ = half.project(X)
    np.testing.assert_allclose((uv2 + 0.5), (uv + 0.5) * 0.5, atol=1e-9)


@pytest.mark.parametrize("extra, key", [
    ("[splice]\nblend_frames = -1\n", "splice.blend_frames"),
    ("[render]\nbackend = 'vulkan'\n", "render.backend"),
    ("[placement]\ncentre = 1\n", "placement.centre"),
    ("[degradations]\nnoise_sigma = -1.0\n", "degradations.noise_sigma"),
    ("[degradations]\nholes = 1.5\n", "degradations.holes"),
])
def test_bad_value_names_key(tmp_path, extra, key):
    msg = error_of(scene_text(extra), tmp_path)
    assert f"{key}: " in msg, msg


def test_bad_top_level(tmp_path):
    assert ": fps: " in error_of("fps = 0\n" + MINIMAL, tmp_path)
    assert ": fps: " in error_of("fps = 'sixty'\n" + MINIMAL, tmp_path)
    assert ": seed: " in error_of('name = "t"\nseed = -1\n', tmp_path)
    assert ": name: missing" in error_of("seed = 1\n", tmp_path)
    assert ": clip: missing" in error_of('name = "t"\nseed = 1\n', tmp_path)
    assert "invalid TOML" in error_of('name = "t\n', tmp_path)
    clips = f'[[clip]]\npath = "{(CMU / "16_15.amc").as_posix()}"\n'
    assert ": clip[0].activity: missing" in error_of(scene_text(clips=clips), tmp_path)
    clips = f'[[clip]]\npath = "{(CMU / "16_15.amc").as_posix()}"\nactivity = "walk"\nstart = 50\nstop = 40\n'
    assert ": clip[0].stop: " in error_of(scene_text(clips=clips), tmp_path)


def test_frame_range_checked_against_clip(tmp_path):
    clips = f'[[clip]]\npath = "{(CMU / "16_15.amc").as_posix()}"\nactivity = "walk"\nstop = 9999\n'
    spec = parse_scene(scene_text(clips=clips), tmp_path / "x.toml")
    with pytest.raises(SceneError, match=re.escape(f"{tmp_path / 'x.toml'}: clip[0].stop: ")):
        build_motion(spec)


def test_degradations_table(tmp_path):
    p = tmp_path / "x.toml"
    p.write_text(scene_text("[degradations]\nnoise_sigma = 2\nshadow = true\ndrop_cameras = ['C2']\n"
                            "[degradations.occluder]\ncentre_xy = [1.0, 0.5]\nheight_m = 1.5\n"))
    deg = load_scene(p).degradations
    assert deg.noise_sigma == 2.0 and deg.shadow and deg.drop_cameras == ("C2",)
    assert deg.occluder.centre_xy == (1.0, 0.5) and deg.occluder.height_m == 1.5


# ---------------------------------------------------------------------- motion
def test_walk_scene_motion():
    spec = load_scene(SCENES / "walk-s16.toml")
    m = build_motion(spec)
    assert m.n_frames == 235  # 471 frames at 120 Hz, 2 glitch frames dropped, at 60 Hz
    assert m.configs.shape == (235, 31) and m.joints.shape == (235, 15, 3)
    assert set(m.labels) == {"walk"}
    assert m.source_frame[0] == 3 and m.source_frame[-1] == 471
    # placed: centred on the rig, travelling along +45 degrees
    path = m.joints[:, 0, :2]
    np.testing.assert_allclose((path.min(0) + path.max(0)) / 2, 0.0, atol=1e-9)
    d = path[-1] - path[0]
    assert abs(np.degrees(np.arctan2(d[1], d[0])) - 45.0) < 1e-6


def test_combo_labels(combo):
    spec, m = combo
    labels = np.array(m.labels)
    assert (labels == "jog").sum() >= 80
    assert (labels == "walk").sum() >= 60
    # walk first, then jog only; the label changes once, where the first blend begins
    change = np.flatnonzero(labels[1:] != labels[:-1])
    assert change.size == 1 and labels[0] == "walk" and labels[-1] == "jog"
    first_jog = change[0] + 1
    assert m.clip.blend_weight[first_jog] < 0.5 and m.source_clip[first_jog] == 1
    assert np.all(m.clip.blend_weight[first_jog:first_jog + 10] < 1.0)
    assert list(np.unique(m.source_clip)) == [0, 1, 2]
    # source frames follow the [[clip]] ranges
    assert m.source_frame[0] == spec.clips[0].start
    assert m.source_frame[m.source_clip == 1][0] == spec.clips[1].start


def _transitions(m):
    return np.flatnonzero(np.diff(m.source_clip) != 0) + 1


def test_splice_continuity(combo):
    _, m = combo
    pelvis = m.joints[:, 0]
    step = np.linalg.norm(np.diff(pelvis, axis=0), axis=1)
    inside = np.ones(step.size, bool)
    for t in _transitions(m):
        inside[max(0, t - 2):t + 12] = False
    # jogging at ~2.8 m/s moves the pelvis ~5 cm per 60 Hz frame; no extra jump at a splice
    assert step.max() < 0.065, step.max()
    assert step[~inside].max() <= step[inside].max() + 0.01
    # every joint: nothing faster than a limb can move
    speed = np.linalg.norm(np.diff(m.joints, axis=0), axis=2) * m.fps
    assert speed.max() < 15.0
    # heading continues: direction of travel over half a second either side of each transition
    for t in _transitions(m):
        before = pelvis[t] - pelvis[t - 30]
        after = pelvis[min(t + 40, m.n_frames - 1)] - pelvis[t + 10]
        cosang = before[:2] @ after[:2] / np.linalg.norm(before[:2]) / np.linalg.norm(after[:2])
        assert np.degrees(np.arccos(min(1.0, cosang))) < 8.0
    # heights are each clip's own: the pelvis stays at standing height
    assert 0.8 < pelvis[:, 2].min() and pelvis[:, 2].max() < 1.15


def test_splice_turns_next_clip_to_continue_heading(clips60):
    walk, jog = clips60["16_15"], clips60["16_35"]
    turn = Rotation.from_rotvec([0.0, np.radians(70.0), 0.0])
    rot = jog.rotations.copy()
    rot[:, 0] = (turn * Rotation.from_quat(rot[:, 0])).as_quat()
    turned = type(jog)(jog.names, jog.parents, jog.offsets, rot, turn.apply(np.array(jog.root_translation)) + [5.0, 0.0, -3.0],
                       jog.fps, source="turned")
    out = splice([walk, turned], 0)
    assert out.n_frames == walk.n_frames + turned.n_frames
    h_walk = heading(walk, "end")
    h_jog = heading(out.slice(walk.n_frames, None), "start")
    assert np.degrees(np.arccos(np.clip(h_walk @ h_jog, -1, 1))) < 1.0
    tr = out.root_translation
    # without a blend only the height may jump (each clip keeps its own); horizontally it is one jog step
    jump = np.linalg.norm((tr[walk.n_frames] - tr[walk.n_frames - 1])[[0, 2]])
    assert jump < 0.06
    # its own height
    np.testing.assert_allclose(tr[walk.n_frames:, 1], jog.root_translation[:, 1])
    # the first clip is untouched
    np.testing.assert_array_equal(tr[:walk.n_frames], walk.root_translation)


def test_splice_of_a_cut_clip_is_the_clip(clips60):
    walk = clips60["16_15"]
    a, b = walk.slice(0, 120), walk.slice(120, None)
    out = splice([a, b], 0)
    assert isinstance(out, SplicedClip) and out.n_frames == walk.n_frames
    # the second piece was turned by the small difference between the measured headings
    err = np.linalg.norm(out.global_positions() - walk.global_positions(), axis=-1)
    assert err.max() < 0.1
    np.testing.assert_array_equal(out.source_clip, np.r_[np.zeros(120), np.ones(walk.n_frames - 120)])
    np.testing.assert_array_equal(out.source_row[120:], np.arange(walk.n_frames - 120))


def test_splice_blend_sources_and_length(clips60):
    walk, jog = clips60["16_15"], clips60["16_35"]
    out = splice([walk, jog], 8)
    assert out.n_frames == walk.n_frames + jog.n_frames - 8
    w = out.blend_weight[walk.n_frames - 8:walk.n_frames]
    assert np.all(np.diff(w) > 0) and 0 < w[0] < 0.1 and 0.9 < w[-1] < 1
    assert np.all(out.source_clip[walk.n_frames - 8:] == 1)
    np.testing.assert_array_equal(out.source_row[walk.n_frames - 8:], np.arange(jog.n_frames))
    # rows of the jog after the blend are the jog's own poses
    np.testing.assert_allclose(np.abs(np.sum(out.rotations[walk.n_frames:, 1:] * jog.rotations[8:, 1:], -1)), 1.0,
                               atol=1e-12)
    sub = out.slice(10, 20)
    assert isinstance(sub, SplicedClip) and list(sub.source_row) == list(range(10, 20))
    half = out.resample(30.0)
    assert half.n_frames == (out.n_frames + 1) // 2 and half.source_clip.shape == (half.n_frames,)


def test_splice_errors(clips60):
    walk, jog = clips60["16_15"], clips60["16_35"]
    with pytest.raises(ValueError, match="resample first"):
        splice([walk, load_clip(CMU / "16_35.amc")], 5)
    with pytest.raises(ValueError, match="clip 1"):
        splice([walk, jog.slice(0, 5)], 5)
    with pytest.raises(ValueError, match="blend_frames"):
        splice([walk, jog], -2)
    with pytest.raises(ValueError, match="at least one"):
        splice([], 0)
    other = load_clip(CMU / "35_01.amc").resample(60.0)
    with pytest.raises(ValueError, match="skeleton"):
        splice([walk, other], 0)


def test_docstring_example_parses():
    import bpfsim.scene as scene_module

    doc = scene_module.__doc__
    block = doc[doc.index("File format"):doc.index("Omitted optional keys")].split("::", 1)[1]
    text = "\n".join(line[4:] for line in block.splitlines())
    spec = parse_scene(text, SCENES / "example.toml")  # its clip paths resolve in scenes/
    assert spec.clips[0].asf == CMU / "16.asf" and spec.splice.blend_frames == 10
    assert spec.degradations.drop_cameras == ("C3",) and spec.degradations.occluder is not None
    m = build_motion(spec)
    assert m.source_frame[0] == 3 and m.source_frame[-1] in (198, 199)
