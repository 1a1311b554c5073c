"""Fast PNG encoders for a dataset's images: 8-bit RGB camera frames, 8-bit labels (masks,
instance and semantic ids) and 16-bit depth. Any PNG reader decodes them; the same image
gives the same bytes (with the pinned zlib-ng).

Each picks PNG's row filter and deflate settings for what it stores, and deflates with
zlib-ng (the same deflate format as zlib, about twice as fast), where OpenCV's encoder
tries libpng's adaptive filters on every row:

- RGB camera frames: the "Sub" filter (each byte minus the same channel of the pixel to
  its left), Huffman coding only (level 1, Z_HUFFMAN_ONLY): sensor noise leaves LZ77
  matches little to find. zlib-ng's Huffman-only output is byte for byte zlib's (checked on
  every frame of a 24-frame set, and by the tests). 640x480: 3.4 ms and 283 kB, against
  6.9 ms with zlib and 11.7 ms and 288 kB with cv2.imencode (measured).
- labels (mostly constant runs of a few values): no filter, run-length matching only
  (level 1, Z_RLE): 640x480, 0.08 ms and 1.5 kB against cv2.imencode's 0.55 ms and 1.8 kB.
- 16-bit depth (smooth, big-endian in PNG): the "Sub" filter, level 1: 640x480, 0.2-1.7 ms
  and 14-160 kB, against cv2.imencode's 1.4-5.2 ms and 10-200 kB (measured on 12 views).
"""

from __future__ import annotations

import struct
import zlib

import numpy as np
from zlib_ng import zlib_ng

_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_SUB = 1


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _png(rows: np.ndarray, w: int, h: int, bits: int, colour: int, level: int, strategy: int):
    z = zlib_ng.compressobj(level, zlib_ng.DEFLATED, 15, 9, strategy)
    idat = z.compress(rows) + z.flush()
    ihdr = struct.pack(">IIBBBBB", w, h, bits, colour, 0, 0, 0)  # no interlace
    return _SIGNATURE + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")


def _sub_rows(a: np.ndarray, bpp: int) -> np.ndarray:
    """Rows of bytes `a` (H x W*bpp) filtered with "Sub" (filter byte first)."""
    h, n = a.shape
    rows = np.empty((h, n + 1), np.uint8)
    rows[:, 0] = _SUB
    rows[:, 1 : bpp + 1] = a[:, :bpp]
    np.subtract(a[:, bpp:], a[:, :-bpp], out=rows[:, bpp + 1 :])  # modulo 256, as PNG defines
    return rows


def encode_png_rgb8(img: np.ndarray) -> bytes:
    """PNG bytes of an HxWx3 uint8 RGB image."""
    a = np.asarray(img)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3 or 0 in a.shape:
        raise ValueError(f"need an HxWx3 uint8 RGB image, got {a.dtype} of shape {a.shape}")
    h, w, c = a.shape
    rows = _sub_rows(np.ascontiguousarray(a).reshape(h, w * c), c)
    return _png(rows, w, h, 8, 2, 1, zlib_ng.Z_HUFFMAN_ONLY)  # 8-bit truecolour


def encode_png_labels8(img: np.ndarray) -> bytes:
    """PNG bytes of an HxW uint8 image of labels (8-bit greyscale)."""
    a = np.asarray(img)
    if a.dtype != np.uint8 or a.ndim != 2 or 0 in a.shape:
        raise ValueError(f"need an HxW uint8 image, got {a.dtype} of shape {a.shape}")
    h, w = a.shape
    rows = np.empty((h, w + 1), np.uint8)
    rows[:, 0] = 0  # filter type None
    rows[:, 1:] = a
    return _png(rows, w, h, 8, 0, 1, zlib_ng.Z_RLE)


def encode_png_gray16(img: np.ndarray) -> bytes:
    """PNG bytes of an HxW uint16 image (16-bit greyscale, e.g. depth in mm)."""
    a = np.asarray(img)
    if a.dtype != np.uint16 or a.ndim != 2 or 0 in a.shape:
        raise ValueError(f"need an HxW uint16 image, got {a.dtype} of shape {a.shape}")
    h, w = a.shape
    be = a.astype(">u2").view(np.uint8).reshape(h, 2 * w)  # PNG stores samples big-endian
    return _png(_sub_rows(be, 2), w, h, 16, 0, 1, zlib_ng.Z_DEFAULT_STRATEGY)


def encode_png_rgb16(img: np.ndarray) -> bytes:
    """PNG bytes of an HxWx3 uint16 image (16-bit truecolour, channels in R, G, B order:
    e.g. surface normals, synth.dataset.normals), "Sub" filtered, deflate level 1."""
    a = np.asarray(img)
    if a.dtype != np.uint16 or a.ndim != 3 or a.shape[2] != 3 or 0 in a.shape:
        raise ValueError(f"need an HxWx3 uint16 image, got {a.dtype} of shape {a.shape}")
    h, w, _ = a.shape
    be = a.astype(">u2").view(np.uint8).reshape(h, 6 * w)  # samples big-endian, R G B
    return _png(_sub_rows(be, 6), w, h, 16, 2, 1, zlib_ng.Z_DEFAULT_STRATEGY)
