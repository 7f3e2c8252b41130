import numpy as np
import pytest

from tracker import resampling
from tracker.annealing import next_beta, survival_rate
from tracker.estimate import weighted_mean


@pytest.mark.parametrize("alpha", [0.2, 0.5, 0.8])
def test_beta_gives_the_asked_survival_rate(rng, alpha):
    ll = -rng.gamma(2.0, 1.0, size=200)
    beta = next_beta(ll, alpha)
    assert survival_rate(ll, beta) == pytest.approx(alpha, abs=1e-3)


def test_beta_ignores_impossible_particles_and_constant_shift(rng):
    ll = -rng.gamma(2.0, 1.0, size=100)
    ll_inf = ll.copy()
    ll_inf[:10] = -np.inf
    beta = next_beta(ll_inf, 0.5)
    assert survival_rate(ll_inf, beta) == pytest.approx(0.5, abs=1e-3)
    # a constant added to the log-likelihood changes nothing
    assert next_beta(ll + 37.0, 0.5) == pytest.approx(next_beta(ll, 0.5), rel=1e-4)


def test_beta_edge_cases(rng):
    assert next_beta(np.full(50, -3.0), 0.5) == 1e6       # all equal: any beta keeps everyone
    ll = np.full(50, -np.inf)
    ll[:5] = -1.0
    assert next_beta(ll, 0.5) == pytest.approx(1e-12)     # only 10% possible: target unreachable
    with pytest.raises(ValueError):
        next_beta(np.array([0.0, np.nan]), 0.5)


@pytest.mark.parametrize("scheme", sorted(resampling.SCHEMES))
def test_resampling_is_unbiased(rng, scheme):
    W = rng.dirichlet(np.ones(8))
    f = resampling.get(scheme)
    counts = np.zeros(8)
    for _ in range(400):
        A = f(W, 100, rng)
        assert A.shape == (100,) and A.min() >= 0 and A.max() < 8
        counts += np.bincount(A, minlength=8)
    np.testing.assert_allclose(counts / counts.sum(), W, atol=0.01)


def test_unknown_scheme_lists_valid_ones():
    with pytest.raises(ValueError, match="systematic"):
        resampling.get("bogus")


def test_weighted_mean_handles_yaw_wrap():
    x = np.zeros((2, 31))
    x[:, 3] = [np.pi - 0.1, -np.pi + 0.1]      # yaw either side of +-180 deg
    x[:, 0] = [1.0, 3.0]
    m = weighted_mean(x, np.array([0.5, 0.5]))
    assert abs(abs(m[3]) - np.pi) < 1e-6       # not 0
    assert m[0] == pytest.approx(2.0)
    x[:, 3] = [7.0, 7.2]                       # unwrapped yaw stays unwrapped
    assert weighted_mean(x, np.array([0.5, 0.5]))[3] == pytest.approx(7.1, abs=1e-6)
