"""Seeded degradations of rendered frames: what makes real multi-camera data hard.

Each degradation is a small pure function (inputs are never modified; new
arrays are returned).  Random ones take an explicit
:class:`numpy.random.Generator` ``rng`` and draw from it in a fixed order,
so the same seed gives identical output; the geometric ones (shadow,
occluder) are deterministic.

========================  =====================================================
function                  effect
========================  =====================================================
:func:`add_pixel_noise`   Gaussian noise on every image channel (grey levels)
:func:`silhouette_holes`  discs cut out of the silhouette (missed foreground)
:func:`spurious_blobs`    discs added to the silhouette (false foreground)
:func:`shadow_blob`       a dark ellipse on the ground under the ankles,
                          segmented as foreground
:func:`paint_occluder`    a static box (pillar) in the world, painted into the
                          image where it is nearer than the body and removed
                          from the silhouette there
:func:`drop_cameras`      fewer cameras: the subset that survives
:func:`blackout`          the person gone from every camera for a few frames:
                          background-only images, empty silhouettes
========================  =====================================================

:class:`Degradations` says which are on, with their parameters (a scene
file's ``degradations`` table; :meth:`Degradations.from_dict`), and
:func:`apply_degradations` applies them to one frame of all cameras in a
fixed order: blackout, shadow, occluder, holes, blobs, noise (the occluder is
drawn over the shadow: a shadow lying between a camera and the box is
hidden too, a small approximation).  A blackout (:class:`Blackout`, the
scene's ``[degradations.blackout] start = F, frames = N``) is the one
degradation that depends on the frame index: frames ``F .. F+N-1`` show the
empty capture area in every camera, the test of a tracker's loss detection
and recovery (:mod:`tracker.health`); the random degradations after it still
apply (a false blob may appear in an empty view).

Shapes and units: images (H, W, 3) uint8 RGB, silhouettes (H, W) bool,
depth (H, W) float32 camera-frame ``Zc`` in m with 0 on background (as the
renderers return them, :mod:`bpfsim.render.base`); radii in pixels; world
positions in metres in the world frame of :mod:`tracker.body` (z up, ground
``z = 0``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Sequence

import cv2
import numpy as np

from bpfsim.tables import dataclass_from_table

from tracker.body import JOINTS
from tracker.camera import Camera

__all__ = [
    "Occluder",
    "Degradations",
    "add_pixel_noise",
    "silhouette_holes",
    "spurious_blobs",
    "shadow_blob",
    "occluder_depth",
    "paint_occluder",
    "drop_cameras",
    "Blackout",
    "blackout",
    "apply_degradations",
]

_LANKLE, _RANKLE = JOINTS.index("lankle"), JOINTS.index("rankle")


def _check_rng(rng) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"degrade: rng must be a numpy.random.Generator, got {type(rng).__name__}")
    return rng


def _check_image(image, what="image") -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"degrade: {what} must be uint8 (H, W, 3), got {image.dtype} {image.shape}")
    return image


def _check_sil(sil, shape=None) -> np.ndarray:
    sil = np.asarray(sil)
    if sil.ndim != 2 or (shape is not None and sil.shape != shape):
        raise ValueError(f"degrade: silhouette must be (H, W){'' if shape is None else f' = {shape}'}, got {sil.shape}")
    return sil.astype(bool)


# ---------------------------------------------------------------------------
# pixel-level degradations
# ---------------------------------------------------------------------------

def add_pixel_noise(image: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Add independent Gaussian noise of ``sigma`` grey levels to every channel of every pixel.

    Parameters
    ----------
    image : (..., H, W, 3) uint8
    sigma : float
        Standard deviation, grey levels (0-255 scale); 0 returns a copy.
    rng : numpy.random.Generator

    Returns
    -------
    uint8, image's shape
        Rounded and clipped to [0, 255].
    """
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"add_pixel_noise: image must be uint8, got {image.dtype}")
    if not (math.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"add_pixel_noise: sigma must be >= 0 grey levels, got {sigma!r}")
    _check_rng(rng)
    if sigma == 0 or image.size == 0:
        return image.copy()
    noise = rng.standard_normal(image.shape, dtype=np.float32)
    noise *= np.float32(sigma)
    flat = image.reshape(-1, image.shape[-2], image.shape[-1]) if image.ndim >= 3 else image
    out = cv2.add(flat, noise.reshape(flat.shape), dtype=cv2.CV_8U)  # rounds and saturates
    return out.reshape(image.shape)


def _discs(mask: np.ndarray, centres: np.ndarray, radii: np.ndarray, value: int) -> None:
    for (u, v), r in zip(centres, radii):
        cv2.circle(mask, (int(round(u)), int(round(v))), max(1, int(round(r))), value, thickness=-1)


def silhouette_holes(silhouette: np.ndarray, count: int, radius_px: float, rng: np.random.Generator) -> np.ndarray:
    """Cut ``count`` discs out of the silhouette (missed foreground).

    Centres are foreground pixels drawn uniformly; radii are uniform in
    ``[radius_px / 2, radius_px]``.  An empty silhouette is returned as is.

    Parameters
    ----------
    silhouette : (H, W) bool
    count : int
        Number of holes, >= 0.
    radius_px : float
        Largest hole radius, px, > 0.
    rng : numpy.random.Generator

    Returns
    -------
    (H, W) bool
    """
    sil = _check_sil(silhouette)
    _check_count_radius("silhouette_holes", count, radius_px)
    _check_rng(rng)
    if count == 0:
        return sil.copy()
    v, u = np.nonzero(sil)
    # draw the same number of values whether or not the silhouette is empty
    pick = rng.random(count)
    radii = rng.uniform(0.5 * radius_px, radius_px, count)
    if u.size == 0:
        return sil.copy()
    idx = np.minimum((pick * u.size).astype(np.int64), u.size - 1)
    mask = sil.astype(np.uint8)
    _discs(mask, np.stack([u[idx], v[idx]], 1), radii, 0)
    return mask.astype(bool)


def spurious_blobs(silhouette: np.ndarray, count: int, radius_px: float, rng: np.random.Generator) -> np.ndarray:
    """Add ``count`` foreground discs anywhere in the image (false foreground).

    Centres are uniform over the image; radii uniform in
    ``[radius_px / 2, radius_px]``.  Only the silhouette changes (a
    segmentation error, not something the camera saw).

    Returns
    -------
    (H, W) bool
    """
    sil = _check_sil(silhouette)
    _check_count_radius("spurious_blobs", count, radius_px)
    _check_rng(rng)
    if count == 0:
        return sil.copy()
    H, W = sil.shape
    centres = rng.uniform([-0.5, -0.5], [W - 0.5, H - 0.5], (count, 2))
    radii = rng.uniform(0.5 * radius_px, radius_px, count)
    mask = sil.astype(np.uint8)
    _discs(mask, centres, radii, 1)
    return mask.astype(bool)


def _check_count_radius(fn, count, radius_px):
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
        raise ValueError(f"{fn}: count must be an integer >= 0, got {count!r}")
    if not (isinstance(radius_px, (int, float, np.floating)) and math.isfinite(radius_px) and radius_px > 0):
        raise ValueError(f"{fn}: radius_px must be a positive number of pixels, got {radius_px!r}")


# ---------------------------------------------------------------------------
# shadow
# ---------------------------------------------------------------------------

def shadow_ellipse(joints: np.ndarray, *, foot_m: float = 0.2, width_m: float = 0.35,
                   n_points: int = 48) -> np.ndarray:
    """World points (n_points, 3) of the shadow's outline on the ground (z = 0).

    The ellipse is centred under the midpoint of the two ankles; its major
    axis runs along the line between them, with semi-axis half the ankles'
    horizontal distance plus ``foot_m``; its minor semi-axis is
    ``width_m / 2``.
    """
    joints = np.asarray(joints, float)
    if joints.shape != (len(JOINTS), 3):
        raise ValueError(f"shadow: joints must be ({len(JOINTS)}, 3) joint centres, got {joints.shape}")
    a, b = joints[_LANKLE, :2], joints[_RANKLE, :2]
    c = 0.5 * (a + b)
    d = a - b
    n = np.linalg.norm(d)
    e1 = d / n if n > 1e-6 else np.array([1.0, 0.0])
    e2 = np.array([-e1[1], e1[0]])
    ang = np.linspace(0, 2 * np.pi, n_points, endpoint=False)
    pts = c + np.outer(np.cos(ang) * (0.5 * n + foot_m), e1) + np.outer(np.sin(ang) * 0.5 * width_m, e2)
    return np.column_stack([pts, np.zeros(n_points)])


def shadow_blob(image: np.ndarray, silhouette: np.ndarray, camera: Camera, joints: np.ndarray, *,
                darkness: float = 0.4, foot_m: float = 0.2, width_m: float = 0.35) -> tuple[np.ndarray, np.ndarray]:
    """A shadow-like ellipse on the ground under the feet (see :func:`shadow_ellipse`).

    The ellipse is projected into ``camera``; on background pixels inside
    it the image is darkened (multiplied by ``1 - darkness``) and the
    silhouette is set, as a background subtraction marks a cast shadow as
    foreground.  Body pixels are untouched (the body is in front of the
    ground).  Deterministic: no ``rng``.

    Parameters
    ----------
    image : (H, W, 3) uint8
    silhouette : (H, W) bool
    camera : tracker.camera.Camera
    joints : (15, 3) ndarray
        Joint centres, m (``tracker.body.joint_centres(model, x)[0]``); the
        ankles are used.
    darkness : float
        In [0, 1].
    foot_m, width_m : float
        Ellipse size, m.

    Returns
    -------
    image : (H, W, 3) uint8
    silhouette : (H, W) bool
    """
    image = _check_image(image)
    sil = _check_sil(silhouette, image.shape[:2])
    if not 0.0 <= darkness <= 1.0:
        raise ValueError(f"shadow_blob: darkness must lie in [0, 1], got {darkness!r}")
    if not (foot_m >= 0 and width_m > 0):
        raise ValueError(f"shadow_blob: need foot_m >= 0 and width_m > 0, got {foot_m!r}, {width_m!r}")
    pts = shadow_ellipse(joints, foot_m=foot_m, width_m=width_m)
    uv, z = camera.project(pts)
    out_img, out_sil = image.copy(), sil.copy()
    if np.any(z <= 0.05):
        return out_img, out_sil
    mask = np.zeros(sil.shape, np.uint8)
    cv2.fillPoly(mask, [np.round(uv * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
    region = (mask > 0) & ~sil
    out_img[region] = np.rint(out_img[region] * (1.0 - darkness)).astype(np.uint8)
    out_sil |= region
    return out_img, out_sil


# ---------------------------------------------------------------------------
# static occluder
# ---------------------------------------------------------------------------

#: bounds of the degradation settings: holes/blobs per camera per frame, and radii and noise (px, grey levels)
MAX_COUNT = 10_000
MAX_PX = 10_000.0

@dataclass(frozen=True)
class Occluder:
    """A static axis-aligned box standing on the ground (a pillar, a cupboard).

    Attributes
    ----------
    centre_xy : (float, float)
        Centre of its footprint, m.
    size_xy : (float, float)
        Footprint extent along world x and y, m.
    height_m : float
        Height, m (the box spans ``0 <= z <= height_m``).
    colour : (int, int, int)
        RGB of its top; its x- and y-facing sides are drawn at 80 % and 65 %.
    """

    centre_xy: tuple = (0.0, 0.0)
    size_xy: tuple = (0.4, 0.4)
    height_m: float = 2.0
    colour: tuple = (128, 118, 104)

    def __post_init__(self):
        for key, n in (("centre_xy", 2), ("size_xy", 2), ("colour", 3)):
            v = getattr(self, key)
            try:
                v = tuple(float(a) for a in v)
            except (TypeError, ValueError):
                raise ValueError(f"occluder.{key}: expected {n} numbers, got {getattr(self, key)!r}") from None
            if len(v) != n or not all(math.isfinite(a) for a in v):
                raise ValueError(f"occluder.{key}: expected {n} finite numbers, got {getattr(self, key)!r}")
            object.__setattr__(self, key, v if key != "colour" else tuple(int(round(a)) for a in v))
        if min(self.size_xy) <= 0:
            raise ValueError(f"occluder.size_xy: sizes must be positive, got {self.size_xy}")
        if not (isinstance(self.height_m, (int, float)) and math.isfinite(self.height_m) and self.height_m > 0):
            raise ValueError(f"occluder.height_m: must be a positive number, got {self.height_m!r}")
        object.__setattr__(self, "height_m", float(self.height_m))
        if not all(0 <= c <= 255 for c in self.colour):
            raise ValueError(f"occluder.colour: RGB values must lie in [0, 255], got {self.colour}")

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) lower and upper corners, m."""
        c, s = np.array(self.centre_xy), np.array(self.size_xy) / 2
        return np.array([[c[0] - s[0], c[1] - s[1], 0.0], [c[0] + s[0], c[1] + s[1], self.height_m]])


def occluder_depth(camera: Camera, occluder: Occluder) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel depth of the occluder box, by ray casting through every pixel.

    The box is static, so the result is cached per (camera, occluder) and
    read-only.

    Returns
    -------
    depth : (H, W) float32
        Camera-frame ``Zc`` (m) where the pixel's ray first enters the box,
        0 where it misses (or the camera is inside the box).
    face : (H, W) int8
        Axis (0 = x, 1 = y, 2 = z) of the face hit, -1 where missed.
    """
    key = (camera.name, camera.K.tobytes(), camera.dist.tobytes(), camera.R.tobytes(), camera.t.tobytes(),
           camera.width, camera.height, occluder)
    hit = _OCCLUDER_CACHE.get(key)
    if hit is None:
        if len(_OCCLUDER_CACHE) >= 64:
            _OCCLUDER_CACHE.pop(next(iter(_OCCLUDER_CACHE)))
        hit = _OCCLUDER_CACHE[key] = _occluder_depth(camera, occluder)
    return hit


_OCCLUDER_CACHE: dict = {}


def _occluder_depth(camera: Camera, occluder: Occluder):
    from bpfsim.render.base import undistorted_grid

    xy = undistorted_grid(camera)
    H, W = xy.shape[:2]
    lo, hi = occluder.bounds
    C = camera.centre
    rays = np.concatenate([xy, np.ones((H, W, 1))], axis=2) @ camera.R  # world direction, Zc = 1 per unit
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t0 = (lo - C) / rays
        t1 = (hi - C) / rays
    tmin = np.minimum(t0, t1)
    tmax = np.maximum(t0, t1)
    # rays parallel to a slab: inside it (any t) or never
    par = rays == 0
    inside_slab = (C >= lo) & (C <= hi)
    tmin = np.where(par, np.where(inside_slab, -np.inf, np.inf), tmin)
    tmax = np.where(par, np.where(inside_slab, np.inf, -np.inf), tmax)
    t_near = tmin.max(axis=2)
    t_far = tmax.min(axis=2)
    hit = (t_near <= t_far) & (t_near > 1e-6)
    depth = np.where(hit, t_near, 0.0).astype(np.float32)
    face = np.where(hit, tmin.argmax(axis=2), -1).astype(np.int8)
    depth.flags.writeable = False
    face.flags.writeable = False
    return depth, face


def paint_occluder(image: np.ndarray, silhouette: np.ndarray, depth: np.ndarray | None, camera: Camera,
                   occluder: Occluder) -> tuple[np.ndarray, np.ndarray]:
    """Draw the static box into one camera's frame, hiding the body behind it.

    A pixel shows the box where the box is hit and is nearer than the body
    there (``depth`` 0 = no body; with ``depth=None`` the box is drawn in
    front of everything); such pixels leave the silhouette (the box is
    static, so a background subtraction never marks it).

    Parameters
    ----------
    image : (H, W, 3) uint8
    silhouette : (H, W) bool
    depth : (H, W) float32 or None
        The body's depth (renderer output with ``with_depth=True``), m.
    camera : tracker.camera.Camera
    occluder : Occluder

    Returns
    -------
    image : (H, W, 3) uint8
    silhouette : (H, W) bool
    """
    image = _check_image(image)
    sil = _check_sil(silhouette, image.shape[:2])
    zb, face = occluder_depth(camera, occluder)
    if zb.shape != sil.shape:
        raise ValueError(f"paint_occluder: camera {camera.name!r} is {camera.width} x {camera.height}, "
                         f"the frame {sil.shape[1]} x {sil.shape[0]}")
    cover = zb > 0
    if depth is not None:
        depth = np.asarray(depth)
        if depth.shape != sil.shape:
            raise ValueError(f"paint_occluder: depth shape {depth.shape} does not match the frame {sil.shape}")
        cover &= (depth <= 0) | (zb < depth)
    shade = np.array([0.80, 0.65, 1.0])
    colours = np.rint(np.outer(shade, occluder.colour)).clip(0, 255).astype(np.uint8)  # per face axis
    out_img, out_sil = image.copy(), sil.copy()
    out_img[cover] = colours[face[cover]]
    out_sil[cover] = False
    return out_img, out_sil


# ---------------------------------------------------------------------------
# cameras
# ---------------------------------------------------------------------------

def drop_cameras(cameras: Sequence[Camera], rng: np.random.Generator, *, names: Sequence[str] | None = (),
                 count: int = 0) -> list[Camera]:
    """The cameras that survive: without ``names``, then without ``count`` more chosen at random.

    Parameters
    ----------
    cameras : sequence of Camera
    rng : numpy.random.Generator
        Chooses the ``count`` random ones (uniformly, without replacement).
    names : sequence of str
        Cameras to drop by name.
    count : int
        Further cameras to drop at random.

    Returns
    -------
    list of Camera
        The rest, in their original order; at least one.

    Raises
    ------
    ValueError
        An unknown name, or nothing would be left.
    """
    _check_rng(rng)
    cameras = list(cameras)
    known = [c.name for c in cameras]
    names = tuple(names or ())
    for n in names:
        if n not in known:
            raise ValueError(f"drop_cameras: no camera named {n!r} (cameras: {', '.join(known)})")
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
        raise ValueError(f"drop_cameras: count must be an integer >= 0, got {count!r}")
    left = [c for c in cameras if c.name not in set(names)]
    if count >= len(left):
        raise ValueError(f"drop_cameras: dropping {len(cameras) - len(left)} by name and {count} at random "
                         f"would leave no camera of {len(cameras)}")
    if count:
        gone = set(rng.choice(len(left), size=count, replace=False).tolist())
        left = [c for i, c in enumerate(left) if i not in gone]
    return left


@dataclass(frozen=True)
class Blackout:
    """Frames in which the person is hidden from every camera.

    Attributes
    ----------
    start : int
        First hidden frame (frame index of the sequence, from 0).
    frames : int
        Number of hidden frames, >= 1.
    """

    start: int
    frames: int

    def __post_init__(self):
        for key, lo in (("start", 0), ("frames", 1)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ValueError(f"blackout.{key}: expected an integer >= {lo}, got {v!r}")
            object.__setattr__(self, key, int(v))

    def covers(self, index: int) -> bool:
        """Whether frame ``index`` is hidden."""
        return self.start <= int(index) < self.start + self.frames


def blackout(image: np.ndarray, silhouette: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The empty capture area: every pixel the renderer's background colour, no foreground.

    Parameters
    ----------
    image : (H, W, 3) uint8
    silhouette : (H, W) bool

    Returns
    -------
    image : (H, W, 3) uint8
        :data:`bpfsim.render.base.BACKGROUND` everywhere (new array).
    silhouette : (H, W) bool
        All False (new array).
    """
    from bpfsim.render.base import BACKGROUND

    image = _check_image(image)
    sil = _check_sil(silhouette, image.shape[:2])
    return np.broadcast_to(BACKGROUND, image.shape).copy(), np.zeros_like(sil)


# ---------------------------------------------------------------------------
# configuration
# ---------------------------------------------------------------------------

def _sub_table(cls, value, key: str, src: str, required: bool = False):
    """``value`` as a ``cls`` (a frozen dataclass): a scene file's table is checked key by key
    (unknown keys, and with ``required`` missing ones, named as ``src.key.name``) and built;
    an instance or None passes; anything else is refused."""
    names = [f.name for f in fields(cls)]
    if isinstance(value, dict):  # straight from a scene file's table
        bad = sorted(set(value) - set(names))
        if bad:
            raise ValueError(f"{src}.{key}.{bad[0]}: unknown key ({key}: {', '.join(names)})")
        missing = [k for k in names if k not in value] if required else []
        if missing:
            raise ValueError(f"{src}.{key}.{missing[0]}: required ({key}: {', '.join(names)})")
        try:
            return cls(**value)
        except ValueError as exc:
            raise ValueError(f"{src}.{exc}") from None
    if value is not None and not isinstance(value, cls):
        raise ValueError(f"{src}.{key}: expected a table ({', '.join(names)}), got {type(value).__name__}")
    return value


@dataclass(frozen=True)
class Degradations:
    """Which degradations are on, with their parameters (all off by default).

    Attributes
    ----------
    noise_sigma : float
        Gaussian pixel noise, grey levels per channel (0 = off).
    holes : int
        Silhouette holes per camera per frame.
    hole_radius_px : float
        Largest hole radius, px.
    blobs : int
        Spurious foreground blobs per camera per frame.
    blob_radius_px : float
        Largest blob radius, px.
    shadow : bool
        Shadow ellipse on the ground under the ankles.
    shadow_darkness : float
        Fraction of brightness the shadow takes away, in [0, 1].
    shadow_foot_m, shadow_width_m : float
        Shadow size (see :func:`shadow_ellipse`), m.
    drop_cameras : tuple of str or None
        Names of cameras removed from the rig (None: none).
    drop_random : int
        Further cameras removed at random (chosen once per sequence).
    occluder : Occluder or None
        A static box in the capture area (a dict of :class:`Occluder`
        fields is converted).
    blackout : Blackout or None
        Frames in which the person is hidden from every camera (a dict
        ``{start, frames}`` is converted).
    """

    noise_sigma: float = 0.0
    holes: int = 0
    hole_radius_px: float = 6.0
    blobs: int = 0
    blob_radius_px: float = 8.0
    shadow: bool = False
    shadow_darkness: float = 0.4
    shadow_foot_m: float = 0.2
    shadow_width_m: float = 0.35
    drop_cameras: tuple | None = None
    drop_random: int = 0
    occluder: Occluder | None = None
    blackout: Blackout | None = None

    def __post_init__(self):
        src = "degradations"
        for key in ("noise_sigma", "hole_radius_px", "blob_radius_px", "shadow_darkness", "shadow_foot_m",
                    "shadow_width_m"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
                raise ValueError(f"{src}.{key}: expected a finite number, got {v!r}")
            object.__setattr__(self, key, float(v))
        for key in ("holes", "blobs", "drop_random"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= v <= MAX_COUNT:
                raise ValueError(f"{src}.{key}: expected an integer in 0..{MAX_COUNT}, got {v!r}")
            object.__setattr__(self, key, int(v))
        for key in ("noise_sigma", "hole_radius_px", "blob_radius_px"):
            if getattr(self, key) > MAX_PX:
                raise ValueError(f"{src}.{key}: must be at most {MAX_PX:g}, got {getattr(self, key)}")
        if not isinstance(self.shadow, (bool, np.bool_)):
            raise ValueError(f"{src}.shadow: expected true or false, got {self.shadow!r}")
        object.__setattr__(self, "shadow", bool(self.shadow))
        if self.noise_sigma < 0:
            raise ValueError(f"{src}.noise_sigma: must be >= 0 grey levels, got {self.noise_sigma}")
        for key in ("hole_radius_px", "blob_radius_px", "shadow_width_m"):
            if getattr(self, key) <= 0:
                raise ValueError(f"{src}.{key}: must be positive, got {getattr(self, key)}")
        if self.shadow_foot_m < 0:
            raise ValueError(f"{src}.shadow_foot_m: must be >= 0, got {self.shadow_foot_m}")
        if not 0 <= self.shadow_darkness <= 1:
            raise ValueError(f"{src}.shadow_darkness: must lie in [0, 1], got {self.shadow_darkness}")
        dc = self.drop_cameras
        if dc is not None:
            if isinstance(dc, str) or not isinstance(dc, (list, tuple)) or not all(isinstance(n, str) for n in dc):
                raise ValueError(f"{src}.drop_cameras: expected a list of camera names, got {dc!r}")
            object.__setattr__(self, "drop_cameras", tuple(dc) or None)
        object.__setattr__(self, "occluder", _sub_table(Occluder, self.occluder, "occluder", src))
        object.__setattr__(self, "blackout", _sub_table(Blackout, self.blackout, "blackout", src, required=True))

    @property
    def active(self) -> bool:
        """Whether any degradation is on."""
        return self != Degradations()

    def to_dict(self) -> dict:
        """Plain dict (TOML/JSON-ready); ``drop_cameras`` and ``occluder`` only when set."""
        d = asdict(self)
        if self.drop_cameras is None:
            del d["drop_cameras"]
        else:
            d["drop_cameras"] = list(self.drop_cameras)
        if self.occluder is None:
            del d["occluder"]
        else:
            d["occluder"] = {k: list(v) if isinstance(v, tuple) else v for k, v in d["occluder"].items()}
        if self.blackout is None:
            del d["blackout"]
        return d

    @classmethod
    def from_dict(cls, d, source: str = "degradations") -> "Degradations":
        """Build from a scene file's table; missing keys are off, unknown keys an error naming ``source``."""
        return dataclass_from_table(cls, d, source, "degradations", "degradations")


def apply_degradations(frame: dict, cameras: Sequence[Camera], joints: np.ndarray, deg: Degradations,
                       rng: np.random.Generator, index: int | None = None) -> dict:
    """Apply ``deg`` to one frame of every camera (camera drops excepted: see :func:`drop_cameras`).

    Parameters
    ----------
    frame : dict
        Renderer output for ``cameras``: ``"image"`` (C, H, W, 3) uint8,
        ``"silhouette"`` (C, H, W) bool, and ``"depth"`` (C, H, W) float32
        (needed for a correct occluder; without it the occluder is drawn in
        front of the body).
    cameras : sequence of Camera
        The ``C`` cameras of ``frame``.
    joints : (15, 3) ndarray
        This frame's joint centres, m (for the shadow).
    deg : Degradations
        Applied per camera in the order blackout, shadow, occluder, holes, blobs, noise.
    rng : numpy.random.Generator
        Used per camera, in camera order: holes, blobs, then noise.
    index : int, optional
        The frame's index in the sequence; needed when ``deg`` has a blackout.

    Returns
    -------
    dict
        ``"image"`` and ``"silhouette"`` degraded (new arrays); other keys
        passed through.
    """
    _check_rng(rng)
    images = np.array(frame["image"], copy=True)
    sils = np.array(frame["silhouette"], dtype=bool, copy=True)
    depth = frame.get("depth")
    cameras = list(cameras)
    if images.ndim != 4 or len(cameras) != images.shape[0] or sils.shape != images.shape[:3]:
        raise ValueError(f"apply_degradations: frame of shape {images.shape} / {sils.shape} does not match "
                         f"{len(cameras)} cameras")
    if deg.blackout is not None and index is None:
        raise ValueError("apply_degradations: a blackout needs the frame index (index=...)")
    hidden = deg.blackout is not None and deg.blackout.covers(index)
    for c, cam in enumerate(cameras):
        img, sil = images[c], sils[c]
        if hidden:
            img, sil = blackout(img, sil)
        if deg.shadow and not hidden:
            img, sil = shadow_blob(img, sil, cam, joints, darkness=deg.shadow_darkness,
                                   foot_m=deg.shadow_foot_m, width_m=deg.shadow_width_m)
        if deg.occluder is not None:
            # over an empty capture area the box is in front of everything
            img, sil = paint_occluder(img, sil, None if depth is None or hidden else depth[c], cam, deg.occluder)
        if deg.holes:
            sil = silhouette_holes(sil, deg.holes, deg.hole_radius_px, rng)
        if deg.blobs:
            sil = spurious_blobs(sil, deg.blobs, deg.blob_radius_px, rng)
        if deg.noise_sigma:
            img = add_pixel_noise(img, deg.noise_sigma, rng)
        images[c], sils[c] = img, sil
    out = dict(frame)
    out["image"], out["silhouette"] = images, sils
    return out
