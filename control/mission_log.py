"""What a mission did: phase timeline on the rig clock, the detection, the commanded
alignment, the zoom steps and per-frame tracking estimates. Radians and metres inside;
`to_json()` gives degrees at the edge (`_deg` keys)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

PHASES = ("SEARCH", "SHIFT", "ALIGN", "ZOOM", "TRACK")


def _deg(rad: float | None) -> float | None:
    return None if rad is None else round(math.degrees(rad), 6)


def _r(x: float | None, nd: int = 6) -> float | None:
    return None if x is None else round(float(x), nd)


def _vec(v, nd: int = 6) -> list[float] | None:
    return None if v is None else [round(float(x), nd) for x in v]


@dataclass(frozen=True)
class PhaseSpan:
    """One phase from `start_s` to `end_s` (rig clock, s)."""

    phase: str
    start_s: float
    end_s: float
    note: str = ""

    def to_json(self) -> dict[str, Any]:
        return {
            "phase": self.phase,
            "start_s": _r(self.start_s),
            "end_s": _r(self.end_s),
            "duration_s": _r(self.end_s - self.start_s),
            "note": self.note,
        }


@dataclass(frozen=True)
class SearchRecord:
    """One scan: the body heading change before it (rad, right +), images taken, result;
    how it moved (mode, body turns and their total angle, neck and eye travel, rad, and
    how many moves of the neck and of each eye's pan-tilt head it made), the
    body's world heading at its start (rad, REP-103, left +) and each image's footprint
    (camera, world azimuth of its centre rad left +, elevation rad, field of view rad)."""

    start_s: float
    end_s: float
    body_turn_rad: float
    images: int
    found: bool
    stamps_s: tuple[float, ...] = ()
    mode: str = "negative"
    eyes: tuple[str, ...] = ("left", "right")
    body_rotations: int = 0
    body_travel_rad: float = 0.0
    neck_travel_rad: float = 0.0
    eye_travel_rad: float = 0.0
    neck_rotations: int = 0
    eye_rotations: int = 0
    heading_rad: float = 0.0
    footprints: tuple[tuple[str, float, float, float, float], ...] = ()
    vantage_xy_m: tuple[float, float] = (0.0, 0.0)

    def to_json(self) -> dict[str, Any]:
        return {
            "start_s": _r(self.start_s),
            "end_s": _r(self.end_s),
            "body_turn_deg": _deg(self.body_turn_rad),
            "images": self.images,
            "found": self.found,
            "mode": self.mode,
            "eyes": list(self.eyes),
            "body_rotations": self.body_rotations,
            "body_travel_deg": _deg(self.body_travel_rad),
            "neck_travel_deg": _deg(self.neck_travel_rad),
            "eye_travel_deg": _deg(self.eye_travel_rad),
            "neck_rotations": self.neck_rotations,
            "eye_rotations": self.eye_rotations,
            "heading_deg": _deg(self.heading_rad),
            "vantage_xy_m": _vec(self.vantage_xy_m),
            "footprints": [
                {
                    "camera": c,
                    "azimuth_world_deg": _deg(a),
                    "elevation_deg": _deg(e),
                    "fov_deg": [_deg(w), _deg(h)],
                }
                for c, a, e, w, h in self.footprints
            ],
        }


@dataclass(frozen=True)
class TransitionRecord:
    """The state machine moved from `source` to `target` (None: the mission ended) at rig
    time `stamp_s`, for `reason`."""

    stamp_s: float
    source: str | None
    target: str | None
    reason: str

    def to_json(self) -> dict[str, Any]:
        return {
            "stamp_s": _r(self.stamp_s),
            "from": self.source,
            "to": self.target,
            "reason": self.reason,
        }


@dataclass(frozen=True)
class EventRecord:
    """Something the mission noticed (an eye failing, a filter rejecting a measurement)."""

    stamp_s: float
    kind: str
    message: str

    def to_json(self) -> dict[str, Any]:
        return {"stamp_s": _r(self.stamp_s), "kind": self.kind, "message": self.message}


@dataclass(frozen=True)
class VantageRecord:
    """A vantage shift: from and to (world x, y m), distance driven (m), why there."""

    start_s: float
    end_s: float
    from_xy_m: tuple[float, float]
    to_xy_m: tuple[float, float]
    distance_m: float
    reason: str

    def to_json(self) -> dict[str, Any]:
        return {
            "start_s": _r(self.start_s),
            "end_s": _r(self.end_s),
            "from_xy_m": _vec(self.from_xy_m),
            "to_xy_m": _vec(self.to_xy_m),
            "distance_m": _r(self.distance_m),
            "reason": self.reason,
        }


def _sighting_json(d) -> dict[str, Any]:
    """The JSON fields a scan detection and the scan decision share: camera, seq, stamp,
    pixel, bearing (deg at the edge), confidence."""
    return {
        "camera": d.camera,
        "seq": d.seq,
        "stamp_s": _r(d.stamp_s),
        "center_px": _vec(d.center_px, 3),
        "bearing_deg": {"azimuth": _deg(d.azimuth_rad), "elevation": _deg(d.elevation_rad)},
        "confidence": _r(d.confidence),
    }


@dataclass(frozen=True)
class ScanDetection:
    """A detection in one scan frame (every one is kept, the chosen one marked): camera,
    exposure stamp, pixel, bearing (rad), confidence."""

    camera: str
    stamp_s: float
    center_px: tuple[float, float]
    azimuth_rad: float
    elevation_rad: float
    confidence: float
    chosen: bool
    seq: int | None = None

    def to_json(self) -> dict[str, Any]:
        return {**_sighting_json(self), "chosen": self.chosen}


@dataclass(frozen=True)
class TelemetryRow:
    """One captured frame: stamp (s), camera, phase, every joint (rad, mm), the body pose
    estimate (world x, y m, yaw rad left +), the detection or track pixel (None: none)."""

    stamp_s: float
    camera: str
    phase: str
    joints: dict[str, float]
    pose_xyyaw: tuple[float, float, float]
    center_px: tuple[float, float] | None = None
    seq: int | None = None


@dataclass(frozen=True)
class DetectionRecord:
    """The scan decision: camera, exposure stamp, pixel, bearing from that camera's optical
    centre (robot axes, azimuth right +, elevation up +), range (m) and how it was had
    (`range_source`: "monocular known size", "monocular ground plane" or "default"), the
    target's estimated position in the robot frame at exposure (m)."""

    camera: str
    stamp_s: float
    center_px: tuple[float, float]
    azimuth_rad: float
    elevation_rad: float
    confidence: float
    range_m: float
    range_source: str
    position_robot_m: tuple[float, float, float]
    #: the detecting frame's sequence number (with `camera`, names the frame)
    seq: int | None = None

    def to_json(self) -> dict[str, Any]:
        return {
            **_sighting_json(self),
            "range_m": _r(self.range_m),
            "range_source": self.range_source,
            "position_robot_m": _vec(self.position_robot_m),
        }


@dataclass(frozen=True)
class AlignmentRecord:
    """The body turn (gamma rad, right +; yaw rate rad/s; duration s), the eyes' commanded
    joints after it, and the stereo check: exposure stamp, range (m), robot-frame position."""

    gamma_rad: float
    yaw_rate_rad_s: float
    turn_s: float
    joints: dict[str, float]
    check_stamp_s: float | None
    stereo_range_m: float | None
    position_robot_m: tuple[float, float, float]
    #: the check frames' sequence numbers by camera
    check_seq: dict[str, int] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "check_seq": dict(self.check_seq),
            "gamma_deg": _deg(self.gamma_rad),
            "yaw_rate_deg_s": _deg(self.yaw_rate_rad_s),
            "turn_s": _r(self.turn_s),
            "joints": _joints_json(self.joints),
            "check_stamp_s": _r(self.check_stamp_s),
            "stereo_range_m": _r(self.stereo_range_m),
            "position_robot_m": _vec(self.position_robot_m),
        }


@dataclass(frozen=True)
class ZoomStep:
    """One zoom step: the focal length (mm) reached, exposure stamp, the target's width in
    each eye (px; None where not detected), the range estimate (m) after it."""

    focal_mm: float
    stamp_s: float
    width_px: dict[str, float | None]
    range_m: float

    def to_json(self) -> dict[str, Any]:
        return {
            "focal_mm": _r(self.focal_mm),
            "stamp_s": _r(self.stamp_s),
            "width_px": {k: _r(v, 3) for k, v in self.width_px.items()},
            "range_m": _r(self.range_m),
        }


@dataclass(frozen=True)
class TrackRecord:
    """One tracking frame: exposure stamp, each eye's frame (seq), the centre the mission
    used (px: the refined colour centroid, or a fresh detection's centre) and the particle
    filter's own estimate (px; eyes whose filter ran), match and lost flags, the target's
    estimated world position (m) and range (m), the body command."""

    stamp_s: float
    center_px: dict[str, tuple[float, float]]
    rho: dict[str, float]
    lost: dict[str, bool]
    position_world_m: tuple[float, float, float]
    range_m: float
    drive: tuple[float, float]
    seq: dict[str, int] = field(default_factory=dict)
    filter_px: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: no eye measured the target this frame: the position is the filter's prediction
    predicted: bool = False
    #: the range filter's 1-sigma (m) and whether it is unsure; the measurement rejected
    range_sigma_m: float = 0.0
    unsure: bool = False
    rejected: bool = False

    def to_json(self) -> dict[str, Any]:
        return {
            "stamp_s": _r(self.stamp_s),
            "seq": dict(self.seq),
            "center_px": {k: _vec(v, 3) for k, v in self.center_px.items()},
            "filter_px": {k: _vec(v, 3) for k, v in self.filter_px.items()},
            "rho": {k: _r(v, 4) for k, v in self.rho.items()},
            "lost": dict(self.lost),
            "position_world_m": _vec(self.position_world_m),
            "range_m": _r(self.range_m),
            "drive": {"forward_m_s": _r(self.drive[0]), "yaw_rate_deg_s": _deg(self.drive[1])},
            "predicted": self.predicted,
            "range_sigma_m": _r(self.range_sigma_m),
            "unsure": self.unsure,
            "rejected": self.rejected,
        }


@dataclass
class MissionLog:
    """Everything a mission did, in rig time. `success`: the target was found, aligned,
    zoomed on and tracked for the requested frames; otherwise `reason` says why not."""

    success: bool = False
    reason: str = ""
    phases: list[PhaseSpan] = field(default_factory=list)
    searches: list[SearchRecord] = field(default_factory=list)
    detections: list[DetectionRecord] = field(default_factory=list)
    alignments: list[AlignmentRecord] = field(default_factory=list)
    zoom: list[ZoomStep] = field(default_factory=list)
    track: list[TrackRecord] = field(default_factory=list)
    reacquisitions: int = 0
    #: graded outcome: "success", "degraded" (done, with `degraded_reasons`), "failed",
    #: "no target found"
    outcome: str = "failed"
    degraded_reasons: list[str] = field(default_factory=list)
    search_mode: str = "negative"
    transitions: list[TransitionRecord] = field(default_factory=list)
    events: list[EventRecord] = field(default_factory=list)
    vantages: list[VantageRecord] = field(default_factory=list)
    scan_detections: list[ScanDetection] = field(default_factory=list)
    telemetry: list[TelemetryRow] = field(default_factory=list)

    @property
    def detection(self) -> DetectionRecord | None:
        return self.detections[-1] if self.detections else None

    @property
    def alignment(self) -> AlignmentRecord | None:
        return self.alignments[-1] if self.alignments else None

    def phase_times(self) -> dict[str, float]:
        """Total rig seconds spent in each phase."""
        out = {p: 0.0 for p in PHASES}
        for s in self.phases:
            out[s.phase] = out.get(s.phase, 0.0) + (s.end_s - s.start_s)
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "success": self.success,
            "reason": self.reason,
            "phases": [p.to_json() for p in self.phases],
            "phase_seconds": {k: _r(v) for k, v in self.phase_times().items()},
            "searches": [s.to_json() for s in self.searches],
            "detection": self.detection.to_json() if self.detection else None,
            "detections": [d.to_json() for d in self.detections],
            "alignment": self.alignment.to_json() if self.alignment else None,
            "zoom": [z.to_json() for z in self.zoom],
            "reacquisitions": self.reacquisitions,
            "track": [t.to_json() for t in self.track],
            "outcome": self.outcome,
            "degraded_reasons": list(self.degraded_reasons),
            "search_mode": self.search_mode,
            "search_totals": self.search_totals(),
            "transitions": [t.to_json() for t in self.transitions],
            "events": [e.to_json() for e in self.events],
            "vantages": [v.to_json() for v in self.vantages],
            "scan_detections": [d.to_json() for d in self.scan_detections],
        }

    def search_totals(self) -> dict[str, Any]:
        """What searching cost until the first detection (or in all, when none): scans,
        images, body rotations, body/neck/eye travel (deg), rig seconds."""
        upto = []
        for s in self.searches:
            upto.append(s)
            if s.found:
                break
        found = any(s.found for s in upto)
        return {
            "detected": found,
            "scans": len(upto),
            "images": sum(s.images for s in upto),
            "body_rotations": sum(s.body_rotations for s in upto),
            "neck_rotations": sum(s.neck_rotations for s in upto),
            "eye_rotations": sum(s.eye_rotations for s in upto),
            "body_travel_deg": _deg(sum(s.body_travel_rad for s in upto)),
            "neck_travel_deg": _deg(sum(s.neck_travel_rad for s in upto)),
            "eye_travel_deg": _deg(sum(s.eye_travel_rad for s in upto)),
            "time_to_detect_s": _r(upto[-1].end_s) if found else None,
            "vantage_shifts": sum(
                1 for v in self.vantages if not found or v.end_s <= upto[-1].end_s
            ),
        }

    def dumps(self) -> str:
        return json.dumps(self.to_json(), indent=1, allow_nan=False)


def _joints_json(j: dict[str, float]) -> dict[str, float]:
    return {
        (k.removesuffix("_rad") + "_deg" if k.endswith("_rad") else k): (
            _deg(v) if k.endswith("_rad") else _r(v)
        )
        for k, v in sorted(j.items())
    }
