"""A small tracker plug-in: annealed random local search around the last estimate.

Run it from the repository root with::

    bpfsim track SEQ.mcap --method examples.local_search:LocalSearch --particles 40 --layers 5 --seed 1 -o RUN.mcap

It shows the whole plug-in interface of :mod:`bpfsim.plugin`: ``start`` once
with frame 0 (cameras, body, the true first configuration, a seeded
``rng``), then ``step`` per frame, returning the 31-D configuration.  Each
step starts from a constant-velocity prediction (the last estimate plus the
last change) and keeps the best of ``particles`` random configurations per
round, for ``layers`` rounds with the noise halved each round, scored by the
paper's weighting function (:func:`tracker.weighting.log_weights`).  It is a greedy
hill-climber, not a particle filter: no weights carry over between frames,
so it drifts where the evidence is ambiguous; it is here to show the
interface, and as a floor any real tracker should beat.

Like every plug-in it imports only :mod:`tracker` and NumPy, never ``bpfsim``.
"""

from __future__ import annotations

import numpy as np

from tracker import body as B
from tracker.weighting import log_weights

#: first-round noise, standard deviation: m for the root position, rad for every angle
SIGMA_POSITION_M = 0.03
SIGMA_ANGLE_RAD = 0.08


class LocalSearch:
    """Greedy annealed local search in the 31-D configuration space."""

    def start(self, start) -> None:
        """Begin at frame 0's true configuration (a :class:`bpfsim.plugin.TrackerStart`)."""
        self.body = start.body
        self.rng = start.rng
        self.particles, self.rounds = start.particles, start.layers
        self.terms = start.terms
        self.x = np.asarray(start.config, float).copy()
        self.velocity = np.zeros(B.N_DOF)         # change per frame (m, rad)
        self.sigma = np.where(np.arange(B.N_DOF) < 3, SIGMA_POSITION_M, SIGMA_ANGLE_RAD)

    def step(self, frame) -> np.ndarray:
        """The estimate of frame ``frame.index``: a ``(31,)`` configuration (m, rad)."""
        guesses = np.stack([self.x, self.x + self.velocity])
        w0 = log_weights(self.body, guesses, frame.evidence, terms=self.terms)
        best, best_w = guesses[int(np.argmax(w0))], float(np.max(w0))
        sigma = self.sigma
        for _ in range(self.rounds):
            cand = best + self.rng.normal(size=(self.particles, B.N_DOF)) * sigma
            cand = np.clip(cand, B.LIMITS[:, 0], B.LIMITS[:, 1])
            w = log_weights(self.body, cand, frame.evidence, terms=self.terms)
            k = int(np.argmax(w))
            if w[k] > best_w:
                best, best_w = cand[k], w[k]
            sigma = sigma / 2
        self.velocity = best - self.x
        self.x = best
        return best
