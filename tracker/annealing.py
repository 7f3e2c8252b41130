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

How it is solved
----------------
ESS / N falls from (share of possible particles) at beta -> 0 to (share of
particles tied for the best) as beta -> infinity, and is smoother in
``log beta``; so the root is bracketed exactly by ``[1e-12, beta_max]`` (both
ends are checked first) and found in ``log beta`` by Brent's method
(bisection, secant and inverse quadratic steps, as ``scipy.optimize.brentq``,
to the same tolerance, 1e-6 in ``log beta``).  The whole search -- about a
dozen survival rates of N exponentials each -- is one compiled call, and so is
:func:`tempered_weights`, the normalised weights and ESS of the chosen beta.
"""

from __future__ import annotations

import numpy as np

from tracker.resampling import ess

__all__ = ["next_beta", "survival_rate", "tempered_weights", "BETA_MIN", "LOG_BETA_TOL"]

#: smallest beta tried: returned when no beta reaches the target survival rate
BETA_MIN = 1e-12
#: tolerance of the root in log(beta) (absolute)
LOG_BETA_TOL = 1e-6


def survival_rate(loglik: np.ndarray, beta: float) -> float:
    """``ESS(beta * loglik) / N`` for log-likelihoods ``loglik`` (N,) (NumPy reference)."""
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
        (:data:`BETA_MIN`) is returned: the possible particles share the weight evenly.
    """
    if not 0.0 < survival < 1.0:
        raise ValueError(f"survival rate must lie in (0, 1), got {survival}")
    loglik = np.asarray(loglik, float)
    if np.isnan(loglik).any():
        raise ValueError("log-likelihoods contain NaN")
    finite = np.isfinite(loglik)
    if not finite.any():
        raise ValueError("every particle has zero weight (all log-likelihoods are -inf)")
    return float(_next_beta(np.ascontiguousarray(loglik[finite]), loglik.size, float(survival), float(beta_max)))


def tempered_weights(loglik: np.ndarray, beta: float) -> tuple[np.ndarray, float]:
    """Normalised weights ``W`` (N,) of ``beta * loglik`` and their ESS (as :func:`tracker.resampling.ess`).

    ``-inf`` log-likelihoods get weight 0; at least one must be finite.
    """
    loglik = np.ascontiguousarray(loglik, dtype=float)
    W = np.empty(loglik.size)
    return W, float(_tempered(loglik, float(beta), W))


# --- compiled parts ---------------------------------------------------------

def _survival_impl(fl, n, beta):
    """ESS(beta * fl) / n for the finite log-likelihoods fl (as survival_rate)."""
    m = -np.inf
    for i in range(fl.shape[0]):
        v = beta * fl[i]
        if v > m:
            m = v
    s1 = 0.0
    s2 = 0.0
    for i in range(fl.shape[0]):
        w = np.exp(beta * fl[i] - m)
        s1 += w
        s2 += w * w
    return s1 * s1 / s2 / n


def _next_beta_impl(fl, n, survival, beta_max):
    lo = BETA_MIN
    if _survival(fl, n, lo) <= survival:
        return lo
    if _survival(fl, n, beta_max) >= survival:
        return beta_max
    # Brent's method on f(log beta) = survival_rate - survival over the exact bracket,
    # step for step as scipy.optimize.brentq (xtol LOG_BETA_TOL, rtol 4 eps, 100 iterations)
    xtol, rtol = LOG_BETA_TOL, 4.0 * 2.220446049250313e-16
    xpre, xcur = np.log(lo), np.log(beta_max)
    fpre = _survival(fl, n, np.exp(xpre)) - survival
    fcur = _survival(fl, n, np.exp(xcur)) - survival
    if fpre == 0.0:
        return np.exp(xpre)
    if fcur == 0.0:
        return np.exp(xcur)
    xblk, fblk, spre, scur = 0.0, 0.0, 0.0, 0.0
    for _ in range(100):
        if fpre != 0.0 and fcur != 0.0 and (fpre < 0.0) != (fcur < 0.0):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2.0
        sbis = (xblk - xcur) / 2.0
        if fcur == 0.0 or abs(sbis) < delta:
            return np.exp(xcur)
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:
                stry = -fcur * (xcur - xpre) / (fcur - fpre)            # secant
            else:
                dpre = (fpre - fcur) / (xpre - xcur)                     # inverse quadratic
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2.0 * abs(stry) < min(abs(spre), 3.0 * abs(sbis) - delta):
                spre, scur = scur, stry
            else:
                spre, scur = sbis, sbis
        else:
            spre, scur = sbis, sbis
        xpre, fpre = xcur, fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0 else -delta
        fcur = _survival(fl, n, np.exp(xcur)) - survival
    return np.exp(xcur)


def _tempered_impl(ll, beta, W):
    m = -np.inf
    for i in range(ll.shape[0]):
        if np.isfinite(ll[i]) and beta * ll[i] > m:
            m = beta * ll[i]
    s1 = 0.0
    s2 = 0.0
    for i in range(ll.shape[0]):
        w = np.exp(beta * ll[i] - m) if np.isfinite(ll[i]) else 0.0
        W[i] = w
        s1 += w
        s2 += w * w
    for i in range(ll.shape[0]):
        W[i] /= s1
    return s1 * s1 / s2


try:
    import numba as _nb
except ImportError:  # pragma: no cover - numba is a declared dependency
    _nb = None

if _nb is not None:
    _survival = _nb.njit(cache=True)(_survival_impl)
    _next_beta = _nb.njit(cache=True)(_next_beta_impl)
    _tempered = _nb.njit(cache=True)(_tempered_impl)
else:  # pragma: no cover
    _survival, _next_beta, _tempered = _survival_impl, _next_beta_impl, _tempered_impl
