"""The mission scored against the simulator's truth beyond the headline evaluation:
every scan detection, why a mission failed, the filter's world error, and the per-frame
telemetry table (`telemetry.csv`)."""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from hw.spec import SIDES

#: a scan detection farther than this from the true centre (px), and outside the target's
#: disc (half the larger side of its visible box, plus BBOX_MARGIN_PX), did not see it
FALSE_DETECTION_PX = 10.0
BBOX_MARGIN_PX = 3.0


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _rms_max(values: list[float]) -> dict[str, float] | None:
    """{"rms", "max"} of a list of errors (None when empty)."""
    if not values:
        return None
    v = np.asarray(values, float)
    return {"rms": float(np.sqrt(np.mean(v**2))), "max": float(np.max(np.abs(v)))}


def realism_name(sim) -> str:
    """The realism profile's name the simulator runs ("ideal" when it has none)."""
    return str(getattr(getattr(sim, "realism", None), "name", "ideal"))


def evaluate(log, truth) -> dict:
    """The mission log against the simulator's truth; `truth((camera, seq))` gives a
    frame's FrameTruth or raises KeyError. Degrees, pixels and metres at the edge:

    - detection: the bearing (azimuth, elevation) and pixel error at detection, range error;
    - alignment: the body heading error (true azimuth of the target from the body's axis
      after the turn);
    - tracking, each {"rms", "max"} over the tracked frames and eyes: `filter_px` (the
      particle filter's own estimate vs the true centre's projection), `refined_px` (the
      centre the mission used, the colour centroid around it, vs the same), `gaze_deg`
      (each eye's true optical axis vs the true direction to the target), `world_m` (the
      mission's estimate of the target's world position vs the true one), `centring_px`
      (the true centre's distance from the image centre).
    """

    def look(camera, seq):
        if seq is None:
            return None
        try:
            return truth((camera, seq))
        except KeyError:
            return None

    out: dict = {}
    det = log.detection
    if det is not None:
        t = look(det.camera, det.seq)
        if t is not None and t.target.center_px is not None:
            out["detection"] = {
                "bearing_error_deg": {
                    "azimuth": math.degrees(_wrap(det.azimuth_rad - t.target.azimuth_rad)),
                    "elevation": math.degrees(det.elevation_rad - t.target.elevation_rad),
                },
                "pixel_error_px": float(
                    np.hypot(*(np.subtract(det.center_px, t.target.center_px)))
                ),
                "range_error_m": det.range_m - t.target.range_m,
                "true_range_m": t.target.range_m,
            }
    al = log.alignment
    if al is not None and al.check_seq:
        t = look("left", al.check_seq.get("left"))
        if t is not None:
            p = np.linalg.inv(t.T_world_robot) @ np.r_[t.target_position_world_m, 1.0]
            eyes = {}
            for s in SIDES:
                ts = look(s, al.check_seq.get(s))
                if ts is not None and ts.target.visible:
                    eyes[s] = list(ts.target.center_px)
            out["alignment"] = {
                "body_error_deg": math.degrees(math.atan2(-p[1], p[0])),
                "eyes_center_px": eyes,
            }
    errs = {k: [] for k in ("filter_px", "refined_px", "gaze_deg", "world_m", "centring_px")}
    per_frame = []
    for tr in log.track:
        row: dict = {"stamp_s": round(tr.stamp_s, 6)}
        world_truth = None
        for s in SIDES:
            t = look(s, tr.seq.get(s))
            if t is None:
                continue
            world_truth = world_truth or t
            if s in tr.center_px or s in tr.filter_px:
                d = t.target_position_world_m - t.T_world_cam[:3, 3]
                gaze = math.degrees(
                    math.acos(np.clip(t.T_world_cam[:3, 2] @ d / np.linalg.norm(d), -1, 1))
                )
                errs["gaze_deg"].append(gaze)
                row[f"{s}_gaze_deg"] = round(gaze, 5)
            if not t.target.visible or t.target.center_px is None:
                continue
            c_true = np.asarray(t.target.center_px)
            for key, est in (("refined_px", tr.center_px), ("filter_px", tr.filter_px)):
                if s in est:
                    e = float(np.hypot(*(np.subtract(est[s], c_true))))
                    errs[key].append(e)
                    row[f"{s}_{key}"] = round(e, 4)
            if s in tr.center_px:
                w, h = t.intrinsics.width, t.intrinsics.height
                c = float(np.hypot(c_true[0] - (w - 1) / 2, c_true[1] - (h - 1) / 2))
                errs["centring_px"].append(c)
                row[f"{s}_centring_px"] = round(c, 4)
        if world_truth is not None:
            e = float(
                np.linalg.norm(
                    np.subtract(tr.position_world_m, world_truth.target_position_world_m)
                )
            )
            errs["world_m"].append(e)
            row["world_m"] = round(e, 6)
        per_frame.append(row)
    if log.track:
        out["tracking"] = {
            "frames": len(log.track),
            **{k: _rms_max(v) for k, v in errs.items()},
            "per_frame": per_frame,
        }
    return out


class FrameTruths:
    """The simulator's truth of the frames a mission used: `get(camera, stamp_s, seq)`
    gives a frame's FrameTruth or None, looked up by (camera, seq) in the simulator's truth
    store (`by_seq`, e.g. `SimRig.truth`); records that name a frame by stamp alone find its
    seq through the mission's telemetry."""

    def __init__(self, by_seq, log=None):
        self.by_seq = by_seq
        self.seq_of = {}
        for r in getattr(log, "telemetry", ()):
            if r.seq is not None:
                self.seq_of[(r.camera, round(r.stamp_s, 9))] = r.seq

    @classmethod
    def from_sim(cls, sim, log=None) -> FrameTruths:
        return cls(sim.truth, log)

    def get(self, camera: str, stamp_s: float, seq: int | None = None):
        if seq is None:
            seq = self.seq_of.get((camera, round(stamp_s, 9)))
        if seq is None:
            return None
        try:
            return self.by_seq((camera, seq))
        except KeyError:
            return None


def _wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def _rms_max_n(v: list[float]) -> dict:
    a = np.asarray(v, float)
    return {"rms": float(np.sqrt(np.mean(a**2))), "max": float(np.max(np.abs(a))), "n": len(v)}


def score_mission(log, truths: FrameTruths, has_target: bool) -> dict:
    """{"scan_detections": [...], "false_detections": n, "why": str|None,
    "track_world_m": {"rms", "max", "n"}, "predicted_frames": n}."""
    scored = []
    false = 0
    for d in log.scan_detections:
        t = truths.get(d.camera, d.stamp_s, d.seq) if has_target else None
        row = {"camera": d.camera, "stamp_s": round(d.stamp_s, 6), "chosen": d.chosen}
        # scored against the true centre's projection even where the cheap visibility says
        # hidden: a sliver it misses can be what was detected
        if t is not None and t.target.center_px is not None:
            e = float(np.hypot(*np.subtract(d.center_px, t.target.center_px)))
            on = e <= FALSE_DETECTION_PX
            if not on and t.target.bbox_px is not None:  # a target cut by the image border:
                x0, y0, x1, y1 = t.target.bbox_px  # within its disc (the uncut extent)
                on = e <= 0.5 * max(x1 - x0 + 1, y1 - y0 + 1) + BBOX_MARGIN_PX
            row.update(
                true_target=on,
                pixel_error_px=e,
                bearing_error_deg={
                    "azimuth": _wrap_deg(math.degrees(d.azimuth_rad - t.target.azimuth_rad)),
                    "elevation": math.degrees(d.elevation_rad - t.target.elevation_rad),
                },
            )
        else:
            row.update(true_target=False, pixel_error_px=None, bearing_error_deg=None)
        false += not row["true_target"]
        scored.append(row)
    world = []
    for tr in log.track:
        for s in ("left", "right"):
            t = truths.get(s, tr.stamp_s)
            if t is not None:
                world.append(
                    float(
                        np.linalg.norm(np.subtract(tr.position_world_m, t.target_position_world_m))
                    )
                )
                break
    out = {
        "outcome": log.outcome,
        "scan_detections": scored,
        "false_detections": false,
        "predicted_frames": sum(1 for t in log.track if t.predicted),
        "why": None if log.success else why_failed(log, truths, has_target),
    }
    if world:
        out["track_world_m"] = _rms_max_n(world)
    return out


def why_failed(log, truths: FrameTruths, has_target: bool) -> str:
    """Why a mission failed, as the truth tells it."""
    if not has_target:
        return "the scene has no target"
    if log.detections:
        return f"found but not tracked to the end: {log.reason}"
    seen = []
    n = 0
    for r in log.telemetry:
        if r.phase != "SEARCH":
            continue
        n += 1
        t = truths.get(r.camera, r.stamp_s, r.seq)
        if t is not None and t.target.visible:
            seen.append(t.target.visible_fraction)
    if not seen:
        return (
            f"the target was visible in no scan frame ({n} frames): hidden by the terrain "
            "or an object, or outside every scan"
        )
    return (
        f"the target was visible in {len(seen)} of {n} scan frames (largest visible "
        f"fraction {max(seen):.2f}) but perception did not detect it"
    )


_JOINT_COLS = (
    "neck_pan_rad",
    "left_pan_rad",
    "left_tilt_rad",
    "right_pan_rad",
    "right_tilt_rad",
    "left_focal_mm",
    "right_focal_mm",
)


def telemetry_rows(log, truths: FrameTruths) -> list[dict]:
    """One row per captured frame: stamp, camera, phase, every joint (deg, mm), body pose
    (x, y m, yaw deg), the mission's pixel, the true pixel and the error (px)."""
    track_by = {round(t.stamp_s, 9): t for t in log.track}
    rows = []
    for r in log.telemetry:
        row = {"stamp_s": round(r.stamp_s, 6), "camera": r.camera, "phase": r.phase}
        for j in _JOINT_COLS:
            v = r.joints.get(j, float("nan"))
            key = j.removesuffix("_rad") + "_deg" if j.endswith("_rad") else j
            row[key] = round(math.degrees(v) if j.endswith("_rad") else v, 6)
        row.update(
            x_m=round(r.pose_xyyaw[0], 6),
            y_m=round(r.pose_xyyaw[1], 6),
            yaw_deg=round(math.degrees(r.pose_xyyaw[2]), 6),
        )
        u = v_ = tu = tv = err = ""
        if r.center_px is not None:
            u, v_ = round(r.center_px[0], 3), round(r.center_px[1], 3)
        t = truths.get(r.camera, r.stamp_s, r.seq)
        if t is not None and t.target.visible and t.target.center_px is not None:
            tu, tv = round(t.target.center_px[0], 3), round(t.target.center_px[1], 3)
            if r.center_px is not None:
                err = round(float(np.hypot(u - tu, v_ - tv)), 4)
        tr = track_by.get(round(r.stamp_s, 9))
        row.update(
            u_px=u,
            v_px=v_,
            true_u_px=tu,
            true_v_px=tv,
            pixel_error_px=err,
            range_m="" if tr is None else round(tr.range_m, 4),
            range_sigma_m="" if tr is None else round(tr.range_sigma_m, 4),
            predicted="" if tr is None else int(tr.predicted),
        )
        rows.append(row)
    return rows


def telemetry_csv(log, truths: FrameTruths) -> str:
    rows = telemetry_rows(log, truths)
    buf = io.StringIO()
    if rows:
        w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    return buf.getvalue()
