"""The whole robot as devices: PTZ heads, a RoboClaw base and two MJPEG cameras whose
frames the simulator renders from the heads' current angles and zoom, on the wall clock.

- Heads (`synth.emulators.ptz`): ``pelco-d`` puts the left head (address 1), the right
  head (2) and the neck (3: a third head whose pan is the neck; its tilt and zoom are
  unused) on one pty, as on an RS-485 bus; ``visca-ip`` runs three VISCA-over-IP heads on
  ephemeral UDP ports of 127.0.0.1 (left, right, neck). Every axis moves with the
  RigSpec's actuator limits (the neck's pan with the neck's), within the RigSpec's joint
  limits, which the calibrations written to rig.toml carry too.
- The base (`synth.emulators.base`): a RoboClaw on a pty. The simulator's `Body` (SimRig's
  unicycle on the terrain, vibration on sand) is driven by the wheel travel the emulated
  encoders count, so the body moves exactly as the encoders say (no slip).
- Cameras (`synth.emulators.mjpeg.MjpegServer`, 127.0.0.1): at each exposure tick
  (``fps``, the readout mode's by default) the camera waits for mid-exposure, takes the true
  joints of that instant from the heads, the body pose and the target position, and
  renders (SimRig's backend, kinematics and sensor model; the nominal camera model: no
  realism profile), then serves the JPEG. One thread owns the renderer (EGL contexts are
  per thread), so the two cameras render in turn.
- The target rests on the terrain and moves at `target_speed_m_s` along
  `target_heading_deg` from the first frame served on.

Truth (for scoring afterwards, never served): ``DIR/truth/{left,right}.jsonl``, one JSON
line per served frame keyed by camera and the server's frame index (``X-Frame-Index``),
with its start of exposure on ``time.monotonic()`` (the clock every process on the machine
shares, the drivers' stamp clock), the true joints, body pose, camera pose, target
position and the target's image truth; ``DIR/emulator.json`` says what runs where and the
body's true start pose. `EmulatorTruth` reads them back as `FrameTruth`s.

Not deterministic: the wall clock and the machine's load decide when frames are exposed
and when commands arrive; the scene, the seed's layout and the device models are fixed.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from hw.atomic_io import write_text_atomic
from hw.interface import JointState
from hw.kinematics import RigKinematics
from hw.optics import intrinsics_for
from hw.protocols.calibration import HeadCalibration
from hw.spec import SIDES, RigSpec
from hw.transforms import invert_T, make_T
from synth.actuators import Axis
from synth.backend import RenderView, make_backend
from synth.blas_threads import blas_on_own_thread
from synth.body import Body
from synth.emulators.base import RoboClawEmulator
from synth.emulators.mjpeg import MjpegServer
from synth.emulators.ptz import EmulatedHead, SerialPtzEmulator, ViscaIpEmulator
from synth.ground_truth import FrameTruth, TargetTruth
from synth.scene import compile_scene, load_scene, target_rest_position
from synth.sensor import SensorModel
from synth.sim_rig import DEFAULT_EXPOSURE_S, SAND_VIBRATION_RAD
from synth.truth import target_truth

PTZ_KINDS = ("pelco-d", "visca-ip")
#: Pelco-D addresses of the heads on the bus
PELCO_ADDRESSES = {"left": 1, "right": 2, "neck": 3}
HEADS = ("left", "right", "neck")
#: the base's calibration (rig.toml [base]); geometry from the RigSpec
BASE_COUNTS_PER_REV = 2000
#: world-thread period (s): the body follows the encoders at least this often
WORLD_TICK_S = 0.005


def _deg(v: float) -> float:
    return round(math.degrees(v), 6)


def head_calibration_table(spec: RigSpec, ptz: str, head: str) -> dict:
    """The rig.toml calibration table of one emulated head: the protocol's model with the
    RigSpec's joint limits and speeds and the lens's focal range."""
    lens = spec.lens
    if head == "neck":
        pan_lo, pan_hi = spec.joint_limits_rad("neck_pan_rad")
        tilt_lo, tilt_hi = spec.joint_limits_rad("left_tilt_rad")
        pan_speed = spec.joint_speed_accel("neck_pan_rad")[0]
    else:
        pan_lo, pan_hi = spec.joint_limits_rad(f"{head}_pan_rad")
        tilt_lo, tilt_hi = spec.joint_limits_rad(f"{head}_tilt_rad")
        pan_speed = spec.joint_speed_accel(f"{head}_pan_rad")[0]
    tilt_speed = spec.joint_speed_accel("left_tilt_rad")[0]
    t: dict = {"model": ptz}
    if ptz == "pelco-d":
        t["address"] = PELCO_ADDRESSES[head]
    t["pan"] = {
        "min_deg": _deg(pan_lo),
        "max_deg": _deg(pan_hi),
        "max_speed_deg_s": _deg(pan_speed),
    }
    t["tilt"] = {
        "min_deg": _deg(tilt_lo),
        "max_deg": _deg(tilt_hi),
        "max_speed_deg_s": _deg(tilt_speed),
    }
    counts = [0, 65535] if ptz == "pelco-d" else [0, 0x4000]
    t["zoom"] = {"counts": counts, "focal_mm": [lens.focal_min_mm, lens.focal_max_mm]}
    return t


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v, allow_nan=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(float(v))
    return str(v)


def to_toml(doc: dict) -> str:
    """A nested dict of tables (dicts) and values as TOML (what rig.toml needs only)."""
    out: list[str] = []

    def table(prefix: str, d: dict) -> None:
        values = {k: v for k, v in d.items() if not isinstance(v, dict)}
        subs = {k: v for k, v in d.items() if isinstance(v, dict)}
        if prefix and (values or not subs):
            out.append(f"[{prefix}]")
        for k, v in values.items():
            out.append(f"{k} = {_toml_value(v)}")
        if prefix and (values or not subs):
            out.append("")
        for k, v in subs.items():
            table(f"{prefix}.{k}" if prefix else k, v)

    table("", doc)
    return "\n".join(out).rstrip() + "\n"


class _HeadAxes:
    """The emulated heads by role, and the true joint state they hold at an instant."""

    def __init__(self, heads: dict[str, EmulatedHead]):
        self.heads = heads

    def joints_at(self, t_mono: float) -> JointState:
        """The heads' true positions at monotonic time `t_mono` (clamped to their limits)."""
        v = {}
        for role, head in self.heads.items():
            with head.lock:
                for axis in ("pan", "tilt", "zoom"):
                    lo, hi = head.limits(axis)
                    v[(role, axis)] = min(hi, max(lo, head.axes[axis].at(t_mono - head.t0)[0]))
        return JointState(
            neck_pan_rad=v[("neck", "pan")],
            left_pan_rad=v[("left", "pan")],
            left_tilt_rad=v[("left", "tilt")],
            right_pan_rad=v[("right", "pan")],
            right_tilt_rad=v[("right", "tilt")],
            left_focal_mm=v[("left", "zoom")],
            right_focal_mm=v[("right", "zoom")],
        )


class EmulatedRig:
    """The robot as devices on loopback (see the module doc); `start()` opens them all,
    warms the renderer up and writes ``directory/rig.toml``; `close()` stops them.

    scene/seed: the simulator's scene; ptz: "pelco-d" or "visca-ip"; resolution: the
    sensor's readout mode; fps: the cameras' frame rate (None: the mode's); exposure_s;
    quality: JPEG quality; target_xyz: the target's start (None: the scene's), resting on
    the terrain; wire_baud: the serial lines' baud (heads; the base runs at 38400);
    poll_hz: the head poll rate written to rig.toml; live: a started
    hw.recording.live.LiveServer that shows every served frame with its true joints, body
    pose and target (left open on close()).
    """

    def __init__(
        self,
        directory: str | Path,
        scene: str | Path = "sand",
        seed: int = 0,
        ptz: str = "pelco-d",
        resolution: str = "320x240",
        fps: float | None = None,
        exposure_s: float = DEFAULT_EXPOSURE_S,
        quality: int = 90,
        target_xyz: tuple[float, float, float] | None = None,
        target_speed_m_s: float = 0.15,
        target_heading_deg: float = 90.0,
        wire_baud: int = 9600,
        poll_hz: float = 10.0,
        spec: RigSpec | None = None,
        sensor_noise: bool = True,
        live=None,
    ):
        if ptz not in PTZ_KINDS:
            raise ValueError(f"ptz must be one of {', '.join(PTZ_KINDS)}, got {ptz!r}")
        blas_on_own_thread()  # small products: BLAS threads only spin (synth.blas_threads)
        self.dir = Path(directory)
        self.spec = spec or RigSpec()
        self.mode = self.spec.sensor.mode(resolution)
        self.resolution = resolution
        self.fps = float(fps or self.mode.fps)
        if not (math.isfinite(self.fps) and 0 < self.fps <= 120):
            raise ValueError(f"fps must be in (0, 120], got {fps!r}")
        if not (math.isfinite(exposure_s) and 0 < exposure_s <= 1.0 / self.fps):
            raise ValueError(
                f"exposure_s must lie in (0, {1.0 / self.fps:g}] s (one frame period), "
                f"got {exposure_s}"
            )
        if not (math.isfinite(target_speed_m_s) and 0 <= target_speed_m_s <= 2.0):
            raise ValueError(f"target speed must be in 0..2 m/s, got {target_speed_m_s}")
        self.exposure_s = float(exposure_s)
        self.ptz = ptz
        self.quality = int(quality)
        self.wire_baud = int(wire_baud)
        self.poll_hz = float(poll_hz)
        self.seed = int(seed)
        self.scene_name = str(scene)
        self.scene = compile_scene(load_scene(scene), seed)
        self.kinematics = RigKinematics(self.spec)
        vib = SAND_VIBRATION_RAD if self.scene.ground == "sand" else 0.0
        self.body = Body(self.spec, self.scene.terrain, seed, (0.0, 0.0, 0.0), vib)
        self.T_world_robot_start = self.body.pose_true(0.0)
        self.sensor = SensorModel(self.spec.sensor, self.mode.binning, seed, noise=sensor_noise)
        self._rng = np.random.default_rng([seed, 11])
        start = np.asarray(
            self.scene.target.position_world_m if target_xyz is None else target_xyz, float
        )
        h = math.radians(target_heading_deg)
        self._target_start = start
        self._target_vel = target_speed_m_s * np.array([math.cos(h), math.sin(h)])
        from synth.placement import stop_at_objects

        # the target stops where its straight path first meets an object
        self._target_xy = stop_at_objects(
            self.scene, lambda t: tuple(self._target_start[:2] + self._target_vel * t)
        )
        self.target_speed_m_s = float(target_speed_m_s)
        self.target_heading_deg = float(target_heading_deg)
        self._target_t0: float | None = None  # monotonic time of the first exposure served
        self._world_lock = threading.Lock()
        self._stop = threading.Event()
        self._renderer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rig-render")
        self._backend = None
        self._truth_files: dict[str, object] = {}
        self._truth_lock = threading.Lock()
        self.cameras: dict[str, MjpegServer] = {}
        self.head_emulators: list = []
        self.heads: dict[str, EmulatedHead] = {}
        self.base: RoboClawEmulator | None = None
        self._threads: list[threading.Thread] = []
        self.render_s: list[float] = []  # render + sensor time of recent frames
        self.latency_s = 0.0
        self.frames_served = {s: 0 for s in SIDES}
        self.live = live

    # -- life cycle -------------------------------------------------------------------
    def start(self) -> EmulatedRig:
        self.dir.mkdir(parents=True, exist_ok=True)
        (self.dir / "truth").mkdir(exist_ok=True)
        try:
            self._start_heads()
            self.base = RoboClawEmulator(0x80, wire_baud=38400)
            self._body_t = time.monotonic()
            self._t_world0 = self._body_t
            self._counts_prev = tuple(self.base.controller.counts)
            t = threading.Thread(target=self._world, name="rig-world", daemon=True)
            t.start()
            self._threads.append(t)
            self._warm_up()
            self._truth_files["commands"] = open(self.dir / "truth" / "commands.jsonl", "w")  # noqa: SIM115
            for i, side in enumerate(SIDES):
                self._truth_files[side] = open(self.dir / "truth" / f"{side}.jsonl", "w")  # noqa: SIM115
                if i:  # free-running cameras: the right one exposes half a period later
                    time.sleep(0.5 / self.fps)
                self.cameras[side] = MjpegServer(
                    self._render_fn(side),
                    fps=self.fps,
                    quality=self.quality,
                    path=f"/{side}.mjpg",
                ).start()
            self._write_config()
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        self._stop.set()
        for cam in self.cameras.values():
            try:
                cam.close()
            except Exception:  # noqa: BLE001 - closing must release the rest
                pass
        for t in self._threads:
            t.join(timeout=2.0)
        for emu in [*self.head_emulators, self.base]:
            if emu is not None:
                try:
                    emu.close()
                except Exception:  # noqa: BLE001
                    pass
        self._renderer.submit(self._close_backend).result(timeout=10)
        self._renderer.shutdown(wait=True)
        with self._truth_lock:
            for f in self._truth_files.values():
                f.close()
            self._truth_files.clear()

    def __enter__(self) -> EmulatedRig:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # -- devices ----------------------------------------------------------------------
    def _start_heads(self) -> None:
        cals = {
            h: HeadCalibration.from_table(head_calibration_table(self.spec, self.ptz, h))
            for h in HEADS
        }
        if self.ptz == "pelco-d":
            emu = SerialPtzEmulator(
                "pelco-d",
                wire_baud=self.wire_baud,
                spec=self.spec,
                calibrations={PELCO_ADDRESSES[h]: cals[h] for h in HEADS},
            )
            self.head_emulators.append(emu)
            self.heads = {h: emu.heads[PELCO_ADDRESSES[h]] for h in HEADS}
        else:
            for h in HEADS:
                emu = ViscaIpEmulator("127.0.0.1", 0, spec=self.spec, calibration=cals[h])
                self.head_emulators.append(emu)
                self.heads[h] = emu.head
        for role, head in self.heads.items():
            self._log_commands(role, head)
        # the neck's pan moves with the neck's actuator limits, not a head's
        neck = self.heads["neck"]
        with neck.lock:
            neck.axes["pan"] = Axis(0.0, *self.spec.joint_speed_accel("neck_pan_rad"))
        self.head_axes = _HeadAxes(self.heads)

    def _log_commands(self, role: str, head: EmulatedHead) -> None:
        """Log every motion command the head executes (monotonic time, axis, goal or
        velocity) to truth/commands.jsonl: command-to-motion latencies are measured
        against it."""
        for kind in ("move_to", "drive"):
            execute = getattr(head, kind)

            def logged(axis, value, *args, _execute=execute, _kind=kind, **kw):
                _execute(axis, value, *args, **kw)
                self._write_line(
                    "commands",
                    {
                        "t_s": head.last_command_s,
                        "head": role,
                        "axis": axis,
                        "kind": _kind,
                        "value": float(value),
                    },
                )

            setattr(head, kind, logged)

    def _write_line(self, name: str, row: dict) -> None:
        line = json.dumps(row, allow_nan=False) + "\n"
        with self._truth_lock:
            f = self._truth_files.get(name)
            if f is not None:
                f.write(line)
                f.flush()

    def _base_table(self) -> dict:
        g = self.spec.geometry
        b = self.spec.body
        top = b.max_forward_m_s + math.radians(b.max_yaw_rate_deg_s) * g.track_m / 2
        return {
            "driver": "roboclaw",
            "port": self.base.device,
            "address": 0x80,
            "baud": 38400,
            "wheel_radius_m": g.wheel_radius_m,
            "track_m": g.track_m,
            "counts_per_rev": float(BASE_COUNTS_PER_REV),
            "max_speed_m_s": round(top, 6),
            "watchdog_s": b.watchdog_s,
        }

    def _counts_per_m(self) -> float:
        return BASE_COUNTS_PER_REV / (2 * math.pi * self.spec.geometry.wheel_radius_m)

    def _world(self) -> None:
        while not self._stop.wait(WORLD_TICK_S):
            self._advance_body()

    def _advance_body(self) -> float:
        """Move the body by the wheel travel the encoders counted since the last call;
        returns the monotonic time it stands at."""
        ctl = self.base.controller
        with self._world_lock:
            with ctl.lock:
                now = ctl.clock()
                ctl._advance(now)
                counts = tuple(ctl.counts)
            dt = now - self._body_t
            if dt <= 0:
                return self._body_t
            k = self._counts_per_m()
            dl = (counts[0] - self._counts_prev[0]) / k
            dr = (counts[1] - self._counts_prev[1]) / k
            self._counts_prev = counts
            v = 0.5 * (dl + dr) / dt
            w = (dr - dl) / self.spec.geometry.track_m / dt
            b = self.spec.body
            v = float(np.clip(v, -b.max_forward_m_s, b.max_forward_m_s))
            wmax = math.radians(b.max_yaw_rate_deg_s)
            w = float(np.clip(w, -wmax, wmax))
            self.body.set_velocity(v, w)
            self.body.advance_to(now - self._t_world0)
            self._body_t = now
            return now

    def target_position(self, t_mono: float) -> np.ndarray:
        """The target's true centre (world m) at monotonic time `t_mono`."""
        if self._target_t0 is None:
            dt = 0.0
        else:
            dt = max(0.0, t_mono - self._target_t0)
        x, y = self._target_xy(dt)
        return np.asarray(target_rest_position(self.scene, float(x), float(y)), float)

    # -- rendering ----------------------------------------------------------------------
    def _close_backend(self) -> None:
        if self._backend is not None:
            self._backend.close()
            self._backend = None

    def _draw(self, side: str, joints: JointState, T_world_robot, target_world):
        """(image, truth dict pieces) of one view; runs on the render thread."""
        if self._backend is None:
            self._backend = make_backend("pyrender", self.scene)
        t0 = time.perf_counter()
        focal = joints.focal_mm(side)
        intr = intrinsics_for(self.spec, focal, self.resolution)
        T_robot_cam = self.kinematics.T_robot_cam(joints, side)
        T_world_cam = T_world_robot @ T_robot_cam
        out = self._backend.render(
            RenderView(T_world_cam, intr, make_T(t=target_world), False, False)
        )
        image = self.sensor.apply(out.radiance, self._rng)
        tt = target_truth(self.scene, target_world, T_world_robot, T_world_cam, intr, None)
        self.render_s.append(time.perf_counter() - t0)
        del self.render_s[:-64]
        return image, T_world_cam, tt

    def _warm_up(self, n: int = 4) -> None:
        """Render a few views (builds the renderer) and time render + JPEG encode and
        decode: the delay from mid-exposure to a decoded frame, less half the exposure, is
        the `latency_s` rig.toml gives the camera driver for its stamps."""
        import cv2

        joints = self.head_axes.joints_at(time.monotonic())
        pose = self.body.pose_true(0.0)
        times = []
        for i in range(n):
            t0 = time.perf_counter()
            img, _, _ = self._renderer.submit(
                self._draw, SIDES[i % 2], joints, pose, self.target_position(0.0)
            ).result()
            ok, buf = cv2.imencode(
                ".jpg", img[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, self.quality]
            )
            cv2.imdecode(buf, cv2.IMREAD_COLOR)
            times.append(time.perf_counter() - t0)
        self.render_s.clear()
        self.latency_s = max(0.0, statistics.median(times[1:]) - 0.5 * self.exposure_s)

    def _render_fn(self, side: str):
        def render(index: int, t_s: float) -> np.ndarray:
            mid = t_s + 0.5 * self.exposure_s
            delay = mid - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            if self._target_t0 is None:
                self._target_t0 = t_s
            joints = self.head_axes.joints_at(mid)
            self._advance_body()  # the body where the encoders say it is now (~ mid)
            with self._world_lock:
                T_world_robot = self.body.pose_true(self._body_t - self._t_world0)
            target = self.target_position(mid)
            image, T_world_cam, tt = self._renderer.submit(
                self._draw, side, joints, T_world_robot, target
            ).result()
            self._record(side, index, t_s, mid, joints, T_world_robot, T_world_cam, target, tt)
            if self.live is not None:  # on the live server's publisher thread
                self.live.submit(
                    self._publish_live, side, t_s, mid, image, joints, T_world_robot, target, tt
                )
            return image

        return render

    def _publish_live(self, side, t_s, mid, image, joints, T_world_robot, target, tt):
        """The served frame on the live view (hw.recording.live), stamped as a recording
        stamps it (start of exposure), with the truth of its mid-exposure: joints, body
        pose (/pose_estimate), target (/mission/target and its pixel, namespace truth)."""
        from hw.recording.live import TRUTH_RGBA
        from hw.recording.topics import WORLD

        live = self.live
        live.publish_image(
            side, t_s, image, intrinsics_for(self.spec, joints.focal_mm(side), self.resolution)
        )
        live.publish_transforms(t_s, joints, T_world_robot)
        live.publish_joints(mid, joints)
        live.publish_pose(mid, T_world_robot)
        live.publish_target(mid, target, WORLD, "truth", TRUTH_RGBA)
        if tt.visible and tt.center_px is not None:
            live.publish_detection(side, t_s, tt.center_px, "truth", TRUTH_RGBA)

    def _record(self, side, index, t_s, mid, joints, T_world_robot, T_world_cam, target, tt):
        row = {
            "camera": side,
            "index": index,
            "stamp_s": t_s,
            "mid_s": mid,
            "exposure_s": self.exposure_s,
            "joints": joints.as_dict(),
            "T_world_robot": np.round(T_world_robot, 9).tolist(),
            "T_world_cam": np.round(T_world_cam, 9).tolist(),
            "target_world_m": [float(v) for v in target],
            "target": {
                "visible": tt.visible,
                "center_px": None if tt.center_px is None else list(tt.center_px),
                "bbox_px": None if tt.bbox_px is None else list(tt.bbox_px),
                "azimuth_rad": tt.azimuth_rad,
                "elevation_rad": tt.elevation_rad,
                "range_m": tt.range_m,
                "visible_fraction": tt.visible_fraction,
            },
        }
        self._write_line(side, row)
        self.frames_served[side] += 1

    # -- the config -----------------------------------------------------------------------
    def camera_urls(self) -> dict[str, str]:
        return {s: self.cameras[s].url for s in SIDES}

    def rig_config(self) -> dict:
        """The hardware rig config (hw.hardware_rig's schema) pointing at these devices."""
        doc: dict = {"rig": {"poll_hz": self.poll_hz}}
        heads: dict = {}
        if self.ptz == "pelco-d":
            doc["buses"] = {"ptz": {"port": self.head_emulators[0].device, "baud": self.wire_baud}}
            for h in SIDES:
                heads[h] = {"bus": "ptz", **head_calibration_table(self.spec, self.ptz, h)}
            neck = {
                "driver": "head",
                "bus": "ptz",
                **head_calibration_table(self.spec, "pelco-d", "neck"),
            }
        else:
            ports = {h: e.port for h, e in zip(HEADS, self.head_emulators, strict=True)}
            for h in SIDES:
                heads[h] = {
                    "host": "127.0.0.1",
                    "port": ports[h],
                    **head_calibration_table(self.spec, self.ptz, h),
                }
            neck = {
                "driver": "head",
                "host": "127.0.0.1",
                "port": ports["neck"],
                **head_calibration_table(self.spec, self.ptz, "neck"),
            }
        doc["heads"] = heads
        doc["neck"] = neck
        doc["lenses"] = {s: {"driver": "head"} for s in SIDES}
        doc["cameras"] = {
            s: {
                "source": self.cameras[s].url,
                "width": self.mode.width,
                "height": self.mode.height,
                "fps": self.fps,
                "exposure_s": self.exposure_s,
                "latency_s": round(self.latency_s, 6),
            }
            for s in SIDES
        }
        doc["base"] = self._base_table()
        return doc

    def _write_config(self) -> None:
        write_text_atomic(self.dir / "rig.toml", to_toml(self.rig_config()))
        info = {
            "schema": "chameleon.emulated_rig/1",
            "scene": self.scene_name,
            "seed": self.seed,
            "resolution": self.resolution,
            "fps": self.fps,
            "exposure_s": self.exposure_s,
            "ptz": self.ptz,
            "clock": "time.monotonic",
            "pid": os.getpid(),
            "cameras": self.camera_urls(),
            "camera_latency_s": self.latency_s,
            "T_world_robot_start": np.round(self.T_world_robot_start, 12).tolist(),
            "target": {
                "start_world_m": [float(v) for v in self.target_position(0.0)],
                "speed_m_s": self.target_speed_m_s,
                "heading_deg": self.target_heading_deg,
                "moves_from": "the first frame served",
            },
        }
        write_text_atomic(
            self.dir / "emulator.json", json.dumps(info, indent=1, allow_nan=False) + "\n"
        )


# --- scoring -------------------------------------------------------------------------------


def read_truth(directory: str | Path) -> tuple[dict, dict[str, list[dict]]]:
    """(emulator.json, frames by camera sorted by index) of an emulated rig's DIR."""
    d = Path(directory)
    info_path = d / "emulator.json"
    if not info_path.is_file():
        raise FileNotFoundError(
            f"{info_path} does not exist; --truth takes the --dir of `chameleon emulate rig`"
        )
    info = json.loads(info_path.read_text())
    frames: dict[str, list[dict]] = {}
    for side in SIDES:
        rows = []
        p = d / "truth" / f"{side}.jsonl"
        if p.is_file():
            for line in p.read_text().splitlines():
                if line.endswith("}"):  # a line being written is skipped
                    rows.append(json.loads(line))
        frames[side] = sorted(rows, key=lambda r: r["index"])
    return info, frames


class EmulatorTruth:
    """The emulator's truth of the frames a hardware rig returned, as `FrameTruth`s in the
    mission's world frame, callable by (camera, seq) (KeyError when unknown).

    `frames`: (camera, seq, stamp_s) of every frame the rig returned; `anchor`: (camera,
    seq, T_world_robot estimate) of one of them taken at rest, normally the first. The
    mission's world is the rig's odometry frame: truth is mapped into it by
    ``T_est @ inv(T_world_robot_true)`` of the anchor frame (so a mission may start
    wherever an earlier one left the body). A frame is matched to the served frame
    ``index = seq + k``, with one offset k per camera (the driver grabs every frame the
    stream carries, so seq and index advance together) chosen so the stamps agree best;
    `match` reports, per camera, k and the driver's stamp error (its stamp minus the true
    start of exposure). A stream that reconnected mid-mission skips served frames, so the
    frames after it sit one or more periods off their stamps: `within_half_period` counts
    the frames that agree, and a mission scored across a reconnect says so there."""

    def __init__(
        self,
        directory: str | Path,
        frames: list[tuple[str, int, float]],
        anchor: tuple[str, int, np.ndarray],
        spec: RigSpec | None = None,
    ):
        self.info, rows = read_truth(directory)
        self.spec = spec or RigSpec()
        self.resolution = self.info["resolution"]
        self.by_index = {s: {r["index"]: r for r in rows[s]} for s in SIDES}
        self._map: dict[tuple[str, int], dict] = {}
        self.match: dict[str, dict] = {}
        period = 1.0 / float(self.info["fps"])
        for side in SIDES:
            mine = sorted((seq, st) for cam, seq, st in frames if cam == side)
            idx = self.by_index[side]
            if not mine or not idx:
                continue
            best = None
            stamps = {i: r["stamp_s"] for i, r in idx.items()}
            # candidate offsets: those that put some frame on its nearest served stamp
            cands = set()
            keys = np.array(sorted(stamps))
            tvals = np.array([stamps[i] for i in keys])
            for seq, st in mine[:: max(1, len(mine) // 20)]:
                j = int(np.argmin(np.abs(tvals - st)))
                for dj in (-1, 0, 1):
                    if 0 <= j + dj < len(keys):
                        cands.add(int(keys[j + dj]) - seq)
            for k in cands:
                errs = [st - stamps[seq + k] for seq, st in mine if seq + k in stamps]
                if len(errs) < 0.9 * len(mine):
                    continue
                score = statistics.median(abs(e) for e in errs)
                if best is None or score < best[0]:
                    best = (score, k, errs)
            if best is None:
                continue
            _, k, errs = best
            for seq, _st in mine:
                if seq + k in idx:
                    self._map[(side, seq)] = idx[seq + k]
            e = np.asarray(errs)
            self.match[side] = {
                "index_offset": k,
                "frames": len(mine),
                "matched": len(errs),
                "stamp_error_s": {
                    "median": float(np.median(e)),
                    "mean": float(np.mean(e)),
                    "max_abs": float(np.max(np.abs(e))),
                },
                "within_half_period": int(np.sum(np.abs(e - np.median(e)) < 0.5 * period)),
            }
        cam, seq, T_est = anchor
        if (cam, seq) not in self._map:
            raise KeyError(f"the anchor frame {(cam, seq)} has no truth in {directory}")
        T_true = np.asarray(self._map[(cam, seq)]["T_world_robot"], float)
        #: maps the emulator's world into the mission's (odometry) world
        self.T_mission_world = np.asarray(T_est, float) @ invert_T(T_true)

    def row(self, key: tuple[str, int]) -> dict:
        return self._map[(str(key[0]), int(key[1]))]

    def __call__(self, key) -> FrameTruth:
        r = self.row(key)
        M = self.T_mission_world
        T_world_robot = M @ np.asarray(r["T_world_robot"], float)
        T_world_cam = M @ np.asarray(r["T_world_cam"], float)
        p = M @ np.r_[np.asarray(r["target_world_m"], float), 1.0]
        t = r["target"]
        joints = JointState(**r["joints"])
        side = r["camera"]
        return FrameTruth(
            T_world_robot=T_world_robot,
            T_world_cam=T_world_cam,
            target=TargetTruth(
                visible=bool(t["visible"]),
                center_px=None if t["center_px"] is None else tuple(t["center_px"]),
                bbox_px=None if t["bbox_px"] is None else tuple(t["bbox_px"]),
                azimuth_rad=float(t["azimuth_rad"]),
                elevation_rad=float(t["elevation_rad"]),
                range_m=float(t["range_m"]),
                visible_fraction=float(t["visible_fraction"]),
            ),
            target_position_world_m=tuple(float(v) for v in p[:3]),
            joints=joints,
            intrinsics=intrinsics_for(self.spec, joints.focal_mm(side), self.resolution),
            T_robot_cam=RigKinematics(self.spec).T_robot_cam(joints, side),
        )
