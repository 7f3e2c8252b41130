"""Annealed particle filtering (Deutscher & Reid 2005), one frame per step.

The filter is the algorithm; what it filters is given to it:

* a **dispersion** object (:mod:`tracker.dynamics`): plain Gaussian noise in
  the 31-D space for standard APF, or HMM synthesis in activity spaces for
  the behaviour-based method (:mod:`tracker.activity`);
* a **log-likelihood** function ``loglik(x (N, 31)) -> (N,)`` for the current
  frame, usually ``functools.partial(tracker.weighting.log_weights, model,
  evidence=Evidence(...))``.

One call of :meth:`AnnealedPF.step` runs the R annealing layers of one frame,
``r = R, R-1, ..., 1``::

    disperse (r = R: temporal prediction with P_R = P; else alpha^(R-r) P)
    beta_r = next_beta(loglik, alpha_r)          # survival rate alpha_r
    log-weights = beta_r * loglik
    resample (systematic by default) -- except after layer 1,
    where the weighted mean E[x_t] is the frame's estimate and
    resampling prepares the next frame.

The share of the weight in each of the dispersion object's models after the
final layer is the activity classifier of Darby et al.  Every frame returns
a :class:`FrameResult`, a collector-style summary (per-layer ESS and beta,
log-likelihoods, model shares, time) that the harness logs.

Randomness comes from one :class:`numpy.random.Generator` given to the
constructor; the same seed gives the same run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from tracker import resampling as _resampling
from tracker.annealing import next_beta, tempered_weights
from tracker.estimate import weighted_mean

__all__ = ["AnnealedPF", "FrameResult"]


@dataclass(frozen=True)
class FrameResult:
    """What one frame of filtering produced.

    Attributes
    ----------
    estimate : (31,) ndarray
        Weighted mean configuration E[x_t].
    ess : (R,) ndarray
        Effective sample size after weighting, per layer, in layer order R..1.
    beta : (R,) ndarray
        Annealing exponent per layer.
    max_loglik : (R,) ndarray
        Best log-likelihood per layer.
    share : (M,) ndarray
        Weight share of each dispersion model after the final layer.
    seconds : float
        Wall time of the step.
    evaluations : int
        Likelihood evaluations done (N * R).
    """

    estimate: np.ndarray
    ess: np.ndarray
    beta: np.ndarray
    max_loglik: np.ndarray
    share: np.ndarray
    seconds: float
    evaluations: int


class AnnealedPF:
    """Annealed particle filter.

    Parameters
    ----------
    dynamics : Dynamics
        Dispersion (see :mod:`tracker.dynamics`).
    n_particles : int
        N, particles per layer.
    layers : int
        R, annealing layers per frame.
    survival : float
        alpha_r, the particle survival rate of every layer.
    resampling : str
        Name of a scheme in :mod:`tracker.resampling`.
    rng : numpy.random.Generator
        The only source of randomness.
    """

    def __init__(self, dynamics, n_particles: int, layers: int, survival: float,
                 resampling: str, rng: np.random.Generator):
        if n_particles < 1 or layers < 1:
            raise ValueError(f"need n_particles >= 1 and layers >= 1, got {n_particles}, {layers}")
        if not 0.0 < survival < 1.0:
            raise ValueError(f"survival rate must lie in (0, 1), got {survival}")
        if not isinstance(rng, np.random.Generator):
            raise ValueError("rng must be a numpy.random.Generator")
        self.dynamics = dynamics
        self.n_particles = int(n_particles)
        self.layers = int(layers)
        self.survival = float(survival)
        self.resample = _resampling.get(resampling)
        self.rng = rng
        self.x = None
        self.labels = None

    def start(self, x0: np.ndarray) -> None:
        """Put every particle at ``x0`` (31,), e.g. the ground truth of frame 0."""
        x0 = np.asarray(x0, float)
        self.dynamics.reset(x0)
        self.x, self.labels = self.dynamics.initial(x0, self.n_particles, self.rng)

    def start_from(self, particles: np.ndarray, weights: np.ndarray | None = None,
                   estimate: np.ndarray | None = None) -> None:
        """Start from a weighted particle set, e.g. the last population of a search
        (:func:`tracker.init.reinitialise`), rather than from one point.

        The filter's ``n_particles`` are drawn from ``particles`` (M, 31) by
        ``weights`` (M,) (uniform when omitted; normalised here) with the
        filter's resampling scheme, so the hypotheses the set holds survive
        into the first frame.  The dynamics are reset as by :meth:`start`
        with ``estimate`` (31,) (default: the weighted mean of the set) as
        the previous frames' estimate, and give the labels (``initial``: the
        HMM methods draw them uniformly).
        """
        x = np.asarray(particles, float)
        if x.ndim != 2 or x.shape[0] < 1 or not np.all(np.isfinite(x)):
            raise ValueError(f"start_from: particles must be a finite (M, D) array with M >= 1, got shape {x.shape}")
        if weights is None:
            W = np.full(x.shape[0], 1.0 / x.shape[0])
        else:
            W = np.asarray(weights, float)
            if W.shape != (x.shape[0],) or not np.all(np.isfinite(W)) or W.min() < 0 or W.sum() <= 0:
                raise ValueError(f"start_from: weights must be ({x.shape[0]},) finite, >= 0, not all zero")
            W = W / W.sum()
        x0 = weighted_mean(x, W) if estimate is None else np.asarray(estimate, float)
        self.dynamics.reset(x0)
        _, self.labels = self.dynamics.initial(x0, self.n_particles, self.rng)
        self.x = x[self.resample(W, self.n_particles, self.rng)].copy()

    def step(self, loglik) -> FrameResult:
        """Filter one frame with log-likelihood function ``loglik``."""
        if self.x is None:
            raise RuntimeError("call start(x0) before step()")
        t0 = time.perf_counter()
        R, N, alpha = self.layers, self.n_particles, self.survival
        x, labels = self.x, self.labels
        ess_r, beta_r, best = np.zeros(R), np.zeros(R), np.zeros(R)
        for k, r in enumerate(range(R, 0, -1)):
            x, labels = self.dynamics.disperse(x, labels, r, R, alpha, self.rng)
            ll = np.asarray(loglik(x), float)
            if not np.isfinite(ll).any():
                # every hypothesis impossible: keep them all, equally weighted
                ll = np.zeros(N)
            beta = next_beta(ll, alpha)
            W, ess_r[k] = tempered_weights(ll, beta)       # W ~ exp(beta ll), normalised
            beta_r[k], best[k] = beta, ll.max()
            if r > 1:
                A = self.resample(W, N, self.rng)
                x, labels = x[A], labels[A]
        estimate = weighted_mean(x, W)
        share = np.bincount(labels, weights=W, minlength=len(self.dynamics.model_names))
        A = self.resample(W, N, self.rng)
        self.x, self.labels = x[A], labels[A]
        self.dynamics.end_frame(estimate)
        return FrameResult(estimate=estimate, ess=ess_r, beta=beta_r, max_loglik=best,
                           share=share, seconds=time.perf_counter() - t0, evaluations=N * R)
