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


def _next_beta_brentq(ll, survival, beta_max=1e6):
    """The earlier implementation: scipy's brentq over NumPy survival rates (the reference)."""
    from scipy.optimize import brentq

    lo = 1e-12
    if survival_rate(ll, lo) <= survival:
        return lo
    if survival_rate(ll, beta_max) >= survival:
        return beta_max
    return float(np.exp(brentq(lambda lb: survival_rate(ll, np.exp(lb)) - survival, np.log(lo), np.log(beta_max),
                               xtol=1e-6)))


def test_compiled_beta_search_matches_brentq(rng):
    """Same root as scipy's brentq to far below its tolerance (1e-6 in log beta), on varied inputs."""
    for trial in range(150):
        n = int(rng.choice([5, 40, 400, 4000]))
        ll = -rng.gamma(rng.uniform(0.3, 5), rng.uniform(0.01, 3), size=n) * 10 ** rng.uniform(-3, 1)
        if trial % 3 == 0:
            ll[rng.random(n) < 0.3] = -np.inf
            ll[0] = -1.0
        alpha = float(rng.choice([0.2, 0.5, 0.8]))
        if abs(np.isfinite(ll).mean() - alpha) < 0.02:            # target at the bracket's end: ill-posed
            continue
        assert np.log(next_beta(ll, alpha)) == pytest.approx(np.log(_next_beta_brentq(ll, alpha)), abs=1e-9)


def test_tempered_weights_are_the_normalised_exponentials(rng):
    from tracker.annealing import tempered_weights

    ll = -rng.gamma(2.0, 1.0, size=300)
    ll[:30] = -np.inf
    W, e = tempered_weights(ll, 0.7)
    lw = np.where(np.isfinite(ll), 0.7 * ll, -np.inf)
    ref = np.exp(lw - lw.max())
    np.testing.assert_allclose(W, ref / ref.sum(), rtol=1e-12, atol=0)
    assert W[:30].max() == 0.0 and W.sum() == pytest.approx(1.0, abs=1e-12)
    assert e == pytest.approx(resampling.ess(lw), rel=1e-12)


def test_compiled_weighted_mean_matches_the_reference(walk16, rng):
    """The one-pass compiled estimate against the NumPy/scipy one (rotation averaging by SVD)."""
    from tracker.estimate import weighted_mean_numpy

    _, _, configs = walk16
    for trial in range(60):
        n = int(rng.choice([1, 2, 40, 500]))
        x = configs[rng.integers(0, len(configs))] + rng.uniform(0.01, 0.6) * rng.standard_normal((n, 31))
        x[:, 3] += 2 * np.pi * rng.integers(-2, 3)                    # unwrapped yaw
        x[:, 12] += rng.choice([0.0, 1.6])                            # shoulder abduction past 90 deg
        W = rng.dirichlet(np.full(n, rng.uniform(0.1, 3.0)))
        a, b = weighted_mean(x, W), weighted_mean_numpy(x, W)
        np.testing.assert_allclose(a[:3], b[:3], rtol=0, atol=1e-12)
        # angles: the same to round-off, or (where an angle lies half a turn from the best
        # particle's, so round-off decides the unwrapping) a whole turn apart
        d = a[3:] - b[3:]
        np.testing.assert_allclose((d + np.pi) % (2 * np.pi) - np.pi, 0.0, rtol=0, atol=1e-10)
        assert np.all((np.abs(d) < 1e-10) | (np.abs(np.abs(d) - 2 * np.pi) < 1e-10))
