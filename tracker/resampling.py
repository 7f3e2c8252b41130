"""Resampling schemes.

Every scheme has the same contract, after nchopin/particles::

    A = scheme(W, M, rng)

``W`` is a ``(N,)`` array of normalised weights (non-negative, summing to 1),
``M`` the number of draws and ``rng`` a :class:`numpy.random.Generator`; the
result ``A`` is an ``(M,)`` int array of ancestor indices, sorted for the
schemes that are naturally ordered.  Schemes are looked up by name with
:func:`get` so that a filter can take ``resampling="systematic"``.

``systematic`` (the default of the filters) has the lowest variance of the
cheap schemes; ``multinomial`` is the textbook one and is mostly useful as a
reference in tests.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SCHEMES", "get", "systematic", "stratified", "multinomial", "residual", "ess"]

SCHEMES: dict = {}


def _register(f):
    SCHEMES[f.__name__] = f
    return f


def _inverse_cdf(su: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Indices of the sorted uniforms ``su`` (M,) under the CDF of ``W`` (N,)."""
    cdf = np.cumsum(W)
    cdf[-1] = 1.0  # guard against round-off leaving the last uniform past the end
    return np.searchsorted(cdf, su, side="right")


@_register
def systematic(W: np.ndarray, M: int, rng: np.random.Generator) -> np.ndarray:
    """One uniform, M evenly spaced points: ``(N,) -> (M,) int``."""
    return _inverse_cdf((rng.uniform() + np.arange(M)) / M, W)


@_register
def stratified(W: np.ndarray, M: int, rng: np.random.Generator) -> np.ndarray:
    """One uniform in each of M strata: ``(N,) -> (M,) int``."""
    return _inverse_cdf((rng.uniform(size=M) + np.arange(M)) / M, W)


@_register
def multinomial(W: np.ndarray, M: int, rng: np.random.Generator) -> np.ndarray:
    """M independent draws: ``(N,) -> (M,) int`` (sorted)."""
    return _inverse_cdf(np.sort(rng.uniform(size=M)), W)


@_register
def residual(W: np.ndarray, M: int, rng: np.random.Generator) -> np.ndarray:
    """Deterministic floor(M W) copies, the rest multinomial: ``(N,) -> (M,) int``."""
    counts = np.floor(M * W).astype(int)
    rest = M - counts.sum()
    A = np.repeat(np.arange(W.size), counts)
    if rest > 0:
        r = M * W - counts
        A = np.concatenate([A, multinomial(r / r.sum(), rest, rng)])
    return np.sort(A)


def get(name: str):
    """The scheme called ``name``; ``ValueError`` lists the valid names."""
    try:
        return SCHEMES[name]
    except KeyError:
        raise ValueError(f"unknown resampling scheme {name!r}; choose one of {sorted(SCHEMES)}") from None


def ess(lw: np.ndarray) -> float:
    """Effective sample size of log-weights ``lw`` (N,): ``(sum w)^2 / sum w^2``.

    ``-inf`` entries count as zero weight; all ``-inf`` gives 0.
    """
    lw = np.asarray(lw, float)
    m = np.max(lw)
    if not np.isfinite(m):
        return 0.0
    w = np.exp(lw - m)
    return float(w.sum() ** 2 / np.sum(w * w))
