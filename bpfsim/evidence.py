"""Image evidence for the tracker: a foreground map and a smoothed edge map per camera.

After Deutscher & Reid (2005) and PARSEC's ``bodytrack`` (``TrackingModel::
CreateEdgeMap``), with OpenCV:

1. **Grey image** from the RGB image (ITU-R 601 weights, ``cv2.COLOR_RGB2GRAY``),
   optionally smoothed by a Gaussian of ``pre_blur`` px first (default 0: none,
   as bodytrack).  Real cameras are noisy: grey-level noise of standard
   deviation ``s`` gives Sobel/8 gradients of about ``0.6 s`` per axis, so from
   ``s ~ 8`` the threshold below fires on noise all over the image and the map
   saturates; a pre-blur of 1-1.5 px removes most of it and keeps the edges.
2. **Gradient**: 3 x 3 Sobel derivatives divided by 8, so ``gx, gy`` are in
   grey levels per pixel (a step of ``c`` grey levels gives ``|g| = c / 2``
   on the two pixels either side of it).
3. **Binarise**: 255 where ``gx^2 + gy^2 >= threshold`` (default 16, i.e. a
   gradient of 4 grey levels per pixel, a step of 8 grey levels), else 0;
   the one-pixel image border is 0 (as in bodytrack).
4. **Smooth** with a separable Gaussian of ``sigma`` px truncated to
   ``ksize`` taps and renormalised (defaults 4 px and 7 taps: exactly
   bodytrack's kernel ``0.1215 0.1420 0.1560 0.1609 ...``).  A wider kernel
   (e.g. ``ksize=17``) widens the basin round each edge but, at HumanEva
   scale where limbs are 8-20 px wide, fills the limbs' interiors.
5. **Rescale** so that a pixel on a straight edge reads 255: the binarised
   line of a step edge is 2 px wide, and after smoothing its centre holds
   ``255 * (k[m] + k[m + 1])`` (``k`` the 1-D kernel, ``m`` its centre), so
   the map is multiplied by ``1 / (k[m] + k[m + 1])`` and clipped to 255.
   Values fall off with distance from an edge, to 0 beyond ``ksize // 2 + 1``
   px (4 px by default); corners, junctions and close parallel edges
   saturate.

The tracker's edge cost is then ``mean(((255 - E) / 255)^2)`` over points
sampled on the projected cone outlines, and its silhouette cost
``mean(1 - FG / 255)`` over points inside them (see ``ANCHORS.md``).

Shapes: ``image`` (H, W, 3) uint8 RGB and ``silhouette`` (H, W) bool, or
with a leading camera axis (C, H, W, 3) / (C, H, W); outputs are uint8 of
the silhouette's shape.
"""

from __future__ import annotations

import functools
import math
import threading
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from bpfsim.tables import dataclass_from_table

__all__ = ["EDGE_THRESHOLD", "EDGE_SIGMA", "EDGE_KSIZE", "EvidenceSpec", "edge_kernel", "edge_map",
           "silhouette_and_edges"]

#: default binarisation threshold on ``gx^2 + gy^2`` (grey levels per pixel, squared)
EDGE_THRESHOLD = 16.0
#: default Gaussian smoothing, px, and its number of taps (bodytrack's kernel)
EDGE_SIGMA = 4.0
EDGE_KSIZE = 7


@functools.lru_cache(maxsize=16)
def edge_kernel(sigma: float = EDGE_SIGMA, ksize: int | None = None) -> tuple[np.ndarray, float]:
    """The 1-D smoothing kernel ``(ksize,)`` float32 (sums to 1) and the rescaling gain.

    Raises
    ------
    ValueError
        ``sigma <= 0`` or ``ksize`` not an odd integer >= 3.
    """
    sigma = _check_sigma(sigma)
    ksize = _check_ksize(EDGE_KSIZE if ksize is None else ksize)
    k = cv2.getGaussianKernel(ksize, sigma, cv2.CV_64F).ravel()
    k /= k.sum()
    m = ksize // 2
    gain = 1.0 / (k[m] + k[m + 1])
    k = k.astype(np.float32)
    k.flags.writeable = False
    return k, gain


#: largest Gaussian blur (sigma, pre_blur) accepted, px: wider blurs only waste time (the kernel grows with it)
MAX_BLUR_PX = 100.0


# One check per setting, shared by the functions ("edge map: sigma: ...") and by
# EvidenceSpec ("evidence.sigma: ...", so scene-file errors name the key).
def _number(value, name: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{where}{name}: expected a finite number, got {value!r}")
    return float(value)


def _check_threshold(threshold, where: str = "edge map: ") -> float:
    threshold = _number(threshold, "threshold", where)
    if threshold <= 0:
        raise ValueError(f"{where}threshold: must be positive, got {threshold}")
    return threshold


def _check_sigma(sigma, where: str = "edge map: ") -> float:
    sigma = _number(sigma, "sigma", where)
    if sigma <= 0:
        raise ValueError(f"{where}sigma: must be a positive number of pixels, got {sigma}")
    if sigma > MAX_BLUR_PX:
        raise ValueError(f"{where}sigma: must be at most {MAX_BLUR_PX:g} px, got {sigma}")
    return sigma


def _check_ksize(ksize, where: str = "edge map: ") -> int:
    if isinstance(ksize, bool) or not isinstance(ksize, int) or ksize < 3 or ksize % 2 == 0:
        raise ValueError(f"{where}ksize: must be an odd integer >= 3, got {ksize!r}")
    return ksize


def _check_pre_blur(pre_blur, where: str = "edge map: ") -> float:
    pre_blur = _number(pre_blur, "pre_blur", where)
    if pre_blur < 0:
        raise ValueError(f"{where}pre_blur: must be >= 0 px, got {pre_blur}")
    if pre_blur > MAX_BLUR_PX:
        raise ValueError(f"{where}pre_blur: must be at most {MAX_BLUR_PX:g} px, got {pre_blur}")
    return pre_blur


@dataclass(frozen=True)
class EvidenceSpec:
    """How a sequence's edge maps are made (a scene file's ``[evidence]`` table).

    Attributes
    ----------
    threshold : float
        Binarisation threshold on ``gx^2 + gy^2`` (grey levels per px, squared).
    sigma : float
        Gaussian smoothing of the binary map, px.
    ksize : int
        Its number of taps (odd, >= 3).
    pre_blur : float
        Gaussian smoothing of the grey image before the gradient, px (0: none).
    """

    threshold: float = EDGE_THRESHOLD
    sigma: float = EDGE_SIGMA
    ksize: int = EDGE_KSIZE
    pre_blur: float = 0.0

    def __post_init__(self):
        for key, check in (("threshold", _check_threshold), ("sigma", _check_sigma), ("ksize", _check_ksize),
                           ("pre_blur", _check_pre_blur)):
            object.__setattr__(self, key, check(getattr(self, key), "evidence."))

    @classmethod
    def from_dict(cls, d, source: str = "evidence") -> "EvidenceSpec":
        """From a scene file's table; unknown keys and bad values are errors naming the key."""
        return dataclass_from_table(cls, d, source, "evidence keys", "evidence")

    def kwargs(self) -> dict:
        """Keyword arguments of :func:`edge_map` / :func:`silhouette_and_edges`."""
        return asdict(self)


#: per-thread scratch images of :func:`_edge_map_one` (freshly allocated ~1.3 MB float images
#: cost more than the filters themselves: page faults on every call)
_SCRATCH = threading.local()


def _scratch(shape) -> tuple:
    """Three float32 scratch images of ``shape`` for this thread (reused from call to call)."""
    buf = getattr(_SCRATCH, "buf", None)
    if buf is None or buf[0].shape != shape:
        buf = _SCRATCH.buf = tuple(np.empty(shape, np.float32) for _ in range(3))
    return buf


def _edge_map_one(grey: np.ndarray, thr8: float, kernel: np.ndarray, gain: float,
                  pre_blur: float = 0.0) -> np.ndarray:
    if pre_blur > 0:
        grey = cv2.GaussianBlur(grey, (0, 0), pre_blur, borderType=cv2.BORDER_REPLICATE)
    gx, gy, smooth = _scratch(grey.shape)
    cv2.Sobel(grey, cv2.CV_32F, 1, 0, dst=gx, ksize=3)
    cv2.Sobel(grey, cv2.CV_32F, 0, 1, dst=gy, ksize=3)
    # (gx/8)^2 + (gy/8)^2 >= thr  <=>  gx^2 + gy^2 >= 64 thr ; kept as float 0/1
    mag = cv2.magnitude(gx, gy, magnitude=smooth)
    binary = gx
    np.copyto(binary, mag >= thr8)
    binary[0, :] = binary[-1, :] = 0.0
    binary[:, 0] = binary[:, -1] = 0.0
    cv2.sepFilter2D(binary, cv2.CV_32F, kernel, kernel, dst=smooth, borderType=cv2.BORDER_CONSTANT)
    return cv2.convertScaleAbs(smooth, alpha=255.0 * gain)  # rounds and saturates to [0, 255]


def edge_map(image: np.ndarray, *, threshold: float = EDGE_THRESHOLD, sigma: float = EDGE_SIGMA,
             ksize: int | None = None, pre_blur: float = 0.0) -> np.ndarray:
    """Smoothed, binarised gradient-magnitude map (steps 1-5 of the module docs).

    Parameters
    ----------
    image : (H, W, 3) or (C, H, W, 3) uint8 RGB, or (H, W) / (C, H, W) uint8 grey
    threshold, sigma, ksize, pre_blur
        See the module docs.

    Returns
    -------
    (H, W) or (C, H, W) uint8
    """
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"edge map: image must be uint8, got {image.dtype}")
    thr8 = math.sqrt(64.0 * _check_threshold(threshold))
    kernel, gain = edge_kernel(float(sigma), ksize)
    pre_blur = _check_pre_blur(pre_blur)
    one = lambda grey: _edge_map_one(grey, thr8, kernel, gain, pre_blur)   # noqa: E731
    if image.ndim == 3 and image.shape[-1] == 3:
        return one(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY))
    if image.ndim == 2:
        return one(image)
    if image.ndim == 4 and image.shape[-1] == 3:
        return np.stack([one(cv2.cvtColor(im, cv2.COLOR_RGB2GRAY)) for im in image])
    raise ValueError(f"edge map: image must be (H, W, 3), (C, H, W, 3), (H, W) or (C, H, W)... "
                     f"got shape {image.shape}")


def silhouette_and_edges(image: np.ndarray, silhouette: np.ndarray, *, threshold: float = EDGE_THRESHOLD,
                         sigma: float = EDGE_SIGMA, ksize: int | None = None,
                         pre_blur: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Foreground map and edge map of one camera's frame (or of C cameras at once).

    Parameters
    ----------
    image : (H, W, 3) or (C, H, W, 3) uint8
        RGB image.
    silhouette : (H, W) or (C, H, W) bool
        Foreground mask (True = body); any non-zero value counts as True.
    threshold, sigma, ksize, pre_blur
        Edge-map parameters (see the module docs): binarisation threshold on
        ``gx^2 + gy^2`` (default 16), Gaussian sigma px (default 4), taps,
        Gaussian pre-smoothing of the grey image px (default 0: none).

    Returns
    -------
    sil : uint8, silhouette's shape
        255 on the foreground, 0 elsewhere.
    edges : uint8, silhouette's shape
        Edge map, ~255 on image edges, 0 more than ``ksize // 2 + 1`` px from any.

    Raises
    ------
    ValueError
        Shapes or dtypes that do not match.
    """
    image = np.asarray(image)
    silhouette = np.asarray(silhouette)
    if image.dtype != np.uint8 or image.ndim not in (3, 4) or image.shape[-1] != 3:
        raise ValueError(f"silhouette_and_edges: image must be uint8 (H, W, 3) or (C, H, W, 3), "
                         f"got {image.dtype} {image.shape}")
    if silhouette.shape != image.shape[:-1]:
        raise ValueError(f"silhouette_and_edges: silhouette shape {silhouette.shape} does not match "
                         f"image shape {image.shape}")
    sil = silhouette.astype(bool, copy=False).view(np.uint8) * np.uint8(255)    # 255 / 0
    return sil, edge_map(image, threshold=threshold, sigma=sigma, ksize=ksize, pre_blur=pre_blur)
