"""The simulated rig: the Rig interface over a compiled scene, a renderer and a sensor.

Time is simulated and deterministic: `wait` and `frame` advance the clock; nothing reads
the wall clock. The same seed gives the same scene, noise and vibration.

- Cameras stream independently: camera c exposes at ``offset_c + k / fps`` for
  ``exposure_s`` (the readout mode's fps; offsets 0 under the ideal profile;
  `DEFAULT_EXPOSURE_S` = 1/60 s, an outdoor daylight exposure at 30 fps). `frame(c)`
  returns the first exposure of c that ends at or after the call and is newer than the
  last one returned (a grabber that hands out fresh frames); the clock advances to the end
  of that exposure. The scene is drawn at mid-exposure (no motion blur).
- Joint readings: exact, at every rig tick (every `TICK_S` and every instant the clock
  stops at, mid-exposures included), into a `JointHistory`; each frame's joints are
  interpolated from it at mid-exposure, so under the ideal profile they are exact.
- The body's pose estimate is odometry + inclinometer (synth.body); the base's watchdog
  stops it when `drive` is not called again within `spec.body.watchdog_s` of rig time.
- Ground truth stays here: `truth_request` says what to compute for each frame,
  `truth(frame)` returns it by (camera, seq); `rig_view()` is the Rig to hand to code
  under test (it cannot reach this object).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hw.errors import FrameTimeout
from hw.interface import (
    JOINTS,
    DeviceHealth,
    Frame,
    JointHistory,
    JointReading,
    JointState,
    PoseEstimate,
    Rig,
    check_joint_limits,
    rig_view,
)
from hw.optics import Intrinsics
from hw.spec import SIDES, RigSpec, check_side
from hw.transforms import apply_T, invert_T, make_T
from synth.actuators import JointSet
from synth.backend import Backend, RenderView, make_backend
from synth.blas_threads import blas_on_own_thread
from synth.body import Body
from synth.compiled import CompiledScene
from synth.ground_truth import FrameTruth, TruthRequest, TruthStore
from synth.realism.odometry import PlanarMotion
from synth.realism.profile import RealismProfile, load_realism
from synth.realism.runtime import KnotRotations, RealismRuntime, SlippingBody
from synth.realism.warp import render_warped
from synth.scene import compile_scene, load_scene
from synth.sensor import SensorModel, shared_sensor_model
from synth.truth import project_distorted, target_truth

#: default vibration amplitude (rad rms scale) on sand; rigid floors do not shake
SAND_VIBRATION_RAD = math.radians(0.35)
#: exposure time of every frame (s): 1/60 s, a daylight exposure at 30 fps
DEFAULT_EXPOSURE_S = 1.0 / 60.0
#: the rig tick (s): joint readings at least this often (100 Hz)
TICK_S = 0.01
#: the devices health() reports on
DEVICES = ("left_head", "right_head", "neck", "left_camera", "right_camera", "base")


@dataclass(frozen=True)
class _Exposure:
    """The world at one camera's mid-exposure, recorded when the clock passed it."""

    tick: int
    stamp_s: float
    mid_s: float
    joints: JointState
    T_world_robot: np.ndarray
    T_world_robot_est: np.ndarray
    target_world_m: np.ndarray | None  # None: the scene has no target
    illumination: float


def _charged(method):
    """A Rig API entry: under the realism profile's `time` section, first charge the wall
    time the caller spent computing since the previous call returned to the rig clock."""

    @functools.wraps(method)
    def call(self, *args, **kwargs):
        dt = self._rt.compute.enter()
        if dt > 0:
            self._advance_to(self._clock_s + dt)
        try:
            return method(self, *args, **kwargs)
        finally:
            self._rt.compute.leave()

    return call


class SimRig(Rig):
    """A simulated dual-PTZ rig on a wheeled base in a scene.

    scene: a built-in scene name or a scene file path; resolution: a readout mode of the
    spec's sensor ("320x240"); backend: "pyrender" or "blender"; start_pose: (x m, y m,
    yaw rad) of the body; joints: the initial joint state (rad, mm); sensor_noise: apply
    shot/read noise (quantisation always); vibration_rad: shake amplitude (None: the
    scene's ground decides); exposure_s: every frame's exposure time (s); realism: the
    error profile, or a preset's name or a profile file for `load_realism` (default
    ideal); noise_bank_seed: share the sensor's noise bank with the process's other rigs
    of that seed (synth.sensor.shared_sensor_model); renderer: a renderer session to draw
    with instead of making one (left open on close()).
    """

    def __init__(
        self,
        scene: str | Path = "sand",
        resolution: str = "320x240",
        seed: int = 0,
        backend: str = "pyrender",
        spec: RigSpec | None = None,
        start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
        joints: JointState | None = None,
        sensor_noise: bool = True,
        vibration_rad: float | None = None,
        backend_options: dict | None = None,
        compiled: CompiledScene | None = None,
        exposure_s: float = DEFAULT_EXPOSURE_S,
        realism: RealismProfile | str | Path | None = None,
        noise_bank_seed: int | None = None,
        renderer: Backend | None = None,
    ):
        self.spec = spec or RigSpec()
        if any(self.spec.sensor.distortion):
            raise ValueError(
                "the simulator renders no lens distortion; give a rig spec whose "
                "sensor.distortion is all zeros"
            )
        self.mode = self.spec.sensor.mode(resolution)
        if not (math.isfinite(exposure_s) and 0 < exposure_s <= 1.0 / self.mode.fps):
            raise ValueError(
                f"exposure_s must lie in (0, {1.0 / self.mode.fps:g}] s (one frame period "
                f"at {self.mode.fps:g} fps), got {exposure_s}"
            )
        self.resolution = resolution
        self.seed = seed
        self.scene = compiled or compile_scene(load_scene(scene, require_target=False), seed)
        #: the error profile (synth.realism) and this unit's models of it
        blas_on_own_thread()  # small products: BLAS threads only spin (synth.blas_threads)
        if realism is None or isinstance(realism, (str, Path)):
            realism = load_realism(realism or "ideal")  # a preset's name or a profile file
        self.realism = realism
        self._rt = RealismRuntime(self.realism, self.spec, resolution, seed, TICK_S)
        #: the kinematics the rig believes (nominal) and the one the renderer draws
        self.kinematics = self._rt.errors.nominal_kinematics
        self.true_kinematics = self._rt.errors.true_kinematics
        self.joints = JointSet(self.spec, joints)
        if vibration_rad is None:
            vibration_rad = SAND_VIBRATION_RAD if self.scene.ground == "sand" else 0.0
        body_args = (self.spec, self.scene.terrain, seed, start_pose, vibration_rad)
        if self.realism.body.enabled or self.realism.gyro.enabled:
            motion = PlanarMotion(
                self.realism.body,
                self.scene.ground,
                start_pose,
                seed,
                self.realism.unit_seed,
                gyro=self.realism.gyro,
            )
            self.body: Body = SlippingBody(*body_args, motion=motion)
        else:
            self.body = Body(*body_args)
        sensor_spec, sensor_extra = self._rt.sensor_options(self.spec)
        if noise_bank_seed is None:
            self.sensor = SensorModel(
                sensor_spec, self.mode.binning, seed, noise=sensor_noise, **sensor_extra
            )
        else:  # a bank shared with the process's other rigs (synth.sensor.shared_sensor_model)
            self.sensor = shared_sensor_model(
                sensor_spec, self.mode.binning, noise_bank_seed, noise=sensor_noise, **sensor_extra
            )
        self._rng = np.random.default_rng([seed, 11])
        self._backend_name = backend
        self._backend_options = backend_options or {}
        self._backend: Backend | None = renderer
        #: a renderer handed in stays open when the rig closes (its owner closes it)
        self._owns_backend = renderer is None
        self._clock_s = 0.0
        self._target_fn: Callable[[float], tuple[float, float, float]] | None = None
        #: the target's fixed centre (m, world); None for a scene without a target
        self._target_pos = (
            None
            if self.scene.target is None
            else np.asarray(self.scene.target.position_world_m, float)
        )
        self._illumination = 1.0
        #: exposure time (s) and start offset (s) of each camera's exposure ticks
        ex = self._rt.exposure
        if ex.p.enabled and ex.span_s > 1.0 / self.mode.fps:
            raise ValueError(
                f"realism exposure_s + readout_s = {ex.span_s:g} s exceeds one frame period "
                f"({1.0 / self.mode.fps:g} s at {self.mode.fps:g} fps)"
            )
        self.exposure_s = ex.exposure_s if ex.p.enabled else float(exposure_s)
        self.camera_offset_s = dict(ex.offset_s)
        self._knots: dict[str, dict[int, list]] = {s: {} for s in SIDES}
        self._last_tick = {s: -1 for s in SIDES}
        self._seq = {s: 0 for s in SIDES}
        self._exposures: dict[str, dict[int, _Exposure]] = {s: {} for s in SIDES}
        self._history = JointHistory(maxlen_s=2.0)
        self._drive_deadline_s: float | None = None
        #: injected faults: device -> (message, rig time it came)
        self._faults: dict[str, tuple[str, float]] = {}
        #: what truth to compute for each frame, and the truth kept by (camera, seq)
        self.truth_request = TruthRequest()
        self._truths = TruthStore()
        #: the last commanded targets (commands in flight under realism included)
        self._goals: dict[str, float] = dict(self.joints.goals)
        # the start-up query of every joint (a driver reads all positions once)
        for j, v in self.joints.positions(0.0).as_dict().items():
            self._history.add(JointReading(j, 0.0, v))
        self._read_joints(0.0)
        for s in SIDES:
            self._record_exposures(s, -math.inf, 0.0)

    # --- the Rig interface ---------------------------------------------------------------

    @_charged
    def now_s(self) -> float:
        return self._clock_s

    @_charged
    def frame(self, camera: str, timeout_s: float = 1.0) -> Frame:
        check_side(camera)
        period = 1.0 / self.mode.fps
        off, e = self.camera_offset_s[camera], self._span_s
        first = math.ceil((self._clock_s - off - e) / period - 1e-9)
        k = max(self._last_tick[camera] + 1, first - 1, 0)
        while self._tick_start(camera, k) + e < self._clock_s - 1e-12:
            k += 1
        dropped = 0
        while self._rt.exposure.dropped(camera, k):
            k, dropped = k + 1, dropped + 1
        t_start = self._tick_start(camera, k)
        if t_start + e - self._clock_s > timeout_s:
            self._advance_to(self._clock_s + timeout_s)
            raise FrameTimeout(f"{camera}_camera", f"no frame within {timeout_s:g} s")
        self._advance_to(t_start + e)
        exp = self._exposures[camera].pop(k)
        self._last_tick[camera] = k
        for old in [i for i in self._exposures[camera] if i < k]:
            del self._exposures[camera][old]
        return self._render(camera, exp, dropped)

    @_charged
    def command(self, targets: dict[str, float], speeds: dict[str, float] | None = None) -> None:
        if not self.realism.commands.enabled:
            self.joints.command(self._clock_s, targets, speeds)
            return
        _check_command(self.spec, targets, speeds)  # refused now, as a driver would
        goals = {**self.joints.positions(self._clock_s).as_dict(), **self._goals}
        self._rt.pending_commands.push(
            self._rt.commands.schedule(self._clock_s, targets, speeds, goals)
        )
        self._goals.update({j: float(v) for j, v in targets.items()})

    @_charged
    def command_velocity(self, velocities: dict[str, float]) -> None:
        if not self.realism.commands.enabled:
            self.joints.command_velocity(self._clock_s, velocities)
            return
        _check_velocities(velocities)
        self._rt.pending_commands.push(
            self._rt.commands.schedule_velocity(self._clock_s, velocities)
        )
        for j in velocities:
            self._goals.pop(j, None)

    def commanded(self) -> dict[str, float]:
        if self.realism.commands.enabled:
            return dict(self._goals)
        return dict(self.joints.goals)

    @_charged
    def readings(self) -> JointHistory:
        return self._history.copy()  # a snapshot: the rig reads on into its own

    @_charged
    def drive(self, forward_m_s: float, yaw_rate_rad_s: float) -> None:
        self.body.set_velocity(forward_m_s, yaw_rate_rad_s)
        moving = forward_m_s != 0.0 or yaw_rate_rad_s != 0.0
        self._drive_deadline_s = self._clock_s + self.spec.body.watchdog_s if moving else None

    @_charged
    def pose_estimate(self) -> PoseEstimate:
        return PoseEstimate(self._clock_s, self.body.pose_estimate(), "odometry+inclinometer")

    @_charged
    def wait(self, duration_s: float) -> None:
        if not duration_s >= 0:
            raise ValueError(f"wait duration must be >= 0 s, got {duration_s}")
        self._advance_to(self._clock_s + duration_s)

    def health(self) -> dict[str, DeviceHealth]:
        """Every device of DEVICES: ok, unless a fault was injected (`inject_fault`): then
        not ok with its message, one error, and last answered when the fault came."""
        out = {}
        for d in DEVICES:
            if d in self._faults:
                message, since_s = self._faults[d]
                out[d] = DeviceHealth(d, False, message, 1, since_s)
            else:
                out[d] = DeviceHealth(d, True, "ok", 0, self._clock_s)
        return out

    def safe_stop(self) -> None:
        self._rt.pending_commands.clear()
        try:
            self.joints.command_velocity(self._clock_s, {j: 0.0 for j in JOINTS})
        except Exception:  # noqa: BLE001 - a safe stop never raises
            pass
        self.body.set_velocity(0.0, 0.0)
        self._drive_deadline_s = None

    def close(self) -> None:
        if self._backend is not None and self._owns_backend:
            self._backend.close()
        self._backend, self._owns_backend = None, True

    # --- simulator-only API (evaluation code; never handed to code under test) -------------

    def rig_view(self) -> Rig:
        """This rig through the Rig API only: what code under test gets."""
        return rig_view(self)

    def inject_fault(self, device: str, message: str) -> None:
        """Make `health()` report `device` (one of DEVICES: "left_head", "left_camera",
        "base", ...) failed with `message` from now on, until `clear_fault(device)`: a
        test instrument for code that watches health (the device keeps working)."""
        if device not in DEVICES:
            raise ValueError(f"unknown device {device!r}; devices are {', '.join(DEVICES)}")
        if not isinstance(message, str) or not message:
            raise ValueError("a fault needs a message saying what is wrong")
        self._faults[device] = (message, self._clock_s)

    def clear_fault(self, device: str) -> None:
        """Undo `inject_fault(device)` (nothing if it has none)."""
        self._faults.pop(device, None)

    def truth(self, frame_or_key: Frame | tuple[str, int]) -> FrameTruth:
        """The truth of a frame this rig returned, by the frame or its (camera, seq)."""
        return self._truths.get(frame_or_key)

    def frames_returned(self) -> dict[str, int]:
        """How many frames each camera has returned."""
        return dict(self._seq)

    def capture_truth(
        self, cameras: tuple[str, ...] = SIDES, request: TruthRequest | None = None
    ) -> tuple[dict[str, Frame], dict[str, FrameTruth]]:
        """`capture(cameras)` with `request` (default: `truth_request`) for these frames
        only; returns the frames and their truth by camera."""
        saved = self.truth_request
        self.truth_request = request or saved
        try:
            frames = self.capture(cameras)
        finally:
            self.truth_request = saved
        return frames, {c: self.truth(f) for c, f in frames.items()}

    @property
    def backend(self) -> Backend:
        if self._backend is None:
            self._backend = make_backend(self._backend_name, self.scene, **self._backend_options)
        return self._backend

    def set_target(self, position_world_m: tuple[float, float, float]) -> None:
        """Put the target's centre at a fixed world position (m) from now on (exposures whose
        middle has passed keep what they saw); a ValueError in a scene without a target."""
        self._need_target()
        p = np.asarray(position_world_m, float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"target position must be 3 finite numbers, got {position_world_m}")
        self._target_fn = None
        self._target_pos = p

    def set_illumination(self, scale: float) -> None:
        """Scale all of the scene's light (sun and sky) by `scale` from the next exposure on:
        a cloud over the sun, a dimmer indoors. The exposure stays fixed, as on the robot."""
        if not (math.isfinite(scale) and scale >= 0):
            raise ValueError(f"illumination scale must be a finite number >= 0, got {scale}")
        self._illumination = float(scale)

    def set_target_trajectory(self, fn: Callable[[float], tuple[float, float, float]]) -> None:
        """Move the target along `fn(t_s) -> (x, y, z)` world metres (rig time); a
        ValueError in a scene without a target."""
        self._need_target()
        self._target_fn = fn

    def _need_target(self) -> None:
        if self.scene.target is None:
            raise ValueError(f"scene {self.scene.name!r} has no target to place or move")

    def target_position(self, t_s: float | None = None) -> np.ndarray | None:
        """The target's true centre (m, world) at rig time `t_s` (default now); None in a
        scene without a target."""
        t = self._clock_s if t_s is None else t_s
        if self._target_pos is None and self._target_fn is None:
            return None
        if self._target_fn is not None:
            return np.asarray(self._target_fn(t), float)
        return self._target_pos

    def true_pose(self) -> np.ndarray:
        """T_world_robot now with vibration (ground truth; control must use `pose()`)."""
        return self.body.pose_true(self._clock_s)

    # --- the simulation ---------------------------------------------------------------------

    def _read_joints(self, t_s: float) -> None:
        """The joint readings due by `t_s`: under the ideal profile an exact reading of
        every joint at every tick; else polled, late, quantised (synth.realism.joints)."""
        if self.realism.joints.enabled:
            self._rt.sample_joints(t_s, self.joints.positions)
            for j, stamp, v in self._rt.deliver_readings(t_s):
                self._history.add(JointReading(j, stamp, v))
            return
        js = self.joints.positions(t_s).as_dict()
        for j in JOINTS:
            self._history.add(JointReading(j, t_s, js[j]))

    def _true_intrinsics(self, side: str, focal_mm: float) -> Intrinsics:
        """The camera model the renderer draws with (the nominal one under ideal)."""
        return self._rt.errors.true_intrinsics(side, focal_mm)

    @property
    def _span_s(self) -> float:
        """From a frame's first row's start of exposure to its last row's end (s)."""
        ex = self._rt.exposure
        return ex.span_s if ex.p.enabled else self.exposure_s

    def _tick_start(self, side: str, k: int) -> float:
        """Start of exposure of camera `side`'s tick k (offset and jitter included)."""
        if self._rt.exposure.p.enabled:
            return self._rt.exposure.tick_start_s(side, k)
        return self.camera_offset_s[side] + k / self.mode.fps

    def _ticks_near(self, side: str, t0: float, t1: float, lead: float):
        """Ticks whose time `start + lead` might lie in (t0, t1] (jitter included)."""
        period = 1.0 / self.mode.fps
        base = self.camera_offset_s[side] + lead
        k = max(0, math.floor((t0 - base) / period) - 1) if math.isfinite(t0) else 0
        while base + (k - 1) * period <= t1:
            yield k
            k += 1

    def _exposure_mids(self, side: str, t0: float, t1: float) -> list[tuple[float, int]]:
        """(mid-exposure s, tick) of camera `side`'s exposures with mid in (t0, t1]."""
        half = 0.5 * self._span_s
        out = []
        for k in self._ticks_near(side, t0, t1, half):
            mid = self._tick_start(side, k) + half
            if t0 < mid <= t1:
                out.append((mid, k))
        return out

    def _knot_events(self, side: str, t0: float, t1: float) -> list[tuple[float, int]]:
        """(time, tick * 16 + knot) of the camera orientations the warp needs in (t0, t1]."""
        if not self._rt.exposure.p.enabled or self._rt.exposure.span_s <= 0:
            return []
        out = []
        for k in self._ticks_near(side, t0 - self._span_s, t1, 0.0):
            for i, t in enumerate(self._rt.knot_times(self._tick_start(side, k))):
                if t0 < t <= t1:
                    out.append((t, k * 16 + i))
        return out

    def _record_knot(self, side: str, code: int, t_s: float) -> None:
        k = code // 16
        R = None  # None: the camera is still (nothing to compute)
        body = self.body
        wheels = (
            (body.motion.wheel_v, body.motion.wheel_w)
            if isinstance(body, SlippingBody)
            else (body.v, body.w)
        )
        joints = ("neck_pan_rad", f"{side}_pan_rad", f"{side}_tilt_rad")
        if any(wheels) or any(self.joints.velocity(j, t_s) for j in joints):
            T = body.pose_true(t_s) @ self._rt.errors.true_T_robot_cam(
                self.joints.positions(t_s), side
            )
            R = T[:3, :3]
        self._knots[side].setdefault(k, []).append((t_s, R))
        for old in [i for i in self._knots[side] if i < k - 4]:
            del self._knots[side][old]

    def _knot_rotations(self, side: str, tick: int) -> KnotRotations | None:
        """The camera's recorded orientations over one frame (None: it stood still)."""
        knots = self._knots[side].pop(tick, None)
        if not knots or all(R is None for _, R in knots):
            return None
        moving = [R for _, R in knots if R is not None]
        # still before the motion began (or after it ended): the nearest recorded one
        filled, last = [], moving[0]
        for t, R in knots:
            last = R if R is not None else last
            filled.append((t, last))
        return KnotRotations([t for t, _ in filled], [R for _, R in filled])

    def _record_exposures(self, side: str, t0: float, t1: float) -> None:
        for t, code in self._knot_events(side, t0, t1):
            self._record_knot(side, code, max(t, 0.0))
        for mid, k in self._exposure_mids(side, t0, t1):
            self._snapshot(side, k, mid)

    def _snapshot(self, side: str, k: int, mid: float) -> None:
        self._exposures[side][k] = _Exposure(
            tick=k,
            stamp_s=self._tick_start(side, k),
            mid_s=mid,
            joints=self.joints.positions(mid),
            T_world_robot=self.body.pose_true(mid),
            T_world_robot_est=self.body.pose_estimate(),
            target_world_m=_copy_or_none(self.target_position(mid)),
            illumination=self._illumination,
        )
        keep = sorted(self._exposures[side])[-4:]
        for old in [i for i in self._exposures[side] if i not in keep]:
            del self._exposures[side][old]

    def _advance_to(self, t_s: float) -> None:
        """Run the world to `t_s`: the body (and its watchdog), a joint reading at every
        rig tick, and the state at every camera's mid-exposure, in time order."""
        t0 = self._clock_s
        if t_s <= t0:
            return
        events: list[tuple[float, int, str, int]] = []
        k = math.floor(t0 / TICK_S + 1e-9) + 1
        while k * TICK_S < t_s - 1e-12:
            events.append((k * TICK_S, 1, "", 0))
            k += 1
        for side in SIDES:
            events.extend((mid, 2, side, kk) for mid, kk in self._exposure_mids(side, t0, t_s))
            events.extend((t, 3, side, c) for t, c in self._knot_events(side, t0, t_s))
        pending = self._rt.pending_commands
        while (tc := pending.next_time()) is not None and tc <= t_s:
            for c in pending.pop_due(tc):
                events.append((max(c.at_s, t0), -1, "", c))
        if self._drive_deadline_s is not None and t0 < self._drive_deadline_s <= t_s:
            events.append((self._drive_deadline_s, 0, "", 0))
        events.sort()
        for t, kind, side, kk in events:
            self.body.advance_to(t)
            if kind == -1:  # a command reaches its joint (realism: commands)
                self._read_joints(t)  # encoders read before the move changes
                if kk.velocity:
                    self.joints.command_velocity(t, {kk.joint: kk.value})
                else:
                    speeds = {kk.joint: kk.speed} if kk.speed is not None else None
                    self.joints.command(t, {kk.joint: kk.value}, speeds)
            elif kind == 3:
                self._record_knot(side, kk, t)
            elif kind == 0:  # the watchdog: no drive command for watchdog_s
                self.body.set_velocity(0.0, 0.0)
                self._drive_deadline_s = None
            elif kind == 1:
                self._read_joints(t)
            else:
                self._read_joints(t)
                self._snapshot(side, kk, t)
        self.body.advance_to(t_s)
        self._clock_s = t_s
        self._read_joints(t_s)

    def _render(self, side: str, exp: _Exposure, dropped: int = 0) -> Frame:
        """Draw an exposure; keep its truth; return the frame with what the rig knows."""
        joints_true = exp.joints
        intr_true = self._true_intrinsics(side, joints_true.focal_mm(side))
        T_robot_cam_true = self._rt.errors.true_T_robot_cam(joints_true, side)
        T_world_cam = exp.T_world_robot @ T_robot_cam_true
        want = self.truth_request
        plan = self._rt.warp_plan(intr_true, self._knot_rotations(side, exp.tick), exp.stamp_s)
        out = render_warped(
            self.backend,
            RenderView(
                T_world_cam,
                intr_true,
                None if exp.target_world_m is None else make_T(t=exp.target_world_m),
                want.depth,
                want.mask,
                want.instances,
                want_normals=want.normals,
            ),
            plan,
            supersample_mask=self._backend_name == "pyrender",
        )
        radiance = (
            out.radiance
            if exp.illumination == 1.0
            else (out.radiance * np.float32(exp.illumination))
        )
        image = self.sensor.apply(radiance, self._rng)
        joints, age = self._history.at(exp.mid_s)
        seq = self._seq[side]
        self._seq[side] += 1
        if want.any:
            self._truths.put(
                (side, seq),
                FrameTruth(
                    T_world_robot=exp.T_world_robot,
                    T_world_cam=T_world_cam,
                    target=_distorted_centre(
                        target_truth(
                            self.scene,
                            exp.target_world_m,
                            exp.T_world_robot,
                            T_world_cam,
                            intr_true,
                            out.mask,
                        ),
                        exp.target_world_m,
                        T_world_cam,
                        intr_true,
                    ),
                    target_position_world_m=None
                    if exp.target_world_m is None
                    else tuple(float(v) for v in exp.target_world_m),
                    mask=out.mask if want.mask else None,
                    depth_m=out.depth_m if want.depth else None,
                    joints=joints_true,
                    intrinsics=intr_true,
                    T_robot_cam=T_robot_cam_true,
                    instance_ids=out.instance_ids if want.instances else None,
                    normals_cam=out.normals_cam if want.normals else None,
                ),
            )
        return Frame(
            image=image,
            camera=side,
            seq=seq,
            stamp_s=exp.stamp_s,
            exposure_s=self._span_s,
            dropped=dropped,
            joints=joints,
            joints_age_s=age,
            intrinsics=self._rt.errors.nominal_intrinsics(side, joints.focal_mm(side)),
            T_robot_cam=self.kinematics.T_robot_cam(joints, side),
            T_world_robot=exp.T_world_robot_est,
        )


def _copy_or_none(position_world_m) -> np.ndarray | None:
    """A float copy of a target position (m), or None (a scene without a target)."""
    return None if position_world_m is None else np.array(position_world_m, float)


def _check_command(spec: RigSpec, targets: dict, speeds: dict | None) -> None:
    """What JointSet.command refuses, checked when a command is given (it acts later)."""
    check_joint_limits(spec, targets)
    for name, v in (speeds or {}).items():
        if name not in targets:
            raise ValueError(f"speed given for {name!r}, which has no target")
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"speed for {name} must be > 0, got {v}")


def _check_velocities(velocities: dict) -> None:
    for name, v in velocities.items():
        if name not in JOINTS:
            raise ValueError(f"unknown joint {name!r}; joints are {', '.join(JOINTS)}")
        if not math.isfinite(v):
            raise ValueError(f"velocity for {name} must be finite, got {v}")


def _distorted_centre(truth, target_world_m, T_world_cam: np.ndarray, intr: Intrinsics):
    """The truth's target centre through the lens's distortion, where the renderer drew it
    (target_truth projects with the pinhole); an absent target's truth as it is."""
    if not any(intr.dist) or truth.center_px is None:
        return truth
    c_cam = apply_T(invert_T(T_world_cam), np.asarray(target_world_m, float)[None])
    uv = project_distorted(c_cam, intr)[0]
    return dataclasses.replace(truth, center_px=(float(uv[0]), float(uv[1])))
