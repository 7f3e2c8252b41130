"""Run summaries (bpfsim.tracking.summarise_frames): activity accuracy and switch delay.

Labels as in combo-s16 (80 walking frames, then 86 jogging, 60 Hz); the classifier's output
is what a run file holds per frame."""

from __future__ import annotations

import numpy as np
import pytest

from bpfsim.tracking import activity_accuracy, summarise_frames, switch_delay

FPS = 60.0
LABELS = ["walk"] * 80 + ["jog"] * 86
MODELS = ("walk", "jog")


def _classified(switch_at: int) -> list:
    return ["walk"] * switch_at + ["jog"] * (len(LABELS) - switch_at)


@pytest.mark.parametrize("switch_at, delay_s", [(80, 0.0), (107, 27 / FPS), (71, -9 / FPS)])
def test_switch_delay_is_the_time_from_the_label_change_to_the_classifiers(switch_at, delay_s):
    assert switch_delay(_classified(switch_at), LABELS, FPS, MODELS) == pytest.approx(delay_s)


def test_a_switch_never_made_lasts_to_the_end_and_a_single_model_has_no_delay():
    assert switch_delay(["walk"] * len(LABELS), LABELS, FPS, MODELS) == pytest.approx(86 / FPS)
    assert switch_delay(["walk"] * 80, ["walk"] * 80, FPS, MODELS) is None          # no change of label
    assert switch_delay(["walk"] * len(LABELS), LABELS, FPS, ("walk",)) is None


def test_a_single_model_reports_no_activity_accuracy():
    """A walking-only model is 'right' on a walking sequence by construction: no figure, not 100 %."""
    walk = ["walk"] * 100
    assert activity_accuracy(walk, walk, 12, ("walk",)) is None
    s = summarise_frames(np.full(100, 20.0), np.full(100, 0.1), walk, walk, 12, ("walk",), fps=FPS)
    assert "activity_accuracy" not in s and "switch_delay_s" not in s
    # two models: the accuracy leaves out 12 frames either side of the change, and the delay is there
    late = _classified(95)
    s = summarise_frames(np.full(len(LABELS), 20.0), np.full(len(LABELS), 0.1), late, LABELS, 12, MODELS, fps=FPS)
    kept = len(LABELS) - 1 - 24                                     # frame 0 and 68..91 left out
    assert s["activity_accuracy"] == pytest.approx((kept - (95 - 92)) / kept)
    assert s["switch_delay_s"] == pytest.approx(15 / FPS)
    assert s["lost_frames"] == 0
