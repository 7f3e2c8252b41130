"""Tracking reads a sequence lazily: ``open_sequence`` gives the frames and ground truth that
``read_sequence`` gives, decodes only the frames asked for (and a few ahead), names the file,
frame and camera of an image that does not decode, and a run tracked from it is the same run
as one tracked from the fully decoded sequence.  Plain APF loads neither scikit-learn nor
hmmlearn."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import ROOT

pytestmark = pytest.mark.osmesa


def test_open_sequence_gives_what_read_sequence_gives(regress_seq):
    from bpfsim.seqio import open_sequence

    lazy = open_sequence(regress_seq.path)
    F = regress_seq.n_frames
    assert len(lazy.silhouettes) == F and lazy.silhouettes.shape == regress_seq.silhouettes.shape
    assert lazy.edges.shape == regress_seq.edges.shape and lazy.silhouettes.dtype == np.uint8
    for t in (0, 1, 7, F - 1, -1):
        assert np.array_equal(lazy.silhouettes[t], regress_seq.silhouettes[t])
        assert np.array_equal(lazy.edges[t], regress_seq.edges[t])
        assert not lazy.silhouettes[t].flags.writeable
    assert np.array_equal(np.asarray(lazy.edges), regress_seq.edges)
    assert np.array_equal(lazy.gt_config, regress_seq.gt_config)
    assert np.array_equal(lazy.gt_joints, regress_seq.gt_joints)
    assert lazy.labels == regress_seq.labels and lazy.fps == regress_seq.fps
    assert [c.to_dict() for c in lazy.cameras] == [c.to_dict() for c in regress_seq.cameras]
    with pytest.raises(IndexError, match="frame 40 outside 0..39"):
        lazy.silhouettes[F]


def _count_decodes(monkeypatch):
    """The frames decoded (any thread), in order of asking."""
    import bpfsim.seqio as S

    calls = []
    real = S._FrameStore._decode

    def counting(self, t):
        calls.append(t)
        return real(self, t)

    monkeypatch.setattr(S._FrameStore, "_decode", counting)
    return calls


def test_only_the_frames_asked_for_are_decoded(regress_seq, monkeypatch):
    from bpfsim.seqio import PREFETCH, open_sequence

    calls = _count_decodes(monkeypatch)
    lazy = open_sequence(regress_seq.path)
    assert not calls                                         # opening decodes nothing
    lazy.silhouettes[3]
    lazy.edges[3]                                            # the same frame: not decoded again
    store = lazy.silhouettes._store
    for job in list(store._jobs.values()):                   # let the read-ahead finish
        job.result()
    assert calls.count(3) == 1 and set(calls) <= set(range(3, 4 + PREFETCH))


def test_tracking_a_few_frames_decodes_only_those(regress_seq, tmp_path, monkeypatch):
    from bpfsim.commands.track import run_tracking

    calls = _count_decodes(monkeypatch)
    run_tracking(regress_seq.path, tmp_path / "r.mcap", particles=6, layers=2, seed=1, frames=4)
    assert sorted(calls) == [0, 1, 2, 3]                     # each once, and none past --frames


def test_a_run_from_the_lazy_sequence_is_the_same_run(regress_seq, tmp_path):
    from bpfsim.commands.track import run_tracking
    from bpfsim.runlog import read_run, same_run

    a, b = tmp_path / "eager.mcap", tmp_path / "lazy.mcap"
    run_tracking(regress_seq.path, a, particles=10, layers=2, seed=3, frames=8, sequence=regress_seq)
    run_tracking(regress_seq.path, b, particles=10, layers=2, seed=3, frames=8)       # open_sequence
    assert same_run(read_run(a), read_run(b)) == []


def _corrupt_png(src, dst, frame: int, cam: int, kind: str = "edges"):
    """Copy sequence ``src`` to ``dst`` with one byte inside one PNG's image data (IDAT) changed."""
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from mcap.reader import make_reader

    with open(src, "rb") as fh:
        blob = next(CompressedImage.FromString(msg.data).data
                    for _s, _ch, msg in make_reader(fh).iter_messages(topics=[f"/cam{cam}/{kind}"])
                    if msg.sequence == frame)
    data = bytearray(src.read_bytes())
    at = data.find(blob)
    assert at > 0 and data.find(blob, at + 1) < 0
    data[at + 41 + (len(blob) - 41) // 2] ^= 0x5A           # past signature, IHDR and IDAT's header
    dst.write_bytes(bytes(data))


def test_a_damaged_image_is_named_by_file_frame_and_camera(regress_seq, tmp_path):
    from bpfsim.commands.track import run_tracking
    from bpfsim.errors import InputError
    from bpfsim.seqio import open_sequence, read_sequence

    bad = tmp_path / "bad.mcap"
    _corrupt_png(regress_seq.path, bad, frame=5, cam=2)
    lazy = open_sequence(bad)                                 # opens: frames are decoded later
    assert np.array_equal(lazy.edges[4], regress_seq.edges[4])
    with pytest.raises(ValueError, match=rf"^{bad}: frame 5 camera 2: /cam2/edges: not a decodable PNG"):
        lazy.edges[5]
    with pytest.raises(ValueError, match=rf"^{bad}: frame 5 camera 2"):
        read_sequence(bad)
    with pytest.raises(InputError, match=rf"{bad}: frame 5 camera 2.*tracking stopped after 5 of 8 frames"):
        run_tracking(bad, tmp_path / "run.mcap", particles=6, layers=2, seed=1, frames=8)
    assert not (tmp_path / "run.mcap").exists() and (tmp_path / "run.mcap.partial").exists()


def test_plain_apf_loads_neither_scikit_learn_nor_hmmlearn(regress_seq, tmp_path):
    code = (f"import sys; from bpfsim.cli import main; "
            f"main(['track', {str(regress_seq.path)!r}, '-o', {str(tmp_path / 'r.mcap')!r}, '--frames', '2', "
            f"'--particles', '6', '--layers', '2', '--seed', '1', '--quiet']); "
            f"print(sorted(m for m in ('sklearn', 'hmmlearn', 'matplotlib', 'scipy.optimize') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout + out.stderr
