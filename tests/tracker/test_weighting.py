"""The weighting function on real rendered evidence (scenes/regress-s16.toml)."""

import numpy as np
import pytest

from tracker.weighting import Evidence, errors, errors_numpy, log_weights

pytestmark = pytest.mark.osmesa


def _evidence(seq, t):
    return Evidence(seq.cameras, seq.silhouettes[t], seq.edges[t])


def test_ground_truth_explains_its_own_evidence(regress_seq):
    ev = _evidence(regress_seq, 20)
    edge, sil = errors(regress_seq.body, regress_seq.gt_config[20][None], ev)
    assert edge.shape == sil.shape == (1, 4)
    assert sil.max() < 0.05          # the true cones lie inside the silhouettes
    assert edge.mean() < 0.2         # and their contours on the edges


def test_weight_falls_as_the_pose_is_perturbed(regress_seq, rng):
    seq = regress_seq
    means = []
    for scale in (0.0, 0.02, 0.05, 0.1, 0.2):
        lls = []
        for t in (5, 15, 25, 35):
            x = seq.gt_config[t] + scale * rng.standard_normal((64, 31)) * (scale > 0)
            ll = log_weights(seq.body, x, _evidence(seq, t))
            lls.append(ll[np.isfinite(ll)].mean())
        means.append(np.mean(lls))
    assert np.all(np.diff(means) < 0), means


def test_translation_offset_costs_weight(regress_seq):
    seq = regress_seq
    x = np.repeat(seq.gt_config[10][None], 4, axis=0)
    x[:, 0] += [0.0, 0.03, 0.1, 0.3]
    ll = log_weights(seq.body, x, _evidence(seq, 10))
    assert np.all(np.diff(ll) < 0)


def test_compiled_kernel_matches_numpy_reference(regress_seq, rng):
    seq = regress_seq
    x = seq.gt_config[12] + 0.05 * rng.standard_normal((30, 31))
    ev = _evidence(seq, 12)
    for a, b in zip(errors(seq.body, x, ev), errors_numpy(seq.body, x, ev)):
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_impossible_poses_get_minus_infinity_and_inputs_are_untouched(regress_seq):
    seq = regress_seq
    x = np.repeat(seq.gt_config[10][None], 3, axis=0)
    x[1, 23:31] = 0.0
    x[1, 24], x[1, 28] = np.deg2rad(-30), np.deg2rad(30)      # thighs crossed through each other
    x[2, 26] = np.deg2rad(-90)                                 # knee bent backwards: outside the limits
    before = x.copy()
    ll = log_weights(seq.body, x, _evidence(seq, 10))
    assert np.isfinite(ll[0]) and ll[1] == -np.inf and ll[2] == -np.inf
    assert not np.isnan(ll).any()
    np.testing.assert_array_equal(x, before)


def test_out_of_view_samples_are_skipped(regress_seq):
    seq = regress_seq
    x = seq.gt_config[10].copy()
    x[2] += 50.0                                               # 50 m up: above every camera's view
    edge, sil = errors(seq.body, x[None], _evidence(seq, 10))
    assert np.all(edge == 0) and np.all(sil == 0)


def test_evidence_rejects_wrong_shapes(regress_seq):
    seq = regress_seq
    with pytest.raises(ValueError, match="cameras, height, width"):
        Evidence(seq.cameras, seq.silhouettes[0][:3], seq.edges[0])
