"""The on-disk cache of the default dispersion covariance (bpfsim.training.cached_array)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bpfsim.training import cached_array

CMU = Path(__file__).resolve().parents[2] / "scenes" / "cmu"


def test_cache_reuses_a_result_until_an_input_changes(tmp_path):
    folder = tmp_path / "cache"
    calls = []

    def compute():
        calls.append(1)
        return np.arange(6.0).reshape(2, 3) * len(calls)

    clip = tmp_path / "a.amc"
    clip.write_bytes((CMU / "16_15.amc").read_bytes())
    first = cached_array("t", [clip], "fps=60", compute, cache=folder)
    again = cached_array("t", [clip], "fps=60", compute, cache=folder)
    np.testing.assert_array_equal(first, again)
    assert len(calls) == 1 and len(list(folder.glob("t-*.npy"))) == 1
    cached_array("t", [clip], "fps=120", compute, cache=folder)        # other settings: computed
    clip.write_bytes(clip.read_bytes() + b"\n")                        # other file contents: computed
    changed = cached_array("t", [clip], "fps=60", compute, cache=folder)
    assert len(calls) == 3 and not np.array_equal(changed, first)
    assert not list(folder.glob(".*"))                                 # no temporary files left


def test_cache_can_be_skipped_and_survives_an_unwritable_folder(tmp_path):
    calls = []
    for _ in range(2):
        cached_array("t", [], "", lambda: calls.append(1) or np.ones(2), cache=False)
    assert len(calls) == 2
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert cached_array("t", [], "", lambda: np.zeros(3), cache=blocker / "cache").tolist() == [0.0, 0.0, 0.0]
