"""Motion-capture quality checks: jumps that no body can make.

Positions come from :meth:`~bpfsim.mocap.clip.Clip.global_positions` (m). A *jump* at
row ``f`` (``1 <= f < F``) means some watched joint moved faster than a speed limit
between rows ``f - 1`` and ``f``: ``|p[f] - p[f-1]| * fps > max_speed_m_s``. By default
the watched joints are the wrists, ankles and head, which move fastest.

CMU 16_15 is the known case: its frames 1-2 are a reset pose and the wrists jump
0.85 m (about 100 m/s) into frame 3, so :func:`first_clean_frame` gives row 2 (file
frame 3). Limb speeds in the CMU walks here stay below 8 m/s, but swinging ankles in
the jogs and runs reach about 9 m/s, so ``find_jumps``'s default limit flags them;
:func:`first_clean_frame` therefore uses a higher default limit (15 m/s).
"""

from __future__ import annotations

import numpy as np

from .clip import Clip

__all__ = ["find_jumps", "first_clean_frame", "DEFAULT_JOINTS"]

#: Candidate names for wrists, ankles and head (CMU ASF names first, then common BVH names).
DEFAULT_JOINTS = ("lwrist", "rwrist", "lfoot", "rfoot", "head", "head_end",
                  "LeftHand", "RightHand", "LeftFoot", "RightFoot", "Head",
                  "LeftWrist", "RightWrist", "LeftAnkle", "RightAnkle")


def _watched(clip: Clip, joints) -> list[int]:
    if joints is not None:
        return [clip.index(j) if isinstance(j, str) else int(j) for j in joints]
    idx = [clip.index(n) for n in DEFAULT_JOINTS if n in clip.names]
    if not idx:
        raise ValueError(f"no wrist/ankle/head joint among {clip.names}; pass joints=")
    return idx


def joint_speeds(clip: Clip, joints=None) -> np.ndarray:
    """Speed of each watched joint between consecutive rows.

    Parameters
    ----------
    clip : Clip
    joints : sequence of str or int, optional
        Joints to watch; default wrists, ankles and head (:data:`DEFAULT_JOINTS`).

    Returns
    -------
    (F - 1, K) ndarray, m/s
        Row ``f - 1`` is the speed from row ``f - 1`` to row ``f``.
    """
    P = clip.global_positions()[:, _watched(clip, joints)]
    return np.linalg.norm(np.diff(P, axis=0), axis=-1) * clip.fps


def find_jumps(clip: Clip, joints=None, max_speed_m_s: float = 8.0) -> np.ndarray:
    """Rows reached by a jump faster than ``max_speed_m_s``.

    Parameters
    ----------
    clip : Clip
    joints : sequence of str or int, optional
        Joints to watch; default wrists, ankles and head.
    max_speed_m_s : float, optional
        Speed limit, m/s.

    Returns
    -------
    (N,) ndarray of int
        Sorted row indices ``f`` (``>= 1``) whose joints moved faster than the limit
        from row ``f - 1``; file frame numbers are ``clip.first_frame + f``.
    """
    v = joint_speeds(clip, joints)
    return np.nonzero(np.any(v > max_speed_m_s, axis=1))[0] + 1


def first_clean_frame(clip: Clip, joints=None, max_speed_m_s: float = 15.0, min_clean_s: float = 0.25) -> int:
    """Row where the clean motion starts.

    The clip is cut at every jump (:func:`find_jumps`); the answer is the first row of
    the first piece lasting at least ``min_clean_s`` (or the whole clip if shorter).

    Parameters
    ----------
    clip : Clip
    joints : sequence of str or int, optional
        Joints to watch; default wrists, ankles and head.
    max_speed_m_s : float, optional
        Speed limit, m/s; the default is above running limb speeds and far below
        marker-swap or reset-pose glitches.
    min_clean_s : float, optional
        Shortest jump-free stretch that counts as motion, s.

    Returns
    -------
    int
        Row index (0 for a clean clip); the file frame is ``clip.first_frame + row``.

    Raises
    ------
    ValueError
        If no jump-free stretch is long enough.
    """
    cuts = np.concatenate([[0], find_jumps(clip, joints, max_speed_m_s), [clip.n_frames]])
    need = min(int(np.ceil(min_clean_s * clip.fps)), clip.n_frames)
    for a, b in zip(cuts[:-1], cuts[1:]):
        if b - a >= need:
            return int(a)
    raise ValueError(f"{clip.source or 'clip'}: no jump-free stretch of {min_clean_s} s")
