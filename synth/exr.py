"""A small numpy reader for *uncompressed* scanline OpenEXR files, single- or multi-part.

Blender's bpy module cannot hand a render's passes to Python in background mode (the
compositor's Viewer node is disabled headless and ``Render Result`` has no pixels), so the
Blender backend writes a multilayer EXR with no compression to a RAM disk and reads it back
here: the file is a header and rows of raw floats, so reading it is a few array views.

Only what that needs is supported: scanline parts, compression NONE, channels of type HALF
or FLOAT (UINT too). Anything else raises ``ExrError`` naming what was found.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

_MAGIC = 20000630
_MULTIPART = 0x1000
_TILED = 0x200
_NONIMAGE = 0x800
_PIXEL_DTYPES = {0: np.dtype("<u4"), 1: np.dtype("<f2"), 2: np.dtype("<f4")}


class ExrError(ValueError):
    """The file is not an EXR this reader can read; the message says why."""


def _cstr(buf: bytes, pos: int) -> tuple[str, int]:
    end = buf.index(b"\0", pos)
    return buf[pos:end].decode("latin-1"), end + 1


def _read_header(buf: bytes, pos: int) -> tuple[dict, int]:
    """Attributes of one header from `pos` to its terminating null byte."""
    attrs: dict = {}
    while buf[pos] != 0:
        name, pos = _cstr(buf, pos)
        typ, pos = _cstr(buf, pos)
        (size,) = struct.unpack_from("<i", buf, pos)
        pos += 4
        value = buf[pos : pos + size]
        pos += size
        if typ == "chlist":
            chans, p = [], 0
            while value[p] != 0:
                cname, p = _cstr(value, p)
                ptype, _plin, xs, ys = struct.unpack_from("<iB3xii", value, p)
                p += 16
                chans.append((cname, ptype, xs, ys))
            attrs[name] = chans
        elif typ == "box2i":
            attrs[name] = struct.unpack("<4i", value)
        elif typ == "compression":
            attrs[name] = value[0]
        elif typ == "int":
            attrs[name] = struct.unpack("<i", value)[0]
        elif typ == "string":
            attrs[name] = value.decode("latin-1")
    return attrs, pos + 1


def read_exr(path: str | Path) -> dict[str, np.ndarray]:
    """Every channel of an uncompressed scanline EXR as an HxW array, by full channel name
    (e.g. ``"ViewLayer.Depth.Z"``). Row 0 is the top of the image."""
    buf = Path(path).read_bytes()
    magic, flags = struct.unpack_from("<ii", buf, 0)
    if magic != _MAGIC:
        raise ExrError(f"{path}: not an OpenEXR file (magic {magic})")
    if flags & (_TILED | _NONIMAGE):
        raise ExrError(f"{path}: tiled or deep EXR (flags 0x{flags:x}); write scanline images")
    multipart = bool(flags & _MULTIPART)
    pos, headers = 8, []
    while True:
        header, pos = _read_header(buf, pos)
        headers.append(header)
        if not multipart or buf[pos] == 0:
            break
    if multipart:
        pos += 1  # the empty header that ends the list
    out: dict[str, np.ndarray] = {}
    for h in headers:
        x0, y0, x1, y1 = h["dataWindow"]
        width, height = x1 - x0 + 1, y1 - y0 + 1
        if h.get("compression", 0) != 0:
            raise ExrError(f"{path}: compression {h.get('compression')}; write with codec NONE")
        nchunks = h.get("chunkCount", height)
        offsets = np.frombuffer(buf, dtype="<u8", count=nchunks, offset=pos)
        pos += 8 * nchunks
        chans = h["channels"]
        if any(c[2] != 1 or c[3] != 1 for c in chans):
            raise ExrError(f"{path}: subsampled channels are not supported")
        dtypes = [_PIXEL_DTYPES[c[1]] for c in chans]
        row_bytes = sum(d.itemsize for d in dtypes) * width
        lead = 12 if multipart else 8  # [part number] y, byte count
        step = lead + row_bytes
        order = np.argsort(offsets)
        if np.all(np.diff(offsets[order].astype(np.int64)) == step):
            start = int(offsets[order[0]])
            block = np.frombuffer(buf, np.uint8, count=step * height, offset=start)
            block = block.reshape(height, step)
            ys = block[:, lead - 8 : lead - 4].copy().view("<i4").ravel() - y0
            rows = np.empty((height, row_bytes), np.uint8)
            rows[ys] = block[:, lead:]
        else:
            rows = np.empty((height, row_bytes), np.uint8)
            for off in offsets:
                (y,) = struct.unpack_from("<i", buf, int(off) + lead - 8)
                rows[y - y0] = np.frombuffer(buf, np.uint8, row_bytes, int(off) + lead)
        col = 0
        for (name, _t, _xs, _ys), dt in zip(chans, dtypes, strict=True):
            nbytes = dt.itemsize * width
            out[name] = rows[:, col : col + nbytes].copy().view(dt).reshape(height, width)
            col += nbytes
    return out
