"""The filter's point estimate: the weighted sample mean E[x_t] of the particles.

A configuration mixes a translation (m) with Euler angles (rad).  Averaging
Euler angles component by component is wrong when they wrap (a yaw of
179 deg and one of -179 deg average to 0) and depends on the Euler order, so:

* the translation is an ordinary weighted mean;
* every 3-DOF rotation group (torso, head, shoulders, hips) is averaged as a
  rotation (:func:`tracker.rotations.average_rotations`: the chordal mean,
  ``sum_i W_i R_i`` projected onto SO(3) by SVD) and turned back into that
  group's Euler angles (middle angle in [-pi/2, pi/2], as scipy's ``as_euler``);
* 1- and 2-DOF groups (hinges, clavicles, pelvis) use the circular mean;
* every angle is finally moved by a multiple of 2 pi to lie nearest to the
  best particle's value, so unwrapped angles (yaw) stay continuous.

:func:`weighted_mean` is one compiled pass over the particles and one batched
SVD of the six groups' sums (it runs once per frame in the filter, and was a
tenth of a 40 x 5 step with a scipy ``Rotation`` per group);
:func:`weighted_mean_numpy` is the reference it is tested against.
"""

from __future__ import annotations

import numpy as np

from tracker.rotations import average_rotations, circular_mean, euler_to_matrix, matrix_to_euler

__all__ = ["weighted_mean", "weighted_mean_numpy", "ROTATION_GROUPS"]

#: (first index, Euler order) of the 3-DOF rotation groups of tracker.body
ROTATION_GROUPS = ((3, "ZYX"), (6, "YXZ"), (11, "YXZ"), (17, "YXZ"), (23, "YXZ"), (27, "YXZ"))

_GROUP_START = np.array([i for i, _ in ROTATION_GROUPS], dtype=np.int64)
_GROUP_ZYX = np.array([order == "ZYX" for _, order in ROTATION_GROUPS])
assert all(order in ("ZYX", "YXZ") for _, order in ROTATION_GROUPS)
#: the angles averaged on the circle: those of no 3-DOF group
_CIRCULAR = np.array([i for i in range(3, 31) if not any(g <= i < g + 3 for g, _ in ROTATION_GROUPS)],
                     dtype=np.int64)


def weighted_mean(x: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Weighted mean configuration.

    Parameters
    ----------
    x : (N, 31) ndarray
        Particles.
    W : (N,) ndarray
        Normalised weights.

    Returns
    -------
    (31,) ndarray
    """
    x = np.ascontiguousarray(x, dtype=float)
    W = np.ascontiguousarray(W, dtype=float)
    if _kernel is None:  # pragma: no cover
        return weighted_mean_numpy(x, W)
    out = np.empty(x.shape[1])
    M = np.empty((len(ROTATION_GROUPS), 3, 3))
    best = _kernel(x, W, _GROUP_START, _GROUP_ZYX, _CIRCULAR, out, M)
    # the chordal mean of each group: the rotation nearest sum_i W_i R_i (SVD, all six at once)
    U, _, Vt = np.linalg.svd(M)
    U[:, :, 2] *= np.sign(np.linalg.det(U @ Vt))[:, None]
    Q = U @ Vt
    # back to Euler angles, middle angle in [-pi/2, pi/2] (as scipy's as_euler)
    z, y = _GROUP_START[_GROUP_ZYX], _GROUP_START[~_GROUP_ZYX]
    q = Q[_GROUP_ZYX]                                  # Rz(a) Ry(b) Rx(c)
    out[z + 1] = np.arctan2(-q[:, 2, 0], np.hypot(q[:, 2, 1], q[:, 2, 2]))
    out[z] = np.arctan2(q[:, 1, 0], q[:, 0, 0])
    out[z + 2] = np.arctan2(q[:, 2, 1], q[:, 2, 2])
    q = Q[~_GROUP_ZYX]                                 # Ry(a) Rx(b) Rz(c)
    out[y + 1] = np.arctan2(-q[:, 1, 2], np.hypot(q[:, 0, 2], q[:, 2, 2]))
    out[y] = np.arctan2(q[:, 0, 2], q[:, 2, 2])
    out[y + 2] = np.arctan2(q[:, 1, 0], q[:, 1, 1])
    ref = x[best, 3:]
    out[3:] = ref + (out[3:] - ref + np.pi) % (2 * np.pi) - np.pi
    return out


def weighted_mean_numpy(x: np.ndarray, W: np.ndarray) -> np.ndarray:
    """NumPy/scipy reference of :func:`weighted_mean` (same results to ~1e-12, slower)."""
    x = np.asarray(x, float)
    W = np.asarray(W, float)
    out = circular_mean(x, W, axis=0)
    out[:3] = W @ x[:, :3]
    for i, order in ROTATION_GROUPS:
        R = euler_to_matrix(x[:, i:i + 3], order)
        out[i:i + 3] = matrix_to_euler(average_rotations(R, W), order)
    ref = x[np.argmax(W)]
    ang = slice(3, None)
    out[ang] = ref[ang] + (out[ang] - ref[ang] + np.pi) % (2 * np.pi) - np.pi
    return out


def _kernel_impl(x, W, group_start, group_zyx, circular, out, M):
    """One pass over the particles: the translation and circular means into out, each
    rotation group's sum_i W_i R_i into M (G, 3, 3); returns the index of the best particle."""
    N = x.shape[0]
    best = 0
    for n in range(N):
        if W[n] > W[best]:
            best = n
    for d in range(3):
        acc = 0.0
        for n in range(N):
            acc += W[n] * x[n, d]
        out[d] = acc
    for k in range(circular.shape[0]):
        d = circular[k]
        sn = 0.0
        cs = 0.0
        for n in range(N):
            sn += W[n] * np.sin(x[n, d])
            cs += W[n] * np.cos(x[n, d])
        out[d] = np.arctan2(sn, cs)
    for gi in range(group_start.shape[0]):
        i = group_start[gi]
        M[gi] = 0.0
        for n in range(N):
            if group_zyx[gi]:
                R = _mm(_mm(_rz(x[n, i]), _ry(x[n, i + 1])), _rx(x[n, i + 2]))
            else:
                R = _mm(_mm(_ry(x[n, i]), _rx(x[n, i + 1])), _rz(x[n, i + 2]))
            w = W[n]
            for a in range(3):
                for b in range(3):
                    M[gi, a, b] += w * R[3 * a + b]
    return best


try:
    import numba as _nb
except ImportError:  # pragma: no cover - numba is a declared dependency
    _nb = None

if _nb is not None:
    from tracker.body import _mm, _rx, _ry, _rz  # compiled 9-tuple rotation helpers

    _kernel = _nb.njit(cache=True)(_kernel_impl)
else:  # pragma: no cover
    _kernel = None
