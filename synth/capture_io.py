"""Capture directories on disk: images, masks, depth and ``capture.json``.

One capture is one exposure of both cameras. Files (see docs/formats/capture.md):
``left.png``/``right.png`` (8-bit RGB), ``left_mask.png``/``right_mask.png`` (the target's
pixels, 255; none set in a scene without a target, whose capture.json has ``"target": null``
and per camera a target entry with ``"present": false``), ``left_depth.png``/
``right_depth.png`` (16-bit millimetres along the optical axis; 0 = no surface, 65535 =
65.535 m or farther) and ``capture.json``. Files are written to a temporary name and moved
into place, so a crash never leaves a half-written file, and a capture directory either
gets every file or none.
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from hw.atomic_io import nonfinite_paths, stage_bytes
from hw.interface import Frame, JointState
from hw.optics import Intrinsics
from synth.ground_truth import FrameTruth, TargetTruth

SCHEMA = "chameleon.capture/1"


class CaptureError(ValueError):
    """A capture directory is missing files or has a malformed capture.json."""


@dataclass
class Capture:
    """A capture read back: the header (scene, backend, seed, ...), frames by camera (what
    the rig reported) and, where the capture has it and it was asked for, truth by camera."""

    header: dict[str, Any]
    frames: dict[str, Frame]
    truths: dict[str, FrameTruth] = field(default_factory=dict)


def _truth_json(t: TargetTruth) -> dict[str, Any]:
    """A camera's `target` entry; in a scene without a target `present` is false and the
    bearing, range, centre and box are null (there is no target to place)."""
    if not t.present:
        return {
            "present": False,
            "visible": False,
            "visible_fraction": 0.0,
            "center_px": None,
            "bbox_px": None,
            "bearing_deg": None,
            "range_m": None,
        }
    return {
        "visible": t.visible,
        "visible_fraction": t.visible_fraction,
        "center_px": list(t.center_px) if t.center_px is not None else None,
        "bbox_px": list(t.bbox_px) if t.bbox_px is not None else None,
        "bearing_deg": {
            "azimuth": math.degrees(t.azimuth_rad),
            "elevation": math.degrees(t.elevation_rad),
        },
        "range_m": t.range_m,
    }


def _truth_from_json(d: dict[str, Any]) -> TargetTruth:
    if not d.get("present", True):
        return TargetTruth.absent()
    return TargetTruth(
        visible=bool(d["visible"]),
        center_px=tuple(d["center_px"]) if d["center_px"] is not None else None,
        bbox_px=tuple(d["bbox_px"]) if d["bbox_px"] is not None else None,
        azimuth_rad=math.radians(d["bearing_deg"]["azimuth"]),
        elevation_rad=math.radians(d["bearing_deg"]["elevation"]),
        range_m=float(d["range_m"]),
        visible_fraction=float(d.get("visible_fraction", 1.0)),
    )


def depth_to_png16(depth_m: np.ndarray) -> np.ndarray:
    """Metres (inf = nothing) -> uint16 millimetres (0 = nothing, saturating at 65535)."""
    # where(isfinite, round(d * 1000), 0) clipped to 0..65535, in place (the same values)
    d = np.multiply(depth_m, 1000.0, dtype=np.result_type(depth_m, np.float32))
    np.round(d, out=d)
    d[~np.isfinite(d)] = 0.0
    np.clip(d, 0, 65535, out=d)
    return d.astype(np.uint16)


def png16_to_depth(png: np.ndarray) -> np.ndarray:
    """uint16 millimetres -> metres, with 0 -> inf."""
    d = png.astype(np.float32) / 1000.0
    d[png == 0] = np.inf
    return d


def _intrinsics_json(intr: Intrinsics) -> dict[str, Any]:
    return {"K": intr.K.tolist(), "dist": list(intr.dist)}


def capture_json(
    frames: dict[str, Frame],
    header: dict[str, Any],
    truths: dict[str, FrameTruth] | None = None,
) -> dict[str, Any]:
    """The capture.json document for `frames` (one exposure of each camera).

    Where a camera has truth (`truths`), `K`, `dist`, `T_world_cam`, `T_robot_cam` and
    `joints` are the truth the renderer drew; `reported` holds what the rig told perception
    (the frame). Without truth (a hardware recording) both are the frame's.
    """
    truths = truths or {}
    first_side = next(iter(frames))
    first = frames[first_side]
    truth = truths.get(first_side)
    doc: dict[str, Any] = {"schema": SCHEMA, **header, "stamp_s": first.stamp_s}
    doc["robot"] = {"T_world_robot_estimate": first.T_world_robot.tolist()}
    if truth is not None:  # the true pose exists only where a simulator knew it
        doc["robot"]["T_world_robot"] = truth.T_world_robot.tolist()
    doc["joints"] = (
        truth.joints if truth is not None and truth.joints is not None else first.joints
    ).to_json()
    if truth is not None:  # null: the scene has no target
        doc["target"] = (
            None
            if truth.target_position_world_m is None
            else {
                "position_world_m": list(truth.target_position_world_m),
                **header.get("target_info", {}),
            }
        )
    doc.pop("target_info", None)
    cams = {}
    for side, f in frames.items():
        t = truths.get(side)
        intr = t.intrinsics if t is not None and t.intrinsics is not None else f.intrinsics
        joints = t.joints if t is not None and t.joints is not None else f.joints
        T_robot_cam = t.T_robot_cam if t is not None and t.T_robot_cam is not None else None
        c: dict[str, Any] = {
            "image": f"{side}.png",
            "width": f.intrinsics.width,
            "height": f.intrinsics.height,
            **_intrinsics_json(intr),
            "focal_mm": intr.focal_mm,
            "pixel_size_m": intr.pixel_m,
            "stamp_s": f.stamp_s,
            "joints": joints.to_json(),
            "T_robot_cam": (f.T_robot_cam if T_robot_cam is None else T_robot_cam).tolist(),
        }
        if t is not None:
            c["T_world_cam"] = t.T_world_cam.tolist()
            c["target"] = _truth_json(t.target)
            if t.mask is not None:
                c["mask"] = f"{side}_mask.png"
            if t.depth_m is not None:
                c["depth"] = f"{side}_depth.png"
        else:
            c["T_world_cam"] = (f.T_world_robot @ f.T_robot_cam).tolist()
        c["reported"] = {
            **_intrinsics_json(f.intrinsics),
            "focal_mm": f.intrinsics.focal_mm,
            "joints": f.joints.to_json(),
            "joints_age_s": f.joints_age_s,
            "T_robot_cam": f.T_robot_cam.tolist(),
            "T_world_robot": f.T_world_robot.tolist(),
            "stamp_s": f.stamp_s,
            "exposure_s": f.exposure_s,
            "seq": f.seq,
            "dropped": f.dropped,
        }
        cams[side] = c
    doc["cameras"] = cams
    return doc


_ENCODE = json.JSONEncoder(allow_nan=False).encode  # C encoder; separators ", " and ": "


def _json_key(k: Any) -> str:
    """A mapping key as `json` writes it (keys that are not strings become strings)."""
    if isinstance(k, str):
        return _ENCODE(k)
    if k is None or isinstance(k, (bool, int, float)):
        return _ENCODE(_ENCODE(k))
    raise TypeError(f"keys must be str, int, float, bool or None, not {type(k).__name__}")


def _compact(o: Any, pad: str) -> str:
    if isinstance(o, dict):
        if not o:
            return "{}"
        inner = pad + " "
        items = ",\n".join(f"{inner}{_json_key(k)}: {_compact(v, inner)}" for k, v in o.items())
        return "{\n" + items + "\n" + pad + "}"
    if isinstance(o, (list, tuple)):
        if not o:
            return "[]"
        if not any(isinstance(x, (dict, list, tuple)) for x in o):
            return "[ " + _ENCODE(o)[1:-1] + " ]"
        inner = pad + " "
        return "[\n" + ",\n".join(inner + _compact(x, inner) for x in o) + "\n" + pad + "]"
    return _ENCODE(o)


def dumps_compact(doc: Any) -> str:
    """JSON with one level of indentation per table but every list of scalars on one line
    (``[ 1, 2.5, 3 ]``); NaN and infinity are refused. Each flat list and scalar goes
    through json's C encoder (`json.dumps(indent=...)` runs its Python one: 2.6 ms for a
    dataset sample's capture.json, ten times this)."""
    return _compact(doc, "")


def _encode_png(img: np.ndarray) -> bytes:
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise OSError("PNG encoding failed")
    return buf.tobytes()


def write_capture(
    out_dir: str | Path,
    frames: dict[str, Frame],
    header: dict[str, Any],
    truths: dict[str, FrameTruth] | None = None,
) -> Path:
    """Write one capture (frames and, from a simulator, their truth by camera) into
    `out_dir` (created if needed); returns capture.json's path.

    Every file is first written under a temporary name in `out_dir`, then all are moved into
    place, capture.json last, so readers never see a capture.json whose files are missing.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    blobs: dict[str, bytes] = {}
    truths = truths or {}
    for side, f in frames.items():
        blobs[f"{side}.png"] = _encode_png(f.image)
        t = truths.get(side)
        if t is not None and t.mask is not None:
            blobs[f"{side}_mask.png"] = _encode_png(t.mask.astype(np.uint8) * 255)
        if t is not None and t.depth_m is not None:
            blobs[f"{side}_depth.png"] = _encode_png(depth_to_png16(t.depth_m))
    doc = capture_json(frames, header, truths)
    blobs["capture.json"] = (dumps_compact(doc) + "\n").encode()
    staged: dict[str, Path] = {}
    try:
        for name, data in blobs.items():
            staged[name] = stage_bytes(out / name, data)
        # until the new capture.json lands the directory reads as no capture at all, so a
        # crash between the renames never pairs an old capture.json with new images
        (out / "capture.json").unlink(missing_ok=True)
        remove_stale_files(out, keep=set(blobs))
        for name in [n for n in blobs if n != "capture.json"] + ["capture.json"]:
            os.replace(staged[name], out / name)
            del staged[name]
    finally:
        for tmp in staged.values():
            tmp.unlink(missing_ok=True)
    return out / "capture.json"


#: files made from a capture (by `chameleon perceive`, ...): a new capture written into the
#: directory removes them, so they never describe images they were not made from
DERIVED_FILES = ("perception.json",)
_CAPTURE_FILE = re.compile(r"^(left|right)(_mask|_depth)?\.png$")


def remove_stale_files(out: Path, keep: set[str]) -> list[str]:
    """Delete the derived files of an earlier capture in `out`, and its image, mask and
    depth files that the capture now written (file names `keep`) does not replace.
    Returns the names deleted."""
    gone = []
    for p in sorted(out.iterdir()):
        name = p.name
        if name in keep or not p.is_file():
            continue
        if name in DERIVED_FILES or _CAPTURE_FILE.match(name):
            p.unlink()
            gone.append(name)
    return gone


def _read_rgb(path: Path) -> np.ndarray:
    """A camera image: 8-bit, 3 channels (RGB in memory); else a CaptureError saying so."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise CaptureError(f"cannot read image {path}")
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        chans = 1 if img.ndim == 2 else img.shape[2]
        raise CaptureError(
            f"{path} has {chans} channel(s) of {img.dtype}; a camera image must be 8-bit RGB "
            f"(3 channels), as `chameleon render` writes it: convert it or re-render"
        )
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def _matrix(value: Any, n: int, key: str) -> np.ndarray:
    """An n x n float matrix from capture.json, or a ValueError naming the key."""
    try:
        m = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        m = None
    if m is None or m.shape != (n, n):
        raise ValueError(f"{key} must be a {n}x{n} matrix of numbers, got {str(value)[:60]}")
    return m


def _count(doc: dict[str, Any], name: str, key: str) -> int:
    """A whole number >= 0 (a frame counter) from `doc[name]`, 0 when absent."""
    v = doc.get(name, 0)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or v < 0 or v != int(v):
        raise ValueError(f"{key}.{name} must be a whole number >= 0, got {str(v)[:60]}")
    return int(v)


def _nonnegative(doc: dict[str, Any], name: str, key: str) -> float:
    """A number >= 0 (a duration, s) from `doc[name]`, 0 when absent."""
    v = doc.get(name, 0.0)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or v < 0:
        raise ValueError(f"{key}.{name} must be a number >= 0, got {str(v)[:60]}")
    return float(v)


def _read_png(path: Path, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray:
    img = cv2.imread(str(path), flags)
    if img is None:
        raise CaptureError(f"cannot read image {path}")
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    return img


def read_mask(cap_dir: str | Path, cam: dict[str, Any]) -> np.ndarray | None:
    """The target mask (HxW bool) of the camera whose capture.json entry is `cam`, in the
    capture directory `cap_dir`; None where the entry names no mask."""
    return _read_png(Path(cap_dir) / cam["mask"]) > 0 if "mask" in cam else None


def _intrinsics_from(
    c: dict[str, Any], width: int, height: int, focal_mm: float, key: str
) -> Intrinsics:
    """Intrinsics from a camera's `K`, `dist`, `focal_mm`, `pixel_size_m` (capture.json
    keys under `key`); a ValueError naming the key if K is no 3x3 matrix with fx, fy > 0."""
    K = _matrix(c["K"], 3, f"{key}.K")
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise ValueError(f"{key}.K: fx and fy must be > 0")
    return Intrinsics(
        width=width,
        height=height,
        fx=K[0, 0],
        fy=K[1, 1],
        cx=K[0, 2],
        cy=K[1, 2],
        focal_mm=float(c.get("focal_mm", focal_mm)),
        pixel_m=float(c.get("pixel_size_m", 0.0)),
        dist=tuple(float(v) for v in c.get("dist", [0.0] * 5)),
    )


def read_capture(cap_dir: str | Path, with_truth: bool = True) -> Capture:
    """Read a capture directory back: frames as the rig reported them (`reported`, or the
    camera's own keys in captures without it) and, if `with_truth`, the truth by camera."""
    d = Path(cap_dir)
    path = d / "capture.json"
    if not path.is_file():
        raise CaptureError(f"{d} is not a capture directory: it has no capture.json")
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:  # not JSON, not UTF-8 text, unreadable
        raise CaptureError(f"{path}: not valid JSON: {exc}") from None
    bad = nonfinite_paths(doc)
    if bad:
        raise CaptureError(
            f"{path}: {', '.join(bad[:3])} {'is' if len(bad) == 1 else 'are'} NaN or infinite; "
            f"every number in capture.json must be finite (fix the value or re-render)"
        )
    if not isinstance(doc, dict):
        raise CaptureError(f"{path}: capture.json must hold a JSON object")
    if doc.get("schema") != SCHEMA:
        raise CaptureError(f"{path}: schema is {doc.get('schema')!r}, expected {SCHEMA!r}")
    try:
        joints_top = JointState.from_json(doc["joints"])
        T_est = _matrix(doc["robot"]["T_world_robot_estimate"], 4, "robot.T_world_robot_estimate")
        frames: dict[str, Frame] = {}
        truths: dict[str, FrameTruth] = {}
        for side, c in doc["cameras"].items():
            key = f"cameras.{side}"
            w, h = int(c["width"]), int(c["height"])
            joints_true = JointState.from_json(c["joints"]) if "joints" in c else joints_top
            rep = c.get("reported", {})
            if not isinstance(rep, dict):
                raise ValueError(f"{key}.reported must be an object, got {str(rep)[:60]}")
            joints = JointState.from_json(rep["joints"]) if "joints" in rep else joints_true
            intr_true = _intrinsics_from(c, w, h, joints_true.focal_mm(side), key)
            intr = (
                _intrinsics_from({**c, **rep}, w, h, joints.focal_mm(side), f"{key}.reported")
                if "K" in rep
                else intr_true
            )
            image = _read_rgb(d / c["image"])
            if image.shape[:2] != (h, w):
                raise CaptureError(
                    f"{d / c['image']} is {image.shape[1]}x{image.shape[0]}, capture.json says "
                    f"{w}x{h}"
                )
            T_robot_cam_true = _matrix(c["T_robot_cam"], 4, f"{key}.T_robot_cam")
            if with_truth and "target" in c:
                mask = read_mask(d, c)
                depth = png16_to_depth(_read_png(d / c["depth"])) if "depth" in c else None
                truths[side] = FrameTruth(
                    T_world_robot=_matrix(doc["robot"]["T_world_robot"], 4, "robot.T_world_robot"),
                    T_world_cam=_matrix(c["T_world_cam"], 4, f"{key}.T_world_cam"),
                    target=_truth_from_json(c["target"]),
                    target_position_world_m=None
                    if doc["target"] is None
                    else tuple(float(v) for v in doc["target"]["position_world_m"]),
                    mask=mask,
                    depth_m=depth,
                    joints=joints_true,
                    intrinsics=intr_true,
                    T_robot_cam=T_robot_cam_true,
                )
            stamp = float(rep.get("stamp_s", c.get("stamp_s", doc["stamp_s"])))
            frames[side] = Frame(
                image=image,
                camera=side,
                seq=_count(rep, "seq", f"{key}.reported"),
                stamp_s=stamp,
                exposure_s=_nonnegative(rep, "exposure_s", f"{key}.reported"),
                dropped=_count(rep, "dropped", f"{key}.reported"),
                joints=joints,
                joints_age_s=float(rep.get("joints_age_s", 0.0)),
                intrinsics=intr,
                T_robot_cam=_matrix(rep["T_robot_cam"], 4, f"{key}.reported.T_robot_cam")
                if "T_robot_cam" in rep
                else T_robot_cam_true,
                T_world_robot=_matrix(rep["T_world_robot"], 4, f"{key}.reported.T_world_robot")
                if "T_world_robot" in rep
                else T_est,
            )
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        if isinstance(exc, CaptureError):
            raise
        raise CaptureError(
            f"{path}: malformed capture.json ({type(exc).__name__}: {exc})"
        ) from None
    header = {k: doc[k] for k in ("scene", "backend", "seed") if k in doc}
    return Capture(header=header, frames=frames, truths=truths)
