"""How particles move: the dispersion step of annealed particle filtering.

A dynamics object answers one question for the filter -- where do these
particles go next? -- through this protocol::

    x, labels = dyn.initial(x0, n, rng)                  # (31,) -> (n, 31), (n,)
    x, labels = dyn.disperse(x, labels, r, R, alpha, rng)
    dyn.end_frame(estimate)                              # E[x_t], (31,)
    dyn.reset(x0)

``labels`` (n,) int says which of ``dyn.model_names`` each particle belongs
to (one name, ``"apf"``, for plain APF; one per activity for the HMM method);
the filter resamples ``x`` and ``labels`` together and never looks inside.

Layers count down: ``r = R`` is the first layer of a new frame (the temporal
prediction), ``r = R-1, ..., 1`` follow each resampling.  Noise shrinks with
the survival rate alpha as the paper's ``P_r = alpha^(R-r) P``.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

__all__ = ["Dynamics", "GaussianDynamics", "NOISE_COVS", "check_noise_cov", "noise_covariance"]

#: structures of the dispersion covariance P (see :func:`noise_covariance`)
NOISE_COVS = ("full", "diagonal")


def check_noise_cov(form) -> str:
    """``form`` if it is one of :data:`NOISE_COVS`, else ``ValueError``."""
    if form not in NOISE_COVS:
        raise ValueError(f"unknown noise covariance form {form!r}; choose one of {list(NOISE_COVS)}")
    return form


def noise_covariance(P: np.ndarray, form: str = "full") -> np.ndarray:
    """The covariance the filter disperses with, from the estimated ``P`` (..., D, D).

    ``"full"`` keeps P as estimated: correlated noise, so the learnt
    covariance of frame-to-frame changes (a left hip swinging against the
    right, say) already acts as a weak linear motion model.  ``"diagonal"``
    keeps only the per-parameter variances: independent noise on each degree
    of freedom, as in Deutscher, Blake & Reid (CVPR 2000) and PARSEC's
    ``bodytrack`` (a standard deviation per pose parameter).  Darby et al.
    only say P is "estimated" from training data.
    """
    P = np.asarray(P, float)
    if check_noise_cov(form) == "full":
        return P
    return np.diagonal(P, axis1=-2, axis2=-1)[..., :, None] * np.eye(P.shape[-1])


class Dynamics(Protocol):
    model_names: tuple[str, ...]

    def initial(self, x0: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]: ...

    def disperse(self, x: np.ndarray, labels: np.ndarray, r: int, R: int, alpha: float,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]: ...

    def end_frame(self, estimate: np.ndarray) -> None: ...

    def reset(self, x0: np.ndarray) -> None: ...


class GaussianDynamics:
    """Standard APF: zero-mean Gaussian noise with covariance ``alpha^(R-r) P`` in the full space.

    Parameters
    ----------
    P : (D, D) ndarray
        Noise covariance per frame (units of the configuration squared: m^2, rad^2),
        e.g. from :func:`estimate_P`.
    """

    model_names = ("apf",)

    def __init__(self, P: np.ndarray):
        P = np.asarray(P, float)
        if P.ndim != 2 or P.shape[0] != P.shape[1]:
            raise ValueError(f"P must be a square matrix, got shape {P.shape}")
        self.P = P
        self._L = np.linalg.cholesky(P + 1e-12 * np.eye(P.shape[0]))

    def initial(self, x0, n, rng):
        return np.repeat(np.asarray(x0, float)[None], n, axis=0), np.zeros(n, dtype=int)

    def disperse(self, x, labels, r, R, alpha, rng):
        scale = np.sqrt(alpha ** (R - r))
        noise = rng.standard_normal(x.shape) @ self._L.T
        return x + scale * noise, labels

    def end_frame(self, estimate):
        pass

    def reset(self, x0):
        pass


def estimate_P(sequences: list[np.ndarray], floor: float = 1e-8,
               ground_isotropic: bool = True) -> np.ndarray:
    """Dispersion covariance P from training sequences: second moment of frame-to-frame differences.

    The raw second moment ``mean(d d^T)`` rather than the covariance: the
    dispersion is a zero-mean random walk, so its spread must also cover the
    steady part of the motion (a walker's ~2 cm per frame of forward travel).

    Parameters
    ----------
    sequences : list of (F_k, D) ndarray
        Configurations (or any sub-vector of them) of each training clip, at
        the tracking frame rate; angles unwrapped over time.
    floor : float
        Added to the diagonal so that P is positive definite.
    ground_isotropic : bool
        Treat elements 0 and 1 (the root's x, y translation in the ground
        plane, m) as one isotropic pair: training subjects walk along
        whatever direction their capture volume allowed, and a test subject
        may walk along any other, so only the horizontal speed is learnt, not
        its direction.

    Returns
    -------
    (D, D) ndarray
    """
    diffs = np.concatenate([np.diff(np.asarray(s, float), axis=0) for s in sequences if len(s) > 1])
    if diffs.shape[0] < 2:
        raise ValueError("estimate_P: need at least 3 frames of training data")
    P = diffs.T @ diffs / diffs.shape[0]
    if ground_isotropic and P.shape[0] >= 2:
        h = 0.5 * (P[0, 0] + P[1, 1])
        P[:2, :] = 0.0
        P[:, :2] = 0.0
        P[0, 0] = P[1, 1] = h
    return P + floor * np.eye(P.shape[0])
