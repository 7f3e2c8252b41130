"""The filter's point estimate: the weighted sample mean E[x_t] of the particles.

A configuration mixes a translation (m) with Euler angles (rad).  Averaging
Euler angles component by component is wrong when they wrap (a yaw of
179 deg and one of -179 deg average to 0) and depends on the Euler order, so:

* the translation is an ordinary weighted mean;
* every 3-DOF rotation group (torso, head, shoulders, hips) is averaged as a
  rotation (:func:`tracker.rotations.average_rotations`) and turned back into
  that group's Euler angles;
* 1- and 2-DOF groups (hinges, clavicles, pelvis) use the circular mean;
* every angle is finally moved by a multiple of 2 pi to lie nearest to the
  best particle's value, so unwrapped angles (yaw) stay continuous.
"""

from __future__ import annotations

import numpy as np

from tracker.rotations import average_rotations, circular_mean, euler_to_matrix, matrix_to_euler

__all__ = ["weighted_mean", "ROTATION_GROUPS"]

#: (first index, Euler order) of the 3-DOF rotation groups of tracker.body
ROTATION_GROUPS = ((3, "ZYX"), (6, "YXZ"), (11, "YXZ"), (17, "YXZ"), (23, "YXZ"), (27, "YXZ"))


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
