"""What every phase of the mission shares: the rig (through `hw.interface.Rig` only),
the perception, the log, the eyes that still work and the belief about the target.

Frames: robot and world REP-103 (x forward, y left, z up); pixels OpenCV; radians inside.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from control.aiming import command_checked, robot_to_world, world_to_robot
from control.mission.config import MissionConfig
from control.mission.eyes import EyeMonitor
from control.mission.progress import Progress
from control.mission.range_filter import FilterUpdate, RangeFilter, ray_covariance, stereo_sigmas
from control.mission_log import EventRecord, MissionLog, TelemetryRow
from hw.errors import FrameTimeout
from hw.interface import Frame, Rig
from hw.kinematics import RigKinematics, direction_of_bearing
from hw.spec import SIDES
from perception.pipeline import Detection, Perception


class MissionAbort(Exception):
    """The mission cannot go on (both eyes failed); the message says why."""


def point_on_ray(frame: Frame, bearing, range_m: float) -> np.ndarray:
    """Robot-frame point `range_m` (m) from `frame`'s optical centre along a bearing."""
    return frame.T_robot_cam[:3, 3] + range_m * direction_of_bearing(
        bearing.azimuth_rad, bearing.elevation_rad
    )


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
        self.target: RangeFilter | None = None
        #: what started the filter: "stereo" or "mono-<eye>"
        self.filter_source = ""
        #: the gate allowance of the newest measurement() (m^2, 3x3), None for none
        self.gate_extra_m2: np.ndarray | None = None
        #: world position where the target was last measured, and when (rig s)
        self.last_seen: tuple[np.ndarray, float] | None = None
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

    # -- the target belief --------------------------------------------------------------
    def eyes_origin_world(self, frames: dict[str, Frame]) -> np.ndarray:
        f = next(iter(frames.values()))
        mid = np.mean([fr.T_robot_cam[:3, 3] for fr in frames.values()], axis=0)
        return robot_to_world(f.T_world_robot, mid)

    def range_m(self) -> float:
        """The filter's range (m) from the eyes' midpoint now (robot frame)."""
        p = world_to_robot(self.rig.pose(), self.target.position_at(self.now()))
        mid = 0.5 * sum(self.kin.T_robot_cam(self.rig.state().positions, s)[:3, 3] for s in SIDES)
        return float(np.linalg.norm(p - mid))

    def _eye_rates(self, frame: Frame) -> dict[str, float]:
        """The frame's eye's pan and tilt rates (rad/s) from the rig's two newest readings
        before mid-exposure (0 with fewer than two)."""
        hist = self.rig.readings()
        t = frame.mid_exposure_s
        rates = {}
        for joint in (f"{frame.camera}_pan_rad", f"{frame.camera}_tilt_rad"):
            ts, vs = hist.series(joint)
            i = int(np.searchsorted(ts, t, side="right"))
            ok = i >= 2 and ts[i - 1] - ts[i - 2] > 0
            rates[joint] = float((vs[i - 1] - vs[i - 2]) / (ts[i - 1] - ts[i - 2])) if ok else 0.0
        return rates

    def joint_lag_rad(self, frame: Frame) -> float:
        """1-sigma (rad) of an eye's pointing from the age of the joint readings its
        frame carries: the eye's pan and tilt rates, from the rig's two newest readings
        before mid-exposure, times the readings' age (`frame.joints_age_s`; none when the
        readings bracket mid-exposure, age <= 0)."""
        age = float(frame.joints_age_s)
        if not age > 0:
            return 0.0
        return age * math.hypot(*self._eye_rates(frame).values())

    def measurement(
        self,
        frames: dict[str, Frame],
        uv: dict[str, tuple[float, float]],
        bearings: dict,
        mono_range_m: float | None = None,
    ):
        """(world point, covariance m^2, origin, kind) from the eyes' pixels: stereo when
        both see it, else one eye's ray at `mono_range_m` (default: the filter's range).
        None when no eye sees it or the rays do not meet in front."""
        sig = self.cfg.meas_sigma_px
        self.gate_extra_m2 = None
        seen = [s for s in SIDES if s in uv and s in frames]
        if not seen:
            return None
        if len(seen) == 2:
            fl, fr = frames["left"], frames["right"]
            st = self.perception.stereo_from_px(fl, uv["left"], fr, uv["right"])
            if st is not None:
                b = float(np.linalg.norm(fl.T_robot_cam[:3, 3] - fr.T_robot_cam[:3, 3]))
                along, across = stereo_sigmas(st.range_m, fl.intrinsics.fx, b, sig)
                # the joints a frame carries are readings `joints_age_s` old: a moving eye
                # was that much further on, which the pixel noise does not cover. That
                # error is the filter's gate's business (a measurement of a slewing eye is
                # no outlier), not its weighting: a sphere that wide would also throw away
                # the ray's precision across the range, and the eyes would lag the target
                lag = {s: self.joint_lag_rad(frames[s]) for s in SIDES}
                lag_along = st.range_m**2 * math.hypot(*lag.values()) / b
                lag_across = st.range_m * max(lag.values())
                self.gate_extra_m2 = np.eye(3) * max(lag_along, lag_across) ** 2
                mid = 0.5 * (fl.T_robot_cam[:3, 3] + fr.T_robot_cam[:3, 3])
                p = np.asarray(st.position_robot_m)
                # a sphere of the along-range sigma: an anisotropic covariance makes the
                # filter read motion across the ray as motion along it (its cross terms)
                cov = np.eye(3) * max(along, across) ** 2
                return (
                    robot_to_world(fl.T_world_robot, p),
                    cov,
                    robot_to_world(fl.T_world_robot, mid),
                    "stereo",
                )
        s = seen[0]
        f = frames[s]
        if mono_range_m is None:
            if self.target is None:
                return None
            o = robot_to_world(f.T_world_robot, f.T_robot_cam[:3, 3])
            mono_range_m = float(np.linalg.norm(self.target.position_at(f.stamp_s) - o))
            along = max(0.5 * mono_range_m, 1.0)  # one eye: the ray says nothing of range
        else:
            along = max(0.3 * mono_range_m, 0.5)
        p = point_on_ray(f, bearings[s], mono_range_m)
        d = p - f.T_robot_cam[:3, 3]
        across = mono_range_m * sig / f.intrinsics.fx
        R = f.T_world_robot[:3, :3]
        cov = R @ ray_covariance(d, along, across) @ R.T
        origin = robot_to_world(f.T_world_robot, f.T_robot_cam[:3, 3])
        return robot_to_world(f.T_world_robot, p), cov, origin, f"mono-{s}"

    def fuse(self, meas, stamp_s: float, reset: bool = False) -> FilterUpdate | None:
        """Fuse a `measurement()`; start the filter on the first one (or with `reset`)."""
        if meas is None:
            return None
        z, cov, origin, kind = meas
        cfg = self.cfg
        # the first stereo fix replaces a guess along one eye's ray (one eye's monocular
        # range, from the target's size or the ground plane, is looser than triangulation)
        reset = reset or (kind == "stereo" and self.filter_source != "stereo")
        if kind == "stereo":
            self.filter_source = "stereo"
        elif reset or self.target is None:
            self.filter_source = kind
        if self.target is None or reset:
            self.target = RangeFilter(
                z, cov, stamp_s, cfg.accel_sigma_m_s2, cfg.gate_sigma, cfg.unsure_range_frac
            )
            self.last_seen = (np.asarray(z, float), stamp_s)
            return FilterUpdate(True, 0.0, self.target.range_sigma(origin))
        up = self.target.update(z, cov, stamp_s, origin, gate_extra_m2=self.gate_extra_m2)
        if up.accepted:
            self.last_seen = (self.target.position, stamp_s)
        return up

    def look(self, reset: bool = False, restart_on_stereo: bool = False):
        """Capture both working eyes, detect, fuse the measurement (with
        `restart_on_stereo`, a stereo fix restarts the filter: after a body turn, whose
        heading the pose estimate knows only as well as the wheels do). Returns (frames,
        detections, FilterUpdate or None)."""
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
            if len(uv) == 1 and self.target is None:
                d = dets[next(iter(uv))]
                mono = d.range_mono_m or self.cfg.default_range_m
            meas = self.measurement(frames, uv, bearings, mono)
            stamp = next(iter(frames.values())).stamp_s
            restart = restart_on_stereo and meas is not None and meas[3] == "stereo"
            up = self.fuse(meas, stamp, reset=reset or restart)
        self.last_dets, self.last_frames = dets, frames
        return frames, dets, up

    def aim_at_target(self, extra: dict[str, float] | None = None) -> dict[str, float]:
        """Point both eyes at the believed target position (now); returns the targets."""
        p = world_to_robot(self.rig.pose(), self.target.position_at(self.now()))
        targets = self.kin.aim_targets(p)
        if extra:
            targets.update(extra)
        self.command(targets)
        return targets
