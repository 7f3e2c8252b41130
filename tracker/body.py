"""The 10-cone articulated body model and its 31-D configuration.

The body is a kinematic tree of 10 truncated cones (torso, head, two upper
arms, two forearms, two thighs, two shins), as in Deutscher & Reid (2005) and
Darby, Li & Costen (2008).  A pose is a configuration vector ``x`` of 31
numbers: 6 global elements, 3 head angles and 22 limb angles.  The model is
pure NumPy and vectorised over any number of configurations: every function
takes ``x`` of shape ``(N, 31)`` (or ``(31,)``) and returns arrays with a
leading ``N``.

Frames and units
----------------
* World frame: right-handed, metres, **z up** (the ground is z = 0).
* Body (torso) frame at the rest configuration ``x = 0``: x forward, y to the
  subject's left, z up.  At rest the subject stands upright facing +x with
  arms hanging and legs straight.
* Angles are radians.  Rotations are intrinsic Euler sequences:
  ``"ZYX"`` means ``R = Rz(a0) @ Ry(a1) @ Rx(a2)`` (see :mod:`tracker.rotations`).
* Each segment has its own frame ``F_s`` (world rotation); a child frame is its
  parent's times a local rotation, and a segment's cone runs from its joint
  along ``F_s @ rest[s]`` (``rest[s]`` is roughly ``(0, 0, +-L)``).

DOF table (index: name, frame it acts in, sign; limits in :data:`LIMITS`)
-------------------------------------------------------------------------
====== ====================== =============================================
index  name                   meaning
====== ====================== =============================================
0-2    tx, ty, tz             pelvis (root) position in the world, m
3-5    yaw, pitch, roll       torso frame ``F_T = ZYX(yaw, pitch, roll)``
6-8    head_y, head_x, head_z head ``F_H = F_T @ YXZ(.)``: nod, side bend, turn
9-10   lclav_z, lclav_x       left clavicle ``F_Cl = F_T @ ZX(.)``: protraction, elevation
11-13  lsho_y, lsho_x, lsho_z left upper arm ``F_UAl = F_Cl @ YXZ(.)``: swing, abduction, twist
14     lelb                   left forearm ``F_FAl = F_UAl @ Rot(axis_lelb, .)``; flexion > 0
15-16  rclav_z, rclav_x       right clavicle
17-19  rsho_y, rsho_x, rsho_z right upper arm
20     relb                   right elbow flexion
21-22  pelv_z, pelv_x         pelvis ``F_P = F_T @ ZX(.)``: twist and list of the hip line
23-25  lhip_y, lhip_x, lhip_z left thigh ``F_THl = F_P @ YXZ(.)``: swing, abduction, twist
26     lkne                   left shin ``F_SHl = F_THl @ Rot(axis_lkne, .)``; flexion > 0
27-29  rhip_y, rhip_x, rhip_z right thigh
30     rkne                   right knee flexion
====== ====================== =============================================

The first 9 elements (global and head) are the paper's omega'; the other 22
are the limb angles that the activity models reduce by PCA.  The clavicles
and the pelvis are not drawn: they only place the shoulder and hip joints.
For the thighs and upper arms a positive ``*_y`` angle swings the limb
backwards (right-hand rule about the body's left axis).

Joint centres
-------------
:data:`JOINTS` lists the 15 HumanEva-style joint centres that
:func:`joint_centres` returns, in that order: pelvis, thorax (base of the
neck), head (top), and left/right shoulder, elbow, wrist, hip, knee, ankle.

Subject shape
-------------
A :class:`BodyModel` holds one subject's rest vectors (bone lengths and
directions, m), the clavicle and hip offsets, the knee and elbow hinge axes
and the cone radii (m).  Radii follow fixed anthropometric ratios of segment
length (:data:`RADIUS_RATIOS`, proximal and distal), after the segment
proportions in Winter, *Biomechanics and Motor Control of Human Movement*.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tracker.rotations import euler_to_matrix, rot_axis

__all__ = [
    "N_DOF",
    "DOF_NAMES",
    "SEGMENTS",
    "JOINTS",
    "LIMITS",
    "RADIUS_RATIOS",
    "OMEGA_INDEX",
    "LIMB_INDEX",
    "ANGLE_INDEX",
    "BodyModel",
    "Pose",
    "forward",
    "joint_centres",
    "intersecting",
    "within_limits",
]

N_DOF = 31

DOF_NAMES = (
    "tx", "ty", "tz", "yaw", "pitch", "roll",
    "head_y", "head_x", "head_z",
    "lclav_z", "lclav_x", "lsho_y", "lsho_x", "lsho_z", "lelb",
    "rclav_z", "rclav_x", "rsho_y", "rsho_x", "rsho_z", "relb",
    "pelv_z", "pelv_x",
    "lhip_y", "lhip_x", "lhip_z", "lkne",
    "rhip_y", "rhip_x", "rhip_z", "rkne",
)

#: indices of the paper's omega' (6 global + 3 head) and of the 22 limb angles
OMEGA_INDEX = np.arange(9)
LIMB_INDEX = np.arange(9, 31)
#: indices that are angles (everything but the translation)
ANGLE_INDEX = np.arange(3, 31)

SEGMENTS = (
    "torso", "head",
    "lupperarm", "lforearm", "rupperarm", "rforearm",
    "lthigh", "lshin", "rthigh", "rshin",
)

JOINTS = (
    "pelvis", "thorax", "head",
    "lshoulder", "lelbow", "lwrist",
    "rshoulder", "relbow", "rwrist",
    "lhip", "lknee", "lankle",
    "rhip", "rknee", "rankle",
)

#: (proximal, distal) cone radius as a fraction of segment length
RADIUS_RATIOS = {
    "torso": (0.30, 0.30),
    "head": (0.24, 0.36),
    "upperarm": (0.17, 0.14),
    "forearm": (0.15, 0.12),
    "thigh": (0.19, 0.13),
    "shin": (0.12, 0.085),
}

_d = np.deg2rad
#: (low, high) rad for every angle; translation unbounded.  Wide anatomical
#: ranges, checked to contain every frame of the bundled CMU walks and jogs.
LIMITS = np.array(
    [[-np.inf, np.inf]] * 3
    + [[-np.inf, np.inf], [_d(-60), _d(60)], [_d(-60), _d(60)]]
    + [[_d(-70), _d(70)], [_d(-50), _d(50)], [_d(-80), _d(80)]]
    + [[_d(-40), _d(40)], [_d(-40), _d(40)],
       [_d(-180), _d(100)], [_d(-60), _d(135)], [_d(-100), _d(100)], [_d(-10), _d(160)]] * 2
    + [[_d(-50), _d(50)], [_d(-40), _d(40)]]
    + [[_d(-140), _d(60)], [_d(-60), _d(60)], [_d(-80), _d(80)], [_d(-10), _d(160)]] * 2
)
# The right side mirrors the left: abduction and twist signs flip.
for _i in (18, 28):
    LIMITS[_i] = -LIMITS[_i][::-1]
for _i in (15, 16, 19, 29):
    LIMITS[_i] = -LIMITS[_i][::-1]

# Cone pairs that are not joined at a joint; a pose where any of them overlap
# is physically impossible.  Thighs share the pelvis and are treated as joined.
_ADJACENT = {
    ("torso", "head"), ("torso", "lupperarm"), ("torso", "rupperarm"),
    ("torso", "lthigh"), ("torso", "rthigh"),
    ("lupperarm", "lforearm"), ("rupperarm", "rforearm"),
    ("lthigh", "lshin"), ("rthigh", "rshin"), ("lthigh", "rthigh"),
}
NON_ADJACENT = np.array(
    [
        (i, j)
        for i in range(len(SEGMENTS))
        for j in range(i + 1, len(SEGMENTS))
        if (SEGMENTS[i], SEGMENTS[j]) not in _ADJACENT
    ]
)


@dataclass(frozen=True, eq=False)
class BodyModel:
    """One subject's cone body.

    Attributes
    ----------
    rest : (10, 3) ndarray
        Each segment's vector from its joint to its distal end, in the
        segment's own frame, m (order of :data:`SEGMENTS`).
    clavicle : (2, 3) ndarray
        Left, right vector from the thorax joint to the shoulder joint in the
        torso frame at rest, m.
    hip : (2, 3) ndarray
        Left, right vector from the pelvis to the hip joint in the torso frame
        at rest, m.
    hinge : (4, 3) ndarray
        Unit hinge axes of left elbow, right elbow, left knee, right knee in
        the parent segment's frame.
    radii : (10, 2) ndarray
        Proximal and distal cone radius of each segment, m.
    name : str
        Subject name, for logs.
    """

    rest: np.ndarray
    clavicle: np.ndarray
    hip: np.ndarray
    hinge: np.ndarray
    radii: np.ndarray
    name: str = ""

    def __post_init__(self):
        for key, shape in (("rest", (10, 3)), ("clavicle", (2, 3)), ("hip", (2, 3)),
                           ("hinge", (4, 3)), ("radii", (10, 2))):
            a = np.asarray(getattr(self, key), dtype=float)
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise ValueError(f"BodyModel.{key}: expected finite array of shape {shape}, got {a.shape}")
            object.__setattr__(self, key, a)
        norm = np.linalg.norm(self.hinge, axis=1, keepdims=True)
        if np.any(norm < 1e-9):
            raise ValueError("BodyModel.hinge: axes must be non-zero")
        if not np.allclose(norm, 1.0, rtol=0, atol=1e-12):  # leave unit axes bit-exact
            object.__setattr__(self, "hinge", self.hinge / norm)
        for key in ("rest", "clavicle", "hip", "hinge", "radii"):
            getattr(self, key).flags.writeable = False

    @property
    def lengths(self) -> np.ndarray:
        """(10,) segment lengths, m."""
        return np.linalg.norm(self.rest, axis=1)

    @classmethod
    def from_lengths(cls, rest, clavicle, hip, hinge, name="") -> "BodyModel":
        """Build a model with radii from :data:`RADIUS_RATIOS`."""
        rest = np.asarray(rest, float)
        L = np.linalg.norm(rest, axis=1)
        kinds = ["torso", "head"] + ["upperarm", "forearm"] * 2 + ["thigh", "shin"] * 2
        radii = np.array([RADIUS_RATIOS[k] for k in kinds]) * L[:, None]
        return cls(rest=rest, clavicle=clavicle, hip=hip, hinge=hinge, radii=radii, name=name)

    def to_dict(self) -> dict:
        """Plain JSON-ready description (lists of floats, m)."""
        return {
            "name": self.name,
            "rest": self.rest.tolist(),
            "clavicle": self.clavicle.tolist(),
            "hip": self.hip.tolist(),
            "hinge": self.hinge.tolist(),
            "radii": self.radii.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "BodyModel":
        unknown = set(d) - {"name", "rest", "clavicle", "hip", "hinge", "radii"}
        if unknown:
            raise ValueError(f"BodyModel: unknown keys {sorted(unknown)}")
        return cls(**{k: (v if k == "name" else np.asarray(v, float)) for k, v in d.items()})


@dataclass(frozen=True, eq=False)
class Pose:
    """Result of forward kinematics for N configurations.

    Attributes
    ----------
    joints : (N, 15, 3) ndarray
        Joint centres in :data:`JOINTS` order, world frame, m.
    start, end : (N, 10, 3) ndarray
        Proximal and distal centre of each cone, world frame, m.
    frames : (N, 10, 3, 3) ndarray
        Each segment's world rotation.
    """

    joints: np.ndarray
    start: np.ndarray
    end: np.ndarray
    frames: np.ndarray


def _as_batch(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[None]
    if x.ndim != 2 or x.shape[1] != N_DOF:
        raise ValueError(f"configuration must have shape (N, {N_DOF}), got {x.shape}")
    return x


def _apply(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate fixed vector(s) ``v`` (3,) by stacked matrices ``R`` (N, 3, 3) -> (N, 3)."""
    return R @ v


def forward(model: BodyModel, x: np.ndarray) -> Pose:
    """Forward kinematics of ``x`` (N, 31) -> :class:`Pose` (world frame, m)."""
    x = _as_batch(x)
    rest, hinge = model.rest, model.hinge
    pelvis = x[:, 0:3]
    F_T = euler_to_matrix(x[:, 3:6], "ZYX")
    thorax = pelvis + _apply(F_T, rest[0])
    F_H = F_T @ euler_to_matrix(x[:, 6:9], "YXZ")
    head = thorax + _apply(F_H, rest[1])
    frames = [F_T, F_H]
    joints = [pelvis, thorax, head]
    starts = [pelvis, thorax]
    ends = [thorax, head]

    arm_limb = []
    for side, o in ((0, 9), (1, 15)):
        F_C = F_T @ euler_to_matrix(x[:, o:o + 2], "ZX")
        shoulder = thorax + _apply(F_C, model.clavicle[side])
        F_UA = F_C @ euler_to_matrix(x[:, o + 2:o + 5], "YXZ")
        elbow = shoulder + _apply(F_UA, rest[2 + 2 * side])
        F_FA = F_UA @ rot_axis(hinge[side], x[:, o + 5])
        wrist = elbow + _apply(F_FA, rest[3 + 2 * side])
        arm_limb.append(((shoulder, elbow, wrist), (F_UA, F_FA)))

    F_P = F_T @ euler_to_matrix(x[:, 21:23], "ZX")
    leg_limb = []
    for side, o in ((0, 23), (1, 27)):
        hip = pelvis + _apply(F_P, model.hip[side])
        F_TH = F_P @ euler_to_matrix(x[:, o:o + 3], "YXZ")
        knee = hip + _apply(F_TH, rest[6 + 2 * side])
        F_SH = F_TH @ rot_axis(hinge[2 + side], x[:, o + 3])
        ankle = knee + _apply(F_SH, rest[7 + 2 * side])
        leg_limb.append(((hip, knee, ankle), (F_TH, F_SH)))

    for (a, b, c), (F1, F2) in arm_limb + leg_limb:
        joints += [a, b, c]
        starts += [a, b]
        ends += [b, c]
        frames += [F1, F2]
    return Pose(
        joints=np.stack(joints, axis=1),
        start=np.stack(starts, axis=1),
        end=np.stack(ends, axis=1),
        frames=np.stack(frames, axis=1),
    )


def joint_centres(model: BodyModel, x: np.ndarray) -> np.ndarray:
    """The 15 joint centres ``(N, 15, 3)`` m of configurations ``x`` (N, 31)."""
    return forward(model, x).joints


def _segment_distance(p0, p1, q0, q1):
    """Closest distance between 3-D segments, vectorised.

    All inputs ``(..., 3)``; returns ``(dist, s, t)`` with ``s, t`` in [0, 1]
    the closest points' fractions along each segment.
    """
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.einsum("...i,...i", d1, d1)
    e = np.einsum("...i,...i", d2, d2)
    f = np.einsum("...i,...i", d2, r)
    c = np.einsum("...i,...i", d1, r)
    b = np.einsum("...i,...i", d1, d2)
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-12, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        t = (b * s + f) / e
        t_c = np.clip(t, 0.0, 1.0)
        s = np.where(t != t_c, np.clip((b * t_c - c) / a, 0.0, 1.0), s)
    t = t_c
    diff = (p0 + d1 * s[..., None]) - (q0 + d2 * t[..., None])
    return np.linalg.norm(diff, axis=-1), s, t


def intersecting(model: BodyModel, x: np.ndarray | None = None, pose: Pose | None = None,
                 shrink: float = 0.8) -> np.ndarray:
    """Which configurations have overlapping non-adjacent cones: ``(N,) bool``.

    Each cone is treated as a capsule round its axis whose radius at the
    closest point is interpolated between the cone's end radii and scaled by
    ``shrink``: the cones are a rough fit to flesh, so limbs that brush
    (an arm swinging past the hip) must not count as interpenetrating.
    Pass ``pose`` to reuse a forward-kinematics result.
    """
    if pose is None:
        pose = forward(model, x)
    i, j = NON_ADJACENT[:, 0], NON_ADJACENT[:, 1]
    dist, s, t = _segment_distance(pose.start[:, i], pose.end[:, i], pose.start[:, j], pose.end[:, j])
    r = model.radii
    ri = r[i, 0] + (r[i, 1] - r[i, 0]) * s
    rj = r[j, 0] + (r[j, 1] - r[j, 0]) * t
    return np.any(dist < shrink * (ri + rj), axis=1)


def within_limits(x: np.ndarray) -> np.ndarray:
    """``(N,) bool``: every angle of ``x`` (N, 31) lies inside :data:`LIMITS`.

    Angles are compared after wrapping to (-pi, pi] (yaw is unbounded).
    """
    x = _as_batch(x)
    a = (x + np.pi) % (2 * np.pi) - np.pi
    a[:, :3] = x[:, :3]
    return np.all((a >= LIMITS[:, 0]) & (a <= LIMITS[:, 1]), axis=1)


# --- compiled per-configuration versions (for the fused weighting kernel) ----------
# tracker.weighting fuses forward kinematics, the joint limits and the intersection test
# with the error terms in one numba kernel over all particles (one particle per loop
# iteration, split across threads).  The functions below are that kernel's per-particle
# parts; they do the arithmetic of ``forward``, ``within_limits`` and ``intersecting``
# above in the same order, on scalars, with rotation matrices as 9-tuples (row-major)
# so that nothing is allocated per particle.  ``forward``/``intersecting``/``within_limits``
# stay the NumPy reference; tests check that the compiled path agrees with them.
# Note: a numba function that takes arrays pays two atomic reference-count updates per
# array argument and call, so the helpers called per matrix take scalars and tuples.

import os as _os
import weakref as _weakref

# numba's "omp" threading layer runs its prange loops on GNU OpenMP, whose idle threads
# by default spin before they sleep.  Where there are more runnable threads than cores
# (two filter threads beside other work on a 2-core machine) a spinning thread holds the
# core the other one needs: a 40 x 5 filter step measured 15 frames/s on 2 threads
# against 250 on 1.  Passive waiting (sleep at once, woken per loop: ~10 us each) fixes
# that and costs nothing measurable otherwise.  Read when libgomp loads (at the first
# parallel loop), so a user's own setting wins.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

try:
    import numba as _nb
except ImportError:  # pragma: no cover - numba is a declared dependency
    _nb = None

_KERNEL_ARRAYS = _weakref.WeakKeyDictionary()


def kernel_arrays(model: BodyModel) -> tuple:
    """The model as the compiled kernels take it (computed once per model and kept).

    Returns ``(rest (10, 3), clavicle (2, 3), hip (2, 3), hinge_kx (4, 9),
    hinge_kk (4, 9), radii (10, 2), lengths (10,), limits_lo (31,), limits_hi (31,),
    pairs (P, 2) int64)``: ``hinge_kx`` is the cross-product matrix of each unit hinge
    axis and ``hinge_kk = kx @ kx`` (the Rodrigues terms of :func:`rot_axis`), both
    row-major, ``pairs``
    is :data:`NON_ADJACENT`.
    """
    got = _KERNEL_ARRAYS.get(model)
    if got is None:
        kx = np.zeros((4, 3, 3))
        for h in range(4):
            k = model.hinge[h] / np.linalg.norm(model.hinge[h])
            kx[h] = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]]
        kk = kx @ kx
        got = (np.ascontiguousarray(model.rest), np.ascontiguousarray(model.clavicle),
               np.ascontiguousarray(model.hip), kx.reshape(4, 9).copy(), np.ascontiguousarray(kk.reshape(4, 9)),
               np.ascontiguousarray(model.radii), np.ascontiguousarray(model.lengths),
               np.ascontiguousarray(LIMITS[:, 0]),
               np.ascontiguousarray(LIMITS[:, 1]), np.ascontiguousarray(NON_ADJACENT, dtype=np.int64))
        _KERNEL_ARRAYS[model] = got
    return got


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return (1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return (c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)


def _mm(A, B):
    """3 x 3 product of row-major 9-tuples."""
    return (A[0] * B[0] + A[1] * B[3] + A[2] * B[6], A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
            A[0] * B[2] + A[1] * B[5] + A[2] * B[8],
            A[3] * B[0] + A[4] * B[3] + A[5] * B[6], A[3] * B[1] + A[4] * B[4] + A[5] * B[7],
            A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
            A[6] * B[0] + A[7] * B[3] + A[8] * B[6], A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
            A[6] * B[2] + A[7] * B[5] + A[8] * B[8])


def _hinge(k, kk, a):
    """Rodrigues rotation by a rad about a unit hinge axis, as rot_axis: I + sin a kx + (1 - cos a) kx kx
    (``k``, ``kk``: the 9-tuples of kx and kx kx)."""
    s, c1 = np.sin(a), 1.0 - np.cos(a)
    return (1.0 + s * k[0] + c1 * kk[0], 0.0 + s * k[1] + c1 * kk[1], 0.0 + s * k[2] + c1 * kk[2],
            0.0 + s * k[3] + c1 * kk[3], 1.0 + s * k[4] + c1 * kk[4], 0.0 + s * k[5] + c1 * kk[5],
            0.0 + s * k[6] + c1 * kk[6], 0.0 + s * k[7] + c1 * kk[7], 1.0 + s * k[8] + c1 * kk[8])


def _moved(p, F, v):
    """p + F @ v for 3-tuples p, v and a 9-tuple F."""
    return (p[0] + (F[0] * v[0] + F[1] * v[1] + F[2] * v[2]),
            p[1] + (F[3] * v[0] + F[4] * v[1] + F[5] * v[2]),
            p[2] + (F[6] * v[0] + F[7] * v[1] + F[8] * v[2]))


def _forward_one_impl(x, rest, clav, hip, kx, kk, start, end):
    """Forward kinematics of one configuration x (31,) into start, end (10, 3), m (as forward).

    ``kx``, ``kk`` (4, 9): the hinge axes' cross-product matrices and their squares, row-major.
    Only scalars and tuples go into the helpers (see the note above).
    """
    pelvis = (x[0], x[1], x[2])
    F_T = _mm(_mm(_rz(x[3]), _ry(x[4])), _rx(x[5]))
    thorax = _moved(pelvis, F_T, (rest[0, 0], rest[0, 1], rest[0, 2]))
    F_H = _mm(F_T, _mm(_mm(_ry(x[6]), _rx(x[7])), _rz(x[8])))
    head = _moved(thorax, F_H, (rest[1, 0], rest[1, 1], rest[1, 2]))
    start[0, 0], start[0, 1], start[0, 2] = pelvis
    end[0, 0], end[0, 1], end[0, 2] = thorax
    start[1, 0], start[1, 1], start[1, 2] = thorax
    end[1, 0], end[1, 1], end[1, 2] = head
    for side in range(2):
        o = 9 + 6 * side
        g = 2 + 2 * side
        F_C = _mm(F_T, _mm(_rz(x[o]), _rx(x[o + 1])))
        shoulder = _moved(thorax, F_C, (clav[side, 0], clav[side, 1], clav[side, 2]))
        F_UA = _mm(F_C, _mm(_mm(_ry(x[o + 2]), _rx(x[o + 3])), _rz(x[o + 4])))
        elbow = _moved(shoulder, F_UA, (rest[g, 0], rest[g, 1], rest[g, 2]))
        h = side
        F_FA = _mm(F_UA, _hinge((kx[h, 0], kx[h, 1], kx[h, 2], kx[h, 3], kx[h, 4], kx[h, 5], kx[h, 6], kx[h, 7], kx[h, 8]),
                                (kk[h, 0], kk[h, 1], kk[h, 2], kk[h, 3], kk[h, 4], kk[h, 5], kk[h, 6], kk[h, 7], kk[h, 8]),
                                x[o + 5]))
        wrist = _moved(elbow, F_FA, (rest[g + 1, 0], rest[g + 1, 1], rest[g + 1, 2]))
        start[g, 0], start[g, 1], start[g, 2] = shoulder
        end[g, 0], end[g, 1], end[g, 2] = elbow
        start[g + 1, 0], start[g + 1, 1], start[g + 1, 2] = elbow
        end[g + 1, 0], end[g + 1, 1], end[g + 1, 2] = wrist
    F_P = _mm(F_T, _mm(_rz(x[21]), _rx(x[22])))
    for side in range(2):
        o = 23 + 4 * side
        g = 6 + 2 * side
        hp = _moved(pelvis, F_P, (hip[side, 0], hip[side, 1], hip[side, 2]))
        F_TH = _mm(F_P, _mm(_mm(_ry(x[o]), _rx(x[o + 1])), _rz(x[o + 2])))
        knee = _moved(hp, F_TH, (rest[g, 0], rest[g, 1], rest[g, 2]))
        h = 2 + side
        F_SH = _mm(F_TH, _hinge((kx[h, 0], kx[h, 1], kx[h, 2], kx[h, 3], kx[h, 4], kx[h, 5], kx[h, 6], kx[h, 7], kx[h, 8]),
                                (kk[h, 0], kk[h, 1], kk[h, 2], kk[h, 3], kk[h, 4], kk[h, 5], kk[h, 6], kk[h, 7], kk[h, 8]),
                                x[o + 3]))
        ankle = _moved(knee, F_SH, (rest[g + 1, 0], rest[g + 1, 1], rest[g + 1, 2]))
        start[g, 0], start[g, 1], start[g, 2] = hp
        end[g, 0], end[g, 1], end[g, 2] = knee
        start[g + 1, 0], start[g + 1, 1], start[g + 1, 2] = knee
        end[g + 1, 0], end[g + 1, 1], end[g + 1, 2] = ankle


def _within_limits_one_impl(x, lo, hi):
    """Every angle of x (31,) inside [lo, hi] after wrapping to (-pi, pi] (as within_limits)."""
    for i in range(x.shape[0]):
        a = x[i]
        if i >= 3:
            # (a + pi) % 2 pi - pi, bit for bit; the modulo (a libm call) only when it
            # is not the identity
            y = a + np.pi
            if not (y >= 0.0 and y < 2 * np.pi):
                y = y % (2 * np.pi)
            a = y - np.pi
        if not (a >= lo[i] and a <= hi[i]):
            return False
    return True


def _intersecting_one_impl(start, end, radii, lengths, pairs, shrink):
    """Whether any non-adjacent pair of cones overlaps (as intersecting, for one pose);
    ``lengths`` (10,) are the cones' axis lengths, m (:attr:`BodyModel.lengths`)."""
    for k in range(pairs.shape[0]):
        i, j = pairs[k, 0], pairs[k, 1]
        # quick rejection: every point of a cone's axis lies within half its length of
        # the axis midpoint, so axes whose midpoints are further apart than the half
        # lengths plus both (shrunk) largest radii cannot come close enough (a margin of
        # 1e-9 keeps round-off from deciding)
        mx = 0.5 * (start[i, 0] + end[i, 0] - start[j, 0] - end[j, 0])
        my = 0.5 * (start[i, 1] + end[i, 1] - start[j, 1] - end[j, 1])
        mz = 0.5 * (start[i, 2] + end[i, 2] - start[j, 2] - end[j, 2])
        reach = (0.5 * (lengths[i] + lengths[j])
                 + shrink * (max(radii[i, 0], radii[i, 1]) + max(radii[j, 0], radii[j, 1]))) * (1.0 + 1e-9)
        if mx * mx + my * my + mz * mz > reach * reach:
            continue
        d1x, d1y, d1z = end[i, 0] - start[i, 0], end[i, 1] - start[i, 1], end[i, 2] - start[i, 2]
        d2x, d2y, d2z = end[j, 0] - start[j, 0], end[j, 1] - start[j, 1], end[j, 2] - start[j, 2]
        rx, ry, rz = start[i, 0] - start[j, 0], start[i, 1] - start[j, 1], start[i, 2] - start[j, 2]
        a = d1x * d1x + d1y * d1y + d1z * d1z
        e = d2x * d2x + d2y * d2y + d2z * d2z
        f = d2x * rx + d2y * ry + d2z * rz
        c = d1x * rx + d1y * ry + d1z * rz
        b = d1x * d2x + d1y * d2y + d1z * d2z
        denom = a * e - b * b
        s = 0.0
        if denom > 1e-12:
            s = min(max((b * f - c * e) / denom, 0.0), 1.0)
        t = (b * s + f) / e
        tc = min(max(t, 0.0), 1.0)
        if t != tc:
            s = min(max((b * tc - c) / a, 0.0), 1.0)
        qx = (start[i, 0] + d1x * s) - (start[j, 0] + d2x * tc)
        qy = (start[i, 1] + d1y * s) - (start[j, 1] + d2y * tc)
        qz = (start[i, 2] + d1z * s) - (start[j, 2] + d2z * tc)
        ri = radii[i, 0] + (radii[i, 1] - radii[i, 0]) * s
        rj = radii[j, 0] + (radii[j, 1] - radii[j, 0]) * tc
        if (qx * qx + qy * qy + qz * qz) ** 0.5 < shrink * (ri + rj):
            return True
    return False


def _forward_points_impl(x, rest, clav, hip, kx, kk, radii, lengths, lo, hi, pairs, shrink, start, end, ok):
    for n in _prange(x.shape[0]):
        _forward_one(x[n], rest, clav, hip, kx, kk, start[n], end[n])
        ok[n] = _within_limits_one(x[n], lo, hi) and not _intersecting_one(start[n], end[n], radii, lengths, pairs,
                                                                            shrink)


if _nb is not None:
    _prange = _nb.prange
    # plain (not inline="always") numba functions: they take only scalars and tuples, so
    # LLVM inlines them at no cost, while numba's own inlining made the first compile of
    # the kernels that use them several times slower
    for _f in (_rx, _ry, _rz, _mm, _hinge, _moved):
        globals()[_f.__name__] = _nb.njit(cache=True)(_f)
    _forward_one = _nb.njit(cache=True)(_forward_one_impl)
    _within_limits_one = _nb.njit(cache=True)(_within_limits_one_impl)
    _intersecting_one = _nb.njit(cache=True)(_intersecting_one_impl)
    _forward_points_kernel = _nb.njit(parallel=True, cache=True, nogil=True)(_forward_points_impl)
else:  # pragma: no cover
    _prange = range
    _forward_one, _within_limits_one, _intersecting_one = _forward_one_impl, _within_limits_one_impl, _intersecting_one_impl
    _forward_points_kernel = _forward_points_impl


def forward_points(model: BodyModel, x: np.ndarray, shrink: float = 0.8):
    """Compiled forward kinematics with the possibility test: ``(start, end, possible)``.

    ``start, end`` (N, 10, 3) m are :attr:`Pose.start` and :attr:`Pose.end` of
    :func:`forward` (to round-off); ``possible`` (N,) bool is
    ``within_limits(x) & ~intersecting(model, x, shrink=shrink)``.
    """
    x = np.ascontiguousarray(_as_batch(x))
    N = x.shape[0]
    start, end, ok = np.empty((N, 10, 3)), np.empty((N, 10, 3)), np.empty(N, np.bool_)
    _forward_points_kernel(x, *kernel_arrays(model), float(shrink), start, end, ok)
    return start, end, ok
