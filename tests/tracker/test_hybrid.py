"""Hybrid dispersion (tracker.hybrid): HMM layers, then full-space refinement layers.

Real CMU clips from scenes/cmu; the models are trained on a few clips with a
short Baum-Welch run (the tests check what the dispersion does to particles,
not how good the models are).
"""

from __future__ import annotations

import numpy as np
import pytest

from tracker import body as B
from tracker.activity import HMMDynamics, fit_activity_models
from tracker.hybrid import HybridDynamics

from tests.conftest import CMU

WALK = ["35_01", "07_01"]


def _configs(name):
    from bpfsim.bodyfit import clip_configurations
    from bpfsim.training import load_training_clip

    return clip_configurations(load_training_clip(CMU / f"{name}.amc"))


@pytest.fixture(scope="module")
def hmm():
    models = fit_activity_models({"walk": [_configs(n) for n in WALK]}, {"walk": [n[:2] for n in WALK]},
                                 random_state=0, n_states=8, n_iter=10)
    x16 = _configs("16_16")
    dyn = HMMDynamics(models, subject_mean=models.space.subject_mean([x16]), noise_cov="diagonal")
    return dyn, x16[40], models


def _hybrid(hmm, carry="estimate", K=2):
    dyn, _, models = hmm
    return HybridDynamics(dyn, models.P_full, refine_layers=K, carry=carry)


def test_refinement_layers_leave_the_activity_space_and_keep_labels(hmm, rng):
    hyb = _hybrid(hmm)
    x0 = hmm[1]
    x, labels = hyb.initial(x0, 50, rng)
    # the true pose itself lies off the eta = 4 space
    rho0 = np.linalg.norm(hyb.residual(x0[None]))
    assert rho0 > 0.05
    x1, l1 = hyb.disperse(x, labels, 2, 5, 0.5, rng)       # r = 2 <= K: refinement
    assert np.array_equal(l1, labels)
    moved = np.linalg.norm(hyb.residual(x1) - hyb.residual(x), axis=1)
    assert np.all(moved > 1e-3), "refinement must move particles off the activity space"
    # the refinement noise is N(0, s P_r) in every refinement layer
    P = hmm[2].P_full
    z = np.random.default_rng(7).standard_normal(x.shape) @ np.linalg.cholesky(P + 1e-12 * np.eye(B.N_DOF)).T
    for r in (1, 2):
        xr, _ = hyb.disperse(x, labels, r, 5, 0.5, np.random.default_rng(7))
        assert np.allclose(xr - x, np.sqrt(hyb.refine_scale) * z)


def test_hmm_layers_carry_the_residual_as_chosen(hmm, rng):
    x0 = hmm[1]
    for carry in ("estimate", "particle", "none"):
        hyb = _hybrid(hmm, carry=carry)
        x, labels = hyb.initial(x0, 30, rng)
        x, labels = hyb.disperse(x, labels, 1, 5, 0.5, rng)     # refine: particles leave the space
        rho = hyb.residual(x)
        estimate = x[3]
        hyb.end_frame(estimate)
        rho_est = hyb.residual(estimate[None])
        for r in (5, 4):                                         # prediction, then an annealing layer
            x, labels = hyb.disperse(x, labels, r, 5, 0.5, rng)
            expect = {"estimate": np.broadcast_to(rho_est, rho.shape), "particle": rho, "none": 0.0}[carry]
            assert np.allclose(hyb.residual(x), expect, atol=1e-9), carry
    # at the start, the residual of x0 itself is handed on
    hyb = _hybrid(hmm)
    x, labels = hyb.initial(x0, 10, rng)
    x, _ = hyb.disperse(x, labels, 5, 5, 0.5, rng)
    assert np.allclose(hyb.residual(x), hyb.residual(x0[None]), atol=1e-9)


def test_the_residual_handed_to_the_next_frame_decays_by_carry_decay(hmm, rng):
    """carry_decay = d: the prediction layer hands on d x the estimate's residual (a random walk of
    search noise would otherwise build up); the annealing layers after it keep each particle's."""
    x0 = hmm[1]
    for d in (1.0, 0.95, 0.5, 0.0):
        hyb = HybridDynamics(hmm[0], hmm[2].P_full, refine_layers=2, carry_decay=d)
        x, labels = hyb.initial(x0, 30, rng)
        x, labels = hyb.disperse(x, labels, 1, 5, 0.5, rng)
        estimate = x[3]
        hyb.end_frame(estimate)
        rho_est = hyb.residual(estimate[None])
        assert np.linalg.norm(rho_est) > 0.05
        x, labels = hyb.disperse(x, labels, 5, 5, 0.5, rng)      # the prediction
        assert np.allclose(hyb.residual(x), np.broadcast_to(d * rho_est, (30, rho_est.shape[1])), atol=1e-9), d
        rho = hyb.residual(x)
        x, labels = hyb.disperse(x, labels, 4, 5, 0.5, rng)      # an annealing layer: kept
        assert np.allclose(hyb.residual(x), rho, atol=1e-9), d
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="carry_decay"):
            HybridDynamics(hmm[0], hmm[2].P_full, carry_decay=bad)


def test_hmm_layers_are_the_hmm_method_counted_from_the_top(hmm):
    """Layer r > K of R is HMM layer r - K of R - K: the same draws as HMMDynamics itself."""
    dyn, x0, _ = hmm
    hyb = _hybrid(hmm, carry="none", K=2)
    x, labels = hyb.initial(x0, 20, np.random.default_rng(1))
    for r in (5, 4, 3):
        dyn.reset(x0)
        a, la = dyn.disperse(x, labels, r - 2, 3, 0.5, np.random.default_rng(r))
        hyb.reset(x0)
        b, lb = hyb.disperse(x, labels, r, 5, 0.5, np.random.default_rng(r))
        assert np.array_equal(la, lb) and np.allclose(a, b)


def test_bad_settings_are_refused(hmm):
    dyn, _, models = hmm
    with pytest.raises(ValueError, match="refine_layers"):
        HybridDynamics(dyn, models.P_full, refine_layers=0)
    with pytest.raises(ValueError, match="P_r"):
        HybridDynamics(dyn, np.eye(B.N_DOF - 1))
    with pytest.raises(ValueError, match="positive definite"):
        HybridDynamics(dyn, -np.eye(B.N_DOF))
    with pytest.raises(ValueError, match="carry"):
        HybridDynamics(dyn, models.P_full, carry="all")
    with pytest.raises(ValueError, match="refine_scale"):
        HybridDynamics(dyn, models.P_full, refine_scale=0.0)
