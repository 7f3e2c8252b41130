"""Shared fixtures: real clips from scenes/, seeded generators."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "scenes"
CMU = SCENES / "cmu"


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def walk16():
    """Subject 16 walking (16_15, glitch frames dropped, 60 Hz): (clip, model, configs)."""
    from bpfsim.bodyfit import clip_configurations, fit_body_model
    from bpfsim.mocap import first_clean_frame, load_clip

    clip = load_clip(CMU / "16_15.amc")
    clip = clip.slice(first_clean_frame(clip), clip.n_frames).resample(60.0)
    return clip, fit_body_model(clip), clip_configurations(clip)
