"""Activity models (tracker.activity): PCA space, HMMs, HMM dispersion.

Real CMU clips from scenes/cmu.  To keep every test at a few seconds the
shared ``models`` fixture trains on a subset (walk: 35_01-04 + 07_01; jog:
35_17-19) and stops Baum-Welch after 30 iterations -- the tests that use it
compare models or check synthesis against the model's own parameters, which
does not need converged training.  Convergence itself is checked on a small
model trained to the end.  The PCA floor uses the full default training set
(PCA only, no HMM).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from tracker import body as B
from tracker.activity import ActivityHMM, ActivityModels, ActivitySpace, HMMDynamics, fit_activity_models

from tests.conftest import CMU, ROOT

S16_OTHER = ["16_16", "16_21", "16_22", "16_31", "16_32", "16_35", "16_36", "16_45", "16_46", "16_56"]
WALK = ["35_01", "35_02", "35_03", "35_04", "07_01"]
JOG = ["35_17", "35_18", "35_19"]

_CACHE: dict = {}


def clip_data(name: str):
    """(configs (F, 31), body model, mocap joints (F, 15, 3)) of a bundled clip at 60 Hz, glitches dropped."""
    if name not in _CACHE:
        from bpfsim.bodyfit import clip_configurations, fit_body_model, mocap_joint_centres
        from bpfsim.training import load_training_clip

        clip = load_training_clip(CMU / f"{name}.amc")
        _CACHE[name] = (clip_configurations(clip), fit_body_model(clip), mocap_joint_centres(clip))
    return _CACHE[name]


def configs(name: str) -> np.ndarray:
    return clip_data(name)[0]


@pytest.fixture(scope="module")
def models() -> ActivityModels:
    return fit_activity_models(
        {"walk": [configs(n) for n in WALK], "jog": [configs(n) for n in JOG]},
        {"walk": [n[:2] for n in WALK], "jog": [n[:2] for n in JOG]},
        random_state=0, n_iter=30, clip_names={"walk": WALK, "jog": JOG},
    )


S16_WALK = ["16_15", "16_16", "16_21", "16_22", "16_31", "16_32"]


def mean16(space: ActivitySpace, tracked: str) -> np.ndarray:
    """Subject 16's mean limb vector from its walking clips (the reference activity) other than ``tracked``."""
    return space.subject_mean([configs(n) for n in S16_WALK if n != tracked])


# ------------------------------------------------------------------ models and space


@pytest.mark.parametrize("clip, best", [("16_15", "walk"), ("16_35", "jog")])
def test_held_out_activity_is_best_explained_by_its_model(models, clip, best):
    space = models.space
    f = space.transform(configs(clip)[:, B.LIMB_INDEX], mean16(space, clip))
    per_frame = models.score_per_frame(f)
    other = "jog" if best == "walk" else "walk"
    assert per_frame[best] > per_frame[other] + 1.0, per_frame


def test_baum_welch_runs_to_convergence():
    space = ActivitySpace(4).fit([configs(n) for n in JOG], ["35"] * len(JOG))
    X = [space.transform(configs(n)[:, B.LIMB_INDEX], space.subject_means_["35"]) for n in JOG]
    h = ActivityHMM(30, random_state=3, n_iter=500, tol=1e-2).fit(np.concatenate(X), [len(x) for x in X])
    assert h.converged_ and 10 < h.n_iter_ < 500
    assert len(h.loglik_curve_) == h.n_iter_
    assert h.loglik_curve_[-1] > h.loglik_curve_[0]
    # EM is monotone up to the eigenvalue floor's small perturbations
    assert np.all(np.diff(h.loglik_curve_) > -1e-3 * abs(h.loglik_curve_[-1]))
    np.testing.assert_allclose(h.startprob_, 1 / 30)              # kept flat
    np.testing.assert_allclose(h.transmat_.sum(1), 1.0)
    assert np.all(h.transmat_ > 0)                                  # no all-zero rows
    assert np.all(np.linalg.eigvalsh(h.covars_) >= 0.999 * h.min_covar)


def test_guards_repair_degenerate_parameters():
    h = ActivityHMM(2, random_state=0, min_covar=1e-3)
    bad_cov = np.array([[[1.0, 1.0], [1.0, 1.0]], [[1e-9, 0.0], [0.0, -1.0]]])   # singular, indefinite
    h._set_params(np.full(2, 0.5), np.array([[0.0, 0.0], [0.3, 0.7]]), np.zeros((2, 2)), bad_cov)
    assert np.all(np.linalg.eigvalsh(h.covars_) >= 0.999e-3)
    np.testing.assert_allclose(h.transmat_[0], 0.5)                 # zero row -> uniform
    assert np.isfinite(h.score(np.zeros((3, 2))))


def test_space_round_trip_and_features(models):
    space = models.space
    x = configs("16_15")[:50]
    mu = mean16(space, "16_15")
    z = space.to_features(x, mu)
    assert z.shape == (50, 9 + space.eta)
    np.testing.assert_array_equal(z[:, :9], x[:, :9])
    x2 = space.from_features(z, mu)
    np.testing.assert_allclose(space.to_features(x2, mu), z, atol=1e-12)   # projection is idempotent
    # a 2*pi shift of any limb angle does not change the features
    x3 = x.copy()
    x3[:, B.LIMB_INDEX[10]] += 2 * np.pi
    np.testing.assert_allclose(space.to_features(x3, mu), z, atol=1e-9)


def test_save_load_round_trip(models, tmp_path):
    models.save(tmp_path / "m")
    loaded = ActivityModels.load(tmp_path / "m")
    assert loaded.names == models.names and loaded.clips == models.clips
    for n in models.names:
        a, b = models.hmms[n], loaded.hmms[n]
        for k in ("startprob_", "transmat_", "means_", "covars_", "loglik_curve_"):
            np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    np.testing.assert_array_equal(loaded.P_full, models.P_full)
    f = loaded.space.transform(configs("16_15")[:, B.LIMB_INDEX], mean16(loaded.space, "16_15"))
    assert loaded.score_per_frame(f) == models.score_per_frame(f)
    for p in (tmp_path / "m").glob("*.npz"):
        np.load(p, allow_pickle=False).files                         # readable without pickle


# ------------------------------------------------------------------ dispersion


def _identity_transition_models(models: ActivityModels) -> ActivityModels:
    """The walking model alone, with every state transitioning to itself."""
    src = models.hmms["walk"]
    h = ActivityHMM(src.n_states, random_state=0, min_covar=src.min_covar)
    h._set_params(src.startprob_, np.eye(src.n_states), src.means_, src.covars_)
    return ActivityModels(models.space, {"walk": h}, models.P_omega, models.P_full, fps=60.0)


def test_layer_R_synthesis_emits_from_the_state(models):
    one = _identity_transition_models(models)
    h, space = one.hmms["walk"], one.space
    mu = mean16(space, "16_15")
    j = int(np.argmax(models.hmms["walk"].occupancy_))
    x0 = space.from_features(np.r_[configs("16_15")[0, :9], h.means_[j]][None], mu)[0]
    dyn = HMMDynamics(one, mu)
    n = 5000
    x, lab = dyn.initial(x0, n, np.random.default_rng(1))
    x1, lab1 = dyn.disperse(x, lab, 5, 5, 0.5, np.random.default_rng(2))
    f = space.to_features(x1, mu)[:, 9:]
    S = h.covars_[j]
    se = np.sqrt(np.diag(S) / n)
    assert np.all(np.abs(f.mean(0) - h.means_[j]) < 5 * se)
    C = np.cov(f.T)
    se_cov = np.sqrt((np.outer(np.diag(S), np.diag(S)) + S**2) / n)
    assert np.all(np.abs(C - S) < 5 * se_cov)
    d_omega = x1[:, :9] - x0[:9]
    Pd = np.diag(one.P_omega)
    assert np.all(np.abs(d_omega.var(0) / Pd - 1) < 5 * np.sqrt(2 / n))


def _logN_all(f, means, covars):
    """Reference: log N(f; mu_k, Sigma_k) for one f (d,) and every state -> (K,)."""
    d = f.shape[0]
    diff = f[None] - means
    sol = np.linalg.solve(covars, diff[..., None])[..., 0]
    return -0.5 * (d * np.log(2 * np.pi) + np.linalg.slogdet(covars)[1] + np.einsum("ki,ki->k", diff, sol))


def _reference_disperse(models, mu, x_prev2, x_prev1, x, r, R, alpha, rng):
    """Slow per-particle reference implementation of the rules (independent code)."""
    space, hmms = models.space, list(models.hmms.values())
    f_prev2 = space.to_features(x_prev2[None], mu)[0, 9:]
    f_prev1 = space.to_features(x_prev1[None], mu)[0, 9:]
    out_x, out_lab = np.empty_like(x), np.empty(len(x), int)
    s = alpha ** (R - r)
    for b in range(len(x)):
        z = space.to_features(x[b][None], mu)[0]
        omega, f = z[:9], z[9:]
        if r == R:
            m = rng.integers(len(hmms))
            h = hmms[m]
            with np.errstate(divide="ignore"):
                delta = np.log(h.startprob_) + _logN_all(f_prev2, h.means_, h.covars_)
                score = np.max(delta[:, None] + np.log(h.transmat_), axis=0) + _logN_all(f, h.means_, h.covars_)
            state = int(np.argmax(score))
            nxt = rng.choice(h.n_states, p=h.transmat_[state])
            f_new = rng.multivariate_normal(h.means_[nxt], h.covars_[nxt])
        else:
            ll = []
            for h in hmms:   # two-step path {E[f_{t-1}], f}
                with np.errstate(divide="ignore"):
                    delta = np.log(h.startprob_) + _logN_all(f_prev1, h.means_, h.covars_)
                    ll.append(np.max(delta[:, None] + np.log(h.transmat_), axis=0)
                              + _logN_all(f, h.means_, h.covars_))
            states = [int(np.argmax(v)) for v in ll]
            best = np.array([v[k] for v, k in zip(ll, states)])
            p = np.exp(best - best.max())
            m = rng.choice(len(hmms), p=p / p.sum())
            f_new = rng.multivariate_normal(f, s * hmms[m].covars_[states[m]])
        omega_new = rng.multivariate_normal(omega, s * models.omega_covariance(models.names[m]))
        out_x[b] = space.from_features(np.r_[omega_new, f_new][None], mu)[0]
        out_lab[b] = m
    return out_x, out_lab


@pytest.mark.parametrize("r", [5, 3])
def test_vectorised_and_per_particle_synthesis_agree(models, r):
    space = models.space
    mu = mean16(space, "16_15")
    gt = configs("16_15")
    n = 5000
    jog = configs("16_35")
    # a spread of poses: 40 walking frames and, in every fourth particle, jogging ones,
    # so that the model allocation of the annealing layers is exercised both ways
    x = gt[np.arange(n) % 40 + 10]
    x[::4] = jog[np.arange(n)[::4] % 40 + 10]
    # a two-step history of far-apart poses, a walking then a jogging one, and walking particles
    # 4-7 frames after the walking pose: layer R's state must follow E[x_{t-2}]'s, so using E[x_{t-1}]
    # there (or the reverse) changes the draws (consecutive frames would hide it)
    x[np.arange(n) % 4 != 0] = gt[np.arange(n)[np.arange(n) % 4 != 0] % 4 + 13]
    x_prev2, x_prev1 = gt[9], jog[30]
    dyn = HMMDynamics(models, mu)
    dyn.reset(x_prev2)
    dyn.end_frame(x_prev1)                          # E[x_{t-2}] = gt[9], E[x_{t-1}] = jog[30]
    xv, lv = dyn.disperse(x, np.zeros(n, int), r, 5, 0.5, np.random.default_rng(10))
    xr, lr = _reference_disperse(models, mu, x_prev2, x_prev1, x, r, 5, 0.5, np.random.default_rng(11))
    zv, zr = space.to_features(xv, mu), space.to_features(xr, mu)
    for k in range(zv.shape[1]):
        assert stats.ks_2samp(zv[:, k], zr[:, k]).pvalue > 1e-3, f"dimension {k}"
    # label proportions agree (two-proportion z-test)
    pv, pr = lv.mean(), lr.mean()
    pool = (pv + pr) / 2
    assert abs(pv - pr) <= 4 * np.sqrt(max(pool * (1 - pool), 1e-12) * 2 / n) + 1e-12


def test_same_seed_same_draws(models):
    mu = mean16(models.space, "16_15")
    x0 = configs("16_15")[0]

    def run(seed):
        dyn = HMMDynamics(models, mu)
        rng = np.random.default_rng(seed)
        x, lab = dyn.initial(x0, 200, rng)
        for r in (5, 4, 3):
            x, lab = dyn.disperse(x, lab, r, 5, 0.5, rng)
        dyn.end_frame(x.mean(0))
        return dyn.disperse(x, lab, 5, 5, 0.5, rng)

    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


def test_disperse_rejects_bad_arguments(models):
    dyn = HMMDynamics(models, mean16(models.space, "16_15"))
    x, lab = dyn.initial(configs("16_15")[0], 10, np.random.default_rng(0))
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="labels"):
        dyn.disperse(x, lab + 5, 5, 5, 0.5, rng)
    with pytest.raises(ValueError, match="r=6"):
        dyn.disperse(x, lab, 6, 5, 0.5, rng)
    with pytest.raises(ValueError, match="alpha"):
        dyn.disperse(x, lab, 4, 5, 1.5, rng)
    with pytest.raises(ValueError, match=r"\(N, 31\)"):
        dyn.disperse(x[:, :30], lab, 4, 5, 0.5, rng)


# ------------------------------------------------------------------ representation floor


@pytest.fixture(scope="module")
def default_space():
    """The PCA space of subjects 35 and 07 (walks and jogs, as the clip index says)."""
    from bpfsim.training import load_index

    entries = load_index(CMU).select(activities=("walk", "jog"), subjects=("35", "07"))
    cs = [configs(e.name) for e in entries]
    return {eta: ActivitySpace(eta).fit(cs, [e.subject for e in entries], [e.activity for e in entries])
            for eta in (4, 8)}


# ------------------------------------------------------------------ centring


def test_subjects_with_different_activity_mixes_get_the_same_walking_mean():
    """One performer (35) entered twice: once with walks only, once with the same walks plus
    jogs.  Centred on the common reference (walking), both get the same mean; pooling all
    frames would put the second part-way to jogging."""
    walks, jogs = WALK[:4], JOG
    cs = [configs(n) for n in walks] + [configs(n) for n in walks + jogs]
    subjects = ["A"] * len(walks) + ["B"] * len(walks + jogs)
    acts = ["walk"] * len(walks) + ["walk"] * len(walks) + ["jog"] * len(jogs)
    space = ActivitySpace(4).fit(cs, subjects, acts)
    assert space.reference_ == ("walk",)
    np.testing.assert_allclose(space.subject_means_["A"], space.subject_means_["B"], atol=1e-12)
    # the frames of a pooled mean are not all walking: it differs by a large share of the spread
    pooled = space.wrap(np.concatenate([c[:, B.LIMB_INDEX] for c in cs[len(walks):]])).mean(0)
    shift = np.abs((pooled - space.subject_means_["A"]) @ space.components_[0])
    assert shift > 0.05 * np.sqrt(space.explained_variance_[0])
    # a tracked subject's mean is taken the same way: its jogs change nothing
    mixed = space.subject_mean([configs(n) for n in walks + jogs], ["walk"] * len(walks) + ["jog"] * len(jogs))
    np.testing.assert_allclose(mixed, space.subject_means_["A"], atol=1e-12)


def test_a_subject_without_the_reference_activity_is_refused():
    cs = [configs("35_01"), configs("35_17")]
    with pytest.raises(ValueError, match="no walk clip"):
        ActivitySpace(4).fit(cs, ["35", "09"], ["walk", "jog"], reference=("walk",))
    with pytest.raises(ValueError, match="no activity is shared"):
        ActivitySpace(4).fit(cs, ["35", "09"], ["walk", "jog"])


def test_population_mean_is_the_average_of_the_subject_means(default_space):
    space = default_space[4]
    np.testing.assert_allclose(space.population_mean(),
                               np.mean([space.subject_means_["35"], space.subject_means_["07"]], axis=0))


def test_online_adaptation_moves_the_mean_towards_the_estimates(models):
    """Walking estimates that sit off the current mean pull an adaptive HMMDynamics' mean to
    the walk's own mean: the clip is played three times over (1 s time constant) and the mean
    in use, averaged over the last pass, lands on the clip's mean limb vector."""
    space = models.space
    x = configs("35_05")
    clip_mean = space.wrap(x[:, B.LIMB_INDEX]).mean(0)
    start = clip_mean + 0.1 * space.components_[0] - 0.05 * space.components_[1]
    dyn = HMMDynamics(models, start, adapt_rate=1.0 / 60.0)
    fixed = HMMDynamics(models, start)
    rng = np.random.default_rng(0)
    for d in (dyn, fixed):
        d.initial(x[0], 8, rng)
    played = np.concatenate([x, x, x])
    used = []
    for t in range(1, len(played)):
        for d in (dyn, fixed):
            d.disperse(np.repeat(played[t - 1][None], 8, 0), np.zeros(8, int), 1, 5, 0.5, rng)
            d.end_frame(played[t])
        used.append(dyn.subject_mean)
    np.testing.assert_array_equal(fixed.subject_mean, start)
    before = np.linalg.norm(start - clip_mean)
    after = np.linalg.norm(np.mean(used[-len(x):], axis=0) - clip_mean)
    assert after < 0.2 * before, (before, after)
    with pytest.raises(ValueError, match="adapt_rate"):
        HMMDynamics(models, start, adapt_rate=1.5)
