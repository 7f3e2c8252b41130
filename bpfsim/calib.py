"""Camera calibration files: the project's JSON format and OpenCV YAML import.

The calibration file
--------------------
A calibration is a UTF-8 JSON file holding one object::

    {
      "format": "bpfsim-calibration",
      "version": 1,
      "cameras": [
        {
          "name": "C1",
          "width": 656, "height": 490,
          "K": [[fx, s, cx], [0, fy, cy], [0, 0, 1]],
          "dist": [k1, k2, p1, p2, k3],
          "R": [[r11, r12, r13], [r21, r22, r23], [r31, r32, r33]],
          "t": [tx, ty, tz]
        },
        ...
      ]
    }

``format`` and ``version`` are optional when reading (``version`` must be 1
if given); ``cameras`` is a non-empty list and camera names are unique.
Every camera has exactly the seven keys shown.

Units and conventions (those of :mod:`tracker.camera`, i.e. OpenCV's):

* ``width``, ``height``: image size, px (positive integers).
* ``K``: intrinsic matrix, px; pixel ``(0, 0)`` is the *centre* of the
  top-left pixel, ``u`` to the right, ``v`` down.
* ``dist``: Brown-Conrady coefficients ``(k1, k2, p1, p2, k3)``,
  dimensionless, applied to normalised coordinates ``(Xc/Zc, Yc/Zc)``.
* ``R``, ``t``: world -> camera, ``Xc = R @ X + t``; ``R`` a proper rotation,
  ``t`` in **metres**.  The world frame is right-handed with **z up** (the
  ground is ``z = 0``); the camera looks along its +z, with +x right and +y
  down in the image.  The camera centre is ``-R.T @ t``.

Floats are written with Python's shortest round-trip ``repr``, so
:func:`save_calibration` followed by :func:`load_calibration` gives back
bit-identical arrays.  Files are written to a temporary file in the same
folder and moved into place with :func:`os.replace`, so a reader never sees a
half-written calibration.

OpenCV YAML
-----------
:func:`import_opencv_yaml` reads one camera from an OpenCV ``FileStorage``
YAML (or XML/JSON) file as written by ``cv2.FileStorage`` and OpenCV's
calibration samples.  Every quantity may be stored under any of several
common key names (see :data:`OPENCV_KEYS`); the rotation is either a 3 x 3
matrix or a 3-element Rodrigues vector.  OpenCV calibrations often give the
translation in the unit of the calibration target (typically mm): pass
``t_scale=0.001`` to convert it to metres.

Every error is a :class:`ValueError` (or :class:`FileNotFoundError`) whose
message starts with the file's path and names the offending key, e.g.
``calib.json: cameras[2].K: expected a 3 x 3 array of numbers``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from bpfsim.fileio import write_text_atomic

from tracker.camera import Camera

__all__ = [
    "FORMAT",
    "VERSION",
    "OPENCV_KEYS",
    "load_calibration",
    "save_calibration",
    "calibration_to_dict",
    "calibration_from_dict",
    "import_opencv_yaml",
]

#: value of the optional ``"format"`` key
FORMAT = "bpfsim-calibration"
#: the only version this module reads and writes
VERSION = 1

_CAMERA_KEYS = ("name", "width", "height", "K", "dist", "R", "t")
_SHAPES = {"K": (3, 3), "dist": (5,), "R": (3, 3), "t": (3,)}
_SHAPE_TEXT = {"K": "a 3 x 3 array", "dist": "5 numbers (k1, k2, p1, p2, k3)",
               "R": "a 3 x 3 array", "t": "3 numbers"}

#: quantity -> key names accepted by :func:`import_opencv_yaml`, in the order tried
OPENCV_KEYS = {
    "K": ("camera_matrix", "cameraMatrix", "K", "intrinsic_matrix", "intrinsics", "M"),
    "dist": ("distortion_coefficients", "dist_coeffs", "distCoeffs", "distortion", "D", "dist"),
    "R": ("rotation", "rotation_matrix", "R", "rvec", "rotation_vector", "rvecs", "om"),
    "t": ("translation", "translation_vector", "T", "tvec", "tvecs", "t"),
    "width": ("image_width", "imageWidth", "width"),
    "height": ("image_height", "imageHeight", "height"),
    "size": ("image_size", "imageSize", "size"),
    "name": ("camera_name", "cameraName", "name"),
}


# ---------------------------------------------------------------------------
# JSON format
# ---------------------------------------------------------------------------

def _error(source, where: str, what: str) -> ValueError:
    return ValueError(f"{source}: {where}: {what}")


def _as_array(value, source, where: str, key: str) -> np.ndarray:
    """Nested lists of numbers -> float array of the shape the key requires."""
    shape = _SHAPES[key]
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise _error(source, where, f"expected {_SHAPE_TEXT[key]} of numbers, got {value!r}") from None
    if isinstance(value, (bool, str)) or a.shape != shape:
        raise _error(source, where, f"expected {_SHAPE_TEXT[key]} of numbers, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise _error(source, where, "contains a non-finite number")
    return a


def _as_size(value, source, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not float(value).is_integer():
        raise _error(source, where, f"expected a positive integer (px), got {value!r}")
    if value <= 0:
        raise _error(source, where, f"image size must be positive, got {value!r}")
    return int(value)


def _camera_from_entry(entry, source, where: str) -> Camera:
    if not isinstance(entry, dict):
        raise _error(source, where, f"expected an object with keys {list(_CAMERA_KEYS)}, got {type(entry).__name__}")
    unknown = sorted(set(entry) - set(_CAMERA_KEYS))
    if unknown:
        raise _error(source, f"{where}.{unknown[0]}", f"unknown key (a camera has {list(_CAMERA_KEYS)})")
    for key in _CAMERA_KEYS:
        if key not in entry:
            raise _error(source, f"{where}.{key}", "missing key")
    name = entry["name"]
    if not isinstance(name, str) or not name:
        raise _error(source, f"{where}.name", f"expected a non-empty string, got {name!r}")
    arrays = {k: _as_array(entry[k], source, f"{where}.{k}", k) for k in _SHAPES}
    width = _as_size(entry["width"], source, f"{where}.width")
    height = _as_size(entry["height"], source, f"{where}.height")
    try:
        return Camera(name=name, width=width, height=height, **arrays)
    except ValueError as exc:  # rotation not orthonormal, focal <= 0, ...
        raise _error(source, where, str(exc)) from None


def calibration_from_dict(data, source="<calibration>") -> list[Camera]:
    """Cameras from an already-parsed calibration object (see module docs).

    Parameters
    ----------
    data : dict
        The top-level JSON object.
    source : str or os.PathLike
        Where ``data`` came from, for error messages (a file path, or a
        scene file and key).

    Returns
    -------
    list of Camera

    Raises
    ------
    ValueError
        Naming ``source`` and the key, for any malformed or missing entry.
    """
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a JSON object with a 'cameras' list, got {type(data).__name__}")
    unknown = sorted(set(data) - {"format", "version", "cameras"})
    if unknown:
        raise _error(source, unknown[0], "unknown key (expected 'format', 'version', 'cameras')")
    if "format" in data and data["format"] != FORMAT:
        raise _error(source, "format", f"expected {FORMAT!r}, got {data['format']!r}")
    if "version" in data and (isinstance(data["version"], bool) or data["version"] != VERSION):
        raise _error(source, "version", f"unsupported version {data['version']!r} (this reader knows {VERSION})")
    if "cameras" not in data:
        raise _error(source, "cameras", "missing key")
    entries = data["cameras"]
    if not isinstance(entries, list) or not entries:
        raise _error(source, "cameras", "expected a non-empty list of cameras")
    cameras, seen = [], {}
    for i, entry in enumerate(entries):
        cam = _camera_from_entry(entry, source, f"cameras[{i}]")
        if cam.name in seen:
            raise _error(source, f"cameras[{i}].name",
                         f"duplicate camera name {cam.name!r} (also cameras[{seen[cam.name]}])")
        seen[cam.name] = i
        cameras.append(cam)
    return cameras


def calibration_to_dict(cameras: Sequence[Camera]) -> dict:
    """The JSON-ready calibration object for ``cameras`` (see module docs)."""
    cameras = list(cameras)
    if not cameras:
        raise ValueError("calibration: no cameras to write")
    names = [c.name for c in cameras]
    if len(set(names)) != len(names):
        raise ValueError(f"calibration: camera names must be unique, got {names}")
    return {
        "format": FORMAT,
        "version": VERSION,
        "cameras": [
            {"name": c.name, "width": int(c.width), "height": int(c.height),
             "K": c.K.tolist(), "dist": c.dist.tolist(), "R": c.R.tolist(), "t": c.t.tolist()}
            for c in cameras
        ],
    }


def load_calibration(path) -> list[Camera]:
    """Read a calibration file.

    Parameters
    ----------
    path : str or os.PathLike
        JSON calibration file (see module docs).

    Returns
    -------
    list of Camera
        In file order.

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    ValueError
        Not JSON, or a key is missing, unknown or malformed; the message
        names ``path`` and the key (and the line for JSON syntax errors).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: calibration file not found") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a UTF-8 text file ({exc.reason})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}:{exc.lineno}: not valid JSON: {exc.msg}") from None
    return calibration_from_dict(data, source=path)


def save_calibration(cameras: Iterable[Camera], path) -> None:
    """Write ``cameras`` to a calibration file, atomically.

    Parameters
    ----------
    cameras : iterable of Camera
        At least one; names must be unique.
    path : str or os.PathLike
        Destination; its folder must exist.  An existing file is replaced
        only once the new one is completely written.
    """
    data = calibration_to_dict(list(cameras))
    write_text_atomic(Path(path), json.dumps(data, indent=2) + "\n")


# ---------------------------------------------------------------------------
# OpenCV FileStorage import
# ---------------------------------------------------------------------------

def _node_array(node, path, key: str) -> np.ndarray:
    """An OpenCV FileNode holding a matrix, a sequence of numbers or a number -> 1-D/2-D float array."""
    if node.isSeq():
        vals = []
        for i in range(node.size()):
            item = node.at(i)
            if not (item.isReal() or item.isInt()):
                raise ValueError(f"{path}: {key}: expected numbers, item {i} is not a number")
            vals.append(item.real())
        return np.array(vals, dtype=float)
    if node.isReal() or node.isInt():
        return np.array([node.real()], dtype=float)
    m = node.mat()
    if m is None:
        raise ValueError(f"{path}: {key}: expected an opencv-matrix or a list of numbers")
    return np.asarray(m, dtype=float)


def _find(fs, path, quantity: str, required: bool = True):
    """First present key for ``quantity``: ``(key, node)`` or ``(None, None)``."""
    for key in OPENCV_KEYS[quantity]:
        node = fs.getNode(key)
        if not node.isNone():
            return key, node
    if required:
        raise ValueError(f"{path}: missing key for {quantity}: tried {', '.join(OPENCV_KEYS[quantity])}")
    return None, None


def _size_value(node, path, key: str) -> int:
    if not (node.isInt() or node.isReal()):
        raise ValueError(f"{path}: {key}: expected a positive integer (px)")
    v = node.real()
    if not math.isfinite(v) or not float(v).is_integer() or v <= 0:
        raise ValueError(f"{path}: {key}: expected a positive integer (px), got {v}")
    return int(v)


def import_opencv_yaml(path, name: str | None = None, *, t_scale: float = 1.0) -> Camera:
    """Read one camera from an OpenCV ``FileStorage`` file.

    Parameters
    ----------
    path : str or os.PathLike
        YAML (``%YAML:1.0``), XML or JSON written by ``cv2.FileStorage``.
        Keys (first found of each, see :data:`OPENCV_KEYS`): the intrinsic
        matrix (``camera_matrix``, ``K``, ...), the distortion
        (``distortion_coefficients``, ``D``, ...; 4, 5, 8, 12 or 14 values,
        but only ``k1 k2 p1 p2 k3`` may be non-zero), the rotation
        (``rotation``/``R`` as 3 x 3, or ``rvec``/``R`` as a 3-vector
        Rodrigues rotation), the translation (``translation``, ``T``,
        ``tvec``), the image size (``image_width`` and ``image_height``, or
        ``image_size`` as ``[width, height]``) and optionally ``camera_name``.
    name : str, optional
        Camera name; by default the file's ``camera_name`` entry, else the
        file's stem.
    t_scale : float
        Factor taking the file's translation to metres (``0.001`` for mm).

    Returns
    -------
    Camera

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    ValueError
        Unreadable file, or a key missing or malformed; the message names
        ``path`` and the key.
    """
    import cv2

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: OpenCV calibration file not found")
    if not (isinstance(t_scale, (int, float)) and math.isfinite(t_scale) and t_scale > 0):
        raise ValueError(f"{path}: t_scale must be a positive number, got {t_scale!r}")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # cv2 may raise SystemError wrapping its parse error
        cause = exc.__cause__ or exc
        detail = str(cause).strip().split(" in function ")[-1].strip("'")  # "<file>(<line>): <what>"
        raise ValueError(f"{path}: not a readable OpenCV FileStorage file: {detail}") from None
    if not fs.isOpened():
        raise ValueError(f"{path}: not a readable OpenCV FileStorage file")
    try:
        k_key, node = _find(fs, path, "K")
        K = _node_array(node, path, k_key)
        if K.size != 9:
            raise ValueError(f"{path}: {k_key}: expected a 3 x 3 camera matrix, got {K.size} values")
        K = K.reshape(3, 3)

        d_key, node = _find(fs, path, "dist")
        d = _node_array(node, path, d_key).ravel()
        if d.size not in (4, 5, 8, 12, 14):
            raise ValueError(f"{path}: {d_key}: expected 4, 5, 8, 12 or 14 distortion coefficients, got {d.size}")
        if d.size > 5 and np.any(d[5:] != 0):
            raise ValueError(f"{path}: {d_key}: coefficients after k3 (rational / thin-prism / tilt model) "
                             "are not supported; only k1 k2 p1 p2 k3")
        dist = np.zeros(5)
        dist[:min(5, d.size)] = d[:5]

        r_key, node = _find(fs, path, "R")
        r = _node_array(node, path, r_key)
        if r.size == 3:
            R = cv2.Rodrigues(r.reshape(3, 1))[0]
        elif r.size == 9:
            R = r.reshape(3, 3)
        else:
            raise ValueError(f"{path}: {r_key}: expected a 3 x 3 rotation matrix or a 3-vector "
                             f"(Rodrigues), got {r.size} values")

        t_key, node = _find(fs, path, "t")
        t = _node_array(node, path, t_key).ravel()
        if t.size != 3:
            raise ValueError(f"{path}: {t_key}: expected 3 translation values, got {t.size}")
        t = t * float(t_scale)

        w_key, w_node = _find(fs, path, "width", required=False)
        h_key, h_node = _find(fs, path, "height", required=False)
        if w_key is not None and h_key is not None:
            width, height = _size_value(w_node, path, w_key), _size_value(h_node, path, h_key)
        else:
            s_key, s_node = _find(fs, path, "size", required=False)
            if s_key is None:
                missing = "width" if w_key is None else "height"
                raise ValueError(f"{path}: missing key for image {missing}: tried "
                                 f"{', '.join(OPENCV_KEYS[missing])} (or {', '.join(OPENCV_KEYS['size'])})")
            size = _node_array(s_node, path, s_key).ravel()
            if size.size != 2:
                raise ValueError(f"{path}: {s_key}: expected [width, height], got {size.size} values")
            width, height = (int(v) if float(v).is_integer() and v > 0 else -1 for v in size)
            if width <= 0 or height <= 0:
                raise ValueError(f"{path}: {s_key}: expected two positive integers, got {size.tolist()}")

        if name is None:
            n_key, n_node = _find(fs, path, "name", required=False)
            name = n_node.string() if n_key is not None and n_node.isString() and n_node.string() else path.stem
    finally:
        fs.release()

    for key, a in (("camera matrix", K), ("distortion", dist), ("rotation", R), ("translation", t)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{path}: {key}: contains a non-finite number")
    try:
        return Camera(name=name, K=K, dist=dist, R=R, t=t, width=width, height=height)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
