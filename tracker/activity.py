"""Activity models: a shared PCA pose space, one HMM per activity, and HMM dispersion.

This is section 2.2-2.3 of Darby, Li & Costen (ICPR 2008), "Behaviour based
particle filtering".  Three layers, each usable on its own:

:class:`ActivitySpace` -- the 13-D feature space (for ``eta = 4``)
    A configuration ``x`` (31,) of :mod:`tracker.body` splits into the paper's
    ``omega'`` (``x[OMEGA_INDEX]``: 6 global + 3 head elements) and 22 limb
    angles (``x[LIMB_INDEX]``).  The limb angles, minus *the subject's own mean
    limb vector*, are reduced by one PCA shared by all activities to
    ``f`` (eta,).  The feature vector is ``z = (omega', f)`` (9 + eta,)::

        f      = (wrap(limbs) - subject_mean - mean_) @ components_.T
        limbs' = f @ components_ + mean_ + subject_mean

    ``wrap`` puts every limb angle on the branch of the training data
    (within pi of ``centre_``, the circular mean), so clips whose angles were
    unwrapped onto different 2*pi branches still share one space; the
    forward kinematics are unchanged by it.

:class:`ActivityHMM` -- one activity's dynamics in ``f``
    A ``hmmlearn.hmm.GaussianHMM`` (full covariances, ``implementation="log"``)
    trained by Baum-Welch to convergence from k-means initial means, a flat
    start distribution that is kept flat, and a uniform initial transition
    matrix.  Each M-step is guarded: the covariance eigenvalues are floored at
    ``min_covar`` (hmmlearn 0.3.3 applies ``min_covar`` only at
    initialisation), a state that received no posterior mass keeps its
    previous Gaussian, and every row of ``transmat_`` gets a tiny floor and is
    renormalised (no all-zero rows).  Parameters are saved as ``.npz``
    (never pickle).

:class:`ActivityModels` -- everything the tracker loads
    The named HMMs, the shared :class:`ActivitySpace` and two dispersion
    covariances estimated from the same training clips at the tracking frame
    rate: ``P_omega`` (9, 9) for ``omega'`` and ``P_full`` (31, 31) for plain
    APF (second moments of frame-to-frame differences,
    :func:`tracker.dynamics.estimate_P`).  Each activity also gets its own
    ``omega'`` covariance from its own clips (``P_omega_by_activity``), and a
    particle's ``omega'`` noise comes from the model it belongs to: a jogger
    travels ~5 cm per frame, a walker ~2 cm, and one matrix for both is too
    wide for walking -- the paper reports that putting jogging data into P
    made walking fail.  Here the tracker goes beyond
    the paper, which used a single P.  :class:`HMMDynamics` uses these
    matrices as estimated (``noise_cov="full"``) or only their diagonals
    (``"diagonal"``, :func:`tracker.dynamics.noise_covariance`), as plain APF
    does with ``P_full``.  :meth:`ActivityModels.save` writes a
    directory of ``.npz`` files plus ``manifest.json``;
    :func:`fit_activity_models` trains the whole set from configurations.

:class:`HMMDynamics` -- the dispersion protocol of :mod:`tracker.dynamics`
    Vectorised over particles; works straight from ``transmat_``, ``means_``,
    ``covars_`` with Cholesky factors and log-determinants precomputed per
    state (and per annealing scale).  The particle state is always the full
    31-D ``x``; ``f`` is recomputed from ``x`` on every call, so the filter may
    resample ``x`` and ``labels`` freely.

    *First layer of a frame* (``r == R``, the temporal prediction).  Each
    particle is assigned to a model uniformly at random (incoming labels are
    ignored).  In that model the state most likely to be active after the
    two-step sequence ``{E[f_{t-2}], f_{t-1}}`` is found by a two-step Viterbi
    step::

        s = argmax_j [ max_i (log pi_i + log N(E[f_{t-2}]; i) + log A_ij) + log N(f_{t-1}; j) ]

    then one transition ``j' ~ A[s, :]`` and one emission
    ``f_t ~ N(mu_j', Sigma_j')``.  ``omega'_t ~ N(omega'_{t-1}, P_m)`` with ``P_m``
    the omega' covariance of the particle's model (see :class:`ActivityModels`).
    ``E[f_{t-2}]`` comes from the estimates passed to :meth:`HMMDynamics.end_frame`
    (the last two are kept; before two frames exist, ``x0`` stands in).
    Beyond the paper, with ``drift`` tables (:func:`state_drift`) omega' also
    moves by the new state's mean change per frame, ``omega'_t ~ N(omega'_{t-1}
    + d_m[j'], P_m)``: the root's height and heading swing with the stride.

    *Annealing layers* (``r < R``, after resampling).  In every model the
    most likely active state is found for the two-step sequence
    ``{E[f_{t-1}], f}`` of the previous frame's estimate and the particle's
    current ``f``, with the same two-step Viterbi step as above::

        i*_m = argmax_j [ max_i (log pi_i + log N(E[f_{t-1}]; i) + log A_ij) + log N(f; j) ]

    and the particle moves to model ``m`` with probability proportional to
    that path's probability (normalised across models in log space).  Using
    the frame's history here, not ``N(f; mu_j, Sigma_j)`` alone, is what makes
    the "wrong" model lose its particles within a few layers, as the paper
    observes: a walking pose after a walking frame is a poor jogging
    sequence even where a jogging state's Gaussian happens to cover it.  The
    chosen state does not transition and emits ``f' ~ N(f, alpha^(R-r) Sigma_{i*})``
    (its mean replaced by the current ``f``), while
    ``omega' ~ N(omega', alpha^(R-r) P_m)``.

Subject means
-------------
Features always depend on *whose* mean limb vector is subtracted, and every
subject must be centred on the same reference, or the HMMs learn clusters
shifted by the subjects' activity mixes (a subject that jogs 14 % of its
frames would be centred on a pose part-way to jogging, one that only walks
on its walking pose).  So a subject's mean is the average of its
per-activity means over the **reference activities**
(:attr:`ActivitySpace.reference_`): by default the activities every
training subject has clips of -- walking, for the bundled CMU clips, so
each subject is centred on its walking mean.  A tracked subject's mean is
taken the same way, from that subject's **other** clips, never from the clip
being tracked (:meth:`ActivitySpace.subject_mean`;
``bpfsim.training.tracked_subject_mean`` does the bookkeeping).  With no
MoCap of the tracked person at all, :meth:`ActivitySpace.population_mean`
(the average of the training subjects' means) stands in, and
:class:`HMMDynamics` can adapt it online from its own estimates
(``adapt_s``).

Units: angles rad, translations m, ``f`` in rad (PCA is a rotation of the
limb-angle space).  Randomness: ``numpy.random.Generator`` objects passed in;
training takes an explicit ``random_state``.
"""

from __future__ import annotations

import functools
import json
import math
import re
from pathlib import Path
from typing import Callable

import numpy as np

from tracker.body import LIMB_INDEX, N_DOF, OMEGA_INDEX
from tracker.dynamics import estimate_P, noise_covariance

__all__ = [
    "ActivitySpace",
    "ActivityHMM",
    "ActivityModels",
    "HMMDynamics",
    "fit_activity_models",
    "state_drift",
    "DRIFT_INDEX",
]

N_OMEGA = len(OMEGA_INDEX)
N_LIMB = len(LIMB_INDEX)
_LOG_2PI = math.log(2.0 * math.pi)
#: added to every transition probability before rows are renormalised
_TRANSMAT_FLOOR = 1e-12
#: a state with less posterior mass (frames) than this keeps its previous Gaussian
_DEAD_STATE_MASS = 1e-6
_NAME_RE = re.compile(r"^[A-Za-z0-9_\-]+$")


def _as_2d(a, width: int, what: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{what} must have shape (N, {width}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} contains non-finite values")
    return a


def _as_vector(a, n: int, what: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be a finite vector of shape ({n},), got shape {a.shape}")
    return a


def _seed_from(random_state) -> int:
    """An int seed for hmmlearn/sklearn from an int or a numpy Generator."""
    if isinstance(random_state, np.random.Generator):
        return int(random_state.integers(2**31 - 1))
    if isinstance(random_state, (int, np.integer)) and not isinstance(random_state, bool):
        return int(random_state)
    raise ValueError(f"random_state must be an int or a numpy.random.Generator, got {random_state!r}")


# --------------------------------------------------------------------------- PCA space


class ActivitySpace:
    """Shared PCA space of subject-centred limb angles (see module docs).

    Parameters
    ----------
    eta : int
        Number of principal components kept (the paper uses 4).

    Attributes
    ----------
    centre_ : (22,) ndarray, rad
        Circular mean of the training limb angles; :meth:`wrap` maps angles
        to within pi of it.
    reference_ : tuple of str
        The activities every subject is centred on.
    activity_offsets_ : dict of str -> (22,) ndarray, rad
        Mean subject-centred limb vector of each activity's training frames:
        what a subject's limbs average to in that activity, minus its mean.
    subject_means_ : dict of str -> (22,) ndarray, rad
        Each training subject's mean (wrapped) limb vector: the average of
        its per-activity means over :attr:`reference_`.
    mean_ : (22,) ndarray, rad
        Mean of the subject-centred training data (near zero).
    components_ : (eta, 22) ndarray
        Orthonormal principal axes, highest variance first.
    explained_variance_ : (eta,) ndarray, rad^2
    explained_variance_ratio_ : (eta,) ndarray
    n_frames_ : int
        Training frames used.
    """

    def __init__(self, eta: int = 4):
        self.eta = eta

    # -- fitting
    def fit(self, configs_by_clip, subjects, activities=None, reference=None) -> "ActivitySpace":
        """Fit the space to training configurations.

        Parameters
        ----------
        configs_by_clip : list of (F_k, 31) ndarray
            Configurations of every training clip (all activities), rad / m.
        subjects : list of str
            Subject of each clip, same length.
        activities : list of str, optional
            Activity of each clip, same length (None: one activity for all).
        reference : sequence of str, optional
            The reference activities every subject is centred on (see
            "Subject means" in the module docs): a subject's mean is the
            average of its per-activity means over these.  Default: the
            activities that every training subject has clips of.

        Returns
        -------
        self

        Raises
        ------
        ValueError
            A subject with no clip of a reference activity, or no activity
            shared by every subject.
        """
        eta = self.eta
        if not isinstance(eta, (int, np.integer)) or not 1 <= eta <= N_LIMB:
            raise ValueError(f"eta must be an int in [1, {N_LIMB}], got {eta!r}")
        configs = [_as_2d(c, N_DOF, f"configs_by_clip[{k}]") for k, c in enumerate(configs_by_clip)]
        subjects = [str(s) for s in subjects]
        if len(configs) == 0 or len(configs) != len(subjects):
            raise ValueError(f"need one subject per clip and at least one clip; got {len(configs)} clips, "
                             f"{len(subjects)} subjects")
        activities = ["all"] * len(configs) if activities is None else [str(a) for a in activities]
        if len(activities) != len(configs):
            raise ValueError(f"need one activity per clip; got {len(configs)} clips, {len(activities)} activities")
        has = {s: {a for a, t in zip(activities, subjects) if t == s} for s in dict.fromkeys(subjects)}
        if reference is None:
            reference = [a for a in dict.fromkeys(activities) if all(a in h for h in has.values())]
            if not reference:
                raise ValueError("no activity is shared by every training subject, so the subjects cannot be "
                                 f"centred alike; activities per subject: "
                                 f"{ {s: sorted(h) for s, h in has.items()} }")
        reference = tuple(str(a) for a in reference)
        for s, h in has.items():
            missing = [a for a in reference if a not in h]
            if missing:
                raise ValueError(f"training subject {s} has no {'/'.join(missing)} clip to be centred on "
                                 f"(reference activities {list(reference)})")
        self.reference_ = reference
        limbs = [c[:, LIMB_INDEX] for c in configs]
        allL = np.concatenate(limbs)
        if allL.shape[0] <= eta:
            raise ValueError(f"need more than eta={eta} training frames, got {allL.shape[0]}")
        self.centre_ = np.arctan2(np.sin(allL).mean(0), np.cos(allL).mean(0))
        wrapped = [self.wrap(L) for L in limbs]
        self.subject_means_ = {}
        for s in dict.fromkeys(subjects):
            mine = [(w, a) for w, t, a in zip(wrapped, subjects, activities) if t == s]
            self.subject_means_[s] = self._reference_mean([w for w, _ in mine], [a for _, a in mine])
        centred = [w - self.subject_means_[s] for w, s in zip(wrapped, subjects)]
        self.activity_offsets_ = {a: np.concatenate([c for c, b in zip(centred, activities) if b == a]).mean(0)
                                  for a in dict.fromkeys(activities)}
        X = np.concatenate(centred)
        from sklearn.decomposition import PCA     # scikit-learn loads in about a second: only when fitting

        pca = PCA(n_components=int(eta), svd_solver="full").fit(X)
        self.mean_ = pca.mean_.copy()
        self.components_ = pca.components_.copy()
        self.explained_variance_ = pca.explained_variance_.copy()
        self.explained_variance_ratio_ = pca.explained_variance_ratio_.copy()
        self.n_frames_ = int(X.shape[0])
        return self

    def _check_fitted(self):
        if not hasattr(self, "components_"):
            raise ValueError("ActivitySpace is not fitted; call fit() or load() first")

    @property
    def n_features(self) -> int:
        """Length of a feature vector ``z = (omega', f)``: 9 + eta."""
        return N_OMEGA + int(self.eta)

    # -- maps
    def wrap(self, limbs) -> np.ndarray:
        """Limb angles ``(N, 22)`` rad moved by multiples of 2*pi to within pi of :attr:`centre_`."""
        if not hasattr(self, "centre_"):
            raise ValueError("ActivitySpace is not fitted; call fit() or load() first")
        L = np.asarray(limbs, dtype=float)
        return (L - self.centre_ + np.pi) % (2.0 * np.pi) - np.pi + self.centre_

    def _reference_mean(self, wrapped, activities) -> np.ndarray:
        """Average over :attr:`reference_` of the per-activity means of wrapped limb arrays."""
        per = []
        for a in self.reference_:
            frames = [w for w, b in zip(wrapped, activities) if b == a]
            if not frames or sum(len(f) for f in frames) == 0:
                raise ValueError(f"no {a!r} frames to take the subject mean from (the space is centred on "
                                 f"the reference activities {list(self.reference_)}; got {sorted(set(activities))})")
            per.append(np.concatenate(frames).mean(0))
        return np.mean(per, axis=0)

    def subject_mean(self, configs, activities=None) -> np.ndarray:
        """Mean limb vector (22,) rad of a subject from its clips' configurations.

        Taken as the training subjects' means were: the average over the
        reference activities (:attr:`reference_`) of the subject's mean in
        each.

        Parameters
        ----------
        configs : list of (F_k, 31) ndarray
            The subject's clips (for a tracked subject: its *other* clips,
            never the tracked one).
        activities : list of str, optional
            Activity of each clip; clips of other activities are ignored.
            None: every clip is taken to be of the (single) reference
            activity, and frames are pooled.
        """
        self._check_fitted()
        if isinstance(configs, np.ndarray):
            configs = [configs]
        cs = [_as_2d(c, N_DOF, f"configs[{k}]") for k, c in enumerate(configs)]
        if not cs or sum(len(c) for c in cs) == 0:
            raise ValueError("subject_mean needs at least one frame")
        wrapped = [self.wrap(c[:, LIMB_INDEX]) for c in cs]
        if activities is None:
            if len(self.reference_) > 1:
                raise ValueError(f"the space is centred on {list(self.reference_)}: say which activity each "
                                 "clip is (activities=...)")
            activities = [self.reference_[0]] * len(cs)
        if len(activities) != len(cs):
            raise ValueError(f"need one activity per clip; got {len(cs)} clips, {len(activities)} activities")
        return self._reference_mean(wrapped, [str(a) for a in activities])

    def population_mean(self) -> np.ndarray:
        """Mean limb vector (22,) rad of the training population: the average of the training
        subjects' means (each over the reference activities).  The stand-in for a tracked
        subject of whom no MoCap exists."""
        self._check_fitted()
        return np.mean([m for m in self.subject_means_.values()], axis=0)

    def transform(self, limbs, subject_mean) -> np.ndarray:
        """Limb angles ``(N, 22)`` rad -> features ``f`` ``(N, eta)`` rad."""
        self._check_fitted()
        L = _as_2d(limbs, N_LIMB, "limbs")
        s = _as_vector(subject_mean, N_LIMB, "subject_mean")
        return (self.wrap(L) - s - self.mean_) @ self.components_.T

    def inverse(self, f, subject_mean) -> np.ndarray:
        """Features ``f`` ``(N, eta)`` -> limb angles ``(N, 22)`` rad (on the training branch)."""
        self._check_fitted()
        f = _as_2d(f, int(self.eta), "f")
        s = _as_vector(subject_mean, N_LIMB, "subject_mean")
        return f @ self.components_ + self.mean_ + s

    def to_features(self, x, subject_mean) -> np.ndarray:
        """Configurations ``(N, 31)`` -> feature vectors ``z = (omega', f)`` ``(N, 9 + eta)``."""
        x = _as_2d(x, N_DOF, "x")
        return np.concatenate([x[:, OMEGA_INDEX], self.transform(x[:, LIMB_INDEX], subject_mean)], axis=1)

    def from_features(self, z, subject_mean) -> np.ndarray:
        """Feature vectors ``(N, 9 + eta)`` -> configurations ``(N, 31)``."""
        z = _as_2d(z, self.n_features, "z")
        x = np.empty((z.shape[0], N_DOF))
        x[:, OMEGA_INDEX] = z[:, :N_OMEGA]
        x[:, LIMB_INDEX] = self.inverse(z[:, N_OMEGA:], subject_mean)
        return x

    # -- persistence
    def save(self, path) -> None:
        """Write the fitted space to ``path`` (.npz, no pickle)."""
        self._check_fitted()
        names = list(self.subject_means_)
        np.savez(
            path, eta=np.int64(self.eta), centre=self.centre_, mean=self.mean_, components=self.components_,
            explained_variance=self.explained_variance_,
            explained_variance_ratio=self.explained_variance_ratio_, n_frames=np.int64(self.n_frames_),
            subject_names=np.array(names, dtype=str),
            subject_means=np.array([self.subject_means_[n] for n in names]).reshape(len(names), N_LIMB),
            reference=np.array(list(self.reference_), dtype=str),
            offset_names=np.array(list(self.activity_offsets_), dtype=str),
            offsets=np.array(list(self.activity_offsets_.values())).reshape(len(self.activity_offsets_), N_LIMB),
        )

    @classmethod
    def load(cls, path) -> "ActivitySpace":
        """Read a space written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as d:
            space = cls(eta=int(d["eta"]))
            space.centre_ = d["centre"].copy()
            space.mean_ = d["mean"].copy()
            space.components_ = d["components"].copy()
            space.explained_variance_ = d["explained_variance"].copy()
            space.explained_variance_ratio_ = d["explained_variance_ratio"].copy()
            space.n_frames_ = int(d["n_frames"])
            space.subject_means_ = {str(n): m.copy() for n, m in zip(d["subject_names"], d["subject_means"])}
            # spaces saved before centring on reference activities pooled all frames: "all"
            space.reference_ = tuple(str(a) for a in d["reference"]) if "reference" in d.files else ("all",)
            space.activity_offsets_ = ({str(n): o.copy() for n, o in zip(d["offset_names"], d["offsets"])}
                                       if "offsets" in d.files else {})
        if space.components_.shape != (space.eta, N_LIMB):
            raise ValueError(f"{path}: components has shape {space.components_.shape}, "
                             f"expected ({space.eta}, {N_LIMB})")
        arrays = {"centre": space.centre_, "mean": space.mean_, "components": space.components_,
                  "explained_variance": space.explained_variance_,
                  **{f"subject_means[{n}]": m for n, m in space.subject_means_.items()},
                  **{f"offsets[{n}]": o for n, o in space.activity_offsets_.items()}}
        for key, a in arrays.items():
            if not (np.issubdtype(np.asarray(a).dtype, np.number) and np.all(np.isfinite(a))):
                raise ValueError(f"{path}: {key} is not all finite numbers")
        for key in ("centre", "mean"):
            if np.asarray(arrays[key]).shape != (N_LIMB,):
                raise ValueError(f"{path}: {key} has shape {np.shape(arrays[key])}, expected ({N_LIMB},)")
        for key, a in arrays.items():
            if key.startswith(("subject_means", "offsets")) and np.shape(a) != (N_LIMB,):
                raise ValueError(f"{path}: {key} has shape {np.shape(a)}, expected ({N_LIMB},)")
        if not 1 <= space.eta <= N_LIMB:
            raise ValueError(f"{path}: eta {space.eta} outside 1..{N_LIMB}")
        return space


# --------------------------------------------------------------------------- HMM


def _floor_covars(covars: np.ndarray, floor: float) -> np.ndarray:
    """Symmetrise ``(K, d, d)`` covariances and clip their eigenvalues at ``floor``."""
    c = 0.5 * (covars + np.swapaxes(covars, 1, 2))
    w, v = np.linalg.eigh(c)
    w = np.maximum(w, floor)
    c = (v * w[:, None, :]) @ np.swapaxes(v, 1, 2)
    return 0.5 * (c + np.swapaxes(c, 1, 2))


def _floor_rows(A: np.ndarray, floor: float) -> np.ndarray:
    """Non-negative rows with ``floor`` added, each renormalised to sum 1."""
    A = np.where(np.isfinite(A), np.maximum(A, 0.0), 0.0) + floor
    return A / A.sum(axis=1, keepdims=True)


@functools.cache
def _hmm_classes():
    """``(_GuardedGaussianHMM, _RecordingMonitor)``: hmmlearn subclasses, built on first use.

    hmmlearn imports scikit-learn and most of SciPy (about a second, more on a
    cold disk); plain APF tracking never needs them, so they load only when an
    HMM is fitted or loaded.  The classes are also module attributes once built
    (``tracker.activity._GuardedGaussianHMM``), so pickling finds them.
    """
    from hmmlearn.base import ConvergenceMonitor
    from hmmlearn.hmm import GaussianHMM

    class _GuardedGaussianHMM(GaussianHMM):
        """GaussianHMM whose M-step keeps the model proper (see :class:`ActivityHMM`)."""

        def _do_mstep(self, stats):
            old_means = np.array(self.means_, copy=True)
            old_covars = np.array(self.covars_, copy=True)
            with np.errstate(divide="ignore", invalid="ignore"):
                super()._do_mstep(stats)
            post = np.asarray(stats["post"])
            dead = (post < _DEAD_STATE_MASS) | ~np.all(np.isfinite(self.means_), axis=1)
            covars = np.array(self._covars_, copy=True)
            means = np.array(self.means_, copy=True)
            means[dead], covars[dead] = old_means[dead], old_covars[dead]
            bad = ~np.all(np.isfinite(covars), axis=(1, 2))
            covars[bad] = old_covars[bad]
            self.means_ = means
            self._covars_ = _floor_covars(covars, self.min_covar)
            self.transmat_ = _floor_rows(self.transmat_, _TRANSMAT_FLOOR)
            self.last_occupancy_ = post.copy()

    class _RecordingMonitor(ConvergenceMonitor):
        """hmmlearn's monitor (full ``history``) that also calls ``callback(iteration, loglik)``."""

        def __init__(self, tol, n_iter, callback=None):
            super().__init__(tol, n_iter, verbose=False)
            self.callback = callback

        def report(self, log_prob):
            super().report(log_prob)
            if self.callback is not None:
                self.callback(self.iter, float(log_prob))

    for cls in (_GuardedGaussianHMM, _RecordingMonitor):
        cls.__qualname__ = cls.__name__
        globals()[cls.__name__] = cls
    return _GuardedGaussianHMM, _RecordingMonitor


def __getattr__(name: str):
    """``_GuardedGaussianHMM`` and ``_RecordingMonitor`` on first access (see :func:`_hmm_classes`)."""
    if name in ("_GuardedGaussianHMM", "_RecordingMonitor"):
        return dict(zip(("_GuardedGaussianHMM", "_RecordingMonitor"), _hmm_classes()))[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class ActivityHMM:
    """One activity's HMM over PCA features ``f`` (hmmlearn ``GaussianHMM`` wrapper).

    Parameters
    ----------
    n_states : int
        Number of hidden states (the paper uses 30).
    random_state : int or numpy.random.Generator
        Seeds the k-means initialisation (required: no hidden randomness).
    min_covar : float
        Floor on every covariance eigenvalue, rad^2; applied at initialisation
        and after every M-step.
    n_iter : int
        Maximum Baum-Welch iterations.
    tol : float
        Convergence threshold on the gain in *total* training log-likelihood
        per iteration (hmmlearn's semantics).

    Attributes
    ----------
    startprob_ : (n_states,) ndarray
        Flat, ``1 / n_states`` (kept flat during training).
    transmat_ : (n_states, n_states) ndarray
        Row-stochastic transition matrix, no zero rows.
    means_ : (n_states, eta) ndarray, rad
    covars_ : (n_states, eta, eta) ndarray, rad^2
        Full, symmetric positive definite.
    loglik_curve_ : (n_iter_,) ndarray
        Training log-likelihood at each Baum-Welch iteration (E-step before
        the M-step of that iteration; hmmlearn's ``monitor_.history``).
    n_iter_ : int
        Iterations run.
    converged_ : bool
        True when training stopped because the gain fell below ``tol``, False
        when it hit ``n_iter``.
    occupancy_ : (n_states,) ndarray
        Expected number of training frames in each state at the last E-step.
    n_frames_, n_sequences_ : int
        Training data size.
    """

    def __init__(self, n_states: int = 30, *, random_state, min_covar: float = 1e-4,
                 n_iter: int = 2000, tol: float = 1e-2):
        self.n_states = n_states
        self.random_state = random_state
        self.min_covar = min_covar
        self.n_iter = n_iter
        self.tol = tol

    def _check_hyper(self):
        if not isinstance(self.n_states, (int, np.integer)) or self.n_states < 1:
            raise ValueError(f"n_states must be a positive int, got {self.n_states!r}")
        if not (np.isfinite(self.min_covar) and self.min_covar > 0):
            raise ValueError(f"min_covar must be positive, got {self.min_covar!r}")
        if not isinstance(self.n_iter, (int, np.integer)) or self.n_iter < 1:
            raise ValueError(f"n_iter must be a positive int, got {self.n_iter!r}")
        if not (np.isfinite(self.tol) and self.tol >= 0):
            raise ValueError(f"tol must be >= 0, got {self.tol!r}")

    @staticmethod
    def _check_X(X, lengths, n_features=None):
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[0] == 0 or (n_features is not None and X.shape[1] != n_features):
            want = f"(n_samples, {n_features})" if n_features is not None else "(n_samples, n_features)"
            raise ValueError(f"X must have shape {want}, got {X.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("X contains non-finite values")
        if lengths is None:
            lengths = np.array([X.shape[0]])
        lengths = np.asarray(lengths, dtype=int)
        if lengths.ndim != 1 or np.any(lengths < 1) or lengths.sum() != X.shape[0]:
            raise ValueError(f"lengths must be positive and sum to n_samples={X.shape[0]}; "
                             f"got {len(lengths)} lengths summing to {int(lengths.sum())}")
        return X, lengths

    def fit(self, X, lengths=None, *, callback: Callable[[int, float], None] | None = None) -> "ActivityHMM":
        """Baum-Welch from k-means initial means until the gain is below ``tol``.

        Parameters
        ----------
        X : (n_samples, eta) ndarray
            Features of all training clips, concatenated.
        lengths : (n_sequences,) ndarray of int, optional
            Frames of each clip (each clip is its own sequence); default one
            sequence.
        callback : callable, optional
            ``callback(iteration, loglik)`` after every iteration (progress).

        Returns
        -------
        self
        """
        self._check_hyper()
        X, lengths = self._check_X(X, lengths)
        K = int(self.n_states)
        if X.shape[0] < K:
            raise ValueError(f"need at least n_states={K} frames to fit, got {X.shape[0]}")
        GuardedGaussianHMM, RecordingMonitor = _hmm_classes()
        hmm = GuardedGaussianHMM(
            n_components=K, covariance_type="full", min_covar=float(self.min_covar),
            covars_prior=0.0, covars_weight=1, random_state=_seed_from(self.random_state),
            n_iter=int(self.n_iter), tol=float(self.tol), params="tmc", init_params="mc",
            implementation="log",
        )
        hmm.startprob_ = np.full(K, 1.0 / K)
        hmm.transmat_ = np.full((K, K), 1.0 / K)
        hmm.monitor_ = RecordingMonitor(float(self.tol), int(self.n_iter), callback)
        hmm.fit(X, lengths)
        curve = np.array(hmm.monitor_.history, dtype=float)
        self._set_params(hmm.startprob_, hmm.transmat_, hmm.means_, hmm.covars_)
        self.loglik_curve_ = curve
        self.n_iter_ = int(len(curve))
        self.converged_ = bool(len(curve) >= 2 and curve[-1] - curve[-2] < self.tol)
        self.occupancy_ = np.asarray(getattr(hmm, "last_occupancy_", np.full(K, np.nan)), dtype=float)
        self.n_frames_ = int(X.shape[0])
        self.n_sequences_ = int(len(lengths))
        return self

    def _set_params(self, startprob, transmat, means, covars, guard: bool = True):
        """Install parameters; ``guard`` floors ``transmat`` rows and covariance eigenvalues first.

        Without ``guard`` (loading saved, already guarded parameters) they are
        only validated, so a save/load round trip is exact.
        """
        K = int(self.n_states)
        startprob = np.asarray(startprob, float)
        transmat = np.asarray(transmat, float)
        means = np.asarray(means, float)
        covars = np.asarray(covars, float)
        d = means.shape[1] if means.ndim == 2 else -1
        if (startprob.shape != (K,) or transmat.shape != (K, K) or means.shape != (K, d)
                or covars.shape != (K, d, d)):
            raise ValueError(f"HMM parameters do not fit n_states={K}: startprob {startprob.shape}, "
                             f"transmat {transmat.shape}, means {means.shape}, covars {covars.shape}")
        if guard:
            transmat = _floor_rows(transmat, _TRANSMAT_FLOOR)
            covars = _floor_covars(covars, float(self.min_covar))
        if not np.isclose(startprob.sum(), 1.0):
            raise ValueError(f"startprob must sum to 1, got {startprob.sum():.6f}")
        rows = transmat.sum(1)
        if not (np.all(transmat >= 0) and np.allclose(rows, 1.0)):
            raise ValueError(f"transmat rows must be non-negative and sum to 1; row sums {rows}")
        eig = np.linalg.eigvalsh(0.5 * (covars + np.swapaxes(covars, 1, 2)))
        if not (np.all(np.isfinite(means)) and np.all(eig > 0)):
            raise ValueError(f"means must be finite and covars positive definite; smallest eigenvalue "
                             f"per state {eig.min(axis=1)}")
        self.startprob_, self.transmat_, self.means_, self.covars_ = startprob, transmat, means, covars
        hmm = _hmm_classes()[0](n_components=K, covariance_type="full", min_covar=float(self.min_covar),
                                implementation="log", init_params="", params="")
        hmm.startprob_, hmm.transmat_, hmm.means_, hmm.covars_ = startprob, transmat, means, covars
        hmm.n_features = d
        self.hmm_ = hmm

    def _check_fitted(self):
        if not hasattr(self, "hmm_"):
            raise ValueError("ActivityHMM is not fitted; call fit() or load() first")

    @property
    def n_features(self) -> int:
        """Feature dimension ``eta``."""
        self._check_fitted()
        return int(self.means_.shape[1])

    def score(self, X, lengths=None) -> float:
        """Total log-likelihood of ``X`` (n_samples, eta) under the model (forward algorithm).

        Divide by ``n_samples`` for a per-frame figure.
        """
        self._check_fitted()
        X, lengths = self._check_X(X, lengths, self.n_features)
        return float(self.hmm_.score(X, lengths))

    def save(self, path) -> None:
        """Write parameters, hyperparameters and training record to ``path`` (.npz, no pickle)."""
        self._check_fitted()
        extra = {}
        for key in ("loglik_curve_", "occupancy_"):
            if hasattr(self, key):
                extra[key.rstrip("_")] = getattr(self, key)
        for key in ("n_iter_", "n_frames_", "n_sequences_"):
            if hasattr(self, key):
                extra[key.rstrip("_")] = np.int64(getattr(self, key))
        if hasattr(self, "converged_"):
            extra["converged"] = np.bool_(self.converged_)
        np.savez(path, startprob=self.startprob_, transmat=self.transmat_, means=self.means_,
                 covars=self.covars_, n_states=np.int64(self.n_states), min_covar=np.float64(self.min_covar),
                 max_iter=np.int64(self.n_iter), tol=np.float64(self.tol), **extra)

    @classmethod
    def load(cls, path) -> "ActivityHMM":
        """Read a model written by :meth:`save` (``random_state`` is not stored: it is set to 0)."""
        with np.load(path, allow_pickle=False) as d:
            m = cls(n_states=int(d["n_states"]), random_state=0, min_covar=float(d["min_covar"]),
                    n_iter=int(d["max_iter"]), tol=float(d["tol"]))
            if not 1 <= m.n_states <= 10_000:
                raise ValueError(f"{path}: n_states {m.n_states} outside 1..10000")
            if not all(np.issubdtype(d[k].dtype, np.floating) for k in ("startprob", "transmat", "means", "covars")):
                raise ValueError(f"{path}: HMM parameters must be float arrays")
            try:
                m._set_params(d["startprob"], d["transmat"], d["means"], d["covars"], guard=False)
            except (ValueError, np.linalg.LinAlgError) as exc:
                raise ValueError(f"{path}: unusable HMM: {exc}") from None
            if np.any(m.startprob_ < 0) or not np.all(np.isfinite(m.covars_)):
                raise ValueError(f"{path}: unusable HMM: negative start probabilities or non-finite covariances")
            if "loglik_curve" in d:
                m.loglik_curve_ = d["loglik_curve"].copy()
            if "occupancy" in d:
                m.occupancy_ = d["occupancy"].copy()
            for key in ("n_iter", "n_frames", "n_sequences"):
                if key in d:
                    setattr(m, key + "_", int(d[key]))
            if "converged" in d:
                m.converged_ = bool(d["converged"])
        return m


# --------------------------------------------------------------------------- model set


class ActivityModels:
    """The named activity HMMs, their shared space and the dispersion covariances.

    Parameters
    ----------
    space : ActivitySpace
        Fitted shared space.
    hmms : dict of str -> ActivityHMM
        Fitted models, in the order that defines model labels.
    P_omega : (9, 9) ndarray
        Per-frame dispersion covariance of omega' (m^2, rad^2).
    P_full : (31, 31) ndarray
        Per-frame dispersion covariance of the whole configuration (plain APF).
    P_omega_by_activity : dict of str -> (9, 9) ndarray, optional
        Per-activity omega' covariance; activities without one use ``P_omega``.
    fps : float
        Frame rate the models were trained at, Hz.
    clips : dict of str -> list of str, optional
        Training clip names per activity (for the record).
    meta : dict, optional
        JSON-ready extras for the manifest (seed, command line, ...).
    """

    def __init__(self, space: ActivitySpace, hmms: dict, P_omega, P_full, fps: float, clips: dict | None = None,
                 meta: dict | None = None, P_omega_by_activity: dict | None = None):
        if not hmms:
            raise ValueError("ActivityModels needs at least one activity model")
        bad = [n for n in hmms if not _NAME_RE.match(str(n))]
        if bad:
            raise ValueError(f"activity names must match {_NAME_RE.pattern}; got {bad}")
        space._check_fitted()
        for n, h in hmms.items():
            h._check_fitted()
            if h.n_features != space.eta:
                raise ValueError(f"model {n!r} has {h.n_features} features but the space has eta={space.eta}")
        self.space = space
        self.hmms = dict(hmms)
        self.P_omega = np.asarray(P_omega, float)
        self.P_full = np.asarray(P_full, float)
        if self.P_omega.shape != (N_OMEGA, N_OMEGA) or self.P_full.shape != (N_DOF, N_DOF):
            raise ValueError(f"P_omega must be ({N_OMEGA}, {N_OMEGA}) and P_full ({N_DOF}, {N_DOF}); "
                             f"got {self.P_omega.shape} and {self.P_full.shape}")
        self.P_omega_by_activity = {}
        for n, P in (P_omega_by_activity or {}).items():
            P = np.asarray(P, float)
            if n not in self.hmms or P.shape != (N_OMEGA, N_OMEGA):
                raise ValueError(f"P_omega_by_activity[{n!r}]: need a known activity and shape "
                                 f"({N_OMEGA}, {N_OMEGA}), got {P.shape}")
            self.P_omega_by_activity[n] = P
        self.fps = float(fps)
        self.clips = {k: list(v) for k, v in (clips or {}).items()}
        self.meta = dict(meta or {})

    @property
    def names(self) -> tuple[str, ...]:
        """Activity names; a particle label is an index into this tuple."""
        return tuple(self.hmms)

    def omega_covariance(self, name: str) -> np.ndarray:
        """The omega' dispersion covariance (9, 9) of activity ``name``."""
        return self.P_omega_by_activity.get(name, self.P_omega)

    def score_per_frame(self, f, lengths=None) -> dict[str, float]:
        """Mean per-frame log-likelihood of features ``f`` (N, eta) under every model."""
        f = np.asarray(f, float)
        return {n: h.score(f, lengths) / len(f) for n, h in self.hmms.items()}

    def manifest(self) -> dict:
        """JSON-ready summary (what :meth:`save` writes as ``manifest.json``)."""
        models = {}
        for n, h in self.hmms.items():
            curve = getattr(h, "loglik_curve_", np.array([]))
            models[n] = {
                "file": f"hmm_{n}.npz",
                "n_iter": int(getattr(h, "n_iter_", 0)),
                "converged": bool(getattr(h, "converged_", False)),
                "n_frames": int(getattr(h, "n_frames_", 0)),
                "final_loglik": float(curve[-1]) if len(curve) else None,
                "final_loglik_per_frame": (float(curve[-1]) / h.n_frames_
                                           if len(curve) and getattr(h, "n_frames_", 0) else None),
                "loglik_curve": [float(v) for v in curve],
            }
        return {
            "format": "bpf-activity-models",
            "version": 1,
            "activities": list(self.names),
            "clips": self.clips,
            "eta": int(self.space.eta),
            "n_states": {n: int(h.n_states) for n, h in self.hmms.items()},
            "fps": self.fps,
            "subjects": list(self.space.subject_means_),
            "explained_variance_ratio": [float(v) for v in self.space.explained_variance_ratio_],
            "space": "space.npz",
            "noise": "noise.npz",
            "models": models,
            "meta": self.meta,
        }

    def save(self, directory) -> Path:
        """Write ``space.npz``, ``noise.npz``, ``hmm_<name>.npz`` and ``manifest.json`` into ``directory``."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        self.space.save(d / "space.npz")
        np.savez(d / "noise.npz", P_omega=self.P_omega, P_full=self.P_full,
                 **{f"P_omega__{n}": P for n, P in self.P_omega_by_activity.items()})
        for n, h in self.hmms.items():
            h.save(d / f"hmm_{n}.npz")
        (d / "manifest.json").write_text(json.dumps(self.manifest(), indent=1) + "\n")
        return d

    @classmethod
    def load(cls, directory) -> "ActivityModels":
        """Read a directory written by :meth:`save`.

        Every file is checked: a missing, unreadable or malformed file (not a
        zip, a bad CRC, missing arrays, wrong shapes), non-finite numbers, an
        HMM whose rows do not sum to 1 or whose covariances are not positive
        definite, or a dispersion covariance that is not symmetric positive
        semi-definite is refused with a ``ValueError`` naming the file and
        the reason; no other exception escapes.
        """
        d = Path(directory)
        path = d / "manifest.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no manifest (is {d} an activity-model directory?)")
        try:
            man = json.loads(path.read_bytes().decode("utf-8"))
        except (UnicodeDecodeError, ValueError, RecursionError) as exc:
            raise ValueError(f"{path}: not a readable manifest ({type(exc).__name__}: {exc})") from None
        if not isinstance(man, dict) or man.get("format") != "bpf-activity-models":
            got = man.get("format") if isinstance(man, dict) else type(man).__name__
            raise ValueError(f"{path}: format is {got!r}, expected 'bpf-activity-models'")
        try:
            acts, entries = list(man["activities"]), man["models"]
            files = {"space": str(man["space"]), "noise": str(man["noise"]),
                     **{n: str(entries[n]["file"]) for n in acts}}
            fps = float(man["fps"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: malformed manifest ({type(exc).__name__}: {exc})") from None
        bad = [f for f in files.values() if Path(f).name != f]
        if bad or not (np.isfinite(fps) and fps > 0) or not acts or len(set(acts)) != len(acts):
            raise ValueError(f"{path}: malformed manifest (files must lie in the folder, fps > 0, "
                             f"activities unique and non-empty)")

        def load_file(key, reader):
            f = d / files[key]
            try:
                return reader(f)
            except FileNotFoundError:
                raise FileNotFoundError(f"{f}: missing (listed in {path})") from None
            except Exception as exc:  # noqa: BLE001 - np.load/zipfile raise many kinds on a damaged file
                msg = str(exc)
                raise ValueError(msg if msg.startswith(str(f)) else f"{f}: {type(exc).__name__}: {msg}") from None

        def noise(f):
            with np.load(f, allow_pickle=False) as z:
                P_omega, P_full = z["P_omega"].copy(), z["P_full"].copy()
                by = {k[len("P_omega__"):]: z[k].copy() for k in z.files if k.startswith("P_omega__")}
            for name, P in (("P_omega", P_omega), ("P_full", P_full), *((f"P_omega__{k}", v) for k, v in by.items())):
                _check_covariance(P, f"{f}: {name}")
            return P_omega, P_full, by

        space = load_file("space", ActivitySpace.load)
        P_omega, P_full, by_activity = load_file("noise", noise)
        hmms = {n: load_file(n, ActivityHMM.load) for n in acts}
        try:
            return cls(space, hmms, P_omega, P_full, fps=fps, clips=man.get("clips", {}),
                       meta=man.get("meta", {}) if isinstance(man.get("meta", {}), dict) else {},
                       P_omega_by_activity=by_activity)
        except (ValueError, TypeError, AttributeError) as exc:
            raise ValueError(f"{d}: the model files do not fit together: {exc}") from None


def _check_covariance(P, what: str) -> None:
    """Refuse a covariance that is not square, finite, symmetric and positive semi-definite."""
    P = np.asarray(P)
    if P.ndim != 2 or P.shape[0] != P.shape[1] or not np.issubdtype(P.dtype, np.floating):
        raise ValueError(f"{what}: expected a square float matrix, got {P.dtype} {P.shape}")
    if not np.all(np.isfinite(P)):
        raise ValueError(f"{what}: contains non-finite values")
    if not np.allclose(P, P.T, rtol=1e-6, atol=1e-12):
        raise ValueError(f"{what}: not symmetric")
    eig = np.linalg.eigvalsh(0.5 * (P + P.T))
    if eig.min() < -1e-9 * max(1.0, float(np.abs(eig).max())):
        raise ValueError(f"{what}: not positive semi-definite (smallest eigenvalue {eig.min():.3g})")


def fit_activity_models(configs_by_activity: dict, subjects_by_activity: dict, *, random_state, eta: int = 4,
                        n_states: int = 30, min_covar: float = 1e-4, n_iter: int = 2000, tol: float = 1e-2,
                        fps: float = 60.0, clip_names: dict | None = None, reference=None,
                        callback: Callable[[str, int, float], None] | None = None) -> ActivityModels:
    """Train the shared space, one HMM per activity and both dispersion covariances.

    Parameters
    ----------
    configs_by_activity : dict of str -> list of (F_k, 31) ndarray
        Training configurations per activity, one array per clip, sampled at
        ``fps``; angles unwrapped over time.
    subjects_by_activity : dict of str -> list of str
        Subject of each clip, same structure.
    random_state : int or numpy.random.Generator
        Seeds every model's k-means initialisation (one child seed per
        activity, in order).
    eta, n_states, min_covar, n_iter, tol
        See :class:`ActivitySpace` and :class:`ActivityHMM`.
    fps : float
        Frame rate of the configurations, Hz (recorded; P is per frame at it).
    clip_names : dict of str -> list of str, optional
        Clip names for the manifest.
    reference : sequence of str, optional
        Activities the subjects are centred on (:meth:`ActivitySpace.fit`;
        default: those every subject has).
    callback : callable, optional
        ``callback(activity, iteration, loglik)`` after every Baum-Welch iteration.

    Returns
    -------
    ActivityModels
    """
    if not configs_by_activity:
        raise ValueError("configs_by_activity is empty")
    if set(configs_by_activity) != set(subjects_by_activity):
        raise ValueError(f"activities differ: configs {sorted(configs_by_activity)}, "
                         f"subjects {sorted(subjects_by_activity)}")
    all_configs, all_subjects, all_acts = [], [], []
    for a, cs in configs_by_activity.items():
        ss = subjects_by_activity[a]
        if len(cs) == 0 or len(cs) != len(ss):
            raise ValueError(f"activity {a!r}: {len(cs)} clips and {len(ss)} subjects")
        all_configs += list(cs)
        all_subjects += list(ss)
        all_acts += [a] * len(cs)
    space = ActivitySpace(eta=eta).fit(all_configs, all_subjects, all_acts, reference=reference)
    seeds = np.random.SeedSequence(_seed_from(random_state)).generate_state(len(configs_by_activity))
    hmms = {}
    for (a, cs), seed in zip(configs_by_activity.items(), seeds):
        ss = subjects_by_activity[a]
        F = [space.transform(np.asarray(c, float)[:, LIMB_INDEX], space.subject_means_[str(s)])
             for c, s in zip(cs, ss)]
        cb = None if callback is None else (lambda i, ll, _a=a: callback(_a, i, ll))
        hmms[a] = ActivityHMM(n_states, random_state=int(seed), min_covar=min_covar, n_iter=n_iter,
                              tol=tol).fit(np.concatenate(F), [len(f) for f in F], callback=cb)
    P_omega = estimate_P([np.asarray(c, float)[:, OMEGA_INDEX] for c in all_configs])
    P_by = {a: estimate_P([np.asarray(c, float)[:, OMEGA_INDEX] for c in cs]) for a, cs in configs_by_activity.items()}
    P_full = estimate_P([np.asarray(c, float) for c in all_configs])
    meta = {"random_state": int(random_state)} if not isinstance(random_state, np.random.Generator) else {}
    meta.update({"min_covar": float(min_covar), "max_iter": int(n_iter), "tol": float(tol)})
    return ActivityModels(space, hmms, P_omega, P_full, fps=fps, clips=clip_names, meta=meta,
                          P_omega_by_activity=P_by)


#: omega' elements a state's drift moves: the root's height and the heading (yaw), the two that
#: swing with the stride; the ground position is left to the random walk (or tracker.motion)
DRIFT_INDEX = np.array([2, 3])


def state_drift(space: "ActivitySpace", hmm: "ActivityHMM", configs, subjects, detrend_frames: int) -> np.ndarray:
    """Each state's mean per-frame change of omega' in the training clips, (K, 9) (beyond the paper).

    The paper predicts omega' by a random walk.  But the root's height bobs and
    the pelvis turns from side to side with every stride (jogging: about
    +-15 degrees), phase-locked to the limbs, so the state the HMM synthesis
    moves a particle to also says how omega' is moving.  For every training
    clip the states are decoded (Viterbi, :meth:`ActivityHMM.hmm_`'s
    ``predict``) from its features; each frame-to-frame change of omega'
    (angles wrapped), minus its centred moving average over ``detrend_frames``
    (what turns and slopes of that clip add, not the stride), is credited to
    the state of the later frame, and every state's mean is taken.  Only
    :data:`DRIFT_INDEX` is kept; a state no frame decodes to gets zero.

    Parameters
    ----------
    configs : list of (F_k, 31) ndarray
        The model's training configurations (m, rad), one array per clip.
    subjects : list of str
        Each clip's subject (its mean is ``space.subject_means_[subject]``).
    detrend_frames : int
        Moving-average width, frames (>= 1; 1: no detrending).
    """
    from scipy.ndimage import uniform_filter1d

    if len(configs) != len(subjects) or not configs:
        raise ValueError(f"state_drift: {len(configs)} clips and {len(subjects)} subjects")
    if not isinstance(detrend_frames, (int, np.integer)) or detrend_frames < 1:
        raise ValueError(f"detrend_frames must be an int >= 1, got {detrend_frames!r}")
    K = hmm.n_states
    total, count = np.zeros((K, N_OMEGA)), np.zeros(K)
    for c, subj in zip(configs, subjects):
        c = np.asarray(c, float)
        if c.shape[0] < 2:
            continue
        f = space.transform(c[:, LIMB_INDEX], space.subject_means_[str(subj)])
        states = hmm.hmm_.predict(f)
        d = np.diff(c[:, OMEGA_INDEX], axis=0)
        d[:, 3:] = (d[:, 3:] + np.pi) % (2 * np.pi) - np.pi
        if detrend_frames > 1:
            d = d - uniform_filter1d(d, size=int(detrend_frames), axis=0, mode="nearest")
        np.add.at(total, states[1:], d)
        np.add.at(count, states[1:], 1.0)
    drift = np.zeros((K, N_OMEGA))
    seen = count > 0
    drift[np.ix_(seen, DRIFT_INDEX)] = total[np.ix_(seen, DRIFT_INDEX)] / count[seen, None]
    return drift


# --------------------------------------------------------------------------- dispersion


class _GaussianBank:
    """K Gaussians with precomputed Cholesky factors, inverses and log-determinants.

    ``scaled(s)`` gives the same bank with every covariance times ``s``
    (cached per scale).
    """

    def __init__(self, means, covars):
        self.means = np.asarray(means, float)                    # (K, d)
        self.chol = np.linalg.cholesky(covars)                   # (K, d, d) lower
        eye = np.broadcast_to(np.eye(self.means.shape[1]), self.chol.shape)
        self.chol_inv = np.linalg.solve(self.chol, eye)           # (K, d, d)
        self.logdet = 2.0 * np.log(np.diagonal(self.chol, axis1=1, axis2=2)).sum(1)  # (K,)
        self._cache = {}

    @property
    def d(self) -> int:
        return self.means.shape[1]

    def scaled(self, s: float):
        """(chol, chol_inv, logdet) of the covariances times ``s``."""
        s = float(s)
        if s not in self._cache:
            r = math.sqrt(s)
            self._cache[s] = (self.chol * r, self.chol_inv / r, self.logdet + self.d * math.log(s))
        return self._cache[s]

    def logpdf(self, f: np.ndarray) -> np.ndarray:
        """log N(f_n; mu_k, Sigma_k) for f (n, d) -> (n, K)."""
        diff = f[:, None, :] - self.means[None]                  # (n, K, d)
        y = np.einsum("kij,nkj->nki", self.chol_inv, diff)
        maha = np.einsum("nki,nki->nk", y, y)
        return -0.5 * (self.d * _LOG_2PI + self.logdet[None] + maha)


class HMMDynamics:
    """Behaviour-based dispersion by HMM synthesis (the :class:`tracker.dynamics.Dynamics` protocol).

    See the module docstring for the algorithm.

    Parameters
    ----------
    models : ActivityModels
        Trained models; particle labels index ``models.names``.
    subject_mean : (22,) ndarray, rad
        The *tracked* subject's mean limb vector, from its other clips
        (never the tracked clip); see "Subject means" in the module docs.
    noise_cov : {"full", "diagonal"}
        Structure of the omega' covariances (:func:`tracker.dynamics.noise_covariance`).
    adapt_rate : float, optional
        Online adaptation of ``subject_mean`` from the filter's own estimates,
        per frame, in (0, 1] (None: the mean is fixed).  After every frame
        (:meth:`end_frame`) the mean moves by ``adapt_rate`` times the
        estimate's limb angles minus what the current mean predicts for the
        activity most particles belong to: ``subject_mean + offset_m``,
        ``offset_m`` that activity's mean offset in training
        (:attr:`ActivitySpace.activity_offsets_`; zero for the reference
        activity).  An exponential moving average with a time constant of
        ``1 / adapt_rate`` frames; when the mean is right, the residual
        averages to zero over a gait cycle.  Estimates confined to the
        activity space only move the mean within the space's span (which
        re-centres the HMMs' features); full-space estimates (the hybrid
        method) move it everywhere.

    Attributes
    ----------
    subject_mean : (22,) ndarray, rad
        The mean in use (changes with ``adapt_rate``).
    """

    def __init__(self, models: ActivityModels, subject_mean, noise_cov: str = "full",
                 adapt_rate: float | None = None, drift: dict | None = None):
        self.models = models
        self.space = models.space
        self.model_names = models.names
        self.subject_mean = _as_vector(subject_mean, N_LIMB, "subject_mean").copy()
        if adapt_rate is not None and not (np.isfinite(adapt_rate) and 0.0 < adapt_rate <= 1.0):
            raise ValueError(f"adapt_rate must be in (0, 1] or None, got {adapt_rate!r}")
        self.adapt_rate = None if adapt_rate is None else float(adapt_rate)
        self._last_labels = None
        offsets = getattr(self.space, "activity_offsets_", {})
        self._offsets = np.array([offsets.get(n, np.zeros(N_LIMB)) for n in self.model_names])   # (M, 22)
        self.P = noise_covariance(np.stack([models.omega_covariance(n) for n in self.model_names]),
                                  noise_cov)                                          # (M, 9, 9)
        self._P_chol = np.linalg.cholesky(0.5 * (self.P + np.swapaxes(self.P, 1, 2)))
        self._log_pi, self._log_A, self._cum_A, self._banks = [], [], [], []
        for h in models.hmms.values():
            with np.errstate(divide="ignore"):
                self._log_pi.append(np.log(h.startprob_))
                self._log_A.append(np.log(h.transmat_))
            cum = np.cumsum(h.transmat_, axis=1)
            cum[:, -1] = 1.0
            self._cum_A.append(cum)
            self._banks.append(_GaussianBank(h.means_, h.covars_))
        self._history = None
        # state drift (beyond the paper): (M, K, 9) mean omega' change per frame of each model's states
        self.drift = None
        if drift is not None:
            missing = [n for n in self.model_names if n not in drift]
            if missing:
                raise ValueError(f"drift: no table for model(s) {missing}")
            D = [np.asarray(drift[n], float) for n in self.model_names]
            for n, d, h in zip(self.model_names, D, models.hmms.values()):
                if d.shape != (h.n_states, N_OMEGA) or not np.all(np.isfinite(d)):
                    raise ValueError(f"drift[{n!r}] must be a finite ({h.n_states}, {N_OMEGA}) array, got {d.shape}")
            self.drift = D
        self._states = None

    @classmethod
    def from_models(cls, models: ActivityModels, subject_mean, noise_cov: str = "full",
                    adapt_rate: float | None = None) -> "HMMDynamics":
        """Same as ``HMMDynamics(models, subject_mean, noise_cov, adapt_rate)``."""
        return cls(models, subject_mean, noise_cov, adapt_rate)

    @property
    def eta(self) -> int:
        return int(self.space.eta)

    # -- protocol: bookkeeping
    def reset(self, x0) -> None:
        """Forget the estimate history; ``x0`` (31,) stands in for E[x_{t-1}] and E[x_{t-2}]."""
        x0 = _as_vector(x0, N_DOF, "x0")
        self._history = [x0.copy(), x0.copy()]

    def end_frame(self, estimate) -> None:
        """Record the filter's estimate E[x_t] (31,) of the frame just finished."""
        e = _as_vector(estimate, N_DOF, "estimate")
        if self._history is None:
            self._history = [e.copy(), e.copy()]
        else:
            self._history = [self._history[-1], e.copy()]
        if self.adapt_rate is not None and self._last_labels is not None and self._last_labels.size:
            m = int(np.argmax(np.bincount(self._last_labels, minlength=len(self.model_names))))
            residual = self.space.wrap(e[LIMB_INDEX][None])[0] - (self.subject_mean + self._offsets[m])
            self.subject_mean = self.subject_mean + self.adapt_rate * residual

    def initial(self, x0, n: int, rng: np.random.Generator):
        """All ``n`` particles at ``x0`` (31,) with uniformly random model labels; also resets.

        Returns
        -------
        x : (n, 31) ndarray
        labels : (n,) ndarray of int
        """
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n must be a positive int, got {n!r}")
        self.reset(x0)
        x = np.repeat(self._history[-1][None], int(n), axis=0)
        return x, rng.integers(len(self.model_names), size=int(n))

    # -- protocol: dispersion
    def disperse(self, x, labels, r: int, R: int, alpha: float, rng: np.random.Generator):
        """Move particles for layer ``r`` of ``R``.

        Parameters
        ----------
        x : (n, 31) ndarray
            Current particles.
        labels : (n,) ndarray of int
            Model index of each particle (ignored when ``r == R``).
        r, R : int
            Layer (counting down, ``R`` first) and number of layers.
        alpha : float
            Survival rate in (0, 1]; covariances scale by ``alpha**(R - r)``.
        rng : numpy.random.Generator

        Returns
        -------
        x : (n, 31) ndarray
        labels : (n,) ndarray of int
        """
        x = _as_2d(x, N_DOF, "x")
        n = x.shape[0]
        M = len(self.model_names)
        labels = np.asarray(labels)
        if labels.shape != (n,) or (n and (labels.min() < 0 or labels.max() >= M)):
            raise ValueError(f"labels must have shape ({n},) with values in [0, {M}); got shape "
                             f"{labels.shape}, range [{labels.min() if labels.size else None}, "
                             f"{labels.max() if labels.size else None}]")
        if not (isinstance(R, (int, np.integer)) and isinstance(r, (int, np.integer)) and 1 <= r <= R):
            raise ValueError(f"need integers 1 <= r <= R, got r={r!r}, R={R!r}")
        if not (np.isfinite(alpha) and 0.0 < alpha <= 1.0):
            raise ValueError(f"alpha must be in (0, 1], got {alpha!r}")
        if self._history is None:
            raise ValueError("HMMDynamics: call reset(x0) or initial(x0, ...) before disperse()")
        z = self.space.to_features(x, self.subject_mean)
        omega, f = z[:, :N_OMEGA], z[:, N_OMEGA:]
        if r == R:
            f_new, labels_new = self._predict(f, rng)
            scale = 1.0
        else:
            scale = float(alpha) ** (R - r)
            f_new, labels_new = self._anneal(f, scale, rng)
        # each particle's omega' noise comes from the model it now belongs to
        noise = np.einsum("nij,nj->ni", self._P_chol[labels_new], rng.standard_normal((n, N_OMEGA)))
        omega_new = omega + math.sqrt(scale) * noise
        if r == R and self.drift is not None:       # the new state's typical change of omega' this frame
            for m in range(len(self.model_names)):
                idx = labels_new == m
                omega_new[idx] += self.drift[m][self._states[idx]]
        self._last_labels = np.asarray(labels_new)
        return self.space.from_features(np.concatenate([omega_new, f_new], axis=1), self.subject_mean), labels_new

    def _predict(self, f: np.ndarray, rng: np.random.Generator):
        """Layer R: random model, two-step Viterbi state, one transition, one emission."""
        n, M, d = f.shape[0], len(self.model_names), self.eta
        labels = rng.integers(M, size=n)
        u = rng.random(n)
        eps = rng.standard_normal((n, d))
        f_prev2 = self.space.to_features(self._history[-2][None], self.subject_mean)[:, N_OMEGA:]
        f_new = np.empty((n, d))
        states = np.zeros(n, dtype=int)
        for m in range(M):
            idx = np.nonzero(labels == m)[0]
            if idx.size == 0:
                continue
            bank = self._banks[m]
            delta1 = self._log_pi[m] + bank.logpdf(f_prev2)[0]                      # (K,)
            v = np.max(delta1[:, None] + self._log_A[m], axis=0)                     # (K,)
            state = np.argmax(v[None] + bank.logpdf(f[idx]), axis=1)                 # (n_m,)
            nxt = np.minimum((self._cum_A[m][state] < u[idx, None]).sum(axis=1), len(v) - 1)
            f_new[idx] = bank.means[nxt] + np.einsum("nij,nj->ni", bank.chol[nxt], eps[idx])
            states[idx] = nxt
        self._states = states
        return f_new, labels

    def _anneal(self, f: np.ndarray, scale: float, rng: np.random.Generator):
        """Layer r < R: most likely state per model after {E[f_{t-1}], f}, reallocation, emission around f."""
        n, M, d = f.shape[0], len(self.model_names), self.eta
        u = rng.random(n)
        eps = rng.standard_normal((n, d))
        best_state = np.empty((n, M), dtype=int)
        best_logp = np.empty((n, M))
        f_prev = self.space.to_features(self._history[-1][None], self.subject_mean)[:, N_OMEGA:]
        for m, bank in enumerate(self._banks):
            delta1 = self._log_pi[m] + bank.logpdf(f_prev)[0]                       # (K,)
            v = np.max(delta1[:, None] + self._log_A[m], axis=0)                      # (K,)
            lp = v[None] + bank.logpdf(f)
            best_state[:, m] = np.argmax(lp, axis=1)
            best_logp[:, m] = lp[np.arange(n), best_state[:, m]]
        logw = best_logp - best_logp.max(axis=1, keepdims=True)
        w = np.exp(logw)
        cum = np.cumsum(w / w.sum(axis=1, keepdims=True), axis=1)
        labels = np.minimum((cum < u[:, None]).sum(axis=1), M - 1)
        f_new = np.empty((n, d))
        for m, bank in enumerate(self._banks):
            idx = np.nonzero(labels == m)[0]
            if idx.size == 0:
                continue
            chol = bank.scaled(scale)[0]
            f_new[idx] = f[idx] + np.einsum("nij,nj->ni", chol[best_state[idx, m]], eps[idx])
        return f_new, labels
