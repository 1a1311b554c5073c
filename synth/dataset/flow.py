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


def _distort(x: np.ndarray, y: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of normalised coordinates (x, y) through OpenCV's plumb_bob model (k1, k2,
    p1, p2, k3), the model synth.truth.project_distorted and cv2.projectPoints use."""
    k1, k2, p1, p2, k3 = (float(v) for v in intr.dist)
    fx, fy, cx, cy = intr.fx, intr.fy, intr.cx, intr.cy
    if not (k1 or k2 or p1 or p2 or k3):
        return fx * x + cx, fy * y + cy
    x2, y2 = x * x, y * y
    r2 = x2 + y2
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    if p1 or p2:
        xy2 = 2.0 * x * y
        xd = x * radial + p1 * xy2 + p2 * (r2 + 2.0 * x2)
        yd = y * radial + p1 * (r2 + 2.0 * y2) + p2 * xy2
    else:  # the simulator's lenses: radial only
        xd, yd = x * radial, y * radial
    return fx * xd + cx, fy * yd + cy


def flow_between(a: FlowInputs, b: FlowInputs, side: str) -> tuple[np.ndarray, np.ndarray]:
    """(flow HxWx2 float32 px, UNKNOWN_FLOW where none; visible HxW bool) of camera `side`
    from sample `a` to sample `b` (see the module)."""
    import cv2

    from synth.realism.warp import _RAYS  # undistort_normalised, cached by intrinsics

    ca, cb = a.capture["cameras"][side], b.capture["cameras"][side]
    ia, ib = camera_intrinsics(ca), camera_intrinsics(cb)
    d = a.depth_mm[side]
    ok = (d != _NO_DEPTH) & (d != _FAR)
    xu, yu = _RAYS.get(ia)
    # float64 throughout: points just in front of camera b magnify any rounding
    # (float32 put one 0.15 px off)
    z = d.astype(np.float64)
    z *= 1e-3
    p_a = np.empty((*d.shape, 3))  # camera a's frame, m
    np.multiply(xu, z, out=p_a[..., 0])
    np.multiply(yu, z, out=p_a[..., 1])
    p_a[..., 2] = z
    Ta, Tb = np.asarray(ca["T_world_cam"], float), np.asarray(cb["T_world_cam"], float)
    T_b_a = np.linalg.inv(Tb) @ Ta
    q = cv2.transform(p_a, T_b_a[:3, :])  # camera b's frame, m
    moved = ok & (a.instances[side] == INDEX_TARGET)
    if moved.any():  # the target's translation from a to b, in camera b's frame
        shift = np.asarray(b.capture["target"]["position_world_m"], float) - np.asarray(
            a.capture["target"]["position_world_m"], float
        )
        q[moved] += Tb[:3, :3].T @ shift
    zb = q[..., 2]
    front = ok & (zb > 1e-6)
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = _distort(q[..., 0] / zb, q[..., 1] / zb, ib)
    h, w = d.shape
    du = u - np.arange(w)[None, :]
    dv = v - np.arange(h)[:, None]
    good = front & np.isfinite(du) & np.isfinite(dv)
    flow = np.full((h, w, 2), UNKNOWN_FLOW, np.float32)
    flow[good, 0] = du[good]
    flow[good, 1] = dv[good]
    # seen in b: inside it, and b's depth at the nearest pixel is the point's
    visible = np.zeros((h, w), bool)
    ys, xs = np.nonzero(good)
    ub, vb = np.rint(u[ys, xs]), np.rint(v[ys, xs])
    inside = (ub >= 0) & (ub < ib.width) & (vb >= 0) & (vb < ib.height)
    ys, xs, ub, vb = ys[inside], xs[inside], ub[inside].astype(np.intp), vb[inside].astype(np.intp)
    db = b.depth_mm[side][vb, ub]
    zq = zb[ys, xs]
    seen_z = db.astype(np.float64) * 1e-3
    close = np.abs(seen_z - zq) <= VISIBLE_TOLERANCE * zq + VISIBLE_TOLERANCE_M
    seen = (db != _NO_DEPTH) & (db != _FAR) & close
    visible[ys[seen], xs[seen]] = True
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
