"""The weighting function on real rendered evidence (scenes/regress-s16.toml)."""

import numpy as np
import pytest

from tracker.weighting import (Evidence, check_terms, coverage_errors, coverage_errors_numpy, errors, errors_numpy,
                               log_weights)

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


def test_a_body_outside_every_camera_scores_worse_than_one_inside(regress_seq):
    seq = regress_seq
    ev = _evidence(seq, 10)
    x = np.repeat(seq.gt_config[10][None], 4, axis=0)
    x[1, 2] += 50.0                                            # 50 m up: above every camera's view
    x[2, 0] += 30.0                                            # 30 m away along x: outside the capture area
    x[3, :2] += 0.3                                            # inside the views, 0.42 m off the truth
    ll = log_weights(seq.body, x, ev)
    assert ll[1] < ll[3] and ll[2] < ll[3] and ll[3] < ll[0]
    # a camera that sees none of the body gives the worst score: every sample costs 1
    edge, sil = errors(seq.body, x[1:2], ev)
    np.testing.assert_array_equal(edge, 1.0)
    np.testing.assert_array_equal(sil, 1.0)
    assert ll[1] == -2.0 * len(seq.cameras)


def test_samples_out_of_one_image_are_charged_in_the_kernel_and_the_reference(regress_seq, rng):
    seq = regress_seq
    ev = _evidence(seq, 10)
    x = np.repeat(seq.gt_config[10][None], 12, axis=0)
    x[:, :2] += np.linspace(0.0, 6.0, 12)[:, None]             # walked out through the edge of the views
    x[1:] += 0.02 * rng.standard_normal(x[1:].shape)
    for a, b in zip(errors(seq.body, x, ev), errors_numpy(seq.body, x, ev)):
        np.testing.assert_allclose(a, b, atol=1e-12)
    edge, sil = errors(seq.body, x, ev)
    assert sil[-1].min() == 1.0 and sil[0].max() < 0.05      # far out: all charged; at the truth: seen


def test_evidence_rejects_wrong_shapes(regress_seq):
    seq = regress_seq
    with pytest.raises(ValueError, match="cameras, height, width"):
        Evidence(seq.cameras, seq.silhouettes[0][:3], seq.edges[0])


# --- the coverage (bidirectional silhouette) term ---------------------------------

ALL_TERMS = ("edge", "silhouette", "coverage")


def test_coverage_kernel_matches_numpy_reference(regress_seq, rng):
    seq = regress_seq
    x = seq.gt_config[12] + 0.05 * rng.standard_normal((30, 31))
    x[0, 2] += 50.0                                            # one body above every camera
    ev = _evidence(seq, 12)
    np.testing.assert_array_equal(coverage_errors(seq.body, x, ev), coverage_errors_numpy(seq.body, x, ev))


def test_ground_truth_covers_its_silhouettes_and_a_shift_uncovers_them(regress_seq):
    seq = regress_seq
    ev = _evidence(seq, 10)
    x = np.repeat(seq.gt_config[10][None], 5, axis=0)
    x[:, 0] += [0.0, 0.01, 0.02, 0.05, 0.1]
    cov = coverage_errors(seq.body, x, ev)
    assert cov.shape == (5, 4)
    assert cov[0].max() < 0.05
    assert np.all(np.diff(cov.sum(axis=1)) > 0), cov.sum(axis=1)
    away = seq.gt_config[10].copy()
    away[2] += 50.0
    np.testing.assert_array_equal(coverage_errors(seq.body, away[None], ev), 1.0)   # nothing explained


def test_coverage_pins_the_root_position_the_one_sided_likelihood_leaves_loose(regress_seq):
    """Over a 9 x 9 x 9 grid of root offsets (+-4 cm), the best-scoring offset of the true pose."""
    seq = regress_seq
    g = np.linspace(-0.04, 0.04, 9)
    D = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    off = {}
    for terms in (("edge", "silhouette"), ALL_TERMS):
        dist = []
        for t in (2, 10, 18, 26, 34):
            X = np.repeat(seq.gt_config[t][None], len(D), axis=0)
            X[:, :3] += D
            dist.append(np.linalg.norm(D[np.argmax(log_weights(seq.body, X, _evidence(seq, t), terms=terms))]))
        off[terms] = 1000.0 * np.mean(dist)
    assert off[ALL_TERMS] <= 4.0, off
    assert off[ALL_TERMS] < off[("edge", "silhouette")], off


def test_terms_are_summed_as_asked(regress_seq, rng):
    seq = regress_seq
    ev = _evidence(seq, 5)
    x = seq.gt_config[5] + 0.02 * rng.standard_normal((8, 31))
    edge, sil = errors(seq.body, x, ev)
    cov = coverage_errors(seq.body, x, ev)
    ll = log_weights(seq.body, x, ev, terms=ALL_TERMS)
    ok = np.isfinite(ll)
    assert ok.any()
    np.testing.assert_allclose(ll[ok], -(edge + sil + cov).sum(axis=1)[ok])
    np.testing.assert_allclose(log_weights(seq.body, x, ev, terms=["coverage"])[ok], -cov.sum(axis=1)[ok])
    np.testing.assert_allclose(log_weights(seq.body, x, ev)[ok], -(edge + sil).sum(axis=1)[ok])


def test_unknown_or_empty_terms_are_refused():
    assert check_terms(["edge", "coverage"]) == ("edge", "coverage")
    with pytest.raises(ValueError, match="unknown weighting terms.*'edges'"):
        check_terms(("edges",))
    with pytest.raises(ValueError, match="unknown weighting terms"):
        check_terms(())


# --- the fused compiled path (issue 12) -------------------------------------------

def _mixed_particles(seq, t, rng, n=200):
    """Particles round the truth at several spreads, some impossible, some out of view."""
    spread = np.resize(np.repeat([0.0, 0.02, 0.1, 0.3], -(-n // 4)), n)
    x = seq.gt_config[t] + spread[:, None] * rng.standard_normal((n, 31))
    x[:6, :2] += np.linspace(0.5, 8.0, 6)[:, None]            # walked out through the edge of the views
    x[6, 2] += 50.0                                           # above every camera
    x[7, 23:31] = 0.0
    x[7, 24], x[7, 28] = np.deg2rad(-30), np.deg2rad(30)      # thighs through each other
    x[8, 26] = np.deg2rad(-90)                                # knee bent backwards
    x[9, 3] += 4 * np.pi                                      # yaw wrapped twice: same pose
    return x


@pytest.mark.parametrize("terms", [("edge", "silhouette"), ("edge",), ("silhouette", "coverage"),
                                   ("edge", "silhouette", "coverage")])
def test_fused_kernel_matches_the_numpy_reference(regress_seq, rng, terms):
    """One compiled kernel (kinematics, limits, intersection, both terms) against the NumPy parts."""
    from tracker.weighting import log_weights_numpy

    seq = regress_seq
    for t in (3, 21, 38):
        ev = _evidence(seq, t)
        x = _mixed_particles(seq, t, rng)
        a, b = log_weights(seq.body, x, ev, terms=terms), log_weights_numpy(seq.body, x, ev, terms=terms)
        np.testing.assert_array_equal(np.isfinite(a), np.isfinite(b))
        assert np.isfinite(a).mean() > 0.5 and not np.isfinite(a[7:9]).any()
        np.testing.assert_allclose(a[np.isfinite(a)], b[np.isfinite(b)], rtol=0, atol=1e-12)


def test_log_weights_do_not_depend_on_the_thread_count(regress_seq, rng):
    """Particles are split across threads, each computed alone: the same bits with 1 or 2 threads."""
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one CPU: numba has one thread")
    seq = regress_seq
    ev = _evidence(seq, 12)
    x = _mixed_particles(seq, 12, rng, n=301)
    before = numba.get_num_threads()
    try:
        out = {}
        for k in (1, 2):
            numba.set_num_threads(k)
            out[k] = (log_weights(seq.body, x, ev), log_weights(seq.body, x, ev, terms=ALL_TERMS), errors(seq.body, x, ev))
    finally:
        numba.set_num_threads(before)
    np.testing.assert_array_equal(out[1][0], out[2][0])
    np.testing.assert_array_equal(out[1][1], out[2][1])
    for a, b in zip(out[1][2], out[2][2]):
        np.testing.assert_array_equal(a, b)


def test_log_weights_accepts_one_configuration_and_a_custom_pattern(regress_seq):
    from tracker.weighting import SamplePattern, log_weights_numpy

    seq = regress_seq
    ev = _evidence(seq, 10)
    x = seq.gt_config[10]
    one = log_weights(seq.body, x, ev)
    assert one.shape == (1,) and one[0] == log_weights(seq.body, x[None], ev)[0]
    dense = SamplePattern.default(n_edge=25, n_rows=9, n_across=5)
    assert (dense.n_edge, dense.n_samples) == (50, 2 * 25 + 9 * 5) and dense.s.shape == dense.u.shape
    assert dense.s.size >= dense.n_samples and dense.s.size % 8 == 0          # padded for the compiled loop
    np.testing.assert_array_equal(dense.s[:50:2], dense.edge_s)
    np.testing.assert_array_equal(dense.u[50:95].reshape(9, 5), np.tile(dense.sil_u, (9, 1)))
    np.testing.assert_allclose(log_weights(seq.body, x, ev, pattern=dense),
                               log_weights_numpy(seq.body, x, ev, pattern=dense), rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match=r"\(N, 31\)"):
        log_weights(seq.body, np.zeros((3, 30)), ev)


def test_full_lens_model_matches_the_reference(regress_seq, rng):
    """Cameras with every distortion term (k1 k2 p1 p2 k3) take the kernel's general path."""
    import dataclasses

    from tracker.weighting import log_weights_numpy

    seq = regress_seq
    cams = [dataclasses.replace(c, dist=np.array([-0.2, 0.05, 0.002 * (-1) ** i, -0.001, 0.01]))
            for i, c in enumerate(seq.cameras)]
    ev = Evidence(cams, seq.silhouettes[15], seq.edges[15])
    x = _mixed_particles(seq, 15, rng)
    a, b = log_weights(seq.body, x, ev), log_weights_numpy(seq.body, x, ev)
    np.testing.assert_array_equal(np.isfinite(a), np.isfinite(b))
    np.testing.assert_allclose(a[np.isfinite(a)], b[np.isfinite(b)], rtol=0, atol=1e-12)
    plain = log_weights(seq.body, x, _evidence(seq, 15))
    ok = np.isfinite(a)
    assert np.abs(a[ok] - plain[ok]).max() > 1e-3                        # the lens terms are used
