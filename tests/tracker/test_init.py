"""The evidence-only start (tracker/init.py) on the first frames of the shipped scenes.

Real data: the first 16 frames (0.25 s, what the heading needs) of scenes/walk-s16.toml
and scenes/combo-s16.toml, rendered once per module.  combo-s16's first frame is the
hard one: the person stands in a corner of the capture area, half outside two of the
four images.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import SCENES

HEAD_FRAMES = 16


@pytest.fixture(scope="module", params=["walk-s16", "combo-s16"])
def head(request, tmp_path_factory):
    """(sequence, evidences) of the first HEAD_FRAMES frames of a shipped scene."""
    from bpfsim.generate import generate
    from bpfsim.render.pyrender_backend import osmesa_library_available
    from bpfsim.scene import load_scene
    from bpfsim.seqio import read_sequence
    from tracker.weighting import Evidence

    ok, why = osmesa_library_available()
    if not ok:
        pytest.skip(why)
    path = tmp_path_factory.mktemp("init") / f"{request.param}.mcap"
    generate(load_scene(SCENES / f"{request.param}.toml"), path, frames=HEAD_FRAMES)
    seq = read_sequence(path)
    return seq, [Evidence(seq.cameras, seq.silhouettes[t], seq.edges[t]) for t in range(HEAD_FRAMES)]


def test_hull_finds_the_person_and_nobody_in_an_empty_frame(head):
    from tracker.init import locate
    from tracker.weighting import Evidence

    seq, evs = head
    hull = locate(evs[0])
    # measured: 4 mm (walk-s16), 110 mm (combo-s16: only two cameras see all of the person)
    assert np.linalg.norm(hull.xy - seq.gt_config[0, :2]) < 0.15
    # the hull's top is the top of the head (measured within 15 mm)
    from tracker.body import JOINTS, joint_centres

    head_z = joint_centres(seq.body, seq.gt_config[0])[0, JOINTS.index("head"), 2]
    assert abs(hull.top_m - head_z) < 0.03
    empty = Evidence(seq.cameras, np.zeros_like(seq.silhouettes[0]), seq.edges[0])
    assert locate(empty) is None


def test_auto_start_places_the_root_within_100_mm(head):
    """The issue's requirement: ``auto`` places the root within 100 mm of the truth on frame 0
    (measured 7-49 mm over seeds 0-4 with the neutral bank of plain APF)."""
    from tracker.init import auto_start

    seq, evs = head
    for seed in (0, 1):
        r = auto_start(seq.body, evs, np.random.default_rng(seed))
        assert np.linalg.norm(r.estimate[:2] - seq.gt_config[0, :2]) < 0.100
        assert abs(r.estimate[2] - seq.gt_config[0, 2]) < 0.06          # pelvis height, m
        # the heading comes from the motion of the first 0.25 s (measured within 0.06 rad)
        assert r.yaw_prior is not None and abs(r.yaw_prior - seq.gt_config[0, 3]) < 0.15
        assert r.seconds > 0 and r.evaluations == 400 * 24


def test_auto_start_is_deterministic_and_refuses_no_frames(head):
    from tracker.init import auto_start

    seq, evs = head
    a = auto_start(seq.body, evs[:3], np.random.default_rng(7))
    b = auto_start(seq.body, evs[:3], np.random.default_rng(7))
    np.testing.assert_array_equal(a.estimate, b.estimate)
    with pytest.raises(ValueError, match="at least one frame"):
        auto_start(seq.body, [], np.random.default_rng(0))


def test_heading_from_motion():
    from tracker.init import heading_from_motion

    t = np.arange(15)[:, None]
    assert heading_from_motion(0.02 * t * np.array([[0.0, 1.0]])) == pytest.approx(np.pi / 2)
    assert heading_from_motion(0.001 * t * np.array([[1.0, 1.0]])) is None      # standing still


def test_reinitialise_returns_its_last_population_and_searches_with_more_particles(head):
    """The restart's search hands back its last population and weights (the filter restarts from
    them), and by default searches with REINIT_PARTICLES a layer, ten times the start's."""
    from tracker.init import REINIT_PARTICLES, SCHEDULE, reinitialise

    seq, evs = head
    last_good = seq.gt_config[0].copy()
    last_good[:2] += 0.2                                  # the person moved while hidden
    r = reinitialise(seq.body, evs[0], last_good, np.random.default_rng(3), n_particles=300)
    assert r.particles.shape == (300, 31) and r.weights.shape == (300,)
    assert np.isclose(r.weights.sum(), 1.0) and (r.weights >= 0).all()
    assert np.linalg.norm(r.estimate[:2] - seq.gt_config[0, :2]) < 0.15
    # a population, not copies of one point
    assert np.unique(np.round(r.particles, 6), axis=0).shape[0] > 30
    again = reinitialise(seq.body, evs[0], last_good, np.random.default_rng(3), n_particles=300)
    np.testing.assert_array_equal(r.particles, again.particles)
    full = reinitialise(seq.body, evs[0], last_good, np.random.default_rng(3))
    layers = sum(n for _, n in SCHEDULE)
    assert REINIT_PARTICLES == 4000 and full.evaluations == REINIT_PARTICLES * layers
    assert full.particles.shape == (REINIT_PARTICLES, 31)


def test_anneal_pose_keeps_its_two_value_return_unless_asked(monkeypatch):
    """``return_particles`` adds the last population and its weights; without it the search returns
    (estimate, best) as before, from the same random numbers."""
    import tracker.init as I
    from tracker.body import N_DOF

    # a stand-in weighting function: the root wants to be at (1, 1)
    monkeypatch.setattr(I, "log_weights", lambda model, x, evidence, terms=None: -np.sum((x[:, :2] - 1.0) ** 2, 1))
    args = (None, None, (0.8, 1.2), 0.0, np.zeros((1, 22)))
    kw = dict(n_particles=50, schedule=(("all", 3),), height_m=0.9)
    out = I.anneal_pose(*args, np.random.default_rng(0), **kw)
    assert len(out) == 2 and out[0].shape == (N_DOF,) and out[1].shape == (3,)
    est, best, x, W = I.anneal_pose(*args, np.random.default_rng(0), return_particles=True, **kw)
    np.testing.assert_array_equal(est, out[0])
    np.testing.assert_array_equal(best, out[1])
    assert x.shape == (50, N_DOF) and W.shape == (50,) and np.isclose(W.sum(), 1.0)


def test_filter_started_from_a_particle_set_keeps_its_hypotheses():
    """AnnealedPF.start_from draws the filter's particles from a weighted set: both of two
    hypotheses survive in proportion to their weights (start(x0) puts every particle on one point);
    the dynamics are reset as by start."""
    from tracker.apf import AnnealedPF
    from tracker.dynamics import GaussianDynamics

    class Recording(GaussianDynamics):
        def reset(self, x0):
            self.reset_to = np.array(x0)

    dyn = Recording(1e-6 * np.eye(31))
    pf = AnnealedPF(dyn, 40, 3, 0.5, "systematic", np.random.default_rng(1))
    a, b = np.zeros(31), np.zeros(31)
    b[11] = 1.0                                           # the left shoulder swung the other way
    cloud = np.array([a] * 30 + [b] * 10)
    w = np.array([1.0] * 30 + [3.0] * 10)                 # half the weight on each hypothesis
    pf.start_from(cloud, w, estimate=a)
    assert pf.x.shape == (40, 31) and pf.labels.shape == (40,)
    n_b = int(np.sum(pf.x[:, 11] == 1.0))
    assert 15 <= n_b <= 25                                # about half, not all on one point
    np.testing.assert_array_equal(dyn.reset_to, a)
    pf2 = AnnealedPF(dyn, 40, 3, 0.5, "systematic", np.random.default_rng(1))
    pf2.start_from(cloud, w, estimate=a)
    np.testing.assert_array_equal(pf.x, pf2.x)            # the same seed, the same start
    pf.start(a)
    assert np.all(pf.x == a)
    pf.start_from(cloud)                                  # uniform weights, estimate the (rotation) mean
    assert 0.15 < dyn.reset_to[11] < 0.3
    with pytest.raises(ValueError, match="weights"):
        pf.start_from(cloud, -w)
    with pytest.raises(ValueError, match="particles"):
        pf.start_from(np.zeros((0, 31)))


def test_hmm_filter_started_from_a_set_resets_its_history():
    """For the HMM dispersion start_from resets the estimate history to the given estimate and
    draws labels over every model, as start does."""
    from tracker.activity import HMMDynamics

    dyn = HMMDynamics.__new__(HMMDynamics)                # no models needed for the bookkeeping
    dyn.model_names = ("walk", "jog")
    from tracker.apf import AnnealedPF

    pf = AnnealedPF(dyn, 40, 3, 0.5, "systematic", np.random.default_rng(0))
    est = np.arange(31) * 0.01
    pf.start_from(np.repeat(est[None], 5, axis=0) + np.random.default_rng(2).normal(0, 0.01, (5, 31)), None, est)
    np.testing.assert_array_equal(dyn._history[0], est)
    np.testing.assert_array_equal(dyn._history[1], est)
    assert set(np.unique(pf.labels)) == {0, 1}
    assert np.unique(pf.x, axis=0).shape[0] > 1
