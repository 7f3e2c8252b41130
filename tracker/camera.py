"""Calibrated pinhole cameras with OpenCV lens distortion.

Conventions (OpenCV's, which calibration files in this field use):

* A world point ``X`` (m, z up) maps to camera coordinates ``Xc = R @ X + t``;
  the camera looks along +z_c, with +x_c to the right of the image and +y_c
  down.  The camera centre in the world is ``-R.T @ t``.
* Normalised coordinates ``(x, y) = (Xc/Zc, Yc/Zc)`` are distorted with the
  Brown-Conrady model and coefficients ``dist = (k1, k2, p1, p2, k3)``::

      r2 = x^2 + y^2
      radial = 1 + k1 r2 + k2 r2^2 + k3 r2^3
      xd = x radial + 2 p1 x y + p2 (r2 + 2 x^2)
      yd = y radial + p1 (r2 + 2 y^2) + 2 p2 x y

* Pixels ``(u, v) = (fx xd + s yd + cx, fy yd + cy)`` from the intrinsic
  matrix ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]``; pixel (0, 0) is the
  *centre* of the top-left pixel, so ``image[int(round(v)), int(round(u))]`` is
  the nearest pixel.

This module is pure NumPy so the tracker can use any calibration; reading and
writing calibration files lives in ``bpfsim.calib``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Camera", "look_at", "project_all"]


@dataclass(frozen=True, eq=False)
class Camera:
    """One calibrated camera.

    Attributes
    ----------
    name : str
    K : (3, 3) ndarray
        Intrinsic matrix, px.
    dist : (5,) ndarray
        OpenCV distortion ``(k1, k2, p1, p2, k3)``.
    R : (3, 3) ndarray
        World -> camera rotation.
    t : (3,) ndarray
        World -> camera translation, m.
    width, height : int
        Image size, px.
    """

    name: str
    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    width: int
    height: int

    def __post_init__(self):
        for key, shape in (("K", (3, 3)), ("dist", (5,)), ("R", (3, 3)), ("t", (3,))):
            a = np.asarray(getattr(self, key), dtype=float)
            if key == "dist" and a.shape == (4,):
                a = np.append(a, 0.0)
            elif key == "dist" and a.shape in ((8,), (12,), (14,)):
                if np.any(a[5:] != 0):
                    raise ValueError(f"camera {self.name!r}: only the distortion terms k1 k2 p1 p2 k3 are "
                                     f"supported, got non-zero higher terms {a[5:].tolist()}")
                a = a[:5]
            if a.shape != shape or not np.all(np.isfinite(a)):
                raise ValueError(f"camera {self.name!r}: {key} must be a finite array of shape {shape}, got {np.shape(getattr(self, key))}")
            object.__setattr__(self, key, a)
        if not np.allclose(self.R @ self.R.T, np.eye(3), atol=1e-6) or np.linalg.det(self.R) < 0:
            raise ValueError(f"camera {self.name!r}: R is not a rotation matrix")
        if self.K[0, 0] <= 0 or self.K[1, 1] <= 0:
            raise ValueError(f"camera {self.name!r}: focal lengths must be positive, got {self.K[0, 0]}, {self.K[1, 1]}")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ValueError(f"camera {self.name!r}: image size must be positive, got {self.width} x {self.height}")
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        for key in ("K", "dist", "R", "t"):
            getattr(self, key).flags.writeable = False

    @property
    def max_r2(self) -> float:
        """Largest squared normalised radius ``x^2 + y^2`` that can be in view.

        Twice that of the image corners under the pinhole model: beyond it the
        distortion polynomial may fold points back into the image, so
        :meth:`project` marks them out of view.
        """
        Kinv = np.linalg.inv(self.K)
        corners = np.array([[-0.5, -0.5, 1], [self.width - 0.5, -0.5, 1],
                            [-0.5, self.height - 0.5, 1], [self.width - 0.5, self.height - 0.5, 1]])
        n = corners @ Kinv.T
        return float(2.0 * np.max(n[:, 0] ** 2 + n[:, 1] ** 2))

    @property
    def centre(self) -> np.ndarray:
        """(3,) camera centre in the world, m."""
        return -self.R.T @ self.t

    def project(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points.

        Parameters
        ----------
        X : (..., 3) ndarray
            World points, m.

        Returns
        -------
        uv : (..., 2) ndarray
            Pixel coordinates (distorted), px.
        depth : (...,) ndarray
            ``Zc``, m; points with ``depth <= 0`` are behind the camera and
            their ``uv`` is meaningless.  Points far outside the field of
            view (beyond :attr:`max_r2`) get ``uv = NaN``.
        """
        Xc = X @ self.R.T + self.t
        z = Xc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            zs = np.where(z > 1e-9, z, 1e-9)
            x, y = Xc[..., 0] / zs, Xc[..., 1] / zs
        k1, k2, p1, p2, k3 = self.dist
        if k1 or k2 or p1 or p2 or k3:
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        else:
            xd, yd = x, y
        K = self.K
        u = K[0, 0] * xd + K[0, 1] * yd + K[0, 2]
        v = K[1, 1] * yd + K[1, 2]
        uv = np.stack([u, v], axis=-1)
        uv[(x * x + y * y) > self.max_r2] = np.nan
        return uv, z

    def to_dict(self) -> dict:
        return {"name": self.name, "width": self.width, "height": self.height,
                "K": self.K.tolist(), "dist": self.dist.tolist(),
                "R": self.R.tolist(), "t": self.t.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "Camera":
        keys = {"name", "width", "height", "K", "dist", "R", "t"}
        unknown, missing = set(d) - keys, keys - set(d)
        if unknown or missing:
            raise ValueError(f"camera: unknown keys {sorted(unknown)}, missing keys {sorted(missing)}")
        return cls(**d)


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """World -> camera ``(R, t)`` for a camera at ``eye`` (m) looking at ``target``.

    The image's up direction is the projection of ``up`` (world z by default).
    """
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: viewing direction is parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return R, -R @ eye


def project_all(cameras, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project points into every camera: ``(..., 3) -> uv (C, ..., 2), depth (C, ...)``."""
    out = [c.project(X) for c in cameras]
    return np.stack([o[0] for o in out]), np.stack([o[1] for o in out])
