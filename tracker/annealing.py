"""Choosing the annealing exponent beta of each layer.

Annealed particle filtering (Deutscher & Reid 2005) weights the particles of
layer r by ``w^beta_r``.  A small beta flattens the weighting function, so many
particles survive resampling and the search stays broad; a large beta keeps
only the best.  Deutscher & Reid choose beta so that the *particle survival
rate* alpha -- the effective sample size of the tempered weights as a fraction
of the number of particles -- equals a target (the paper uses 0.5 in every
layer)::

    ESS(beta * loglik) / N = alpha,   ESS(lw) = (sum e^lw)^2 / sum e^(2 lw)

:func:`next_beta` solves this by root-finding on log-likelihoods, like
``next_annealing_epn`` in nchopin/particles.  Log-likelihoods of ``-inf``
(impossible poses) have zero weight for every beta > 0.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from tracker.resampling import ess

__all__ = ["next_beta", "survival_rate"]


def survival_rate(loglik: np.ndarray, beta: float) -> float:
    """``ESS(beta * loglik) / N`` for log-likelihoods ``loglik`` (N,)."""
    loglik = np.asarray(loglik, float)
    with np.errstate(invalid="ignore"):
        lw = np.where(np.isfinite(loglik), beta * loglik, -np.inf)
    return ess(lw) / loglik.size


def next_beta(loglik: np.ndarray, survival: float, beta_max: float = 1e6) -> float:
    """The beta giving survival rate ``survival`` for ``loglik`` (N,).

    Parameters
    ----------
    loglik : (N,) ndarray
        Log-likelihoods (finite or ``-inf``).
    survival : float
        Target alpha in (0, 1).
    beta_max : float
        Returned when even this beta keeps more than ``survival`` (all
        log-likelihoods nearly equal).

    Returns
    -------
    float
        beta >= 0.  If fewer than ``survival * N`` particles are possible at
        all, no beta reaches the target and the smallest positive bracket
        (1e-12) is returned: the possible particles share the weight evenly.
    """
    if not 0.0 < survival < 1.0:
        raise ValueError(f"survival rate must lie in (0, 1), got {survival}")
    loglik = np.asarray(loglik, float)
    if np.isnan(loglik).any():
        raise ValueError("log-likelihoods contain NaN")
    finite = np.isfinite(loglik)
    if not finite.any():
        raise ValueError("every particle has zero weight (all log-likelihoods are -inf)")
    lo = 1e-12
    if survival_rate(loglik, lo) <= survival:
        return lo
    if survival_rate(loglik, beta_max) >= survival:
        return beta_max
    # ESS is smoother in log(beta); bracket in log space.
    f = lambda lb: survival_rate(loglik, np.exp(lb)) - survival
    return float(np.exp(brentq(f, np.log(lo), np.log(beta_max), xtol=1e-6)))
