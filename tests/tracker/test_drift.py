"""State drift (tracker.activity.state_drift, HMMDynamics(drift=...)): each HMM state's mean change
of the root's height and heading per frame, learned from the training clips and added at the
temporal prediction.  Real CMU walks and jogs from scenes/cmu; short Baum-Welch runs."""

from __future__ import annotations

import numpy as np
import pytest

from tracker import body as B
from tracker.activity import DRIFT_INDEX, N_OMEGA, HMMDynamics, fit_activity_models, state_drift

from tests.conftest import CMU

CLIPS = {"walk": ["35_01", "07_01"], "jog": ["35_17"]}


def _configs(name):
    from bpfsim.bodyfit import clip_configurations
    from bpfsim.training import load_training_clip

    return clip_configurations(load_training_clip(CMU / f"{name}.amc"))


@pytest.fixture(scope="module")
def trained():
    configs = {a: [_configs(n) for n in ns] for a, ns in CLIPS.items()}
    subjects = {a: [n[:2] for n in ns] for a, ns in CLIPS.items()}
    models = fit_activity_models(configs, subjects, random_state=0, n_states=8, n_iter=10)
    return models, configs, subjects


def test_a_state_drift_is_the_mean_detrended_change_of_the_frames_decoded_to_it(trained):
    models, configs, subjects = trained
    hmm, space = models.hmms["jog"], models.space
    c, subj = configs["jog"][0], subjects["jog"][0]
    D = state_drift(space, hmm, [c], [subj], detrend_frames=1)
    assert D.shape == (hmm.n_states, N_OMEGA)
    off = np.setdiff1d(np.arange(N_OMEGA), DRIFT_INDEX)
    assert np.all(D[:, off] == 0) and np.abs(D[:, DRIFT_INDEX]).max() > 0
    states = hmm.hmm_.predict(space.transform(c[:, B.LIMB_INDEX], space.subject_means_[subj]))
    d = np.diff(c[:, :N_OMEGA], axis=0)
    d[:, 3:] = (d[:, 3:] + np.pi) % (2 * np.pi) - np.pi
    for j in np.unique(states[1:]):
        assert np.allclose(D[j, DRIFT_INDEX], d[states[1:] == j][:, DRIFT_INDEX].mean(axis=0))
    # detrending removes what the whole clip does (a steady turn): a constant added yaw rate is gone
    turned = c.copy()
    turned[:, 3] += 0.01 * np.arange(len(c))
    a = state_drift(space, hmm, [c], [subj], detrend_frames=61)
    b = state_drift(space, hmm, [turned], [subj], detrend_frames=61)
    assert np.allclose(a, b, atol=1e-9)
    assert not np.allclose(state_drift(space, hmm, [turned], [subj], detrend_frames=1), D)
    # the pelvis swings with the jogging stride: states differ by more than a degree a frame
    assert np.ptp(D[:, 3]) > np.radians(1.0)


def test_the_prediction_adds_the_new_state_drift_and_nothing_else(trained):
    models, configs, _ = trained
    names = list(models.hmms)
    rng_tables = np.random.default_rng(5)
    drift = {n: np.where(np.isin(np.arange(N_OMEGA), DRIFT_INDEX), rng_tables.normal(0, 0.01, (h.n_states, N_OMEGA)),
                         0.0) for n, h in models.hmms.items()}
    x0 = configs["walk"][0][30]
    mean = models.space.subject_means_["35"]
    plain = HMMDynamics(models, mean, noise_cov="diagonal")
    drifting = HMMDynamics(models, mean, noise_cov="diagonal", drift=drift)
    for dyn in (plain, drifting):
        dyn.reset(x0)
    x = np.repeat(x0[None], 40, axis=0)
    labels = np.zeros(40, int)
    a, la = plain.disperse(x, labels, 5, 5, 0.5, np.random.default_rng(1))
    b, lb = drifting.disperse(x, labels, 5, 5, 0.5, np.random.default_rng(1))
    assert np.array_equal(la, lb)
    expect = np.stack([drift[names[m]][s] for m, s in zip(lb, drifting._states)])
    assert np.allclose(b[:, B.OMEGA_INDEX] - a[:, B.OMEGA_INDEX], expect, atol=1e-12)
    assert np.allclose(b[:, B.LIMB_INDEX], a[:, B.LIMB_INDEX])
    # annealing layers are untouched
    a4, _ = plain.disperse(a, la, 4, 5, 0.5, np.random.default_rng(2))
    b4, _ = drifting.disperse(a, la, 4, 5, 0.5, np.random.default_rng(2))
    assert np.array_equal(a4, b4)
    with pytest.raises(ValueError, match="drift"):
        HMMDynamics(models, mean, drift={"walk": drift["walk"]})
    with pytest.raises(ValueError, match="drift"):
        HMMDynamics(models, mean, drift={n: d[:, :3] for n, d in drift.items()})

