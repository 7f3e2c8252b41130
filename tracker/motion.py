"""A constant-velocity prior on the root's ground position (beyond the paper).

Darby et al. (and Deutscher & Reid's standard APF) predict the 6 global
elements of a configuration by a random walk: ``omega'_t = omega'_{t-1} +
N(0, P)``.  A walking person moves about 1.3 m/s, 22 mm per frame at 60 Hz,
always forward, so a zero-mean walk must spend particles just to keep up,
and with few of them the root lags and drifts.  Measured on the
leave-one-subject-out walks at 20 x 5 (subject 07, HMM method) the root was
43 mm off on average, and 18 mm with 200 particles.

:class:`RootVelocity` wraps any dynamics object (:mod:`tracker.dynamics`)
and, at the temporal prediction of every frame (layer ``r = R``) only, moves
every particle's ground position ``(tx, ty)`` by the root's recent velocity
times one frame::

    v_t = (E[x_{t-1}] - E[x_{t-1-k}]) / k        (ground plane only, m per frame)
    x_t^(b) <- disperse(x_{t-1}^(b)) + v_t

with ``k`` frames (``window_s`` seconds) of the filter's own estimates, fewer
at the start of a track.  The annealing layers after it are untouched, and so
is everything else: the height, the orientation and the limbs keep the
wrapped method's dispersion.

Why the ground plane only and an average over a window: the estimates jitter
by 10-40 mm from frame to frame, and a one-frame difference feeds that
jitter back into the prediction (measured: the error rose from 48 to 120 mm
on subject 07).  Over a third of a second the jitter averages out while a
walker's speed barely changes.  The height bobs twice per gait cycle, so its
velocity is not constant over any such window (adding it also made things
worse); heading changes slowly and is left to the noise.

The estimates are the filter's own, so nothing here needs ground truth; on
a re-initialisation (:meth:`reset`) the history is dropped and the velocity
is zero until new estimates come.
"""

from __future__ import annotations

import numpy as np

from tracker.body import N_DOF

__all__ = ["RootVelocity", "GROUND_INDEX"]

#: the configuration elements the velocity moves: the root's ground position (m)
GROUND_INDEX = np.array([0, 1])


class RootVelocity:
    """Dynamics ``inner`` plus a constant-velocity prediction of the root's ground position.

    Parameters
    ----------
    inner : Dynamics
        The method's own dispersion (standard APF, HMM, hybrid).
    window_frames : int
        ``k``, the frames of estimates the velocity is averaged over (>= 1).

    Same protocol as every dynamics object (:mod:`tracker.dynamics`).
    """

    def __init__(self, inner, window_frames: int):
        if not isinstance(window_frames, (int, np.integer)) or window_frames < 1:
            raise ValueError(f"window_frames must be an int >= 1, got {window_frames!r}")
        self.inner = inner
        self.window_frames = int(window_frames)
        self.model_names = inner.model_names
        self._ground = []              # (2,) ground positions of the last k + 1 estimates, m

    @classmethod
    def from_seconds(cls, inner, window_s: float, fps: float) -> "RootVelocity":
        """``window_s`` seconds of estimates at ``fps`` frames per second (at least one frame)."""
        if not (np.isfinite(window_s) and window_s > 0 and np.isfinite(fps) and fps > 0):
            raise ValueError(f"need window_s > 0 and fps > 0, got {window_s!r}, {fps!r}")
        return cls(inner, max(1, int(round(window_s * fps))))

    @property
    def velocity(self) -> np.ndarray:
        """(2,) the ground velocity the next prediction adds, m per frame (zero without history)."""
        if len(self._ground) < 2:
            return np.zeros(2)
        return (self._ground[-1] - self._ground[0]) / (len(self._ground) - 1)

    def _remember(self, x) -> None:
        x = np.asarray(x, float)
        if x.shape != (N_DOF,) or not np.all(np.isfinite(x)):
            raise ValueError(f"RootVelocity: an estimate must be a finite ({N_DOF},) configuration")
        self._ground = (self._ground + [x[GROUND_INDEX].copy()])[-(self.window_frames + 1):]

    # -- protocol
    def reset(self, x0) -> None:
        self.inner.reset(x0)
        self._ground = []
        self._remember(x0)

    def initial(self, x0, n: int, rng: np.random.Generator):
        x, labels = self.inner.initial(x0, n, rng)
        self._ground = []
        self._remember(x0)
        return x, labels

    def end_frame(self, estimate) -> None:
        self.inner.end_frame(estimate)
        self._remember(estimate)

    def disperse(self, x, labels, r: int, R: int, alpha: float, rng: np.random.Generator):
        x, labels = self.inner.disperse(x, labels, r, R, alpha, rng)
        if r == R:
            x = np.array(x, float)
            x[:, GROUND_INDEX] += self.velocity
        return x, labels

    def __getattr__(self, name):
        # what callers ask of the method itself (space, subject_mean, hmm, ...) comes from it
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)
