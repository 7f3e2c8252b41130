"""Tests for bpfsim.evidence (silhouette and edge maps) and bpfsim.degrade (seeded degradations)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from bpfsim.degrade import (Degradations, Occluder, add_pixel_noise, apply_degradations, drop_cameras,
                            occluder_depth, paint_occluder, shadow_blob, silhouette_holes, spurious_blobs)
from bpfsim.evidence import EvidenceSpec, edge_kernel, edge_map, silhouette_and_edges
from bpfsim.render import BACKGROUND, FakeRenderer
from bpfsim.rig import humaneva_rig
from tests.conftest import standing_body
from tracker.body import JOINTS, joint_centres


@pytest.fixture(scope="module")
def frame():
    model, x = standing_body(swing=True)
    cams = humaneva_rig()
    out = FakeRenderer().render(model, x, cams, with_depth=True)
    return model, x, cams, out


def boundary_and_distance(sil: np.ndarray):
    """Silhouette boundary pixels and every pixel's distance (px) to the boundary."""
    b = cv2.morphologyEx(sil.astype(np.uint8), cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0
    dist = cv2.distanceTransform((~b).astype(np.uint8), cv2.DIST_L2, 5)
    return b, dist


# --------------------------------------------------------------------------- edge maps
def test_kernel_is_bodytracks():
    k, gain = edge_kernel()
    parsec = [0.12149085090552, 0.14203719483447, 0.15599734045770, 0.16094922760463,
              0.15599734045770, 0.14203719483447, 0.12149085090552]
    assert np.allclose(k, parsec, atol=1e-7)
    assert gain == pytest.approx(1 / (parsec[3] + parsec[4]))
    with pytest.raises(ValueError, match="ksize"):
        edge_kernel(4.0, 6)
    with pytest.raises(ValueError, match="sigma"):
        edge_kernel(0.0)


def test_edge_map_of_a_step_rectangle():
    img = np.full((120, 160, 3), 40, np.uint8)
    img[40:80, 50:110] = 200
    e = edge_map(img)
    sil = np.zeros((120, 160), bool)
    sil[40:80, 50:110] = True
    b, dist = boundary_and_distance(sil)
    straight = b.copy()
    straight[35:45, :] = straight[75:85, :] = False               # away from the corners
    assert np.all(e[straight] >= 250)                              # a straight edge reads ~255
    assert np.all(e[dist >= 5] == 0)                               # ~0 away from edges
    assert e[60, 80] == 0 and e[5, 5] == 0


def test_edge_threshold_is_on_the_squared_gradient():
    img = np.full((60, 60), 100, np.uint8)
    img[:, 30:] = 107                                              # step of 7: |g| = 3.5 < 4
    assert edge_map(img).max() == 0
    img[:, 30:] = 108                                              # step of 8: |g| = 4, g^2 = 16 >= 16
    assert edge_map(img).max() > 200
    assert edge_map(img, threshold=17.0).max() == 0


def test_edges_peak_on_silhouette_boundaries(frame):
    _, _, cams, out = frame
    sil, edges = silhouette_and_edges(out["image"], out["silhouette"])
    assert sil.dtype == np.uint8 and set(np.unique(sil)) <= {0, 255}
    assert np.array_equal(sil == 255, out["silhouette"])
    for c in range(len(cams)):
        b, dist = boundary_and_distance(out["silhouette"][c])
        assert np.median(edges[c][b]) >= 200
        outside_far = (~out["silhouette"][c]) & (dist > 5)
        assert edges[c][outside_far].max() == 0
    one = silhouette_and_edges(out["image"][2], out["silhouette"][2])
    assert np.array_equal(one[0], sil[2]) and np.array_equal(one[1], edges[2])   # vectorised == per camera


def test_evidence_input_errors(frame):
    _, _, _, out = frame
    with pytest.raises(ValueError, match="silhouette shape"):
        silhouette_and_edges(out["image"], out["silhouette"][:, :10])
    with pytest.raises(ValueError, match="uint8"):
        silhouette_and_edges(out["image"].astype(float), out["silhouette"])
    with pytest.raises(ValueError, match="threshold"):
        edge_map(out["image"][0], threshold=-1.0)


def test_pre_blur_keeps_the_body_edges_in_camera_noise(frame):
    """Pixel noise of 12 grey levels saturates bodytrack's edge map; a 1.5 px pre-blur clears it."""
    _, _, cams, out = frame
    noisy = add_pixel_noise(out["image"], 12.0, np.random.default_rng(4))
    far_share, on_edges = {}, {}
    for blur in (0.0, 1.5):
        edges = edge_map(noisy, pre_blur=blur)
        fars, ons = [], []
        for c in range(len(cams)):
            b, dist = boundary_and_distance(out["silhouette"][c])
            far = (~out["silhouette"][c]) & (dist > 10)
            fars.append(np.mean(edges[c][far] >= 128))
            ons.append(np.median(edges[c][b]))
        far_share[blur], on_edges[blur] = np.mean(fars), np.min(ons)
    assert far_share[0.0] > 0.5, far_share              # edges everywhere: the map says nothing
    assert far_share[1.5] < 0.05, far_share
    assert on_edges[1.5] >= 200, on_edges               # the body's outline survives
    clean = edge_map(out["image"], pre_blur=1.5)
    assert np.array_equal(edge_map(out["image"]), edge_map(out["image"], pre_blur=0.0))
    assert not np.array_equal(clean, edge_map(out["image"]))
    with pytest.raises(ValueError, match="pre_blur"):
        edge_map(out["image"][0], pre_blur=-1.0)


def test_evidence_settings_from_scene_tables():
    spec = EvidenceSpec.from_dict({"pre_blur": 1.5, "threshold": 20}, source="scene.toml: evidence")
    assert spec == EvidenceSpec(threshold=20.0, pre_blur=1.5) and spec.kwargs()["sigma"] == 4.0
    for table, words in (({"preblur": 1}, "scene.toml: evidence.preblur: unknown key"),
                         ({"pre_blur": -1}, "scene.toml: evidence.pre_blur: must be >= 0"),
                         ({"ksize": 6}, "scene.toml: evidence.ksize: must be an odd integer"),
                         ({"threshold": "high"}, "scene.toml: evidence.threshold: expected a finite number")):
        with pytest.raises(ValueError) as err:
            EvidenceSpec.from_dict(table, source="scene.toml: evidence")
        assert str(err.value).startswith(words), str(err.value)


# --------------------------------------------------------------------------- degradations
def _same(a, b):
    return all(np.array_equal(x, y) for x, y in zip(a, b)) if isinstance(a, tuple) else np.array_equal(a, b)


@pytest.mark.parametrize("fn", [
    lambda f, rng: add_pixel_noise(f["image"][0], 6.0, rng),
    lambda f, rng: silhouette_holes(f["silhouette"][0], 5, 6.0, rng),
    lambda f, rng: spurious_blobs(f["silhouette"][0], 5, 8.0, rng),
    lambda f, rng: [c.name for c in drop_cameras(humaneva_rig(), rng, count=2)],
])
def test_same_seed_same_output_other_seed_differs(frame, fn):
    out = frame[3]
    a = fn(out, np.random.default_rng(7))
    b = fn(out, np.random.default_rng(7))
    assert _same(a, b)
    others = [fn(out, np.random.default_rng(s)) for s in (8, 9, 10)]
    assert any(not _same(a, o) for o in others)


def test_degradations_are_pure_and_do_what_they_say(frame):
    model, x, cams, out = frame
    img, sil = out["image"][0].copy(), out["silhouette"][0].copy()
    rng = np.random.default_rng(1)
    noisy = add_pixel_noise(img, 5.0, rng)
    assert 4.0 < (noisy.astype(float) - img).std() < 6.0
    holed = silhouette_holes(sil, 4, 5.0, rng)
    assert holed.sum() < sil.sum() and not np.any(holed & ~sil)
    blobbed = spurious_blobs(sil, 4, 8.0, rng)
    assert blobbed.sum() > sil.sum() and np.all(blobbed[sil])
    assert np.array_equal(img, out["image"][0]) and np.array_equal(sil, out["silhouette"][0])
    assert np.array_equal(add_pixel_noise(img, 0.0, rng), img)
    with pytest.raises(ValueError, match="Generator"):
        add_pixel_noise(img, 5.0, np.random.RandomState(0))
    with pytest.raises(ValueError, match="count"):
        silhouette_holes(sil, -1, 5.0, rng)


def test_shadow_lies_on_the_ground_under_the_feet(frame):
    model, x, cams, out = frame
    joints = joint_centres(model, x)[0]
    for c, cam in enumerate(cams):
        img, sil = shadow_blob(out["image"][c], out["silhouette"][c], cam, joints)
        added = sil & ~out["silhouette"][c]
        assert added.sum() > 50
        v, u = np.nonzero(added)
        ankles = cam.project(joints[[JOINTS.index("lankle"), JOINTS.index("rankle")]])[0]
        assert np.median(v) > ankles[:, 1].min() - 5                 # at or below the ankles in the image
        assert np.all(img[added] < BACKGROUND)                       # darker background
        body = out["silhouette"][c]
        assert np.array_equal(img[body], out["image"][c][body])      # body untouched
        again = shadow_blob(out["image"][c], out["silhouette"][c], cam, joints)
        assert _same(again, (img, sil))


def test_occluder_hides_only_what_is_behind_it(frame):
    model, x, cams, out = frame
    cam = cams[0]                                                   # at (+4.5, 0, 2.4) looking at the centre
    front = Occluder(centre_xy=(2.0, 0.0), size_xy=(0.3, 0.6), height_m=2.2)
    behind = Occluder(centre_xy=(-2.0, 0.0), size_xy=(0.3, 0.6), height_m=2.2)
    img, sil, depth = out["image"][0], out["silhouette"][0], out["depth"][0]
    zf, _ = occluder_depth(cam, front)
    assert (zf > 0).sum() > 1000 and np.all(zf[zf > 0] > 1.5)
    i1, s1 = paint_occluder(img, sil, depth, cam, front)
    hidden = sil & (zf > 0)
    assert hidden.sum() > 100 and not np.any(s1 & (zf > 0))      # body behind the pillar is gone
    assert np.array_equal(s1, sil & ~(zf > 0))
    assert not np.array_equal(i1[zf > 0], img[zf > 0])
    i2, s2 = paint_occluder(img, sil, depth, cam, behind)
    assert np.array_equal(s2, sil)                                  # the body is in front of this one
    zb, _ = occluder_depth(cam, behind)
    assert np.array_equal(i2[sil], img[sil]) and (zb > 0).sum() > 100
    with pytest.raises(ValueError, match="occluder.size_xy"):
        Occluder(size_xy=(0.0, 1.0))


def test_apply_degradations_is_seeded(frame):
    model, x, cams, out = frame
    joints = joint_centres(model, x)[0]
    deg = Degradations(noise_sigma=4.0, holes=3, blobs=2, shadow=True,
                       occluder=Occluder(centre_xy=(2.0, 0.5)))
    a = apply_degradations(out, cams, joints, deg, np.random.default_rng(3))
    b = apply_degradations(out, cams, joints, deg, np.random.default_rng(3))
    c = apply_degradations(out, cams, joints, deg, np.random.default_rng(4))
    assert np.array_equal(a["image"], b["image"]) and np.array_equal(a["silhouette"], b["silhouette"])
    assert not np.array_equal(a["image"], c["image"])
    clean = apply_degradations(out, cams, joints, Degradations(), np.random.default_rng(3))
    assert np.array_equal(clean["image"], out["image"]) and np.array_equal(clean["silhouette"], out["silhouette"])
    assert not Degradations().active and deg.active


def test_degradations_from_scene_tables():
    d = Degradations.from_dict({"noise_sigma": 3, "holes": 2, "drop_cameras": ["C2"],
                                "occluder": {"centre_xy": [1, 0], "size_xy": [0.5, 0.5], "height_m": 2}},
                               source="scene.toml: degradations")
    assert d.noise_sigma == 3.0 and d.drop_cameras == ("C2",) and d.occluder.centre_xy == (1.0, 0.0)
    assert Degradations.from_dict(d.to_dict()) == d
    for table, words in (({"nosie_sigma": 1}, "scene.toml: degradations.nosie_sigma: unknown key"),
                         ({"holes": -1}, "scene.toml: degradations.holes"),
                         ({"shadow": "yes"}, "scene.toml: degradations.shadow"),
                         ({"shadow_darkness": 2.0}, "scene.toml: degradations.shadow_darkness"),
                         ({"occluder": {"hight_m": 2}}, "scene.toml: degradations.occluder.hight_m"),
                         ({"occluder": {"size_xy": [1, -1]}}, "scene.toml: degradations.occluder.size_xy")):
        with pytest.raises(ValueError) as err:
            Degradations.from_dict(table, source="scene.toml: degradations")
        assert str(err.value).startswith(words), str(err.value)


def test_drop_cameras():
    cams = humaneva_rig()
    rng = np.random.default_rng(0)
    assert [c.name for c in drop_cameras(cams, rng, names=["C2"])] == ["C1", "C3", "C4"]
    left = drop_cameras(cams, rng, names=["C1"], count=2)
    assert len(left) == 1 and left[0].name != "C1"
    with pytest.raises(ValueError, match="C9"):
        drop_cameras(cams, rng, names=["C9"])
    with pytest.raises(ValueError, match="no camera"):
        drop_cameras(cams, rng, count=4)
