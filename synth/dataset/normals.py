"""Surface normals of a dataset image (``<camera>_normals.png``, with ``--normals``).

Each pixel holds the unit normal of the surface its centre sees, in the camera's optical
frame (OpenCV: x right, y down, z forward), at the frame's reference pose (capture.json's
``T_world_cam``), on the image's own pixel grid (through the lens and the warp exactly as
depth and instance ids are). A 16-bit RGB PNG: channel c (R = x, G = y, B = z) stores
round((n_c + 1) / 2 * 65535); (0, 0, 0) where no surface is seen (the sky), which no unit
normal encodes. Why a PNG: lossless, a quarter of float32's size after deflate, read by
any image library (cv2.imread gives B, G, R: reverse the channels), and a step of
3e-5 (0.002 deg) is far below any renderer's own error. `png16_to_normals` decodes.

Which normal: the renderer's shading normal of the mesh, smooth where the mesh is smooth
(the terrain, spheres, rocks) and the face's own across creases sharper than
synth.surface_normals.CREASE_DEG (box edges, cylinder rims). pyrender draws exactly that;
Blender's Cycles Normal pass also carries its materials' bump (sand ripples, floor grit).
"""

from __future__ import annotations

import numpy as np

_SCALE = 65535.0 / 2.0


def normals_to_png16(normals_cam: np.ndarray) -> np.ndarray:
    """HxWx3 float unit normals (0, 0, 0 where none) -> HxWx3 uint16 (see the module)."""
    n = np.asarray(normals_cam, np.float32)
    none = (n[..., 0] == 0) & (n[..., 1] == 0) & (n[..., 2] == 0)
    none |= ~np.isfinite(n).all(axis=-1)
    q = np.clip(n, -1.0, 1.0)
    q += np.float32(1.0)
    q *= np.float32(_SCALE)
    np.rint(q, out=q)
    q[none] = 0.0
    # a real normal never encodes as (0, 0, 0): that would need n = (-1, -1, -1)
    return q.astype(np.uint16)


def png16_to_normals(png: np.ndarray, bgr: bool = False) -> np.ndarray:
    """HxWx3 uint16 (R, G, B; `bgr` for cv2.imread's order) -> HxWx3 float32 normals,
    NaN where there is none."""
    a = np.asarray(png)
    if bgr:
        a = a[..., ::-1]
    n = a.astype(np.float32) / np.float32(_SCALE) - np.float32(1.0)
    n[~np.any(a != 0, axis=-1)] = np.nan
    return n
