"""A fast PNG decoder for the harness's own silhouettes, edge maps and images.

Why not ``cv2.imdecode``: on a 656 x 490 grey silhouette or edge map it takes
about 1.0-1.1 ms (one core, min of 5), of which zlib's inflate is only about
0.25 ms; the rest is libpng's row-by-row machinery.  With 8 such images per
frame of 4 cameras that is as much as the filter step itself.  Here the PNG
chunks are checked and joined in Python, the stream is inflated by zlib in one
call, and the row filters (none, sub, up, average, Paeth) are undone in one
compiled pass (numba): about 0.45 ms an image, all told.

What it accepts
---------------
8-bit grey (colour type 0), not interlaced, with ``IHDR``, ``IDAT`` and
``IEND`` chunks and any ancillary chunk but ``tRNS``: the silhouettes and edge
maps :func:`bpfsim.seqio.encode_png` writes.  Anything else (RGB, where this
pass is no faster than libpng's; palette, 16 bit, alpha, interlace, JPEG)
returns None from :func:`decode`, and the caller uses OpenCV.

Trust
-----
The output is only returned when every chunk's CRC-32 matches, the zlib
stream is whole (zlib checks its header and Adler-32), it inflates to exactly
``height x (1 + width x channels)`` bytes (never more is inflated: no zip
bomb), and every row has a known filter type.  Any failure returns None: the
caller falls back to OpenCV, which gives the error for a damaged file (or
decodes a valid file this decoder does not take), so the fast path changes
speed, never results (tested against OpenCV on every filter type and on
mutated files).  The compiled pass only indexes inside the row it works on.

Threads
-------
A reader thread decodes frames while the main thread tracks, so the decoding
must not need Python's interpreter lock (the GIL): every time a thread comes
back from C code to Python while the other thread runs Python, it may wait up to
the interpreter's switch interval (5 ms) for the lock.  Decoding each PNG through
``zlib.decompress`` and then the compiled pass costs several such returns per
image; with the main thread running the filter, a 3 ms frame took 10 ms.  So
:func:`decode_frame` does all the images of a frame in *one* compiled call that
never takes the GIL: zlib's own C ``uncompress`` is called from the compiled code
(the C library, ``libz``, through ``ctypes``; its address is passed as an
argument, so the compiled function can still be cached on disk), then the row
filters are undone.  Only the chunk walk above (a few microseconds an image) is
Python.  Where no ``libz`` can be loaded, the same checks run through Python's
``zlib`` module instead, image by image.

The compiled functions are cached on disk (``cache=True``; ``tools/setup.sh``
compiles them once).
"""

from __future__ import annotations

import ctypes
import struct
import sys
import zlib

import numpy as np
from numba import njit

__all__ = ["decode", "decode_frame", "SIGNATURE"]

#: the 8 bytes every PNG starts with
SIGNATURE = b"\x89PNG\r\n\x1a\n"

@njit(cache=True, nogil=True)
def _unfilter(raw, height, width, bpp, out):
    """Undo the PNG row filters of ``raw`` (height rows of 1 + width * bpp bytes) into ``out``
    (height * width * bpp bytes, flat).  Returns 0, or -1 for an unknown filter type.

    Sums are kept in local ints masked to 8 bits (PNG's arithmetic is modulo 256); the grey
    ``sub`` filter, the one OpenCV writes, runs on an accumulator, not on the output just stored.
    """
    stride = width * bpp
    for y in range(height):
        rr = raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)]
        f = raw[y * (stride + 1)]
        oo = out[y * stride:(y + 1) * stride]
        up = out[(y - 1) * stride:y * stride] if y > 0 else out[0:0]
        if f == 0 or (f == 2 and y == 0):
            for x in range(stride):
                oo[x] = rr[x]
        elif f == 1:
            if bpp == 1:
                acc = 0
                for x in range(stride):
                    acc = (acc + rr[x]) & 255
                    oo[x] = acc
            else:
                for x in range(bpp):
                    oo[x] = rr[x]
                for x in range(bpp, stride):
                    oo[x] = (rr[x] + oo[x - bpp]) & 255
        elif f == 2:
            for x in range(stride):
                oo[x] = (rr[x] + up[x]) & 255
        elif f == 3:
            for x in range(stride):
                a = oo[x - bpp] if x >= bpp else 0
                b = up[x] if y > 0 else 0
                oo[x] = (rr[x] + ((a + b) >> 1)) & 255
        elif f == 4:
            for x in range(stride):
                a = np.int64(oo[x - bpp]) if x >= bpp else 0
                b = np.int64(up[x]) if y > 0 else 0
                c = np.int64(up[x - bpp]) if (y > 0 and x >= bpp) else 0
                pa = abs(b - c)
                pb = abs(a - c)
                pc = abs(a + b - 2 * c)
                if pa <= pb and pa <= pc:
                    pr = a
                elif pb <= pc:
                    pr = b
                else:
                    pr = c
                oo[x] = (rr[x] + pr) & 255
        else:
            return -1
    return 0


def _chunks(data: bytes):
    """``(width, height, zlib stream)`` of a PNG this decoder takes, else None."""
    if len(data) < 8 + 25 or data[:8] != SIGNATURE:
        return None
    pos, n = 8, len(data)
    ihdr, idat = None, []
    while pos + 12 <= n:
        length, ctype = struct.unpack_from(">I4s", data, pos)
        end = pos + 8 + length
        if end + 4 > n:
            return None
        if zlib.crc32(data[pos + 4:end]) != struct.unpack_from(">I", data, end)[0]:
            return None
        body = data[pos + 8:end]
        if ctype == b"IHDR":
            if ihdr is not None or length != 13:
                return None
            ihdr = struct.unpack(">IIBBBBB", body)
        elif ctype == b"IDAT":
            if ihdr is None:
                return None
            idat.append(body)
        elif ctype == b"IEND":
            break
        elif ctype == b"tRNS" or not ctype[:1].islower():      # transparency, or an unknown critical chunk
            return None
        pos = end + 4
    else:
        return None                                             # no IEND
    if ihdr is None or not idat:
        return None
    width, height, depth, colour, method, filt, interlace = ihdr
    if depth != 8 or colour != 0 or method or filt or interlace or not (0 < width and 0 < height):
        return None
    if width * height > 1 << 28:
        return None
    return width, height, b"".join(idat)


def _load_uncompress():
    """zlib's ``uncompress(dest, destLen*, source, sourceLen)`` from the C library, or None."""
    names = ("libz.dylib",) if sys.platform == "darwin" else ("zlib1.dll",) if sys.platform == "win32" else ("libz.so.1",)
    for name in names:
        try:
            fn = ctypes.CDLL(name).uncompress
        except (OSError, AttributeError):
            continue
        fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_ulong]
        fn.restype = ctypes.c_int
        return fn
    return None


#: zlib's C ``uncompress``, called from compiled code (None: no libz, Python's zlib instead)
_UNCOMPRESS = _load_uncompress()


@njit(cache=True, nogil=True)
def _inflate_unfilter(uncompress, streams, starts, ends, height, width, out, raw, status):
    """Inflate ``streams[starts[i]:ends[i]]`` and undo its row filters into ``out[i]`` (flat), for every
    ``i`` whose ``status[i]`` is 0; sets ``status[i]`` to 1 when the stream does not inflate to exactly
    ``height x (1 + width)`` bytes (zlib checks its header and Adler-32) or a row has an unknown filter.
    ``out[i]`` is only written when the image passed those checks.  ``raw`` is scratch of one byte more
    than an inflated image: more is never inflated (no zip bomb)."""
    size = height * (width + 1)
    got = np.empty(1, np.uint64)
    for i in range(starts.size):
        if status[i] != 0:
            continue
        got[0] = raw.size
        n = ends[i] - starts[i]
        src = streams[starts[i]:ends[i]] if n > 0 else streams[0:0]
        if n <= 0 or uncompress(raw.ctypes.data, got.ctypes.data, src.ctypes.data, n) != 0 or got[0] != size:
            status[i] = 1
            continue
        for y in range(height):
            if raw[y * (width + 1)] > 4:
                status[i] = 1
        if status[i] == 0 and _unfilter(raw, height, width, 1, out[i]) != 0:
            status[i] = 1


def _inflate_python(stream: bytes, height: int, width: int) -> np.ndarray | None:
    """The inflated rows of ``stream`` checked as :func:`_inflate_unfilter` does, by Python's zlib."""
    size = height * (width + 1)
    try:
        z = zlib.decompressobj()
        raw = z.decompress(stream, size + 1)        # at most one byte more than the image: no zip bomb
    except zlib.error:
        return None
    if len(raw) != size or not z.eof:               # eof: the stream ended and its Adler-32 matched
        return None
    raw = np.frombuffer(raw, np.uint8)
    if raw[::width + 1].max() > 4:                  # an unknown row filter: checked before out is written
        return None
    return raw


def decode_frame(datas, out: np.ndarray) -> np.ndarray:
    """Decode the grey PNGs ``datas`` (N of them) into ``out`` (N, H, W) uint8, C-contiguous.

    Returns a (N,) bool array: True where image ``i`` was decoded into ``out[i]``;
    False where it is not a PNG this decoder takes, has another size than
    ``(H, W)``, or does not check out -- then ``out[i]`` is untouched and the
    caller decodes it by OpenCV (which gives the error for a damaged file).  All
    the images are inflated and unfiltered in one compiled call that runs
    without the GIL (see the module docs).
    """
    N = out.shape[0] if out.ndim == 3 else -1
    if out.ndim != 3 or out.dtype != np.uint8 or not out.flags.c_contiguous or not out.flags.writeable:
        raise ValueError("decode_frame: out must be a writeable, C-contiguous uint8 (N, H, W) array")
    if len(datas) != N:
        raise ValueError(f"decode_frame: {len(datas)} PNGs for {N} images")
    return _decode_chunks([_chunks(bytes(d)) for d in datas], out)


def _decode_chunks(gots, out: np.ndarray) -> np.ndarray:
    """:func:`decode_frame` of images whose chunks :func:`_chunks` has walked already (None: not taken)."""
    N, H, W = out.shape
    status = np.zeros(N, np.int64)
    parts, starts, ends, pos = [], np.zeros(N, np.int64), np.zeros(N, np.int64), 0
    for i, got in enumerate(gots):
        if got is None or got[:2] != (W, H) or W * H == 0:
            status[i] = 1
            continue
        parts.append(got[2])
        starts[i], pos = pos, pos + len(got[2])
        ends[i] = pos
    flat = out.reshape(N, H * W)
    if _UNCOMPRESS is not None:
        if (status == 0).any():
            streams = np.frombuffer(b"".join(parts), np.uint8)
            _inflate_unfilter(_UNCOMPRESS, streams, starts, ends, H, W, flat,
                              np.empty(H * (W + 1) + 1, np.uint8), status)
        return status == 0
    stream = b"".join(parts)
    for i in np.flatnonzero(status == 0):
        raw = _inflate_python(stream[starts[i]:ends[i]], H, W)
        if raw is None or _unfilter(raw, H, W, 1, flat[i]) != 0:
            status[i] = 1
    return status == 0


def decode(data: bytes, out: np.ndarray | None = None) -> np.ndarray | None:
    """Decode PNG ``data`` (8-bit grey; see the module docs) into ``out`` or a new array.

    Returns the ``(H, W)`` uint8 image, or None when the data is not a PNG this
    decoder takes or does not check out (CRC, Adler-32, size, filter type): then
    the caller uses OpenCV.  ``out`` must have the image's shape, be uint8,
    C-contiguous and writeable, else None is returned too; ``out`` is only
    written when the decode succeeds.
    """
    got = _chunks(bytes(data))
    if got is None:
        return None
    width, height, _ = got
    if out is not None and (out.shape != (height, width) or out.dtype != np.uint8 or not out.flags.c_contiguous
                            or not out.flags.writeable):
        return None
    img = np.empty((height, width), np.uint8) if out is None else out
    return img if _decode_chunks([got], img.reshape(1, height, width))[0] else None
