"""Scoring a perception stack's estimates against a set's ground truth, image by image.

Per image (one camera of one sample), from capture.json's truth and the stack's output in
the perception.json layout (`chameleon perceive`):

- the target is *visible* when its truth says so (any pixel of its mask);
- a detection is *true* when the target is visible and the detected centre lies within
  the box around its visible part and the projection of its true centre (which lies
  outside the visible part where the target is mostly hidden or cut by the image border,
  and a stack that completes a ball's hidden part puts its centre there), grown by
  `GATE_FRACTION` of the box's size plus `GATE_PX` on every side; any other detection is a
  *false detection*;
- pixel error: detected centre to the projection of the target's true centre (px; each
  record keeps both, `center_px` and `true_center_px`);
- visible pixel error: detected centre to the centre of the target's visible pixels (its
  truth mask; px). Where part of the target is hidden the two differ: a stack that
  completes a hidden ball scores on the first, one that reports what it sees on the
  second, and neither error alone says which it does;
- bearing error: `evaluation.figures.bearing_error`, the great-circle angle between the
  detected and the true line of sight (deg), both from the camera's optical centre in the
  robot's axes (azimuth right +, elevation up +);
- stereo range error: `evaluation.figures.range_error_pct` (%), ranges from the midpoint
  of the two optical centres, for samples where both eyes detected the target truly.

Pixel errors are `evaluation.figures.pixel_error_px`. `summarise` reports detection rate
(true detections / visible images), false detections, and the statistics record
(`evaluation.figures.stats`: n, rms, mean, median, p95, max) of each error, overall and by
scene, zoom, distance, occlusion, realism source and the target's shape.
"""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Any

import numpy as np

from evaluation.figures import bearing_error, pixel_error_px, range_error_pct, stats
from hw.numbers import is_finite_number

GATE_FRACTION = 0.25
GATE_PX = 3.0
#: focal length bins (mm): [lo, hi)
ZOOM_BINS = ((0.0, 10.0, "6-10 mm"), (10.0, 20.0, "10-20 mm"), (20.0, 1e9, "20-36 mm"))
#: range bins (m)
DISTANCE_BINS = ((0.0, 5.0, "< 5 m"), (5.0, 10.0, "5-10 m"), (10.0, 1e9, ">= 10 m"))
#: visible fraction bins
OCCLUSION_BINS = ((0.95, 2.0, "unoccluded"), (0.5, 0.95, "partly"), (0.0, 0.5, "mostly hidden"))


def _bin(value: float, bins) -> str:
    for lo, hi, name in bins:
        if lo <= value < hi:
            return name
    return bins[-1][2]


def stereo_true_range_m(cap: dict) -> float:
    """Target range (m) from the midpoint of the two cameras' true optical centres."""
    c = [np.array(cap["cameras"][s]["T_world_cam"])[:3, 3] for s in ("left", "right")]
    return float(np.linalg.norm(np.array(cap["target"]["position_world_m"]) - 0.5 * (c[0] + c[1])))


def result_problem(result: Any) -> str | None:
    """What is wrong with a stack's output for one sample (None: nothing): the layout
    `score_sample` reads, with finite numbers where it computes."""
    if not isinstance(result, dict):
        return f"returned {type(result).__name__}, not a dict"
    cams = result.get("cameras", {})
    if not isinstance(cams, dict):
        return "its 'cameras' is not a dict of camera name to detection"
    for side, det in cams.items():
        if det is None:
            continue
        if not isinstance(det, dict):
            return f"cameras.{side} is {type(det).__name__}, not a dict"
        if not det.get("detected"):
            continue
        c, b = det.get("center_px"), det.get("bearing_deg")
        if not (isinstance(c, list | tuple) and len(c) == 2 and all(map(is_finite_number, c))):
            what = f"its center_px {c!r} is not two finite numbers [u, v]"
            return f"cameras.{side} is detected but {what}"
        angles = (b.get("azimuth"), b.get("elevation")) if isinstance(b, dict) else (None,)
        if not all(map(is_finite_number, angles)):
            what = f"its bearing_deg {b!r} lacks a finite azimuth or elevation"
            return f"cameras.{side} is detected but {what}"
    st = result.get("stereo")
    if st is not None and not (isinstance(st, dict) and is_finite_number(st.get("range_m"))):
        return f"its stereo {st!r} has no finite range_m"
    return None


def mask_centroid(mask: np.ndarray) -> tuple[float, float] | None:
    """(u, v) px of the centre of a boolean HxW mask's pixels (None: empty)."""
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        return None
    return float(xs.mean()), float(ys.mean())


def score_sample(
    cap: dict,
    result: dict,
    groups: dict[str, str],
    visible_centres: dict[str, tuple[float, float] | None] | None = None,
) -> list[dict[str, Any]]:
    """Per-image records of one sample: `cap` its capture.json, `result` the stack's
    output ({"cameras": {side: {...}}, "stereo": {...} or absent}), `groups` the sample's
    scene, realism source and target shape, `visible_centres` each camera's centre of the
    target's visible pixels (`mask_centroid` of its truth mask; absent: not scored)."""
    visible_centres = visible_centres or {}
    records = []
    true_dets = {}
    for side, c in cap["cameras"].items():
        t = c["target"]
        det = result.get("cameras", {}).get(side) or {"detected": False}
        detected = bool(det.get("detected"))
        rec: dict[str, Any] = {
            "camera": side,
            "visible": bool(t["visible"]),
            "visible_fraction": float(t.get("visible_fraction", 1.0)),
            "range_m": float(t["range_m"]),
            "focal_mm": float(c["focal_mm"]),
            "detected": detected,
            "true_detection": False,
            "false_detection": False,
            "center_px": None,  # the stack's, where it detected
            "true_center_px": t.get("center_px"),  # the projected true centre
            "pixel_error_px": None,
            "visible_center_px": None,  # the centre of the target's visible pixels
            "visible_pixel_error_px": None,
            "bearing_error_deg": None,
            **groups,
        }
        vc = visible_centres.get(side)
        if vc is not None:
            rec["visible_center_px"] = [float(vc[0]), float(vc[1])]
        rec["zoom"] = _bin(rec["focal_mm"], ZOOM_BINS)
        rec["distance"] = _bin(rec["range_m"], DISTANCE_BINS)
        rec["occlusion"] = _bin(rec["visible_fraction"], OCCLUSION_BINS)
        if detected:
            u, v = det["center_px"]
            rec["center_px"] = [float(u), float(v)]
            ok = False
            if rec["visible"] and t["bbox_px"] is not None:
                x0, y0, x1, y1 = t["bbox_px"]
                if t["center_px"] is not None:
                    cu, cv = t["center_px"]
                    x0, y0, x1, y1 = min(x0, cu), min(y0, cv), max(x1, cu), max(y1, cv)
                gx = GATE_FRACTION * (x1 - x0 + 1) + GATE_PX
                gy = GATE_FRACTION * (y1 - y0 + 1) + GATE_PX
                ok = x0 - gx <= u <= x1 + gx and y0 - gy <= v <= y1 + gy
            rec["true_detection"], rec["false_detection"] = ok, not ok
            if ok:
                true_dets[side] = True
                if t["center_px"] is not None:
                    cu, cv = t["center_px"]
                    rec["pixel_error_px"] = pixel_error_px((u, v), (cu, cv))
                if vc is not None:
                    rec["visible_pixel_error_px"] = pixel_error_px((u, v), vc)
                b, tb = det["bearing_deg"], t["bearing_deg"]
                rec["bearing_error_deg"] = bearing_error(
                    *(math.radians(x) for x in (b["azimuth"], b["elevation"])),
                    *(math.radians(x) for x in (tb["azimuth"], tb["elevation"])),
                ).angle_deg
        records.append(rec)
    st = result.get("stereo")
    if st and len(true_dets) == 2:
        r_true = stereo_true_range_m(cap)
        err = range_error_pct(float(st["range_m"]), r_true)
        records[0]["stereo_range_error_pct"] = err  # once per sample, on its first camera
    return records


def _summary(records: list[dict]) -> dict[str, Any]:
    visible = [r for r in records if r["visible"]]
    true = [r for r in records if r["true_detection"]]
    stereo = [r["stereo_range_error_pct"] for r in records if "stereo_range_error_pct" in r]
    return {
        "images": len(records),
        "visible": len(visible),
        "true_detections": len(true),
        "detection_rate": len(true) / len(visible) if visible else None,
        "false_detections": sum(r["false_detection"] for r in records),
        "false_detection_rate": (
            sum(r["false_detection"] for r in records) / len(records) if records else None
        ),
        "pixel_error_px": stats(
            [r["pixel_error_px"] for r in true if r["pixel_error_px"] is not None]
        ),
        "visible_pixel_error_px": stats(
            [r["visible_pixel_error_px"] for r in true if r["visible_pixel_error_px"] is not None]
        ),
        "bearing_error_deg": stats([r["bearing_error_deg"] for r in true]),
        "stereo_range_error_pct": stats(stereo),
    }


BREAKDOWNS = ("scene", "zoom", "distance", "occlusion", "realism", "shape")


def summarise(records: list[dict]) -> dict[str, Any]:
    """Overall figures and the same figures per group of each breakdown."""
    by: dict[str, dict[str, Any]] = {}
    for key in BREAKDOWNS:
        groups: dict[str, list[dict]] = defaultdict(list)
        for r in records:
            groups[str(r.get(key))].append(r)
        by[key] = {g: _summary(rs) for g, rs in sorted(groups.items())}
    return {"overall": _summary(records), "by": by}
