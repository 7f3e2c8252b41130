"""The fast grey-PNG decoder (bpfsim/png.py) decodes exactly what OpenCV decodes: every row
filter, every kind of deflate block, odd sizes; it turns down what it does not take (colour,
16 bit, interlace, transparency, damage) so that ``decode_png`` falls back to OpenCV, and a
damaged PNG never decodes to anything OpenCV would not give."""

from __future__ import annotations

import struct
import zlib

import cv2
import numpy as np
import pytest

from bpfsim import png
from bpfsim.seqio import decode_png, encode_png


def _chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def _png(a: np.ndarray, filt: int, level: int = 6, strategy: int = zlib.Z_DEFAULT_STRATEGY, rng=None,
         colour: int = 0, depth: int = 8, interlace: int = 0, extra: bytes = b"") -> bytes:
    """A grey PNG of ``a`` (H, W) uint8 written by hand: row filter ``filt`` (-1: a random one per row)."""
    H, W = a.shape
    rows, prev = [], np.zeros(W, int)
    for y in range(H):
        f = int(rng.integers(0, 5)) if filt < 0 else filt
        cur = a[y].astype(int)
        left = np.concatenate([[0], cur[:-1]])
        ul = np.concatenate([[0], prev[:-1]])
        if f == 0:
            r = cur
        elif f == 1:
            r = cur - left
        elif f == 2:
            r = cur - prev
        elif f == 3:
            r = cur - ((left + prev) >> 1)
        else:
            pa, pb, pc = np.abs(prev - ul), np.abs(left - ul), np.abs(left + prev - 2 * ul)
            r = cur - np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, prev, ul))
        rows.append(bytes([f]) + (r & 255).astype(np.uint8).tobytes())
        prev = cur
    co = zlib.compressobj(level, zlib.DEFLATED, 15, 8, strategy)
    z = co.compress(b"".join(rows)) + co.flush()
    ihdr = struct.pack(">IIBBBBB", W, H, depth, colour, 0, 0, interlace)
    return png.SIGNATURE + _chunk(b"IHDR", ihdr) + extra + _chunk(b"IDAT", z) + _chunk(b"IEND", b"")


def _cv2(data: bytes):
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)


@pytest.mark.parametrize("filt", [-1, 0, 1, 2, 3, 4])
def test_every_row_filter_and_block_kind_decodes_as_opencv_does(filt):
    rng = np.random.default_rng(filt + 10)
    for trial in range(12):
        H, W = int(rng.integers(1, 30)), int(rng.integers(1, 30))
        a = (rng.integers(0, 256, (H, W)) if trial % 2 else rng.integers(0, 3, (H, W)) * 120).astype(np.uint8)
        for level, strategy in ((0, 0), (1, zlib.Z_FIXED), (6, 0), (9, zlib.Z_RLE), (6, zlib.Z_HUFFMAN_ONLY)):
            data = _png(a, filt, level, strategy, rng)
            got = png.decode(data)
            assert got is not None and np.array_equal(got, a) and np.array_equal(_cv2(data), a)


def test_the_harness_own_pngs_decode_into_a_given_array():
    rng = np.random.default_rng(0)
    a = np.zeros((490, 656), np.uint8)
    a[100:300, 200:260] = 255
    b = np.clip(rng.normal(128, 60, (490, 656)), 0, 255).astype(np.uint8)
    for img in (a, b):
        out = np.full_like(img, 7)
        assert png.decode(encode_png(img), out) is out and np.array_equal(out, img)
    wrong = np.zeros((10, 10), np.uint8)
    assert png.decode(encode_png(a), wrong) is None and not wrong.any()       # shape mismatch: untouched


def test_what_it_does_not_take_goes_to_opencv():
    rng = np.random.default_rng(1)
    grey = rng.integers(0, 256, (9, 11)).astype(np.uint8)
    rgb = rng.integers(0, 256, (9, 11, 3)).astype(np.uint8)
    trns = _png(grey, 0, extra=_chunk(b"tRNS", b"\x00\x07"))
    for data in (encode_png(rgb), trns, b"not a png at all", encode_png(grey)[:-20],
                 cv2.imencode(".jpg", grey)[1].tobytes()):
        assert png.decode(data) is None
    assert np.array_equal(decode_png(encode_png(rgb)), rgb)                   # RGB back, through OpenCV
    with pytest.raises(ValueError, match="not a decodable PNG"):
        decode_png(b"not a png at all")


def test_a_damaged_png_is_never_decoded_into_something_else():
    rng = np.random.default_rng(2)
    a = np.zeros((60, 80), np.uint8)
    a[10:40, 20:50] = 255
    base = encode_png(a)
    taken = 0
    for k in range(1500):
        b = bytearray(base)
        for _ in range(int(rng.integers(1, 4))):
            b[int(rng.integers(0, len(b)))] = int(rng.integers(0, 256))
        if k % 4 == 0:
            b = b[:int(rng.integers(0, len(b)))]
        got = png.decode(bytes(b))
        if got is not None:                 # only when every check passed: OpenCV agrees
            taken += 1
            assert np.array_equal(got, _cv2(bytes(b)))
    assert taken < 50                       # damage is almost always caught (CRCs)


def _frame_pngs(rng, H=490, W=656):
    """Grey images like a frame's silhouettes and edge maps, and their PNGs as the harness writes them."""
    imgs = []
    for k in range(4):
        a = np.zeros((H, W), np.uint8)
        a[50 + 20 * k:300, 100 + 30 * k:200 + 40 * k] = 255
        imgs.append(a)
        imgs.append(np.clip(rng.normal(100, 50, (H, W)), 0, 255).astype(np.uint8))
    return imgs, [encode_png(a) for a in imgs]


@pytest.fixture(params=["libz", "python-zlib"])
def inflater(request, monkeypatch):
    """Both ways of inflating: zlib's C uncompress from compiled code, and Python's zlib module
    (used where no libz can be loaded)."""
    if request.param == "libz":
        assert png._UNCOMPRESS is not None, "libz should load on this machine"
    else:
        monkeypatch.setattr(png, "_UNCOMPRESS", None)
    return request.param


def test_a_whole_frame_decodes_in_one_call_as_opencv_decodes_it(inflater):
    imgs, datas = _frame_pngs(np.random.default_rng(3))
    out = np.full((len(imgs), 490, 656), 7, np.uint8)
    ok = png.decode_frame(datas, out)
    assert ok.all()
    for a, b, d in zip(out, imgs, datas):
        assert np.array_equal(a, b) and np.array_equal(a, _cv2(d))


def test_a_frame_with_bad_images_decodes_the_good_ones_and_leaves_the_rest_untouched(inflater):
    rng = np.random.default_rng(4)
    imgs, datas = _frame_pngs(rng)
    damaged = bytearray(datas[1])
    k = len(damaged) - 30                     # inside the compressed data, and its CRC fixed: only zlib can tell
    damaged[k] ^= 0x5A
    body_end = len(damaged) - 12 - 4          # IDAT's CRC sits before the 12-byte IEND chunk
    start = damaged.rfind(b"IDAT", 0, k)
    damaged[body_end:body_end + 4] = struct.pack(">I", zlib.crc32(bytes(damaged[start:body_end])))
    wrong_size = encode_png(np.zeros((10, 10), np.uint8))
    rgb = encode_png(rng.integers(0, 256, (490, 656, 3)).astype(np.uint8))
    datas[1], datas[4], datas[6] = bytes(damaged), wrong_size, rgb
    out = np.full((len(imgs), 490, 656), 7, np.uint8)
    ok = png.decode_frame(datas, out)
    assert ok.tolist() == [True, False, True, True, False, True, False, True]
    for i in range(len(imgs)):
        assert np.array_equal(out[i], imgs[i]) if ok[i] else (out[i] == 7).all()
    with pytest.raises(ValueError):
        png.decode_frame(datas[:3], out)
