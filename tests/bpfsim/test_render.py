"""Tests for bpfsim.render (pyrender/OSMesa and fake backends), bpfsim.contact and tools/bench_render.py.

The key check is that the renderer and ``Camera.project`` agree on camera
conventions (the classic OpenGL/OpenCV flip bug): projected ground-truth joint
centres must fall inside the rendered silhouettes.  Tests that need OSMesa are
marked ``osmesa`` and skip only when the OSMesa library cannot be loaded.
"""

from __future__ import annotations

import builtins
import importlib.util
from pathlib import Path

import cv2
import numpy as np
import pytest

from bpfsim.contact import contact_sheet, contact_sheet_image
from bpfsim.render import BACKGROUND, SEGMENT_COLOURS, FakeRenderer, make_renderer, segment_transforms
from bpfsim.render.base import cone_outline_points
from bpfsim.render.pyrender_backend import frustum_mesh, osmesa_library_available
from bpfsim.rig import humaneva_rig
from tests.conftest import standing_body
from tracker.body import JOINTS, SEGMENTS, BodyModel, forward, joint_centres

ROOT = Path(__file__).resolve().parents[2]
CMU = ROOT / "scenes" / "cmu"

OSMESA_OK, OSMESA_WHY = osmesa_library_available()
#: skip only when the OSMesa library cannot be loaded (the reason names libosmesa6)
needs_osmesa = pytest.mark.skipif(not OSMESA_OK, reason=OSMESA_WHY)


@pytest.fixture(scope="module")
def walk():
    """(model, x (F, 31), source): the CMU 16_15 walk at 60 Hz, centred on the capture area."""
    try:
        from bpfsim.bodyfit import clip_configurations, fit_body_model
        from bpfsim.mocap import load_clip
    except ImportError:
        model, x = standing_body()
        xs = np.repeat(x[None], 12, axis=0)
        xs[:, 11] = np.linspace(-0.6, 0.6, 12)   # swing an arm and a leg so the poses differ
        xs[:, 23] = np.linspace(0.4, -0.4, 12)
        return model, xs, "standing"
    clip = load_clip(CMU / "16_15.amc").resample(60)
    model, x = fit_body_model(clip), clip_configurations(clip).copy()
    x[:, :2] -= 0.5 * (x[:, :2].min(axis=0) + x[:, :2].max(axis=0))
    return model, x, "16_15"


@pytest.fixture(scope="module")
def rig():
    return humaneva_rig()


@pytest.fixture(scope="module")
def gl():
    if not OSMESA_OK:
        pytest.skip(OSMESA_WHY)
    with make_renderer("pyrender") as r:
        yield r


def joints_in_silhouette(sils, cameras, joints, dilate_px: int = 2) -> tuple[int, int]:
    """(inside, in view) over (joint, camera) pairs, silhouettes dilated by ``dilate_px``."""
    k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * dilate_px + 1, 2 * dilate_px + 1))
    inside = total = 0
    for c, cam in enumerate(cameras):
        d = cv2.dilate(sils[c].astype(np.uint8), k)
        uv, z = cam.project(joints)
        for (u, v), zz in zip(np.round(uv).astype(int), z):
            if zz > 0 and 0 <= u < cam.width and 0 <= v < cam.height:
                total += 1
                inside += bool(d[v, u])
    return inside, total


def iou(a, b) -> float:
    return float((a & b).sum() / max(1, (a | b).sum()))


# --------------------------------------------------------------------------- geometry shared by backends
def test_segment_transforms_put_cones_on_their_axes(walk):
    model, xs, _ = walk
    pose = forward(model, xs[:5])
    T = segment_transforms(model, pose)
    L = model.lengths
    ends = T[..., :3, :3] @ np.array([0, 0, 1.0]) * L[:, None] + T[..., :3, 3]
    assert np.allclose(T[..., :3, 3], pose.start) and np.allclose(ends, pose.end, atol=1e-9)
    assert np.allclose(np.linalg.det(T[..., :3, :3]), 1.0)
    pts = cone_outline_points(model, T[0], 8)                     # (10, 16, 3)
    axis = (pose.end[0] - pose.start[0]) / L[:, None]
    radial = pts[:, :8] - pose.start[0][:, None]
    assert np.allclose(np.linalg.norm(radial, axis=-1), model.radii[:, :1])
    assert np.allclose(np.einsum("sqi,si->sq", radial, axis), 0.0, atol=1e-12)


def test_frustum_mesh_is_closed_with_outward_normals():
    m = frustum_mesh(0.1, 0.05, 0.4, sections=24)
    assert m.is_watertight or len(m.vertices) == 2 * 24 + 2 * 25   # caps do not share side vertices
    assert np.allclose(np.linalg.norm(m.vertex_normals, axis=1), 1.0)
    side = m.vertices[:48]
    assert np.all(np.einsum("ij,ij->i", m.vertex_normals[:48, :2], side[:, :2]) > 0)
    assert m.bounds[1][2] == pytest.approx(0.4) and m.volume > 0
    with pytest.raises(ValueError):
        frustum_mesh(0.1, 0.0, 0.4)


# --------------------------------------------------------------------------- fake renderer (no OpenGL)
def test_fake_renderer_contract_and_joints(walk, rig):
    model, xs, _ = walk
    r = FakeRenderer()
    inside = total = 0
    for x in xs[:: max(1, len(xs) // 12)]:
        out = r.render(model, x, rig, with_depth=True)
        assert out["image"].shape == (4, 490, 656, 3) and out["image"].dtype == np.uint8
        assert out["silhouette"].shape == (4, 490, 656) and out["silhouette"].dtype == bool
        assert out["depth"].dtype == np.float32
        assert np.array_equal(out["depth"] > 0, out["silhouette"])
        bg = ~out["silhouette"]
        assert np.all(out["image"][bg] == BACKGROUND)
        i, t = joints_in_silhouette(out["silhouette"], rig, joint_centres(model, x)[0])
        inside, total = inside + i, total + t
    assert total > 100 and inside / total >= 0.99


def test_fake_renderer_paints_near_over_far(rig):
    model, x = standing_body()
    ua = SEGMENTS.index("lupperarm")
    pose = forward(model, x[None])
    mid = 0.5 * (pose.start[0, ua] + pose.end[0, ua])
    cams = humaneva_rig(centre_xy=(0.0, 0.0))
    left = next(c for c in cams if c.centre[1] > 4)      # on the subject's left (+y)
    right = next(c for c in cams if c.centre[1] < -4)
    out = FakeRenderer().render(model, x, [left, right])
    for k, cam, seg_expected in ((0, left, "lupperarm"), (1, right, None)):
        u, v = np.round(cam.project(mid)[0]).astype(int)
        colour = out["image"][k, v, u]
        if seg_expected:
            assert np.array_equal(colour, SEGMENT_COLOURS[SEGMENTS.index(seg_expected)])
        else:   # from the right, the left arm is hidden behind the torso / right arm
            assert not np.array_equal(colour, SEGMENT_COLOURS[ua])


def test_render_input_errors(walk, rig):
    model, xs, _ = walk
    r = FakeRenderer()
    with pytest.raises(ValueError, match="shape"):
        r.render(model, xs[0][:30], rig)
    with pytest.raises(ValueError, match="no cameras"):
        r.render(model, xs[0], [])
    with pytest.raises(ValueError, match="one image size"):
        r.render(model, xs[0], [rig[0], humaneva_rig(width=320, height=240)[1]])
    with pytest.raises(ValueError, match="unknown renderer backend"):
        make_renderer("vulkan")


def test_pyrender_import_error_names_osmesa(monkeypatch):
    from bpfsim.render import pyrender_backend

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "pyrender" or name.startswith("pyrender."):
            raise ImportError("Unable to load OpenGL library")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(ImportError) as err:
        pyrender_backend.import_pyrender()
    assert "libosmesa6" in str(err.value) and "PYOPENGL_PLATFORM=osmesa" in str(err.value)


# --------------------------------------------------------------------------- pyrender backend (OSMesa)
@pytest.mark.osmesa
@needs_osmesa
def test_projected_joints_fall_inside_rendered_silhouettes(gl, walk, rig):
    """Renderer and Camera.project agree on the camera conventions (no OpenGL/OpenCV flip bug)."""
    model, xs, source = walk
    inside = total = 0
    for x in xs[:: max(1, len(xs) // 24)]:
        sils = gl.render(model, x, rig)["silhouette"]
        i, t = joints_in_silhouette(sils, rig, joint_centres(model, x)[0])
        inside, total = inside + i, total + t
    assert total >= (300 if source == "16_15" else 100)
    assert inside / total >= 0.99, f"{inside}/{total} joints inside the silhouettes ({source})"


@pytest.mark.osmesa
@needs_osmesa
def test_the_joint_check_catches_a_missing_flip(walk, rig, monkeypatch):
    """Without the 180 degree turn about x the camera looks backwards: the check must fail."""
    from bpfsim.render import pyrender_backend

    model, xs, _ = walk
    monkeypatch.setattr(pyrender_backend, "CV_TO_GL", np.eye(3))
    with make_renderer("pyrender") as r:
        inside = total = 0
        for x in xs[:: max(1, len(xs) // 4)]:
            i, t = joints_in_silhouette(r.render(model, x, rig)["silhouette"], rig, joint_centres(model, x)[0])
            inside, total = inside + i, total + t
    assert inside / total < 0.5


@pytest.mark.osmesa
@needs_osmesa
@pytest.mark.parametrize("k1", [0.0, -0.15])
def test_pyrender_and_fake_silhouettes_agree(gl, walk, k1):
    model, xs, _ = walk
    cams = humaneva_rig(k1=k1)
    fake = FakeRenderer(n_points=32)
    for x in xs[:: max(1, len(xs) // 5)]:
        a = gl.render(model, x, cams)["silhouette"]
        b = fake.render(model, x, cams)["silhouette"]
        for c in range(len(cams)):
            if b[c].sum() < 500:       # body (nearly) out of view
                continue
            assert iou(a[c], b[c]) > 0.9, (cams[c].name, iou(a[c], b[c]))
            ya, xa = np.nonzero(a[c])
            yb, xb = np.nonzero(b[c])
            # no half-pixel or flip offset between the two conventions
            assert abs(xa.mean() - xb.mean()) < 1.0 and abs(ya.mean() - yb.mean()) < 1.0


@pytest.mark.osmesa
@needs_osmesa
def test_pyrender_image_contract(gl, walk, rig):
    model, xs, _ = walk
    out = gl.render(model, xs[len(xs) // 2], rig, with_depth=True)
    img, sil, depth = out["image"], out["silhouette"], out["depth"]
    assert img.shape == (4, 490, 656, 3) and img.dtype == np.uint8
    assert sil.shape == (4, 490, 656) and sil.dtype == bool
    assert depth.shape == (4, 490, 656) and depth.dtype == np.float32
    assert all(s.sum() > 1000 for s in sil)
    k = np.ones((7, 7), np.uint8)
    for c, cam in enumerate(rig):
        far = cv2.dilate(sil[c].astype(np.uint8), k) == 0
        assert np.all(img[c][far] == BACKGROUND)                  # plain background
        inner = cv2.erode(sil[c].astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        assert np.all(depth[c][inner] > 0) and np.all(depth[c][far] == 0)
        zc = cam.project(xs[len(xs) // 2][:3])[1]
        assert abs(np.median(depth[c][inner]) - zc) < 0.5        # depth is camera Zc in metres
        grey = cv2.cvtColor(img[c], cv2.COLOR_RGB2GRAY)[inner]
        assert grey.std() > 15                                     # shaded, several colours
        assert len(np.unique(img[c][inner].reshape(-1, 3) // 32, axis=0)) >= 8


@pytest.mark.osmesa
@needs_osmesa
def test_pyrender_shortcuts_are_bit_for_bit(walk, rig):
    """The remap limited to the body's neighbourhood, and the silhouette taken from GL's alpha without
    reading the depth back, give what the full remap of the depth mask gives, exactly -- the body
    whole in view, cut by the image edge, and out of view."""
    model, xs, _ = walk
    x_edge = xs[0].copy()
    x_edge[:2] = rig[0].centre[:2] + 0.5 * (x_edge[:2] - rig[0].centre[:2])   # towards camera 0: cut by its edges
    x_gone = xs[0].copy()
    x_gone[2] += 50.0                                                           # far above every camera
    with make_renderer("pyrender") as part, make_renderer("pyrender") as full:
        for x in (xs[len(xs) // 2], x_edge, x_gone):
            a = part.render(model, x, rig, with_depth=True)
            a_no_depth = part.render(model, x, rig)
            full.render(model, x, rig)
            for view in full._views.values():
                view.plain_background = False                                   # force the full remap
                view.alpha_is_mask = False                                      # and the depth mask
            b = full.render(model, x, rig, with_depth=True)
            for k in ("image", "silhouette", "depth"):
                assert a[k].dtype == b[k].dtype and a[k].tobytes() == b[k].tobytes(), k
                if k != "depth":
                    assert a_no_depth[k].tobytes() == b[k].tobytes(), k
        assert a["silhouette"].sum() == 0 and np.all(a["image"] == BACKGROUND)  # the last: nobody in view
        assert all(v.plain_background and v.alpha_is_mask for v in part._views.values())


@pytest.mark.osmesa
@needs_osmesa
def test_pyrender_reuses_contexts_and_shaders(gl, walk, rig):
    model, xs, _ = walk
    gl.render(model, xs[0], rig)
    views = dict(gl._views)
    progs = {k: len(v.gl._renderer._program_cache._program_cache) for k, v in views.items()}
    for x in xs[1:12]:
        gl.render(model, x, rig)
    assert gl._views == views                                      # no new GL context per frame
    after = {k: len(v.gl._renderer._program_cache._program_cache) for k, v in views.items()}
    assert after == progs and max(after.values()) <= 4             # shaders compiled once, not per draw


@pytest.mark.osmesa
@needs_osmesa
def test_pyrender_follows_a_new_model_and_closes(walk, rig):
    model, xs, _ = walk
    fat = BodyModel(rest=model.rest, clavicle=model.clavicle, hip=model.hip, hinge=model.hinge,
                    radii=model.radii * 1.5)
    with make_renderer("pyrender", shading="flat") as r:
        a = r.render(model, xs[0], rig[:1])
        b = r.render(fat, xs[0], rig[:1])
        assert b["silhouette"].sum() > 1.2 * a["silhouette"].sum()
        inner = cv2.erode(a["silhouette"][0].astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        px = a["image"][0][inner]
        exact = np.zeros(len(px), bool)
        for c in SEGMENT_COLOURS:                                  # flat: the segment colours, except
            exact |= np.all(px == c, axis=1)                       # where the remap blends two limbs
        assert exact.mean() > 0.9
    with pytest.raises(ValueError, match="close"):
        r.render(model, xs[0], rig[:1])


# --------------------------------------------------------------------------- contact sheet and bench
def test_contact_sheet(tmp_path, walk, rig):
    from bpfsim.evidence import silhouette_and_edges

    model, xs, _ = walk
    out = FakeRenderer().render(model, xs[0], rig)
    sil, edges = silhouette_and_edges(out["image"], out["silhouette"])
    uv = np.stack([cam.project(joint_centres(model, xs[0])[0])[0] for cam in rig])
    path = contact_sheet(out["image"], sil, edges, uv, tmp_path / "sheet.png", labels=[c.name for c in rig])
    back = cv2.imread(str(path))
    assert back.shape == (4 * 490 + 3 * 4, 3 * 656 + 2 * 4, 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sheet.png"]
    plain = contact_sheet_image(out["image"], sil, edges, None)
    drawn = cv2.cvtColor(back, cv2.COLOR_BGR2RGB)
    u, v = np.round(uv[0, JOINTS.index("pelvis")]).astype(int)
    win = (slice(v - 4, v + 5), slice(656 + 4 + u - 4, 656 + 4 + u + 5))  # silhouette panel, row 0
    assert not np.array_equal(drawn[win], plain[win])
    with pytest.raises(ValueError, match="png"):
        contact_sheet(out["image"], sil, edges, None, tmp_path / "sheet.jpg")
    with pytest.raises(ValueError, match="joints_uv"):
        contact_sheet(out["image"], sil, edges, uv[:, :3], tmp_path / "x.png")


def test_bench_render_runs(capsys):
    spec = importlib.util.spec_from_file_location("bench_render", ROOT / "tools" / "bench_render.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    assert bench.main(["--frames", "2", "--repeats", "1", "--backend", "fake"]) == 0
    out = capsys.readouterr().out
    assert "frames/s" in out and "render" in out and "encode" in out
