"""Shared fixtures: real clips from scenes/, seeded generators."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "scenes"
CMU = SCENES / "cmu"


def standing_body(swing: bool = False):
    """A hand-made standing cone body (no MoCap): ``(BodyModel, x (31,))``.

    ``swing`` moves the left arm forward and the left leg back, so limbs overlap in side views.
    """
    from tracker.body import N_DOF, BodyModel

    rest = np.array([[0, 0, 0.50], [0, 0, 0.26], [0, 0, -0.29], [0, 0, -0.25], [0, 0, -0.29], [0, 0, -0.25],
                     [0, 0, -0.42], [0, 0, -0.42], [0, 0, -0.42], [0, 0, -0.42]], float)
    model = BodyModel.from_lengths(rest, [[0, 0.18, -0.03], [0, -0.18, -0.03]], [[0, 0.09, -0.05], [0, -0.09, -0.05]],
                                   [[0, 1.0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, -1.0, 0]], name="standing")
    x = np.zeros(N_DOF)
    x[2] = 0.94
    if swing:
        x[11], x[23] = 0.5, -0.3
    return model, x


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


@pytest.fixture(scope="session")
def regress_seq(tmp_path_factory):
    """scenes/regress-s16.toml rendered once per test session (40 frames, 328 x 245, 4 cameras)."""
    from bpfsim.generate import generate
    from bpfsim.render.pyrender_backend import osmesa_library_available
    from bpfsim.scene import load_scene
    from bpfsim.seqio import read_sequence

    ok, why = osmesa_library_available()
    if not ok:
        pytest.skip(why)
    path = tmp_path_factory.mktemp("seq") / "regress-s16.mcap"
    generate(load_scene(SCENES / "regress-s16.toml"), path)
    return read_sequence(path)


@pytest.fixture(scope="session")
def small_models(tmp_path_factory):
    """Activity models trained quickly on a few clips (those of the regression check)."""
    from bpfsim.regression import train_check_models

    return train_check_models(tmp_path_factory.mktemp("models"))
