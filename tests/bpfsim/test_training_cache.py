"""The on-disk cache of the default dispersion covariance (bpfsim.training.cached_array)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bpfsim.training import cache_dir, cached_array

CMU = Path(__file__).resolve().parents[2] / "scenes" / "cmu"


def test_cache_reuses_a_result_until_an_input_changes(tmp_path, monkeypatch):
    monkeypatch.setenv("BPF_CACHE", str(tmp_path / "cache"))
    calls = []

    def compute():
        calls.append(1)
        return np.arange(6.0).reshape(2, 3) * len(calls)

    clip = tmp_path / "a.amc"
    clip.write_bytes((CMU / "16_15.amc").read_bytes())
    first = cached_array("t", [clip], "fps=60", compute)
    again = cached_array("t", [clip], "fps=60", compute)
    np.testing.assert_array_equal(first, again)
    assert len(calls) == 1 and len(list((tmp_path / "cache").glob("t-*.npy"))) == 1
    cached_array("t", [clip], "fps=120", compute)              # other settings: computed
    clip.write_bytes(clip.read_bytes() + b"\n")                # other file contents: computed
    changed = cached_array("t", [clip], "fps=60", compute)
    assert len(calls) == 3 and not np.array_equal(changed, first)
    assert not list((tmp_path / "cache").glob(".*"))           # no temporary files left


def test_cache_can_be_switched_off_and_survives_an_unwritable_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("BPF_CACHE", "off")
    assert cache_dir() is None
    assert cached_array("t", [], "", lambda: np.ones(2)).tolist() == [1.0, 1.0]
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("BPF_CACHE", str(blocker / "cache"))
    assert cached_array("t", [], "", lambda: np.zeros(3)).tolist() == [0.0, 0.0, 0.0]
