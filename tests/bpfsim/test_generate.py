"""Tests for bpfsim.generate and the generate / contact-sheet commands: scene -> MCAP -> arrays."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from bpfsim.evidence import silhouette_and_edges
from bpfsim.generate import GenerateStats, generate
from bpfsim.render import FakeRenderer, Renderer
from bpfsim.render.pyrender_backend import osmesa_library_available
from bpfsim.scene import build_cameras, build_motion, load_scene
from bpfsim.seqio import read_sequence
from tracker.camera import project_all

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "scenes"
CMU = SCENES / "cmu"

_OSMESA_OK, _OSMESA_WHY = osmesa_library_available()
needs_osmesa = pytest.mark.skipif(not _OSMESA_OK, reason=_OSMESA_WHY)  # the reason names libosmesa6


def tiny_scene(tmp_path: Path, backend: str = "fake", extra: str = "", stop: int = 15) -> Path:
    """A few frames of 16_15 at 164 x 122 (a quarter of HumanEva's size)."""
    path = tmp_path / "tiny.toml"
    path.write_text(f'''
name = "tiny"
seed = 5
[[clip]]
path = "{(CMU / '16_15.amc').as_posix()}"
activity = "walk"
start = 3
stop = {stop}
[placement]
centre = true
heading_deg = 45.0
[rig]
width = 164
height = 122
[render]
backend = "{backend}"
{extra}''')
    return path


def check_round_trip(spec, out: Path, renderer: Renderer) -> None:
    motion = build_motion(spec)
    cams = build_cameras(spec.rig)
    seq = read_sequence(out, load_images=True)
    F = motion.n_frames
    assert seq.n_frames == F and seq.fps == spec.fps and seq.labels == list(motion.labels)
    np.testing.assert_array_equal(seq.gt_config, motion.configs)
    np.testing.assert_array_equal(seq.gt_joints, motion.joints)
    assert [c.to_dict() for c in seq.cameras] == [c.to_dict() for c in cams]
    # BodyModel renormalises its hinge axes on construction, which may move their last bit
    for k, v in motion.body.to_dict().items():
        if k == "name":
            assert seq.body.name == v
        else:
            np.testing.assert_allclose(seq.body.to_dict()[k], v, rtol=0, atol=1e-15)
    assert seq.scene["name"] == spec.name and seq.scene_toml == spec.text
    for f in range(F):
        frame = renderer.render(motion.body, motion.configs[f], cams)
        sil, edges = silhouette_and_edges(frame["image"], frame["silhouette"])
        np.testing.assert_array_equal(seq.silhouettes[f], sil)
        np.testing.assert_array_equal(seq.edges[f], edges)
        np.testing.assert_array_equal(seq.images[f], frame["image"])


def test_round_trip_fake(tmp_path):
    spec = load_scene(tiny_scene(tmp_path))
    stats = GenerateStats()
    out = generate(spec, tmp_path / "out" / "tiny.mcap", stats=stats)
    assert stats.frames == 6 and stats.cameras == 4 and stats.fps > 0
    assert sorted(p.name for p in out.parent.iterdir()) == ["tiny.mcap"]
    with FakeRenderer() as r:
        check_round_trip(spec, out, r)


@pytest.mark.osmesa
@needs_osmesa
def test_round_trip_pyrender(tmp_path):
    from bpfsim.render import PyrenderRenderer

    spec = load_scene(tiny_scene(tmp_path, backend="pyrender", stop=9))
    out = generate(spec, tmp_path / "tiny.mcap")
    with PyrenderRenderer() as r:
        check_round_trip(spec, out, r)


class FailingRenderer(Renderer):
    """The fake renderer, except that it raises on its ``fail_at``-th frame (from 0)."""

    def __init__(self, fail_at: int):
        self.inner, self.fail_at, self.calls, self.closed = FakeRenderer(), fail_at, 0, False

    def render(self, model, x, cameras, *, with_depth=False):
        if self.calls == self.fail_at:
            raise RuntimeError(f"renderer failed on frame {self.calls}")
        self.calls += 1
        return self.inner.render(model, x, cameras, with_depth=with_depth)

    def close(self):
        self.closed = True


def test_failure_mid_write_leaves_nothing(tmp_path):
    spec = load_scene(tiny_scene(tmp_path))
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    with pytest.raises(RuntimeError, match="frame 3"):
        generate(spec, out_dir / "tiny.mcap", renderer=FailingRenderer(3))
    assert list(out_dir.iterdir()) == []  # no output, no partial file
    # an older complete file of that name survives a failed rewrite untouched
    good = generate(spec, out_dir / "tiny.mcap", frames=2)
    before = good.read_bytes()
    with pytest.raises(RuntimeError):
        generate(spec, good, renderer=FailingRenderer(1))
    assert sorted(p.name for p in out_dir.iterdir()) == ["tiny.mcap"] and good.read_bytes() == before


def test_degradations_seeded_and_prefix_stable(tmp_path):
    spec = load_scene(tiny_scene(tmp_path, extra="[degradations]\nnoise_sigma = 3.0\nholes = 2\nblobs = 1\n"
                                                 "shadow = true\n"))
    a = read_sequence(generate(spec, tmp_path / "a.mcap", frames=3, workers=1), load_images=True)
    b = read_sequence(generate(spec, tmp_path / "b.mcap", frames=5, workers=3), load_images=True)
    c = read_sequence(generate(spec, tmp_path / "s.mcap", frames=3, workers=0), load_images=True)
    np.testing.assert_array_equal(c.images, a.images)
    np.testing.assert_array_equal(a.images, b.images[:3])
    np.testing.assert_array_equal(a.silhouettes, b.silhouettes[:3])
    (tmp_path / "clean").mkdir()
    clean = read_sequence(generate(load_scene(tiny_scene(tmp_path / "clean")), tmp_path / "c.mcap", frames=3),
                          load_images=True)
    assert not np.array_equal(clean.images, a.images) and not np.array_equal(clean.silhouettes, a.silhouettes)


def test_worker_processes_write_the_serial_file(tmp_path):
    """processes=2 (frames in chunks, in two processes) writes the very bytes of the serial path."""
    from bpfsim.generate import CHUNK_FRAMES

    spec = load_scene(tiny_scene(tmp_path, extra="[degradations]\nnoise_sigma = 3.0\nholes = 2\nshadow = true\n"))
    serial = generate(spec, tmp_path / "serial.mcap", processes=1, workers=0)
    stats = GenerateStats()
    parallel = generate(spec, tmp_path / "parallel.mcap", processes=2, stats=stats)
    assert stats.processes == 2 and stats.frames == 6 > CHUNK_FRAMES      # two chunks, one per process
    assert parallel.read_bytes() == serial.read_bytes()


@pytest.mark.osmesa
@needs_osmesa
def test_worker_processes_pyrender_match_serial(tmp_path):
    spec = load_scene(tiny_scene(tmp_path, backend="pyrender", stop=12))
    serial = read_sequence(generate(spec, tmp_path / "s.mcap", processes=1), load_images=True)
    parallel = read_sequence(generate(spec, tmp_path / "p.mcap", processes=2), load_images=True)
    assert parallel.n_frames == serial.n_frames == 5          # two chunks
    for kind in ("images", "silhouettes", "edges"):
        np.testing.assert_array_equal(getattr(parallel, kind), getattr(serial, kind))


def test_worker_process_failure_leaves_nothing(tmp_path):
    """An error inside a worker process (here: a non-finite pose at frame 5) reaches the caller; no file."""
    from bpfsim.generate import prepare

    spec = load_scene(tiny_scene(tmp_path))
    prep = prepare(spec)
    configs = prep.motion.configs.copy()
    configs[5, 0] = np.nan
    bad = dataclasses.replace(prep, motion=dataclasses.replace(prep.motion, configs=configs))
    out_dir = tmp_path / "out"
    with pytest.raises(ValueError, match="finite configuration"):
        generate(spec, out_dir / "bad.mcap", processes=2, prepared=bad)
    assert list(out_dir.iterdir()) == []


def test_auto_processes():
    """One process per core for long runs, none for short ones (start-up would dominate), at most 8."""
    from bpfsim.generate import AUTO_MIN_FRAMES_PER_PROCESS as M, auto_processes

    assert auto_processes(M - 1, cores=2) == 1 and auto_processes(2 * M, cores=2) == 2
    assert auto_processes(235, cores=1) == 1 and auto_processes(10 ** 6, cores=64) == 8


def test_generate_checks_arguments(tmp_path):
    spec = load_scene(tiny_scene(tmp_path))
    with pytest.raises(ValueError, match=r"frames must be an integer in 1\.\.6"):
        generate(spec, tmp_path / "x.mcap", frames=7)
    with pytest.raises(ValueError, match="workers"):
        generate(spec, tmp_path / "x.mcap", workers=-1)
    with pytest.raises(ValueError, match="processes"):
        generate(spec, tmp_path / "x.mcap", processes=0)
    assert not (tmp_path / "x.mcap").exists()


def test_cli_generate_and_contact_sheet(tmp_path, capsys):
    from bpfsim.cli import main

    scene = tiny_scene(tmp_path)
    out = tmp_path / "seq.mcap"
    assert main(["generate", str(scene), "-o", str(out), "--frames", "3", "--no-progress"]) == 0
    assert "3 frames x 4 cameras" in capsys.readouterr().out
    sheet = tmp_path / "sheet.png"
    assert main(["contact-sheet", str(out), "--frame", "2", "-o", str(sheet)]) == 0
    img = cv2.imread(str(sheet))
    assert img.shape[0] > 4 * 122 and img.shape[1] > 3 * 164
    assert main(["contact-sheet", str(out), "--frame", "3", "-o", str(sheet), "--force"]) == 2
    assert "frame must be in 0..2" in capsys.readouterr().err
    # offline inspection of the sequence: metadata only, the same facts as the full reader
    assert main(["inspect", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    seq = read_sequence(out)
    assert info["kind"] == "sequence" and info["scene"] == "tiny" and info["frames"] == seq.n_frames == 3
    assert info["fps"] == seq.fps and (info["width"], info["height"]) == (164, 122)
    assert [c["name"] for c in info["cameras"]] == [c.name for c in seq.cameras]
    np.testing.assert_allclose([c["centre_m"] for c in info["cameras"]], [c.centre for c in seq.cameras], atol=1e-3)
    assert info["segments"] == [["walk", 0, 2]] and info["activities"] == {"walk": 3}
    assert info["image_format"] == "png" and info["messages"] > 3 * 4 * 3
    assert main(["inspect", str(out)]) == 0
    text = capsys.readouterr().out
    assert "frames       3 at 60 Hz" in text and "activities   walk 0-2" in text and "degradations none" in text
    assert main(["inspect", str(out), "--plot", str(tmp_path / "p")]) == 2
    assert "contact-sheet" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text(scene.read_text().replace("[rig]", "[rig]\ncolour = 'red'"))
    assert main(["generate", str(bad), "-o", str(tmp_path / "bad.mcap")]) == 2
    assert f"{bad}: unknown key 'rig.colour'" in capsys.readouterr().err
    assert not (tmp_path / "bad.mcap").exists()


# ------------------------------------------------------------ camera convention
def joints_on_silhouettes(scene: str, renderer: Renderer, step: int = 5, width: int = 328, height: int = 245,
                          mangle=None):
    """Fraction of in-view (joint, camera, frame) triples whose GT joint projects onto the silhouette.

    Every ``step``-th frame, at a reduced resolution (the preset builds K for it); the
    silhouette is grown by 2 px (distance transform) for the tolerance.
    """
    spec = load_scene(SCENES / f"{scene}.toml")
    spec = dataclasses.replace(spec, rig=dataclasses.replace(spec.rig, width=width, height=height))
    motion = build_motion(spec)
    cams = build_cameras(spec.rig)
    hits = total = 0
    for f in range(0, motion.n_frames, step):
        sil = renderer.render(motion.body, motion.configs[f], cams)["silhouette"]
        if mangle is not None:
            sil = mangle(sil)
        uv, depth = project_all(cams, motion.joints[f])
        for c in range(len(cams)):
            dist = cv2.distanceTransform(np.where(sil[c], 0, 255).astype(np.uint8), cv2.DIST_L2, 5)
            for (u, v), z in zip(uv[c], depth[c]):
                if z <= 0 or not (0 <= u <= width - 1 and 0 <= v <= height - 1):
                    continue
                total += 1
                hits += dist[int(round(v)), int(round(u))] <= 2.0
    return hits / total, total


@pytest.mark.osmesa
@needs_osmesa
@pytest.mark.parametrize("scene", ["walk-s16", "combo-s16"])
def test_camera_convention_pyrender(scene):
    from bpfsim.render import PyrenderRenderer

    with PyrenderRenderer() as r:
        frac, n = joints_on_silhouettes(scene, r)
    assert n > 1000 and frac >= 0.99, (frac, n)


@pytest.mark.parametrize("scene", ["walk-s16", "combo-s16"])
def test_camera_convention_fake(scene):
    with FakeRenderer() as r:
        frac, n = joints_on_silhouettes(scene, r, step=10)
        assert n > 500 and frac >= 0.99, (frac, n)
        # the check has teeth: a mirrored image (a sign error in x) fails it
        frac, n = joints_on_silhouettes(scene, r, step=10, mangle=lambda s: s[:, :, ::-1])
        assert frac < 0.5, frac


def test_scene_evidence_settings_shape_the_edge_maps(tmp_path):
    """[evidence] reaches the generator: the stored edge maps are those of the scene's settings."""
    from bpfsim.evidence import edge_map

    spec = load_scene(tiny_scene(tmp_path, extra="[evidence]\npre_blur = 1.5\nthreshold = 9.0\n"))
    assert spec.evidence.pre_blur == 1.5 and spec.evidence.threshold == 9.0
    seq = read_sequence(generate(spec, tmp_path / "e.mcap", frames=2), load_images=True)
    for f in range(2):
        np.testing.assert_array_equal(seq.edges[f], edge_map(seq.images[f], pre_blur=1.5, threshold=9.0))
        assert not np.array_equal(seq.edges[f], edge_map(seq.images[f]))
    assert seq.scene["evidence"]["pre_blur"] == 1.5
    (tmp_path / "bad").mkdir()
    with pytest.raises(ValueError, match=r"tiny.toml: evidence.sigma: must be a positive"):
        load_scene(tiny_scene(tmp_path / "bad", extra="[evidence]\nsigma = 0.0\n"))


def test_jpeg_images_are_smaller_and_leave_the_evidence_unchanged(tmp_path):
    """[render] image_format = "jpeg": lossy camera images, the same silhouettes and edge maps."""
    (tmp_path / "png").mkdir()
    (tmp_path / "jpg").mkdir()
    noise = "[degradations]\nnoise_sigma = 6.0\n"      # camera noise: where PNG stops compressing
    png = read_sequence(generate(load_scene(tiny_scene(tmp_path / "png", extra=noise)), tmp_path / "p.mcap",
                                 frames=4), load_images=True)
    spec = load_scene(tiny_scene(tmp_path / "jpg", extra="image_format = \"jpeg\"\njpeg_quality = 85\n" + noise))
    assert (spec.render.image_format, spec.render.jpeg_quality) == ("jpeg", 85)
    jpg = read_sequence(generate(spec, tmp_path / "j.mcap", frames=4), load_images=True)
    np.testing.assert_array_equal(jpg.silhouettes, png.silhouettes)
    np.testing.assert_array_equal(jpg.edges, png.edges)
    diff = np.abs(jpg.images.astype(int) - png.images.astype(int))
    assert 0 < diff.mean() < 6.0
    assert (tmp_path / "j.mcap").stat().st_size < 0.6 * (tmp_path / "p.mcap").stat().st_size
    from bpfsim.mcapio import read_mcap

    msgs = read_mcap(tmp_path / "j.mcap", topics={"/cam0/image", "/cam0/edges"}).messages
    assert {m.format for _, m in msgs["/cam0/image"]} == {"jpeg"}
    assert {m.format for _, m in msgs["/cam0/edges"]} == {"png"}
    (tmp_path / "bad").mkdir()
    with pytest.raises(ValueError, match=r"render.image_format: .*'png' or 'jpeg'"):
        load_scene(tiny_scene(tmp_path / "bad", extra="image_format = \"webp\"\n"))


FORK_AFTER_WORK = r'''
import sys
import threading
from pathlib import Path

if __name__ == "__main__":                          # spawned workers import this file
    import cv2
    import numpy as np
    sys.path.insert(0, sys.argv[1])
    from bpfsim import generate as G
    from bpfsim.scene import load_scene

    spec, out = load_scene(Path(sys.argv[2])), Path(sys.argv[3])
    first = G.start_method()
    cv2.setNumThreads(2)                            # OpenCV's pool started by work, as an experiment's overlays do
    a = np.random.default_rng(0).random((1500, 1500)).astype(np.float32)
    for _ in range(3):
        cv2.GaussianBlur(a, (15, 15), 3)
    opencv = G.start_method()
    stop = threading.Event()
    reader = threading.Thread(target=stop.wait)     # an idle Python thread, as a tracking run's frame reader
    reader.start()
    python = G.start_method()
    G.generate(spec, out / "p.mcap", processes=2)
    stop.set()
    reader.join()
    G.generate(spec, out / "s.mcap", processes=1, workers=0)
    print(first, opencv, python, (out / "p.mcap").read_bytes() == (out / "s.mcap").read_bytes())
'''


def test_worker_processes_are_not_forked_from_a_process_that_has_started_threads(tmp_path):
    """A process that has worked (here OpenCV's thread pool; in an experiment, the overlays of the
    previous subject) must not fork its render workers: the children hung in OpenCV for ever.
    A fresh single-threaded process forks (instant); one with threads spawns, and writes the
    same bytes."""
    import os
    import subprocess
    import sys

    from tests.conftest import ROOT

    scene = tiny_scene(tmp_path)
    script = tmp_path / "fork_after_work.py"
    script.write_text(FORK_AFTER_WORK)
    proc = subprocess.run([sys.executable, str(script), str(ROOT), str(scene), str(tmp_path)], capture_output=True,
                          text=True, timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["fork", "spawn", "spawn", "True"]
