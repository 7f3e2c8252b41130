"""Synthetic camera rigs: HumanEva-II-like colour cameras around a capture area.

Geometry (world frame of :mod:`tracker.body`: metres, right-handed, z up,
ground ``z = 0``)
------------------------------------------------------------------------------
A rig is ``n_cameras`` cameras on a circle of ``radius_m`` round the capture
area's centre ``centre_xy``, at azimuths ``azimuth0_deg + k * 360 / n``
(degrees, counter-clockwise from world +x), mounted ``mount_height_m`` above
the ground and looking at the point ``target_height_m`` above the centre.
The capture area is a ``area_m`` x ``area_m`` square, axis-aligned, round
the centre.  With the defaults the four cameras stand off the middle of the
sides of a 4 x 4 m area (azimuths 0, 90, 180, 270 degrees), 4.5 m from its
centre and 2.4 m up, looking at the centre 1 m above the ground, like the
four colour cameras of HumanEva-II (656 x 490 px at 60 Hz).

Intrinsics: square pixels, no skew, principal point at the image centre
``((W - 1) / 2, (H - 1) / 2)`` (pixel centres at integers, as in
:mod:`tracker.camera`), focal length ``fx = fy = (W / 2) / tan(hfov / 2)``
from the horizontal field of view ``hfov_deg``, and radial distortion
``(k1, k2, 0, 0, 0)`` (``k1 < 0``: barrel, as in real wide-ish lenses).

Coverage: with the defaults (60 degree horizontal field of view, focal
length 568 px) all four cameras see a standing person (0-1.9 m tall, 0.3 m
round) whole anywhere within 1.5 m of the centre, at least three cameras over
about 78 % of the 4 x 4 m area and at least two everywhere in it; close to a
camera that camera sees only part of the body.  (Off the corners instead,
``azimuth0_deg=45``, the corners of the area are seen whole by only one
camera at this field of view.)
:func:`coverage` measures this for any rig.

Calibration error: a real rig's calibration is never exact.
:func:`calibration_error` gives the cameras a tracker would be handed after
an imperfect calibration (each camera turned, moved and its focal length
changed by given amounts in random directions); the renderer keeps the true
cameras.

Cameras are named ``C1 .. Cn`` as in HumanEva.  :class:`RigSpec` is the
frozen description a scene file carries (:meth:`RigSpec.from_dict` checks a
scene's ``rig`` table key by key).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from bpfsim.tables import dataclass_from_table
from tracker.camera import Camera, look_at

__all__ = ["HUMANEVA_FPS", "RigSpec", "rig_from_spec", "humaneva_rig", "check_rig", "coverage", "calibration_error"]

#: frame rate of the HumanEva-II colour cameras, Hz
HUMANEVA_FPS = 60.0


#: most cameras a rig may have, and the largest image side, px (bounds, so that a typo cannot hang a scene load)
MAX_CAMERAS = 64
MAX_IMAGE_PX = 8192

@dataclass(frozen=True)
class RigSpec:
    """A ring of identical cameras round a square capture area (see module docs).

    Attributes
    ----------
    n_cameras : int
        Number of cameras, >= 1.
    width, height : int
        Image size, px.
    radius_m : float
        Horizontal distance of each camera from the area's centre, m.
    mount_height_m : float
        Camera height above the ground, m.
    target_height_m : float
        Height of the point above the centre every camera looks at, m.
    hfov_deg : float
        Horizontal field of view, degrees, in (0, 170).
    k1, k2 : float
        Radial distortion coefficients (OpenCV).
    azimuth0_deg : float
        Azimuth of camera C1, degrees counter-clockwise from world +x.
    centre_xy : tuple of float
        Centre of the capture area on the ground, m.
    area_m : float
        Side of the square capture area, m; cameras must stand outside it.
    """

    n_cameras: int = 4
    width: int = 656
    height: int = 490
    radius_m: float = 4.5
    mount_height_m: float = 2.4
    target_height_m: float = 1.0
    hfov_deg: float = 60.0
    k1: float = -0.15
    k2: float = 0.0
    azimuth0_deg: float = 0.0
    centre_xy: tuple = (0.0, 0.0)
    area_m: float = 4.0

    def __post_init__(self):
        src = "rig"
        for key in ("n_cameras", "width", "height"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) and not (
                    isinstance(v, float) and v.is_integer()):
                raise ValueError(f"{src}.{key}: expected a positive integer, got {v!r}")
            if v <= 0:
                raise ValueError(f"{src}.{key}: must be positive, got {v!r}")
            limit = MAX_CAMERAS if key == "n_cameras" else MAX_IMAGE_PX
            if v > limit:
                raise ValueError(f"{src}.{key}: must be at most {limit}, got {v!r}")
            object.__setattr__(self, key, int(v))
        for key in ("radius_m", "mount_height_m", "target_height_m", "hfov_deg", "k1", "k2",
                    "azimuth0_deg", "area_m"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                    or not math.isfinite(v):
                raise ValueError(f"{src}.{key}: expected a finite number, got {v!r}")
            object.__setattr__(self, key, float(v))
        c = self.centre_xy
        try:
            c = tuple(float(v) for v in c)
        except (TypeError, ValueError):
            raise ValueError(f"{src}.centre_xy: expected two numbers (x, y) m, got {self.centre_xy!r}") from None
        if len(c) != 2 or not all(math.isfinite(v) for v in c):
            raise ValueError(f"{src}.centre_xy: expected two finite numbers (x, y) m, got {self.centre_xy!r}")
        object.__setattr__(self, "centre_xy", c)
        if self.radius_m <= 0:
            raise ValueError(f"{src}.radius_m: must be positive, got {self.radius_m}")
        if self.mount_height_m <= 0:
            raise ValueError(f"{src}.mount_height_m: the camera must be above the ground, got {self.mount_height_m}")
        if not 0.0 < self.hfov_deg < 170.0:
            raise ValueError(f"{src}.hfov_deg: must lie in (0, 170) degrees, got {self.hfov_deg}")
        if self.area_m <= 0:
            raise ValueError(f"{src}.area_m: must be positive, got {self.area_m}")
        if not -0.5 < self.k1 < 0.5 or not -0.5 < self.k2 < 0.5:
            raise ValueError(f"{src}.k1/k2: radial distortion out of the plausible range (-0.5, 0.5), "
                             f"got {self.k1}, {self.k2}")

    @property
    def focal_px(self) -> float:
        """Focal length ``fx = fy``, px."""
        return (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    def to_dict(self) -> dict:
        """Plain dict (TOML/JSON-ready) with the field names as keys."""
        d = asdict(self)
        d["centre_xy"] = list(self.centre_xy)
        return d

    @classmethod
    def from_dict(cls, d, source: str = "rig") -> "RigSpec":
        """Build from a scene file's table; errors name ``source`` and the key.

        Missing keys take the defaults above; unknown keys are an error.
        """
        return dataclass_from_table(cls, d, source, "rig keys", "rig")


def rig_from_spec(spec: RigSpec | dict | None = None, **overrides) -> list[Camera]:
    """The cameras of a :class:`RigSpec` (or of its dict form, or of keyword overrides).

    Parameters
    ----------
    spec : RigSpec or dict, optional
        Rig description; default ``RigSpec()``.
    **overrides
        Field values replacing those of ``spec``.

    Returns
    -------
    list of Camera
        ``C1 .. Cn`` in azimuth order.

    Raises
    ------
    ValueError
        A field is impossible (non-positive size or focal length, field of
        view out of range, a camera inside the capture area, a camera looking
        straight down or at its own position, the target outside a camera's
        image).
    """
    if spec is None:
        spec = RigSpec(**overrides)
    elif isinstance(spec, dict):
        spec = RigSpec.from_dict({**spec, **overrides})
    elif overrides:
        spec = RigSpec(**{**asdict(spec), **overrides})
    _check_distortion(spec)
    cx0, cy0 = spec.centre_xy
    target = np.array([cx0, cy0, spec.target_height_m])
    half = spec.area_m / 2.0
    f = spec.focal_px
    K = np.array([[f, 0.0, (spec.width - 1) / 2.0], [0.0, f, (spec.height - 1) / 2.0], [0.0, 0.0, 1.0]])
    dist = np.array([spec.k1, spec.k2, 0.0, 0.0, 0.0])
    cameras = []
    for k in range(spec.n_cameras):
        az = math.radians(spec.azimuth0_deg + 360.0 * k / spec.n_cameras)
        eye = np.array([cx0 + spec.radius_m * math.cos(az), cy0 + spec.radius_m * math.sin(az),
                        spec.mount_height_m])
        name = f"C{k + 1}"
        if max(abs(eye[0] - cx0), abs(eye[1] - cy0)) <= half:
            raise ValueError(f"rig: camera {name} at ({eye[0]:.2f}, {eye[1]:.2f}) m stands inside the "
                             f"{spec.area_m:g} x {spec.area_m:g} m capture area; increase radius_m "
                             f"(> {half * math.sqrt(2):.2f} m reaches beyond the corners) or reduce area_m")
        try:
            R, t = look_at(eye, target)
        except ValueError:
            raise ValueError(f"rig: camera {name} looks straight along the vertical; "
                             "it needs a horizontal offset from its target") from None
        cameras.append(Camera(name=name, K=K.copy(), dist=dist.copy(), R=R, t=t,
                              width=spec.width, height=spec.height))
    check_rig(cameras, target)
    return cameras


def _check_distortion(spec: RigSpec) -> None:
    """The radial distortion must be invertible out to the image corners (no fold-over)."""
    rho = math.hypot(spec.width / 2.0, spec.height / 2.0) / spec.focal_px  # corner, distorted normalised
    r = np.linspace(0.0, 4.0 * rho, 4001)
    rd = r * (1.0 + spec.k1 * r**2 + spec.k2 * r**4)
    slope = 1.0 + 3.0 * spec.k1 * r**2 + 5.0 * spec.k2 * r**4
    bad = np.nonzero(slope <= 0)[0]
    reach = rd[: bad[0]].max() if bad.size else rd.max()
    if reach < 1.05 * rho:
        raise ValueError(f"rig.k1/k2: distortion ({spec.k1}, {spec.k2}) folds over before the image corners "
                         f"at {spec.hfov_deg:g} degrees horizontal field of view; use smaller coefficients")


def humaneva_rig(width: int = 656, height: int = 490, **kwargs) -> list[Camera]:
    """Four HumanEva-II-like colour cameras (656 x 490 px, 60 Hz) round a 4 x 4 m area.

    Parameters
    ----------
    width, height : int
        Image size, px.
    **kwargs
        Any other :class:`RigSpec` field (``radius_m``, ``mount_height_m``,
        ``hfov_deg``, ``k1``, ``centre_xy``, ...).

    Returns
    -------
    list of Camera
        ``C1 .. C4`` (see module docs for the geometry).
    """
    return rig_from_spec(RigSpec(width=width, height=height, **kwargs))


def check_rig(cameras, target) -> None:
    """Reject cameras that cannot see ``target`` (3,) m.

    Raises
    ------
    ValueError
        A camera has ``target`` behind it, or outside its image, or two
        cameras share a name.
    """
    target = np.asarray(target, float)
    names = [c.name for c in cameras]
    if len(set(names)) != len(names):
        raise ValueError(f"rig: camera names must be unique, got {names}")
    for cam in cameras:
        uv, z = cam.project(target)
        if z <= 0.05:
            raise ValueError(f"rig: camera {cam.name} has its target {target.tolist()} behind it (depth {z:.3f} m)")
        if not (0 <= uv[0] <= cam.width - 1 and 0 <= uv[1] <= cam.height - 1):
            raise ValueError(f"rig: camera {cam.name} does not see its target {target.tolist()} "
                             f"(projects to ({uv[0]:.0f}, {uv[1]:.0f}) px in a {cam.width} x {cam.height} image)")


def coverage(cameras, centre_xy=(0.0, 0.0), area_m: float = 4.0, person_height_m: float = 1.9,
             person_radius_m: float = 0.3, step_m: float = 0.25) -> np.ndarray:
    """How many cameras see a standing person whole, over a grid of the capture area.

    A person at ``(x, y)`` is modelled as the 16 points of two rings of radius
    ``person_radius_m`` round the vertical axis at heights 0 and
    ``person_height_m``; a camera sees the person if all of them project in
    front of it and inside its image.

    Returns
    -------
    (G, G) ndarray of int
        Count per grid point, ``G = floor(area_m / step_m) + 1``; rows along y.
    """
    g = np.arange(-area_m / 2, area_m / 2 + 1e-9, step_m)
    ang = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    ring = np.stack([np.cos(ang), np.sin(ang)], 1) * person_radius_m
    out = np.zeros((g.size, g.size), int)
    for i, yy in enumerate(g):
        for j, xx in enumerate(g):
            pts = np.concatenate([np.column_stack([ring + [centre_xy[0] + xx, centre_xy[1] + yy],
                                                   np.full(8, h)]) for h in (0.0, person_height_m)])
            for cam in cameras:
                uv, z = cam.project(pts)
                ok = (z > 0.05) & (uv[:, 0] >= 0) & (uv[:, 0] <= cam.width - 1) \
                    & (uv[:, 1] >= 0) & (uv[:, 1] <= cam.height - 1)
                out[i, j] += bool(ok.all())
    return out


def calibration_error(cameras, rng: np.random.Generator, *, rotation_deg: float = 0.0,
                      translation_mm: float = 0.0, focal_pct: float = 0.0) -> list[Camera]:
    """The cameras as an imperfect calibration would give them.

    Each camera, in order, draws from ``rng``: a rotation axis uniform on the sphere (its
    orientation is turned by ``rotation_deg`` about that axis through the camera centre),
    a direction uniform on the sphere (its centre moves ``translation_mm`` that way) and a
    sign (its focal lengths ``fx, fy`` and the skew scale by ``1 +- focal_pct / 100``).
    The magnitudes are exact, the directions random; principal point, distortion and
    image size are kept.

    Parameters
    ----------
    cameras : sequence of Camera
        The true cameras.
    rng : numpy.random.Generator
    rotation_deg, translation_mm, focal_pct : float
        Error magnitudes: degrees, mm, % (all >= 0).

    Returns
    -------
    list of Camera
        Same names and order.

    Raises
    ------
    ValueError
        A negative magnitude, or ``focal_pct >= 50``.
    """
    from scipy.spatial.transform import Rotation

    for key, v in (("rotation_deg", rotation_deg), ("translation_mm", translation_mm), ("focal_pct", focal_pct)):
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"calibration_error: {key} must be a number >= 0, got {v!r}")
    if focal_pct >= 50:
        raise ValueError(f"calibration_error: focal_pct must be < 50, got {focal_pct!r}")
    out = []
    for cam in cameras:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        shift = rng.normal(size=3)
        shift /= np.linalg.norm(shift)
        sign = 1.0 if rng.random() < 0.5 else -1.0
        dR = Rotation.from_rotvec(axis * math.radians(rotation_deg)).as_matrix()
        centre = cam.centre + shift * translation_mm / 1000.0
        R = cam.R @ dR.T                   # the camera's axes in the world (R.T) turn by dR about its centre
        t = -R @ centre
        K = np.array(cam.K, dtype=float)
        f = 1.0 + sign * focal_pct / 100.0
        K[0, 0] *= f
        K[0, 1] *= f
        K[1, 1] *= f
        out.append(Camera(name=cam.name, K=K, dist=cam.dist.copy(), R=R, t=t, width=cam.width, height=cam.height))
    return out
