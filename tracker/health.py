"""Is the track still on the person?  A per-frame health signal, and what to do when it is not.

A particle filter that has lost the person does not know it: its weights are
normalised every frame, so it keeps reporting a confident estimate of
nothing.  :class:`HealthMonitor` watches three numbers per frame and says
which of four states the track is in:

``foreground``
    How much of the person the cameras show: each camera's foreground pixel
    count (:func:`foreground_counts`) over its running level (an exponential
    average over healthy frames, time constant ``level_s``), the median over
    cameras.  Below ``absent_share`` the person is **absent** (hidden,
    blacked out, out of the capture area): there is no evidence to track on.
``outside``
    The share of the estimate's silhouette samples that fall outside the
    silhouettes, averaged over cameras (:func:`outside_share`; the paper's
    silhouette error of the estimate, in [0, 1]).  About 0.05 on a good track.
``loglik``
    The best log-likelihood of the frame's final annealing layer, against its
    running level (exponential mean and mean absolute deviation over healthy
    frames).

States (:data:`STATES`):

* ``"ok"`` -- the levels are updated and the estimate is the new *last good
  estimate*;
* ``"absent"`` -- the person is not in the evidence; the filter should not
  run on it (it would wander off after noise) but hold its estimate, coasting
  the root on its last velocity (:func:`coast`);
* ``"suspect"`` -- evidence present, but ``outside`` above ``lost_outside``
  or the log-likelihood more than ``lost_drop`` mean absolute deviations
  below its level; after ``patience_s`` seconds of suspect frames in a row
  the track is
* ``"lost"`` -- the caller re-initialises (:func:`tracker.init.reinitialise`)
  around the last good estimate.

A frame with evidence after one or more absent frames also asks for a
re-initialisation (:attr:`HealthMonitor.reappeared`; the caller logs the frame
as ``"reappeared"``): the person may have moved while hidden.  After any re-initialisation the loss test rests for
``cooldown_s`` seconds, so one event gives one re-initialisation.

Thresholds are parameters of :class:`HealthMonitor` (no globals); times are
seconds, converted with the sequence's frame rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tracker import body as B
from tracker.weighting import Evidence, errors

__all__ = ["STATES", "FrameHealth", "HealthMonitor", "foreground_counts", "outside_share", "coast"]

#: the states of :class:`HealthMonitor`
STATES = ("ok", "absent", "suspect", "lost", "reappeared")


def foreground_counts(evidence: Evidence) -> np.ndarray:
    """Foreground pixels (silhouette >= 0.5) per camera, (C,) int.

    One ``count_nonzero`` per camera: NumPy's ``count_nonzero`` along an axis
    goes through a slow generic reduction (0.46 ms for 4 cameras at 656 x 490;
    this way 0.08 ms).
    """
    C = evidence.shape[0]
    return np.array([np.count_nonzero(cam >= 128) for cam in evidence.sil.reshape(C, -1)], dtype=np.int64)


def outside_share(model: B.BodyModel, x: np.ndarray, evidence: Evidence) -> float:
    """Share of the silhouette samples of configuration ``x`` (31,) off the silhouettes, mean over cameras.

    The paper's silhouette error of one pose (:func:`tracker.weighting.errors`):
    0 when every sample lies on foreground, 1 when none does (or none is in view).
    """
    _, sil = errors(model, np.asarray(x, float)[None], evidence)
    return float(sil.mean())


def coast(history: np.ndarray, frames_ahead: int) -> np.ndarray:
    """Hold the last estimate of ``history`` (K, 31), its root moved on its ground velocity.

    The velocity (m/frame, x and y only) is the mean over the history; with
    fewer than 2 estimates the last one is held.  Returns (31,).
    """
    h = np.asarray(history, float).reshape(-1, B.N_DOF)
    out = h[-1].copy()
    if len(h) >= 2:
        v = (h[-1, :2] - h[0, :2]) / (len(h) - 1)
        out[:2] += v * int(frames_ahead)
    return out


@dataclass(frozen=True)
class FrameHealth:
    """The health signal of one frame (JSON-ready with :meth:`to_dict`).

    Attributes
    ----------
    state : str
        One of :data:`STATES`.
    foreground : float
        Median over cameras of foreground pixels over their running level.
    outside : float
        :func:`outside_share` of the estimate (NaN when the filter did not run).
    loglik : float
        Best log-likelihood of the final layer (NaN when the filter did not run).
    level : float
        Running level of ``loglik`` before this frame (NaN before the first).
    """

    state: str
    foreground: float
    outside: float = math.nan
    loglik: float = math.nan
    level: float = math.nan

    def to_dict(self) -> dict:
        f = lambda v: None if not math.isfinite(v) else round(float(v), 5)
        return {"state": self.state, "foreground": f(self.foreground), "outside": f(self.outside),
                "loglik": f(self.loglik), "level": f(self.level)}


class HealthMonitor:
    """Per-frame loss detection (see the module docs).

    Parameters
    ----------
    fps : float
        Frame rate, Hz.
    absent_share : float
        Below this share of its running foreground level (median over cameras)
        the person is absent.
    lost_outside : float
        ``outside`` above this is suspect.
    lost_drop : float
        A best log-likelihood more than this many mean absolute deviations
        below its running level is suspect.
    min_deviation : float
        Floor of the mean absolute deviation (log-likelihood units).
    patience_s : float
        Suspect this long in a row (s) means lost.
    level_s : float
        Time constant of the running levels, s.
    cooldown_s : float
        No loss test this long (s) after a re-initialisation.
    """

    def __init__(self, fps: float, *, absent_share: float = 0.25, lost_outside: float = 0.35,
                 lost_drop: float = 6.0, min_deviation: float = 0.05, patience_s: float = 0.1,
                 level_s: float = 1.0, cooldown_s: float = 0.5):
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"HealthMonitor: fps must be > 0 Hz, got {fps!r}")
        for name, v in (("absent_share", absent_share), ("lost_outside", lost_outside)):
            if not 0.0 < v < 1.0:
                raise ValueError(f"HealthMonitor: {name} must lie in (0, 1), got {v!r}")
        for name, v in (("lost_drop", lost_drop), ("min_deviation", min_deviation), ("patience_s", patience_s),
                        ("level_s", level_s), ("cooldown_s", cooldown_s)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"HealthMonitor: {name} must be >= 0, got {v!r}")
        self.fps = float(fps)
        self.absent_share, self.lost_outside, self.lost_drop = absent_share, lost_outside, lost_drop
        self.min_deviation = min_deviation
        self.patience = max(1, int(round(patience_s * fps)))
        self.rate = 1.0 - math.exp(-1.0 / max(level_s * fps, 1e-9))
        self.cooldown = int(round(cooldown_s * fps))
        self.fg_level = None
        self.ll_level = math.nan
        self.ll_dev = math.nan
        self.suspect_run = 0
        self.rest = 0
        self.absent_run = 0
        self._last = None                # (evidence, its foreground counts): the frame last counted

    def _counts(self, evidence: Evidence) -> np.ndarray:
        """:func:`foreground_counts` of ``evidence``, counted once per frame (:meth:`presence` and
        :meth:`update` of a frame ask for the same evidence)."""
        if self._last is None or self._last[0] is not evidence:
            self._last = (evidence, foreground_counts(evidence).astype(float))
        return self._last[1]

    def start(self, evidence: Evidence) -> None:
        """Take the foreground levels from the frame the track starts on."""
        self.fg_level = np.maximum(self._counts(evidence), 1.0)

    def presence(self, evidence: Evidence) -> tuple[bool, float]:
        """(person present, median foreground share of its level) for this frame."""
        counts = self._counts(evidence)
        if self.fg_level is None:
            self.fg_level = np.maximum(counts, 1.0)
        share = float(np.median(counts / self.fg_level))
        return share >= self.absent_share, share

    @property
    def reappeared(self) -> bool:
        """The last frame given to :meth:`absent` was absent and none present since."""
        return self.absent_run > 0

    def absent(self, share: float) -> FrameHealth:
        """Record an absent frame (the filter did not run)."""
        self.absent_run += 1
        self.suspect_run = 0
        return FrameHealth("absent", share)

    def restarted(self) -> None:
        """A re-initialisation happened: rest the loss test for ``cooldown_s``."""
        self.absent_run = 0
        self.suspect_run = 0
        self.rest = self.cooldown

    def update(self, evidence: Evidence, share: float, outside: float, loglik: float) -> FrameHealth:
        """Judge a frame the filter ran on (evidence present); returns its :class:`FrameHealth`."""
        self.absent_run = 0
        level = self.ll_level
        bad = outside > self.lost_outside
        if math.isfinite(level):
            bad = bad or loglik < level - self.lost_drop * max(self.ll_dev, self.min_deviation)
        if self.rest > 0:
            self.rest -= 1
            bad = False
        self.suspect_run = self.suspect_run + 1 if bad else 0
        if self.suspect_run >= self.patience:
            state = "lost"
        elif bad:
            state = "suspect"
        else:
            state = "ok"
            a = self.rate
            counts = np.maximum(self._counts(evidence), 1.0)
            self.fg_level = (1 - a) * self.fg_level + a * counts
            if math.isfinite(loglik):
                if not math.isfinite(level):
                    self.ll_level, self.ll_dev = loglik, self.min_deviation
                else:
                    self.ll_dev = (1 - a) * self.ll_dev + a * abs(loglik - level)
                    self.ll_level = (1 - a) * level + a * loglik
        return FrameHealth(state, share, outside, loglik, level)
