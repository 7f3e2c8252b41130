"""Running a tracker over a sequence: sequence in, per-frame results out.

This is the glue between the harness and :mod:`tracker`: it turns each frame
of a sequence (silhouettes, edge maps, calibrations) into a
:class:`tracker.weighting.Evidence`, builds the dispersion for the chosen
method, runs :class:`tracker.apf.AnnealedPF` from the ground truth of the
first frame (as the paper does), and scores every estimate against the
MoCap ground truth: the HumanEva error, the mean distance (mm) over the 15
joint centres.

Methods
-------
``apf``
    APF in the full 31-D space: Gaussian dispersion with the covariance P of
    frame-to-frame differences of the training configurations.  With
    ``noise_cov="diagonal"`` it is the standard APF of Deutscher et al. and
    PARSEC's bodytrack (independent noise per degree of freedom), the
    baseline the paper compares against; the default full P is a stronger
    variant, its correlations acting as a linear motion model.
``hmm``
    The behaviour-based method: HMM synthesis in the activity spaces of a
    trained :class:`tracker.activity.ActivityModels`; the particles' share per
    model, smoothed over the previous 0.2 s, is the activity classifier.
``hybrid``
    Beyond the paper (its section 4 suggests combining the activity models
    with standard APF): the HMM method for the first ``layers -
    refine_layers`` layers of every frame, then ``refine_layers`` layers of
    full-space dispersion with APF's P (:class:`tracker.hybrid.HybridDynamics`),
    so the estimate is no longer confined to the eta-dimensional activity
    space.  Same budget (particles x layers) as the other two; the activity
    classifier works as for ``hmm``.

Two settings apply to both methods: ``noise_cov`` -- the dispersion
covariance as estimated (``"full"``) or only its diagonal (``"diagonal"``,
independent noise per degree of freedom, as PARSEC's bodytrack; see
:func:`tracker.dynamics.noise_covariance`) -- and ``terms``, the weighting
function's error terms (:data:`tracker.weighting.TERMS`; the paper's edge and
silhouette terms by default, ``"coverage"`` adds the bidirectional silhouette
term).

The result is a :class:`RunResult`; :mod:`bpfsim.runlog` writes it as MCAP.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import numpy as np

from bpfsim.plugin import is_plugin
from tracker import body as B
from tracker.apf import AnnealedPF
from tracker.dynamics import check_noise_cov, noise_covariance
from tracker.weighting import DEFAULT_TERMS, Evidence, check_terms, log_weights

__all__ = ["RunConfig", "RunResult", "track_sequence", "summarise_frames", "activity_accuracy", "LOST_MM"]

METHODS = ("apf", "hmm", "hybrid")


@dataclass(frozen=True)
class RunConfig:
    """How to track: the filter's settings (recorded in every run file)."""

    method: str = "apf"
    particles: int = 40
    layers: int = 5
    survival: float = 0.5
    resampling: str = "systematic"
    seed: int = 0
    models: str | None = None          # directory of trained activity models
    smooth_s: float = 0.2              # activity-share smoothing window, s
    terms: tuple = DEFAULT_TERMS       # weighting-function error terms (tracker.weighting.TERMS)
    noise_cov: str = "full"            # structure of the dispersion covariance P: "full" or "diagonal"
    refine_layers: int = 2             # hybrid: final layers per frame that refine in the full 31-D space

    def __post_init__(self):
        if self.method not in METHODS and not is_plugin(self.method):
            raise ValueError(f"unknown method {self.method!r}; choose one of {list(METHODS)}, "
                             "or a tracker plug-in named as package.module:Factory (bpfsim.plugin)")
        if self.particles < 1 or self.layers < 1:
            raise ValueError(f"need particles >= 1 and layers >= 1, got {self.particles}, {self.layers}")
        if not 0.0 < self.survival < 1.0:
            raise ValueError(f"survival rate must lie in (0, 1), got {self.survival}")
        # a list (as JSON gives it back) or one name is fine; unknown names are not
        object.__setattr__(self, "terms", check_terms(self.terms))
        check_noise_cov(self.noise_cov)
        if self.method in ("hmm", "hybrid") and not self.models:
            raise ValueError(f"method {self.method!r} needs trained activity models (--models DIR; see 'bpfsim train')")
        if self.method == "hybrid" and not 1 <= self.refine_layers < self.layers:
            raise ValueError(f"hybrid needs 1 <= refine_layers < layers, got refine_layers={self.refine_layers}, "
                             f"layers={self.layers}")


@dataclass
class RunResult:
    """Per-frame output of one tracking run (frame 0 is the ground-truth start).

    Attributes
    ----------
    estimate : (F, 31) ndarray
    joints : (F, 15, 3) ndarray, m
    error_mm : (F,) ndarray
        Mean joint-centre error; NaN where the sequence has no ground truth.
    ess, beta, max_loglik : (F, R) ndarray
        Per layer, in layer order R..1 (row 0 is NaN: no filtering at the start).
    share : (F, M) ndarray
        Weight share per model after the final layer.
    share_smooth : (F, M) ndarray
        ``share`` averaged over the previous ``smooth_s`` seconds.
    activity : list of str
        The model with the largest smoothed share, per frame.
    seconds : (F,) ndarray
        Filter wall time per frame (evidence decoding excluded).
    model_names : tuple of str
    config : RunConfig
    fps : float
        Sequence frame rate, Hz.
    labels : list of str
        The sequence's ground-truth activity labels (may be empty).
    """

    estimate: np.ndarray
    joints: np.ndarray
    error_mm: np.ndarray
    ess: np.ndarray
    beta: np.ndarray
    max_loglik: np.ndarray
    share: np.ndarray
    share_smooth: np.ndarray
    activity: list
    seconds: np.ndarray
    model_names: tuple
    config: RunConfig
    fps: float
    labels: list = field(default_factory=list)

    def summary(self) -> dict:
        """Error statistics over the tracked frames (1..F-1), mm, and speed."""
        return summarise_frames(self.error_mm, self.seconds, self.activity, self.labels,
                                int(round(self.config.smooth_s * self.fps)), self.model_names)


#: a frame whose error exceeds this (mm) counts as lost
LOST_MM = 150.0


def summarise_frames(error_mm, seconds, activity, labels, margin: int, model_names) -> dict:
    """The run summary: frames, mean/median/max error (mm), lost frames, frames/s,
    and activity accuracy where it applies.  Frame 0 (the ground-truth start) is left out."""
    e = np.asarray(error_mm, float)[1:]
    sec = np.asarray(seconds, float)[1:]
    out = {
        "frames": int(e.size),
        "mean_mm": float(np.nanmean(e)) if e.size else float("nan"),
        "median_mm": float(np.nanmedian(e)) if e.size else float("nan"),
        "max_mm": float(np.nanmax(e)) if e.size else float("nan"),
        "lost_frames": int(np.sum(e > LOST_MM)),
        "fps": float(sec.size / sec.sum()) if sec.size and sec.sum() > 0 else float("nan"),
    }
    acc = activity_accuracy(list(activity), list(labels), margin, tuple(model_names))
    if acc is not None:
        out["activity_accuracy"] = acc
    return out


def activity_accuracy(activity: list, labels: list, margin: int,
                      model_names: tuple) -> float | None:
    """Share of frames whose activity matches the label, leaving out ``margin``
    frames either side of every change of label (and frame 0).

    None when there are no labels or no model is named after any label
    (plain APF has the single model ``"apf"``).
    """
    if not labels or len(labels) != len(activity) or not set(labels) & set(model_names):
        return None
    lab = np.asarray(labels)
    keep = np.ones(len(lab), bool)
    keep[0] = False
    for k in np.flatnonzero(lab[1:] != lab[:-1]) + 1:
        keep[max(0, k - margin):k + margin] = False
    if not keep.any():
        return None
    return float(np.mean(np.asarray(activity)[keep] == lab[keep]))


def sequence_clips(sequence) -> list[str]:
    """Paths of the MoCap clips a sequence was made from (resolved against its scene file)."""
    from pathlib import Path

    scene = sequence.scene or {}
    base = Path(scene.get("path") or ".").parent
    return [str(base / c["path"]) for c in scene.get("clips", [])]


def _dynamics(config: RunConfig, sequence, training_P):
    if config.method == "apf":
        from tracker.dynamics import GaussianDynamics

        return GaussianDynamics(noise_covariance(training_P, config.noise_cov))
    from bpfsim.training import tracked_subject_mean
    from tracker.activity import ActivityModels, HMMDynamics

    models = ActivityModels.load(config.models)
    # The subject's mean limb vector comes from its *other* clips, never the tracked ones.
    clips = sequence_clips(sequence)
    if not clips:
        raise ValueError(f"{sequence.path}: the sequence names no MoCap clips, so the subject's "
                         "mean pose for the activity space cannot be found")
    mean = tracked_subject_mean(models, clips)
    hmm = HMMDynamics.from_models(models, subject_mean=mean, noise_cov=config.noise_cov)
    if config.method == "hybrid":
        from tracker.hybrid import HybridDynamics

        return HybridDynamics(hmm, noise_covariance(models.P_full, config.noise_cov), config.refine_layers)
    return hmm


def track_sequence(sequence, config: RunConfig, P: np.ndarray | None = None,
                   on_frame=None, stop: int | None = None) -> RunResult:
    """Track ``sequence`` (a :class:`bpfsim.seqio.Sequence`) with ``config``.

    Parameters
    ----------
    P : (31, 31) ndarray, optional
        Dispersion covariance for ``apf``; by default the one stored with the
        activity models, else estimated from the default training set.
    on_frame : callable, optional
        ``on_frame(t, record)`` after every frame (including the start, t = 0),
        with ``record`` a dict of that frame's results (see :class:`RunResult`
        for the keys); the run-log writer streams these to disk.
    stop : int, optional
        Track only frames ``0..stop-1``.
    """
    from bpfsim.training import default_dispersion

    if is_plugin(config.method):          # a tracker plug-in (bpfsim.plugin) instead of the APF
        from bpfsim.plugin import track_plugin

        return track_plugin(sequence, config, on_frame=on_frame, stop=stop)
    if config.method == "apf" and P is None:
        P = default_dispersion(config.models)
    model = sequence.body
    F = sequence.gt_config.shape[0] if stop is None else min(stop, sequence.gt_config.shape[0])
    rng = np.random.default_rng(config.seed)
    dyn = _dynamics(config, sequence, P)
    names = tuple(dyn.model_names)
    pf = AnnealedPF(dyn, config.particles, config.layers, config.survival, config.resampling, rng)
    x0 = np.asarray(sequence.gt_config[0], float)
    pf.start(x0)
    # compile the weighting kernel outside the timed frames
    log_weights(model, x0[None], Evidence(sequence.cameras, sequence.silhouettes[0], sequence.edges[0]))

    R, M = config.layers, len(names)
    n_smooth = max(1, int(round(config.smooth_s * sequence.fps)))
    cols = {k: [] for k in ("estimate", "joints", "error_mm", "ess", "beta", "max_loglik",
                            "share", "share_smooth", "activity", "seconds")}
    for t in range(F):
        if t == 0:
            est, nan = x0, np.full(R, np.nan)
            rec = dict(ess=nan, beta=nan, max_loglik=nan, seconds=0.0,
                       share=np.bincount(pf.labels, minlength=M) / config.particles)
        else:
            ev = Evidence(sequence.cameras, sequence.silhouettes[t], sequence.edges[t])
            res = pf.step(partial(log_weights, model, evidence=ev, terms=config.terms))
            est = res.estimate
            rec = dict(ess=res.ess, beta=res.beta, max_loglik=res.max_loglik,
                       seconds=res.seconds, share=res.share)
        joints = B.joint_centres(model, est)[0]
        rec["estimate"], rec["joints"] = est, joints
        rec["error_mm"] = float(np.linalg.norm(joints - sequence.gt_joints[t], axis=-1).mean() * 1000.0)
        recent = cols["share"][-(n_smooth - 1):] if n_smooth > 1 else []
        rec["share_smooth"] = np.mean(recent + [rec["share"]], axis=0)
        rec["activity"] = names[int(np.argmax(rec["share_smooth"]))]
        for k in cols:
            cols[k].append(rec[k])
        if on_frame is not None:
            on_frame(t, rec)
    arr = {k: np.asarray(v) for k, v in cols.items() if k != "activity"}
    return RunResult(**arr, activity=cols["activity"], model_names=names, config=config,
                     fps=float(sequence.fps), labels=list(sequence.labels[:F]))
