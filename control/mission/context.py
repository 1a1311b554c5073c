"""What every phase of the mission shares: the rig (through `hw.interface.Rig` only),
the perception, the log, the eyes that still work and the target estimate
(`target_estimate.TargetEstimate`).

Frames: robot and world REP-103 (x forward, y left, z up); pixels OpenCV; radians inside.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from control.aiming import command_checked, world_to_robot
from control.mission.config import MissionConfig
from control.mission.eyes import EyeMonitor
from control.mission.measurement import Measurement, measure
from control.mission.progress import Progress
from control.mission.range_filter import FilterUpdate
from control.mission.target_estimate import TargetEstimate
from control.mission_log import EventRecord, MissionLog, TelemetryRow
from hw.errors import FrameTimeout
from hw.interface import Frame, Rig
from hw.kinematics import RigKinematics
from hw.spec import SIDES
from perception.pipeline import Detection, Perception


class MissionAbort(Exception):
    """The mission cannot go on (both eyes failed); the message says why."""


def yaw_of(T_world_robot: np.ndarray) -> float:
    """Heading (rad, REP-103, left +) of a pose."""
    return math.atan2(float(T_world_robot[1, 0]), float(T_world_robot[0, 0]))


def _camera_of(exc: Exception) -> str | None:
    dev = str(getattr(exc, "device", ""))
    for s in SIDES:
        if dev.startswith(s):
            return s
    return None


class MissionContext:
    """Shared state of one mission run."""

    def __init__(self, rig: Rig, cfg: MissionConfig, perception: Perception | None = None):
        self.rig = rig
        self.cfg = cfg
        self.spec = rig.spec
        self.kin = RigKinematics(rig.spec)
        self.perception = perception or Perception(spec=rig.spec)
        self.log = MissionLog(search_mode=cfg.search_mode)
        self.eyes = EyeMonitor(cfg.black_frame_level, cfg.eye_fail_frames)
        self.progress = Progress(cfg.progress)
        lens = self.spec.lens
        self.search_focal = float(
            lens.focal_min_mm if cfg.search_focal_mm is None else cfg.search_focal_mm
        )
        self.phase = "SEARCH"
        #: where the target is believed to be, shared by every behaviour
        self.target = TargetEstimate(cfg.accel_sigma_m_s2, cfg.gate_sigma, cfg.unsure_range_frac)
        self.last_dets: dict[str, Detection] = {}
        self.last_frames: dict[str, Frame] = {}
        self.tracked = 0
        self.shift_m = 0.0
        self.search_started_s: float | None = None
        #: salient ground points the scans saw (world x, y m, saliency): what may hide it
        self.seen_obstacles: list[tuple[float, float, float]] = []
        #: frames left out because their eye's image was unusable (black)
        self.unusable_frames = 0
        self.period_s = 1.0 / self.spec.sensor.mode(rig.resolution).fps

    # -- the rig ------------------------------------------------------------------------
    def now(self) -> float:
        return self.rig.now_s()

    def command(self, targets: dict[str, float]) -> None:
        command_checked(self.rig, targets)

    def settle(self) -> None:
        self.rig.wait_settled(timeout_s=self.cfg.settle_timeout_s)

    def event(self, kind: str, message: str) -> None:
        self.log.events.append(EventRecord(self.now(), kind, message))

    def capture(self, cameras: tuple[str, ...] = SIDES) -> dict[str, Frame]:
        """The next frame of each named eye that still works; black frames and frame
        timeouts count against the eye (EyeMonitor), and a failed eye is logged and left
        out from then on. Raises MissionAbort when no eye is left."""
        for _ in range(4 * self.cfg.eye_fail_frames + 2):
            cams = tuple(c for c in cameras if c in self.eyes.alive)
            if not self.eyes.alive:
                raise MissionAbort("both eyes failed: " + "; ".join(self.eyes.failed.values()))
            if not cams:
                return {}
            try:
                frames = self.rig.capture(cams)
                break
            except FrameTimeout as exc:
                cam = _camera_of(exc)
                if cam is None:
                    raise
                msg = self.eyes.timed_out(cam, str(exc))
                if msg:
                    self.event("eye_failed", msg)
        else:
            raise MissionAbort("no frames from " + ", ".join(cameras))
        out = {}
        for c, f in frames.items():
            ok, msg = self.eyes.frame_ok(c, f.image)
            if msg:
                self.event("eye_failed", msg)
            T = f.T_world_robot
            self.log.telemetry.append(
                TelemetryRow(
                    stamp_s=f.stamp_s,
                    camera=c,
                    phase=self.phase,
                    joints=f.joints.as_dict(),
                    pose_xyyaw=(float(T[0, 3]), float(T[1, 3]), yaw_of(T)),
                    seq=f.seq,
                )
            )
            if ok:
                out[c] = f
            else:
                self.unusable_frames += 1
        self.progress.tick(self.now(), self.phase, f"eyes {'+'.join(self.eyes.alive)}")
        return out

    def note_pixel(self, frame: Frame, uv: tuple[float, float] | None) -> None:
        """Attach a detection/track pixel to this frame's telemetry row."""
        for i in range(len(self.log.telemetry) - 1, max(-1, len(self.log.telemetry) - 4), -1):
            r = self.log.telemetry[i]
            if r.camera == frame.camera and r.stamp_s == frame.stamp_s:
                self.log.telemetry[i] = dataclasses.replace(r, center_px=uv)
                return

    # -- the target estimate ------------------------------------------------------------
    def range_m(self) -> float:
        """The estimate's range (m) from the eyes' midpoint now (robot frame)."""
        p = world_to_robot(self.rig.pose(), self.target.position_at(self.now()))
        mid = 0.5 * sum(self.kin.T_robot_cam(self.rig.state().positions, s)[:3, 3] for s in SIDES)
        return float(np.linalg.norm(p - mid))

    def measure(
        self,
        frames: dict[str, Frame],
        uv: dict[str, tuple[float, float]],
        bearings: dict,
        mono_range_m: float | None = None,
    ) -> Measurement | None:
        """`measurement.measure` with this mission's perception, rig, pixel noise and
        target estimate: stereo when both eyes see the target, else one eye's ray at
        `mono_range_m` (m; default: the estimate's range)."""
        return measure(
            frames,
            uv,
            bearings,
            perception=self.perception,
            rig=self.rig,
            sigma_px=self.cfg.meas_sigma_px,
            estimate=self.target,
            mono_range_m=mono_range_m,
        )

    def look(
        self, reset: bool = False, restart_on_stereo: bool = False
    ) -> tuple[dict[str, Frame], dict[str, Detection], FilterUpdate | None]:
        """Capture both working eyes, detect, fuse the measurement into the target
        estimate (with `restart_on_stereo`, a stereo fix restarts the filter: after a body
        turn, whose heading the pose estimate knows only as well as the wheels do).
        Returns (frames, detections, FilterUpdate or None)."""
        frames = self.capture()
        dets = {s: self.perception.detect(f) for s, f in frames.items()}
        uv, bearings = {}, {}
        for s, d in dets.items():
            if d.detected:
                uv[s], bearings[s] = d.center_px, d.bearing
                self.note_pixel(frames[s], d.center_px)
        up = None
        if uv:
            mono = None
            if len(uv) == 1 and not self.target.known:
                d = dets[next(iter(uv))]
                mono = d.range_mono_m or self.cfg.default_range_m
            meas = self.measure(frames, uv, bearings, mono)
            stamp = next(iter(frames.values())).stamp_s
            restart = restart_on_stereo and meas is not None and meas.kind == "stereo"
            up = self.target.fuse(meas, stamp, reset=reset or restart)
        self.last_dets, self.last_frames = dets, frames
        return frames, dets, up

    def aim_at_target(self, extra: dict[str, float] | None = None) -> dict[str, float]:
        """Point both eyes at the estimated target position (now), with `extra` joint
        targets; returns the joint targets commanded (rad, mm)."""
        p = world_to_robot(self.rig.pose(), self.target.position_at(self.now()))
        targets = self.kin.aim_targets(p)
        if extra:
            targets.update(extra)
        self.command(targets)
        return targets
