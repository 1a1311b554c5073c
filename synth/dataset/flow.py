"""Optical flow between consecutive samples of a sequence (``chameleon dataset --flow``).

A *sequence* is the samples of one scene variant (synth.dataset.sequence_mcap): views of
one static world (terrain, rocks, distractors) from another robot pose, neck, pan, tilt
and zoom, with the target moved (it only translates). For camera C of sample k:

- ``C_flow_forward.flo``: where each pixel's surface point appears in camera C of sample
  k + 1, minus the pixel (u, v) (OpenCV pixels: x right, y down, px); absent in the
  variant's last sample;
- ``C_flow_backward.flo``: the same towards sample k - 1; absent in the variant's first;
- ``C_flow_forward_visible.png`` / ``C_flow_backward_visible.png``: 8-bit, 255 where that
  point is seen in the other image (in front of it, inside it, and its depth there within
  `VISIBLE_TOLERANCE` of the point's), 0 where it is hidden, out of view or no surface.

Computed from geometry alone, never the images: pixel (u, v) of sample k with depth z
(the ``C_depth.png`` millimetres, so that a set read back from disk gives the same bytes)
is the point z (x_u, y_u, 1) in the camera frame, (x_u, y_u) its undistorted normalised
coordinates (synth.realism.warp.undistort_normalised: the inverse of the true lens), taken
into the world with the true ``T_world_cam`` (capture.json), moved by the target's
translation when its instance id is the target's, and projected into the other camera
with its true pose and lens (OpenCV's plumb_bob). Depth 0 (no surface) or 65535 (65.535 m
or farther, unknown) gives no flow. What it leaves out: the rolling shutter's row times
(each frame is taken at its reference pose, as its depth is).

Format: Middlebury ``.flo`` (the optical-flow benchmarks' format, which
``cv2.readOpticalFlow`` reads): the float32 tag 202021.25 ("PIEH"), int32 width and
height, then float32 (du, dv) per pixel, rows top first, little-endian; unknown flow is
`UNKNOWN_FLOW` (1e10, Middlebury's "> 1e9 is unknown").
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hw.optics import Intrinsics
from synth.compiled import INDEX_TARGET

UNKNOWN_FLOW = np.float32(1e10)
FLO_TAG = 202021.25
#: a point counts as seen in the other image where that image's depth at the point's
#: nearest pixel is within this fraction of the point's depth (plus 2 cm)
VISIBLE_TOLERANCE = 0.01
VISIBLE_TOLERANCE_M = 0.02
#: depth PNG values that carry no depth
_NO_DEPTH, _FAR = 0, 65535


@dataclass(frozen=True)
class FlowInputs:
    """What flow needs of one sample: its capture.json document and, by camera, the depth
    PNG's millimetres (HxW uint16) and instance ids (HxW uint8), exactly as on disk."""

    index: int
    capture: dict
    depth_mm: dict[str, np.ndarray]
    instances: dict[str, np.ndarray]

    @classmethod
    def from_blobs(cls, index: int, capture_json: bytes, depth_mm, instances) -> FlowInputs:
        return cls(index, json.loads(capture_json), dict(depth_mm), dict(instances))

    @classmethod
    def from_disk(cls, index: int, sdir: Path) -> FlowInputs:
        import cv2

        cap = (sdir / "capture.json").read_bytes()
        sides = list(json.loads(cap)["cameras"])
        read = lambda name: cv2.imread(str(sdir / name), cv2.IMREAD_UNCHANGED)  # noqa: E731
        depth = {s: read(f"{s}_depth.png") for s in sides}
        inst = {s: read(f"{s}_instances.png") for s in sides}
        return cls.from_blobs(index, cap, depth, inst)


def camera_intrinsics(cam: dict) -> Intrinsics:
    """The true intrinsics of a capture.json camera record."""
    K = cam["K"]
    return Intrinsics(
        width=int(cam["width"]),
        height=int(cam["height"]),
        fx=float(K[0][0]),
        fy=float(K[1][1]),
        cx=float(K[0][2]),
        cy=float(K[1][2]),
        focal_mm=float(cam["focal_mm"]),
        pixel_m=float(cam["pixel_size_m"]),
        dist=tuple(float(v) for v in cam["dist"]),
    )


def _project(points_cam: np.ndarray, intr: Intrinsics) -> np.ndarray:
    from synth.truth import project_distorted

    return project_distorted(points_cam, intr)


def flow_between(a: FlowInputs, b: FlowInputs, side: str) -> tuple[np.ndarray, np.ndarray]:
    """(flow HxWx2 float32 px, UNKNOWN_FLOW where none; visible HxW bool) of camera `side`
    from sample `a` to sample `b` (see the module)."""
    from synth.realism.warp import undistort_normalised

    ca, cb = a.capture["cameras"][side], b.capture["cameras"][side]
    ia, ib = camera_intrinsics(ca), camera_intrinsics(cb)
    d = a.depth_mm[side]
    h, w = d.shape
    flow = np.full((h, w, 2), UNKNOWN_FLOW, np.float32)
    visible = np.zeros((h, w), bool)
    ok = (d != _NO_DEPTH) & (d != _FAR)
    if not ok.any():
        return flow, visible
    xu, yu = undistort_normalised(ia)
    vs, us = np.nonzero(ok)
    z = d[vs, us].astype(np.float64) / 1000.0
    p_cam = np.stack([xu[vs, us] * z, yu[vs, us] * z, z], axis=1)
    Ta, Tb = np.asarray(ca["T_world_cam"], float), np.asarray(cb["T_world_cam"], float)
    p_world = p_cam @ Ta[:3, :3].T + Ta[:3, 3]
    moved = a.instances[side][vs, us] == INDEX_TARGET
    if moved.any():
        shift = np.asarray(b.capture["target"]["position_world_m"], float) - np.asarray(
            a.capture["target"]["position_world_m"], float
        )
        p_world[moved] += shift
    q = (p_world - Tb[:3, 3]) @ Tb[:3, :3]  # R^T (p - t) for each row
    front = q[:, 2] > 1e-6
    uv = np.full((len(q), 2), np.nan)
    uv[front] = _project(q[front], ib)
    du, dv = uv[:, 0] - us, uv[:, 1] - vs
    good = front & np.isfinite(du) & np.isfinite(dv)
    flow[vs[good], us[good], 0] = du[good]
    flow[vs[good], us[good], 1] = dv[good]
    # seen in b: inside it, and b's depth at the nearest pixel is the point's
    ub, vb = np.rint(uv[:, 0]), np.rint(uv[:, 1])
    inside = good & (ub >= 0) & (ub < ib.width) & (vb >= 0) & (vb < ib.height)
    db = b.depth_mm[side]
    k = np.flatnonzero(inside)
    zb = db[vb[k].astype(np.intp), ub[k].astype(np.intp)].astype(np.float64) / 1000.0
    has = (zb > 0) & (zb < _FAR / 1000.0)
    close = np.abs(zb - q[k, 2]) <= VISIBLE_TOLERANCE * q[k, 2] + VISIBLE_TOLERANCE_M
    seen = k[has & close]
    visible[vs[seen], us[seen]] = True
    return flow, visible


def encode_flo(flow: np.ndarray) -> bytes:
    """Middlebury .flo bytes of an HxWx2 float32 flow."""
    f = np.ascontiguousarray(flow, dtype="<f4")
    h, w = f.shape[:2]
    return struct.pack("<fii", FLO_TAG, w, h) + f.tobytes()


def decode_flo(data: bytes) -> np.ndarray:
    """HxWx2 float32 flow of .flo bytes (unknown stays UNKNOWN_FLOW)."""
    tag, w, h = struct.unpack("<fii", data[:12])
    if tag != FLO_TAG:
        raise ValueError(f"not a .flo file (tag {tag!r})")
    return np.frombuffer(data, "<f4", count=2 * w * h, offset=12).reshape(h, w, 2).copy()
