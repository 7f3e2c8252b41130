"""Small vectorised rotation helpers used by the body model and the filter.

Every function works on stacks: angles of shape ``(...,)`` give matrices of
shape ``(..., 3, 3)``.  Matrices act on column vectors (``v' = R @ v``) and
compose left to right as *intrinsic* rotations: ``R = Ra(a) @ Rb(b)`` rotates
about axis a first in the parent frame, then about the already-rotated b axis.
This is scipy's upper-case (intrinsic) Euler convention, e.g.
``Rotation.from_euler("ZYX", [yaw, pitch, roll])``; the hot path uses these
hand-written versions because building scipy ``Rotation`` objects for every
particle and layer costs more than the arithmetic.

Angles are in radians throughout.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "rot_x",
    "rot_y",
    "rot_z",
    "rot_axis",
    "euler_to_matrix",
    "matrix_to_euler",
    "average_rotations",
    "circular_mean",
]

_AXIS = {"X": 0, "Y": 1, "Z": 2}


def _basic(angle: np.ndarray, i: int) -> np.ndarray:
    """Rotation by ``angle`` (rad) about basis axis ``i``; shape ``angle.shape + (3, 3)``."""
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    j, k = (i + 1) % 3, (i + 2) % 3
    out[..., i, i] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = -s
    out[..., k, j] = s
    return out


def rot_x(a: np.ndarray) -> np.ndarray:
    """Rotation about x by ``a`` rad: ``(...,) -> (..., 3, 3)``."""
    return _basic(a, 0)


def rot_y(a: np.ndarray) -> np.ndarray:
    """Rotation about y by ``a`` rad: ``(...,) -> (..., 3, 3)``."""
    return _basic(a, 1)


def rot_z(a: np.ndarray) -> np.ndarray:
    """Rotation about z by ``a`` rad: ``(...,) -> (..., 3, 3)``."""
    return _basic(a, 2)


def rot_axis(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues rotation about a fixed unit ``axis`` (3,) by ``angle`` (...,) rad."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    a = np.asarray(angle, dtype=float)[..., None, None]
    return np.eye(3) + np.sin(a) * kx + (1.0 - np.cos(a)) * (kx @ kx)


def euler_to_matrix(angles: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler angles ``(..., len(order))`` rad to matrices ``(..., 3, 3)``.

    ``order`` is a string of upper-case axes such as ``"ZYX"``: the result is
    ``R_Z(angles[..., 0]) @ R_Y(angles[..., 1]) @ R_X(angles[..., 2])``.
    Orders of one or two axes are allowed (for 1- and 2-DOF joints).
    """
    angles = np.asarray(angles, dtype=float)
    out = _basic(angles[..., 0], _AXIS[order[0]])
    for n, ax in enumerate(order[1:], start=1):
        out = out @ _basic(angles[..., n], _AXIS[ax])
    return out


def matrix_to_euler(R: np.ndarray, order: str) -> np.ndarray:
    """Inverse of :func:`euler_to_matrix` for three distinct axes; ``(..., 3, 3) -> (..., 3)`` rad.

    The middle angle lies in [-pi/2, pi/2]; the outer two in (-pi, pi].
    Near gimbal lock (middle angle +-pi/2) the split between the outer two is arbitrary.
    """
    from scipy.spatial.transform import Rotation

    R = np.asarray(R, dtype=float)
    flat = R.reshape(-1, 3, 3)
    eul = Rotation.from_matrix(flat).as_euler(order)
    return eul.reshape(R.shape[:-2] + (3,))


def average_rotations(R: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted chordal mean of rotations.

    Parameters
    ----------
    R : (N, 3, 3) ndarray
        Rotations to average.
    w : (N,) ndarray
        Non-negative weights (need not be normalised).

    Returns
    -------
    (3, 3) ndarray
        The rotation closest in Frobenius norm to ``sum_i w_i R_i`` (projection
        onto SO(3) by SVD); unlike averaging Euler angles it does not depend on
        the parameterisation or on angle wrap-around.
    """
    M = np.einsum("n,nij->ij", np.asarray(w, float), np.asarray(R, float))
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def circular_mean(a: np.ndarray, w: np.ndarray, axis: int = 0) -> np.ndarray:
    """Weighted circular mean of angles ``a`` (rad) along ``axis``, in (-pi, pi]."""
    w = np.asarray(w, float)
    shape = [1] * np.ndim(a)
    shape[axis] = -1
    w = w.reshape(shape)
    return np.arctan2((w * np.sin(a)).sum(axis), (w * np.cos(a)).sum(axis))
