"""A pure OpenCV rasteriser of the cone body: tests without OpenGL, and a cross-check.

Each cone's outline is the convex hull of its two end circles
(:func:`~bpfsim.render.base.cone_outline_points`, ``n_points`` each)
projected through :meth:`tracker.camera.Camera.project` (lens distortion
included), inset by half a pixel and filled with ``cv2.fillConvexPoly`` at 1/16 px
precision, which covers the pixels whose centres lie inside the outline
(OpenCV draws with pixel centres at integer coordinates, the convention of
:mod:`tracker.camera`).  Cones are painted far to near by the depth of
their axis midpoint (painter's order), each in one flat
:data:`~bpfsim.render.base.SEGMENT_COLOURS` colour; ``"depth"`` is that
midpoint depth over the cone's whole outline.

It shares only the cone geometry (:func:`~bpfsim.render.base.segment_transforms`)
with the pyrender backend, and uses the projection code instead of
OpenGL's camera and a remap for distortion, so agreement of the two
silhouettes checks the pyrender camera conventions.

Approximations: a cone any of whose outline points lies closer than
``znear`` to a camera's image plane is skipped for that camera; the hull's
edges are straight in the distorted image, where the true outline bends
(by up to about 0.9 px over a 150 px limb near the image edge with the
default rig's ``k1 = -0.15``); the painter's order can be wrong where cones
interpenetrate.
Points far outside the field of view (normalised radius beyond 1.25 times
the image corners') are projected with the distortion factor frozen at that
radius, because the distortion polynomial folds back further out.

Meshes (:meth:`FakeRenderer.render_surface`): the vertices are projected the
same way and every triangle is scan-converted into a z-buffer (a numba
kernel, looping over triangles and the pixel centres of each one's bounding
box: a pixel is covered when its centre lies inside or on the projected
triangle, and keeps the nearest triangle by depth interpolated linearly in
the image).  Each pixel takes its triangle's region colour, flat; ``"depth"``
is the interpolated camera depth.  Triangles with a vertex nearer than
``znear`` are skipped.  Straight projected edges make the same sub-pixel
approximation as for cones.
"""

from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np

from tracker.body import SEGMENTS, BodyModel
from tracker.camera import Camera

from .base import (BACKGROUND, SEGMENT_COLOURS, Renderer, Surface, body_transforms, check_render_inputs,
                   check_surface_inputs, cone_outline_points, undistorted_grid)

__all__ = ["FakeRenderer"]

_SHIFT = 4  # fractional bits for cv2.fillConvexPoly


def _project(cam: Camera, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`Camera.project`, with the distortion frozen beyond 1.25 x the image corners' radius."""
    uv, z = cam.project(X)
    if not np.any(cam.dist):
        return uv, z
    g = undistorted_grid(cam)
    r_lim = 1.25 * float(np.hypot(g[[0, 0, -1, -1], [0, -1, 0, -1], 0], g[[0, 0, -1, -1], [0, -1, 0, -1], 1]).max())
    Xc = X @ cam.R.T + cam.t
    zs = np.where(z > 1e-9, z, 1e-9)
    x, y = Xc[..., 0] / zs, Xc[..., 1] / zs
    far = np.hypot(x, y) > r_lim
    if np.any(far):
        k1, k2, _, _, k3 = cam.dist
        r2 = r_lim * r_lim
        f = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        K = cam.K
        u = K[0, 0] * x * f + K[0, 1] * y * f + K[0, 2]
        v = K[1, 1] * y * f + K[1, 2]
        uv = np.where(far[..., None], np.stack([u, v], axis=-1), uv)
    return uv, z


def _inset_hull(points: np.ndarray, d: float = 0.5) -> np.ndarray | None:
    """Convex hull of ``points`` (M, 2) px with every edge moved ``d`` px inwards.

    ``cv2.fillConvexPoly`` fills every pixel whose centre lies within about
    half a pixel *outside* the polygon too; insetting by ``d = 0.5`` makes it
    fill (nearly) the pixels whose centres lie inside, as OpenGL does.
    Returns ``None`` for a hull thinner than ``2 d``.
    """
    hull = cv2.convexHull(points.astype(np.float32)).reshape(-1, 2).astype(np.float64)
    if hull.shape[0] < 3:
        return None
    e = np.roll(hull, -1, axis=0) - hull                    # edge i: hull[i] -> hull[i+1]
    length = np.linalg.norm(e, axis=1)
    keep = length > 1e-6
    hull, e, length = hull[keep], e[keep], length[keep]
    if hull.shape[0] < 3:
        return None
    area2 = np.sum(hull[:, 0] * np.roll(hull[:, 1], -1) - np.roll(hull[:, 0], -1) * hull[:, 1])
    n = np.stack([-e[:, 1], e[:, 0]], axis=1) / length[:, None] * np.sign(area2)  # inward normals
    n_prev = np.roll(n, 1, axis=0)
    denom = 1.0 + np.sum(n * n_prev, axis=1)
    out = hull + d * (n + n_prev) / np.maximum(denom, 1e-3)[:, None]
    # edges much shorter than d can flip: the hull of the moved vertices drops those loops
    out = cv2.convexHull(out.astype(np.float32)).reshape(-1, 2).astype(np.float64)
    if out.shape[0] < 3:
        return None
    area2_out = np.sum(out[:, 0] * np.roll(out[:, 1], -1) - np.roll(out[:, 0], -1) * out[:, 1])
    if abs(area2_out) < 1e-9 or abs(area2_out) > abs(area2):   # hull thinner than 2 d
        return None
    return out


def rasterise(uv: np.ndarray, z: np.ndarray, faces: np.ndarray, height: int, width: int,
              znear: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Z-buffer scan conversion of projected triangles (see module docs).

    Parameters
    ----------
    uv : (V, 2) float
        Projected vertices, px (pixel centres at integers).
    z : (V,) float
        Camera depths, m.
    faces : (T, 3) int
    height, width : int
        Image size, px.
    znear : float
        Triangles with a vertex nearer than this (m) are skipped.

    Returns
    -------
    depth : (H, W) float64
        Depth of the nearest triangle, ``inf`` where none.
    face : (H, W) int32
        Index of the nearest triangle, -1 where none.
    """
    from ._zbuffer import zbuffer     # numba, compiled once and cached on disk

    zbuf = np.full((height, width), np.inf)
    fid = np.full((height, width), -1, np.int32)
    zbuffer(np.ascontiguousarray(uv, dtype=np.float64), np.ascontiguousarray(z, dtype=np.float64),
             np.ascontiguousarray(faces, dtype=np.int32), float(znear), zbuf, fid)
    return zbuf, fid


class FakeRenderer(Renderer):
    """Flat-coloured convex-hull cones, painted far to near (see module docs).

    Parameters
    ----------
    n_points : int
        Points per cone end circle.
    colours : (10, 3) uint8, optional
        Per-segment RGB.
    background : (3,) uint8, optional
        Background RGB.
    znear : float
        Minimum depth (m) of a cone's outline points for it to be drawn.
    """

    def __init__(self, *, n_points: int = 16, colours=None, background=None, znear: float = 0.05):
        if not (isinstance(n_points, int) and n_points >= 3):
            raise ValueError(f"FakeRenderer: n_points must be an integer >= 3, got {n_points!r}")
        self.n_points = n_points
        self.colours = np.asarray(SEGMENT_COLOURS if colours is None else colours, dtype=np.uint8)
        if self.colours.shape != (len(SEGMENTS), 3):
            raise ValueError(f"FakeRenderer: colours must have shape (10, 3), got {self.colours.shape}")
        self.background = np.asarray(BACKGROUND if background is None else background, dtype=np.uint8)
        if self.background.shape != (3,):
            raise ValueError(f"FakeRenderer: background must have shape (3,), got {self.background.shape}")
        self.znear = float(znear)

    def render(self, model: BodyModel, x: np.ndarray, cameras: Sequence[Camera], *,
               with_depth: bool = False) -> dict[str, np.ndarray]:
        """Render ``x`` (31,) into every camera; see :meth:`Renderer.render`."""
        x, cameras, (H, W) = check_render_inputs(model, x, cameras)
        T = body_transforms(model, x)
        pts = cone_outline_points(model, T, self.n_points)  # (10, 2n, 3)
        mid = 0.5 * (T[:, :3, 3] + (T[:, :3, :3] @ np.array([0.0, 0.0, 1.0])) * model.lengths[:, None])
        C = len(cameras)
        images = np.empty((C, H, W, 3), np.uint8)
        images[:] = self.background
        sils = np.zeros((C, H, W), np.uint8)
        depths = np.zeros((C, H, W), np.float32) if with_depth else None
        scale = float(1 << _SHIFT)
        for ci, cam in enumerate(cameras):
            uv, z = _project(cam, pts)          # (10, 2n, 2), (10, 2n)
            _, zmid = cam.project(mid)          # (10,)
            img, sil = images[ci], sils[ci]
            for s in np.argsort(-zmid, kind="stable"):
                if np.any(z[s] < self.znear):
                    continue
                hull = _inset_hull(uv[s])
                if hull is None:
                    continue
                hull = np.round(hull * scale).astype(np.int32)
                colour = tuple(int(c) for c in self.colours[s])
                cv2.fillConvexPoly(img, hull, colour, lineType=cv2.LINE_8, shift=_SHIFT)
                cv2.fillConvexPoly(sil, hull, 1, lineType=cv2.LINE_8, shift=_SHIFT)
                if with_depth:
                    cv2.fillConvexPoly(depths[ci], hull, float(zmid[s]), lineType=cv2.LINE_8, shift=_SHIFT)
        out = {"image": images, "silhouette": sils.astype(bool)}
        if with_depth:
            out["depth"] = depths
        return out

    def render_surface(self, surface: Surface, vertices: np.ndarray, cameras: Sequence[Camera], *,
                       with_depth: bool = False) -> dict[str, np.ndarray]:
        """Render a mesh (``vertices`` (V, 3), world, m) into every camera; see :meth:`Renderer.render_surface`."""
        v, cameras, (H, W) = check_surface_inputs(surface, vertices, cameras)
        C = len(cameras)
        images = np.empty((C, H, W, 3), np.uint8)
        sils = np.empty((C, H, W), bool)
        depths = np.zeros((C, H, W), np.float32) if with_depth else None
        palette = surface.colours[surface.face_region]                     # (T, 3)
        for ci, cam in enumerate(cameras):
            uv, z = _project(cam, v)
            zbuf, fid = rasterise(uv, z, surface.faces, H, W, self.znear)
            hit = fid >= 0
            sils[ci] = hit
            images[ci] = self.background
            images[ci][hit] = palette[fid[hit]]
            if with_depth:
                depths[ci][hit] = zbuf[hit]
        out = {"image": images, "silhouette": sils}
        if with_depth:
            out["depth"] = depths
        return out
