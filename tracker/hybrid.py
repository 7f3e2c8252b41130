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

    layer r > K :  HMMDynamics.disperse(x, labels, r - K, R - K, alpha)
    layer r <= K:  x <- x + N(0, alpha^(R-r) P_r)

``P_r`` is the full-space dispersion covariance (by default the one plain
APF uses, :attr:`tracker.activity.ActivityModels.P_full`, in the same
``noise_cov`` form), shrunk like an APF layer at the same depth: with R = 5,
K = 2 and alpha = 0.5 the refinement layers move particles by about 0.35 and
0.25 of one frame's typical change.  The weighting function is the same for
all layers.

**The residual.**  A particle refined in the full space has limb angles off
the activity space: ``limbs = inverse(f) + rho`` with ``rho`` orthogonal to
the PCA components.  At the next frame's HMM layers only ``f`` is moved
(synthesis and annealing act on ``f = transform(limbs)``, which ``rho`` does
not change); with ``carry_residual=True`` (the default) each particle keeps
its own ``rho`` through them, so what the refinement found survives into the
next frame instead of being projected away, and the refinement layers start
from last frame's off-space correction rather than from the PCA floor.  The
residual moves with the particle when it is resampled (it is part of ``x``).

Labels are untouched by the refinement layers, so the share of weight per
activity model after the final layer is still the activity classifier.

Same protocol as every dynamics object (:mod:`tracker.dynamics`).
"""

from __future__ import annotations

import math

import numpy as np

from tracker.body import LIMB_INDEX, N_DOF

__all__ = ["HybridDynamics"]


class HybridDynamics:
    """HMM-guided layers followed by ``refine_layers`` full-space layers (see module docs).

    Parameters
    ----------
    hmm : tracker.activity.HMMDynamics
        The behaviour-based dispersion used for layers ``r > refine_layers``.
    P_r : (31, 31) ndarray
        Full-space refinement covariance per frame (m^2, rad^2), scaled by
        ``alpha^(R-r)`` at layer ``r``.
    refine_layers : int
        K, the number of final layers that refine in the full space (>= 1).
        With fewer layers per frame than K + 1, the first layer is still an
        HMM layer (the temporal prediction) and the rest refine.
    carry_residual : bool
        Keep each particle's off-activity-space limb residual through the
        HMM layers (see module docs).
    """

    def __init__(self, hmm, P_r: np.ndarray, refine_layers: int = 2, carry_residual: bool = True):
        P_r = np.asarray(P_r, float)
        if P_r.shape != (N_DOF, N_DOF) or not np.all(np.isfinite(P_r)):
            raise ValueError(f"P_r must be a finite ({N_DOF}, {N_DOF}) matrix, got shape {P_r.shape}")
        if not isinstance(refine_layers, (int, np.integer)) or refine_layers < 1:
            raise ValueError(f"refine_layers must be an int >= 1, got {refine_layers!r}")
        try:
            self._L = np.linalg.cholesky(0.5 * (P_r + P_r.T) + 1e-12 * np.eye(N_DOF))
        except np.linalg.LinAlgError:
            raise ValueError("P_r is not positive definite") from None
        self.hmm = hmm
        self.P_r = P_r
        self.refine_layers = int(refine_layers)
        self.carry_residual = bool(carry_residual)
        self.model_names = hmm.model_names

    # -- protocol: bookkeeping (the HMM layers need the estimate history)
    def reset(self, x0) -> None:
        self.hmm.reset(x0)

    def end_frame(self, estimate) -> None:
        self.hmm.end_frame(estimate)

    def initial(self, x0, n: int, rng: np.random.Generator):
        return self.hmm.initial(x0, n, rng)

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
            rho = self.residual(x) if self.carry_residual else None
            x_new, labels = self.hmm.disperse(x, labels, r - K, R - K, alpha, rng)
            if rho is not None:
                x_new[:, LIMB_INDEX] += rho
            return x_new, labels
        x = np.asarray(x, float)
        scale = math.sqrt(float(alpha) ** (R - r))
        return x + scale * (rng.standard_normal(x.shape) @ self._L.T), np.asarray(labels)
