"""Hybrid dispersion: HMM-guided layers, then refinement in the full 31-D space.

Beyond the paper.  Darby et al.'s particles live in the activity space: the
22 limb angles are confined to the eta-dimensional PCA space of
:class:`tracker.activity.ActivitySpace`, so however well the filter searches,
its estimate cannot get closer to the truth than the truth's own projection
(the "PCA floor": 15-25 mm on CMU subject 16 at eta = 4, and 35-40 mm on
people less like the training subjects).  Their section 4 suggests combining
the activity models with standard APF; this module does it within each frame.

Of the R annealing layers of a frame, the first ``R - K`` are the HMM method
(:class:`tracker.activity.HMMDynamics`: HMM synthesis at layer R, annealing in
the activity spaces after it, particles migrating between models), and the
last ``K`` (``refine_layers``) disperse every particle in the full space::

    layer r > K :  HMMDynamics.disperse(x, labels, r - K, R - K, alpha), residual carried (below)
    layer r <= K:  x <- x + N(0, s P_r)

``P_r`` is the full-space dispersion covariance (by default the one plain
APF uses, :attr:`tracker.activity.ActivityModels.P_full`, in the same
``noise_cov`` form) and ``s`` (``refine_scale``, default 0.25) its share: a
refinement step is half a frame's typical change in standard deviation,
because the HMM layers have already moved the particles to this frame's pose
and only the off-space part is left to find.  The weighting function is the
same for all layers.

The residual
------------
A configuration refined in the full space has limb angles off the activity
space: ``limbs = inverse(f) + rho`` with ``rho`` orthogonal to the PCA
components (:meth:`HybridDynamics.residual`).  The HMM layers only move
``f`` (synthesis and annealing act on ``f = transform(limbs)``, which ``rho``
does not change), so what happens to ``rho`` through them is a choice,
``carry``:

``"estimate"`` (default)
    At the first layer of a frame every particle takes the residual of the
    previous frame's estimate E[x_{t-1}] (of ``x0`` at the start); the HMM
    annealing layers keep each particle's residual.  The weighted mean
    averages the refinement noise away, so the off-space correction found in
    one frame is handed to the next without diffusing: the refinement layers
    start from last frame's correction rather than from the PCA floor.
    With ``carry_decay`` ``d`` < 1 the prediction layer hands on ``d`` times
    the estimate's residual.  The weighted mean does not average all of the
    refinement's noise away: what is left is added again at the next frame,
    so with ``d = 1`` the residual is partly a random walk of search noise.
    ``d = 0.95`` (a time constant of 20 frames) bounds that walk and still
    keeps a correction that persists.  Measured on the leave-one-subject-out
    walks (20 x 5, seeds 1-3): subject 07 50.4 -> 36.4 mm, and no subject
    worse by more than 1.1 mm; ``d = 0`` (``carry="none"``) helped 07 as
    much but lost 4-5 mm on subjects tracked with the population's mean,
    whose persistent offset the residual had been correcting.
``"particle"``
    Each particle keeps its own residual through the HMM layers.  Measured
    worse: a particle's residual is a random walk that the weights do not
    pull back (29 against 25 mm on walk-s16 at 20 x 5, 42 against 30 mm on
    subject 35 held out).
``"none"``
    Residuals are dropped: every frame restarts from the activity space.

Labels are untouched by the refinement layers, so the share of weight per
activity model after the final layer is still the activity classifier.

Same protocol as every dynamics object (:mod:`tracker.dynamics`).
"""

from __future__ import annotations

import math

import numpy as np

from tracker.body import LIMB_INDEX, N_DOF

__all__ = ["HybridDynamics"]


#: what happens to a particle's off-activity-space residual in the HMM layers (see module docs)
CARRY = ("estimate", "particle", "none")


class HybridDynamics:
    """HMM-guided layers followed by ``refine_layers`` full-space layers (see module docs).

    Parameters
    ----------
    hmm : tracker.activity.HMMDynamics
        The behaviour-based dispersion used for layers ``r > refine_layers``.
    P_r : (31, 31) ndarray
        Full-space refinement covariance per frame (m^2, rad^2).
    refine_layers : int
        K, the number of final layers that refine in the full space (>= 1).
        With fewer layers per frame than K + 1, the first layer is still an
        HMM layer (the temporal prediction) and the rest refine.
    refine_scale : float
        s, the refinement layers disperse with ``N(0, s P_r)``.
    carry : {"estimate", "particle", "none"}
        What the HMM layers do with the off-activity-space limb residual.
    carry_decay : float in [0, 1]
        ``carry="estimate"``: the share of the estimate's residual handed to the
        next frame (default 1: all of it, as before this setting existed).
    """

    def __init__(self, hmm, P_r: np.ndarray, refine_layers: int = 2, refine_scale: float = 0.25,
                 carry: str = "estimate", carry_decay: float = 1.0):
        P_r = np.asarray(P_r, float)
        if P_r.shape != (N_DOF, N_DOF) or not np.all(np.isfinite(P_r)):
            raise ValueError(f"P_r must be a finite ({N_DOF}, {N_DOF}) matrix, got shape {P_r.shape}")
        if not isinstance(refine_layers, (int, np.integer)) or refine_layers < 1:
            raise ValueError(f"refine_layers must be an int >= 1, got {refine_layers!r}")
        if not (np.isfinite(refine_scale) and refine_scale > 0):
            raise ValueError(f"refine_scale must be a positive number, got {refine_scale!r}")
        if carry not in CARRY:
            raise ValueError(f"unknown carry {carry!r}; choose one of {list(CARRY)}")
        if not (np.isfinite(carry_decay) and 0.0 <= carry_decay <= 1.0):
            raise ValueError(f"carry_decay must lie in [0, 1], got {carry_decay!r}")
        try:
            self._L = np.linalg.cholesky(0.5 * (P_r + P_r.T) + 1e-12 * np.eye(N_DOF))
        except np.linalg.LinAlgError:
            raise ValueError("P_r is not positive definite") from None
        self.hmm = hmm
        self.P_r = P_r
        self.refine_layers = int(refine_layers)
        self.refine_scale = float(refine_scale)
        self.carry = carry
        self.carry_decay = float(carry_decay)
        self.model_names = hmm.model_names
        self._rho_estimate = None

    # -- protocol: bookkeeping (the HMM layers need the estimate history)
    def reset(self, x0) -> None:
        self.hmm.reset(x0)
        self._rho_estimate = self.residual(np.asarray(x0, float)[None])[0]

    def end_frame(self, estimate) -> None:
        self.hmm.end_frame(estimate)
        # after the HMM's own bookkeeping: an adaptive subject mean has moved by now
        self._rho_estimate = self.residual(np.asarray(estimate, float)[None])[0]

    def initial(self, x0, n: int, rng: np.random.Generator):
        x, labels = self.hmm.initial(x0, n, rng)
        self._rho_estimate = self.residual(np.asarray(x0, float)[None])[0]
        return x, labels

    # -- protocol: dispersion
    def residual(self, x: np.ndarray) -> np.ndarray:
        """Off-activity-space limb residual ``rho`` (n, 22) rad of configurations ``x`` (n, 31)."""
        space, mean = self.hmm.space, self.hmm.subject_mean
        limbs = space.wrap(np.asarray(x, float)[:, LIMB_INDEX])
        return limbs - space.inverse(space.transform(limbs, mean), mean)

    def disperse(self, x, labels, r: int, R: int, alpha: float, rng: np.random.Generator):
        """Move particles for layer ``r`` of ``R`` (HMM layer if ``r`` > K, else refinement).

        Returns
        -------
        x : (n, 31) ndarray
        labels : (n,) ndarray of int
        """
        if not (isinstance(R, (int, np.integer)) and isinstance(r, (int, np.integer)) and 1 <= r <= R):
            raise ValueError(f"need integers 1 <= r <= R, got r={r!r}, R={R!r}")
        K = min(self.refine_layers, R - 1)
        if r > K:
            rho = None
            if self.carry == "particle" or (self.carry == "estimate" and r < R):
                rho = self.residual(x)
            elif self.carry == "estimate" and self._rho_estimate is not None:
                rho = self.carry_decay * self._rho_estimate          # 1.0 * rho is rho, bit for bit
            x_new, labels = self.hmm.disperse(x, labels, r - K, R - K, alpha, rng)
            if rho is not None:
                x_new[:, LIMB_INDEX] += rho
            return x_new, labels
        x = np.asarray(x, float)
        noise = rng.standard_normal(x.shape) @ self._L.T
        return x + math.sqrt(self.refine_scale) * noise, np.asarray(labels)
