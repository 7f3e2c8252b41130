"""Motion-capture input/output: CMU ASF/AMC and BVH into one :class:`Clip` representation.

Everything is in metres, seconds and radians, in the file's own world frame (CMU and
BVH: y up; the CMU subjects here walk and face along +z, their left is +x). A
:class:`Clip` holds a joint tree (parents before children, joint 0 the root), rest
offsets ``(J, 3)``, local rotation quaternions ``(F, J, 4)`` in scipy's ``(x, y, z, w)``
order with world-aligned rest frames, and the root translation ``(F, 3)``;
``global_positions()`` gives ``(F, J, 3)``.

Typical use::

    from bpfsim.mocap import load_clip, first_clean_frame
    clip = load_clip("scenes/cmu/16_15.amc")          # finds 16.asf beside it, 120 Hz
    clip = clip.slice(first_clean_frame(clip), None)   # drop the reset-pose frames
    xyz = clip.resample(60.0).global_positions()

Malformed files raise :class:`MocapError` with a ``"PATH:LINE: what is wrong"`` message.
"""

from .amc import CMU_FPS, load_clip, read_amc
from .asf import Bone, Root, Skeleton, read_asf
from .bvh import read_bvh, write_bvh
from .clip import Clip, MocapError
from .quality import find_jumps, first_clean_frame, joint_speeds

__all__ = [
    "Clip", "MocapError",
    "Skeleton", "Bone", "Root", "read_asf",
    "read_amc", "load_clip", "CMU_FPS",
    "read_bvh", "write_bvh",
    "find_jumps", "first_clean_frame", "joint_speeds",
    "SplicedClip", "splice",
]
from .splice import SplicedClip, splice  # noqa: E402  (bpfsim.mocap.splice)
