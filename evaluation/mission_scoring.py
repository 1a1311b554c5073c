"""The mission scored against a truth source: one function, `evaluate_mission`, with every
figure of evaluation.figures looked up once per frame; why a mission failed; the per-frame
telemetry table (`telemetry.csv`).

A truth source is a callable `(camera, seq) -> FrameTruth` that raises KeyError for a
frame it does not know: the simulator's (`SimRig.truth`), a recording's
(`ReplayRig.truth`) or the emulated rig's (`synth.emulators.rig.EmulatorTruth`).
`FrameTruths` wraps one for the log's records. Frames without truth are counted
(`frames_without_truth`), never scored as zero and never dropped silently.

Units at the edge: degrees, pixels, metres; frames as evaluation.figures states them
(bearings azimuth right +, elevation up + in the robot's axes; positions in the mission's
world frame).
"""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from evaluation.figures import (
    bearing_error,
    centring_px,
    gaze_error_deg,
    pixel_error_px,
    position_error_m,
    stats,
)
from hw.interface import JOINTS
from hw.spec import SIDES

#: a scan detection farther than this from the true centre (px), and outside the target's
#: disc (half the larger side of its visible box, plus BBOX_MARGIN_PX), did not see it
FALSE_DETECTION_PX = 10.0
BBOX_MARGIN_PX = 3.0

#: the per-eye tracking figures of `evaluate_mission`, each a `figures.stats` record
TRACK_FIGURES = ("filter_px", "refined_px", "gaze_deg", "centring_px")


def realism_name(sim) -> str:
    """The realism profile's name the simulator runs ("ideal" when it has none)."""
    return str(getattr(getattr(sim, "realism", None), "name", "ideal"))


class FrameTruths:
    """The truth of the frames a mission used: `get(camera, stamp_s, seq)` gives a frame's
    FrameTruth or None, looked up by (camera, seq) in a truth source (`by_seq`, e.g.
    `SimRig.truth`); records that name a frame by stamp alone find its seq through the
    mission's telemetry."""

    def __init__(self, by_seq, log=None):
        self.by_seq = by_seq
        self.seq_of = {}
        for r in getattr(log, "telemetry", ()):
            if r.seq is not None:
                self.seq_of[(r.camera, round(r.stamp_s, 9))] = r.seq

    @classmethod
    def from_sim(cls, sim, log=None) -> FrameTruths:
        return cls(sim.truth, log)

    def get(self, camera: str, stamp_s: float | None = None, seq: int | None = None):
        if seq is None and stamp_s is not None:
            seq = self.seq_of.get((camera, round(stamp_s, 9)))
        if seq is None:
            return None
        try:
            return self.by_seq((camera, seq))
        except KeyError:
            return None


def _scored_on_target(t) -> bool:
    return t is not None and t.target.visible and t.target.center_px is not None


def _detection(log, truths: FrameTruths) -> dict | None:
    """The scan decision's bearing, pixel and range errors (None: no detection)."""
    det = log.detection
    if det is None:
        return None
    t = truths.get(det.camera, det.stamp_s, det.seq)
    out = {
        "camera": det.camera,
        "seq": det.seq,
        "frames_without_truth": 0,
        "bearing_error_deg": None,
        "pixel_error_px": None,
        "range_error_m": None,
        "true_range_m": None,
    }
    if t is None or t.target.center_px is None:
        out["frames_without_truth"] = int(t is None)
        return out
    out.update(
        bearing_error_deg=bearing_error(
            det.azimuth_rad, det.elevation_rad, t.target.azimuth_rad, t.target.elevation_rad
        ).to_json(),
        pixel_error_px=pixel_error_px(det.center_px, t.target.center_px),
        range_error_m=det.range_m - t.target.range_m,
        true_range_m=t.target.range_m,
    )
    return out


def _alignment(log, truths: FrameTruths) -> dict | None:
    """The body's heading error after the turn: the target's true azimuth from the body's
    long axis (deg, left +), from the check frame of whichever eye has truth (the left
    first; an eye that failed has none), and where each eye sees the target's true centre."""
    al = log.alignment
    if al is None:
        return None
    looked = {s: truths.get(s, seq=al.check_seq.get(s)) for s in SIDES if s in al.check_seq}
    have = {s: t for s, t in looked.items() if t is not None}
    out = {
        "camera": None,
        "body_error_deg": None,
        "eyes_center_px": {
            s: list(t.target.center_px) for s, t in have.items() if _scored_on_target(t)
        },
        "frames_without_truth": len(looked) - len(have),
    }
    if have:
        s, t = next(iter(have.items()))
        p = np.linalg.inv(t.T_world_robot) @ np.r_[t.target_position_world_m, 1.0]
        out.update(camera=s, body_error_deg=math.degrees(math.atan2(-p[1], p[0])))
    return out


def _tracking(log, truths: FrameTruths) -> dict | None:
    """Per-frame tracking errors over the tracked frames and eyes (module doc of
    `evaluate_mission`); one truth look-up per eye and frame."""
    if not log.track:
        return None
    errs: dict[str, list[float]] = {k: [] for k in (*TRACK_FIGURES, "world_m")}
    per_frame = []
    without = 0
    for tr in log.track:
        row: dict = {"stamp_s": round(tr.stamp_s, 6)}
        world_truth = None
        for s in SIDES:
            t = truths.get(s, seq=tr.seq.get(s))
            if t is None:
                continue
            world_truth = world_truth or t
            if s in tr.center_px or s in tr.filter_px:
                g = gaze_error_deg(t.T_world_cam, t.target_position_world_m)
                errs["gaze_deg"].append(g)
                row[f"{s}_gaze_deg"] = round(g, 5)
            if not _scored_on_target(t):
                continue
            for key, est in (("refined_px", tr.center_px), ("filter_px", tr.filter_px)):
                if s in est:
                    e = pixel_error_px(est[s], t.target.center_px)
                    errs[key].append(e)
                    row[f"{s}_{key}"] = round(e, 4)
            if s in tr.center_px:
                c = centring_px(t.target.center_px, t.intrinsics.width, t.intrinsics.height)
                errs["centring_px"].append(c)
                row[f"{s}_centring_px"] = round(c, 4)
        if world_truth is None:
            without += 1
        else:
            e = position_error_m(tr.position_world_m, world_truth.target_position_world_m)
            errs["world_m"].append(e)
            row["world_m"] = round(e, 6)
        per_frame.append(row)
    return {
        "frames": len(log.track),
        "frames_without_truth": without,
        **{k: stats(v) for k, v in errs.items()},
        "per_frame": per_frame,
    }


def _scan_detections(log, truths: FrameTruths, has_target: bool) -> list[dict]:
    scored = []
    for d in log.scan_detections:
        t = truths.get(d.camera, d.stamp_s, d.seq) if has_target else None
        row = {
            "camera": d.camera,
            "seq": d.seq,
            "stamp_s": round(d.stamp_s, 6),
            "chosen": d.chosen,
            "true_target": False,
            "pixel_error_px": None,
            "bearing_error_deg": None,
        }
        # scored against the true centre's projection even where the cheap visibility says
        # hidden: a sliver it misses can be what was detected
        if t is not None and t.target.center_px is not None:
            e = pixel_error_px(d.center_px, t.target.center_px)
            on = e <= FALSE_DETECTION_PX
            if not on and t.target.bbox_px is not None:  # a target cut by the image border:
                x0, y0, x1, y1 = t.target.bbox_px  # within its disc (the uncut extent)
                on = e <= 0.5 * max(x1 - x0 + 1, y1 - y0 + 1) + BBOX_MARGIN_PX
            row.update(
                true_target=on,
                pixel_error_px=e,
                bearing_error_deg=bearing_error(
                    d.azimuth_rad, d.elevation_rad, t.target.azimuth_rad, t.target.elevation_rad
                ).to_json(),
            )
        scored.append(row)
    return scored


def evaluate_mission(log, truths: FrameTruths, has_target: bool = True) -> dict:
    """The mission log against its truth (`truths`), degrees, pixels and metres:

    - `frames_without_truth`: frames the mission captured (telemetry rows) that the truth
      source does not know;
    - `detection` (None: no detection): the scan decision's `bearing_error_deg`
      (`figures.bearing_error`: great-circle `angle` and signed `azimuth`, `elevation`),
      `pixel_error_px`, `range_error_m` (estimate - truth), `true_range_m`; the errors are
      None when its frame has no truth;
    - `alignment` (None: no alignment): `body_error_deg`, the target's true azimuth from
      the body's long axis after the turn (left +), from `camera`'s check frame;
      `eyes_center_px` the target's true centre in each eye's check frame;
    - `tracking` (None: nothing tracked): `frames`, `frames_without_truth` and a
      `figures.stats` record of each: `filter_px` (the particle filter's estimate vs the
      true centre's projection), `refined_px` (the centre the mission used, vs the same),
      `gaze_deg` (each eye's true optical axis vs the true direction to the target),
      `world_m` (the mission's estimate of the target's world position vs the true one,
      one figure per tracked frame), `centring_px` (the true centre's distance from the
      image centre); `per_frame` rows of them;
    - `scan_detections` (each scan detection scored), `false_detections` (those not on
      the target), `predicted_frames` (tracked frames without a measurement), `why` (for a
      failed mission, why as the truth tells it; else None).

    `has_target` False: the scene has no target, so every scan detection is false.
    """
    scans = _scan_detections(log, truths, has_target)
    missing = sum(1 for r in log.telemetry if truths.get(r.camera, r.stamp_s, r.seq) is None)
    return {
        "frames_without_truth": missing,
        "detection": _detection(log, truths),
        "alignment": _alignment(log, truths),
        "tracking": _tracking(log, truths),
        "scan_detections": scans,
        "false_detections": sum(1 for r in scans if not r["true_target"]),
        "predicted_frames": sum(1 for t in log.track if t.predicted),
        "why": None if log.success else why_failed(log, truths, has_target),
    }


def evaluate(log, truth) -> dict:
    """Old name, kept as a thin alias: `evaluate_mission(log, FrameTruths(truth, log))`
    with `truth((camera, seq))` a truth source."""
    return evaluate_mission(log, FrameTruths(truth, log))


def score_mission(log, truths: FrameTruths, has_target: bool) -> dict:
    """Old name, kept as a thin alias of `evaluate_mission` (the tracked world error is
    now `tracking.world_m`, once; there is no `track_world_m`)."""
    return evaluate_mission(log, truths, has_target)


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


_JOINT_COLS = JOINTS  # the rig interface's joints, in its order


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
