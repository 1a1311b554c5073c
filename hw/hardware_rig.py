"""The hardware rig's configuration: which driver on which port for each camera, head,
lens, neck and base, from one TOML file; and the devices it opens.

    [rig]
    spec = "my_rig.toml"        # optional: a RigSpec override file (hw.spec), relative to this file
    poll_hz = 10                # head position polls per second

    [buses.ptz]                 # a serial line several heads share
    port = "/dev/ttyUSB0"
    baud = 9600

    [heads.left]                # a head: where it is, then its calibration
    bus = "ptz"                 # serial heads: the bus; VISCA over IP: host = "...", port = 52381
    model = "pelco-d"           # hw.protocols.calibration keys follow
    address = 1

    [heads.right]
    bus = "ptz"
    model = "pelco-d"
    address = 2

    [neck]                      # driver = "head": a head whose pan is the neck (tilt unused)
    driver = "head"             # or "fixed": the neck stays at `pan_deg` (default 0)
    bus = "ptz"
    model = "pelco-d"
    address = 3

    [lenses.left]               # driver = "head": the head's own zoom; "fixed": focal_mm
    driver = "head"

    [cameras.left]              # hw.drivers.camera keys (source = device, URL, file, glob)
    source = "http://127.0.0.1:8081/stream.mjpg"

    [[cameras.left.zoom_table]] # optional, written by `chameleon calibrate` (hw.zoom_table):
    focal_mm = 6.0              # K and dist per zoom step; frames then carry these,
    ...                         # interpolated at the frame's focal length (else the spec's)

    [base]                      # "roboclaw" (port + hw.drivers.base_roboclaw keys) or "none"
    driver = "roboclaw"
    port = "/dev/ttyACM0"

Every table and key is checked before any device opens: an error names the file, the key
and the fix (`RigConfigError`). Opening devices imports pyserial and OpenCV lazily.
"""

from __future__ import annotations

import math
import threading
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hw.devices import HeadPoller, HeadReading
from hw.drivers.speed_cap import check_cap_value
from hw.errors import CommandRejected, DeviceFault, DeviceTimeout, FrameTimeout, JointLimitError
from hw.interface import (
    JOINTS,
    DeviceHealth,
    Frame,
    JointHistory,
    JointReading,
    PoseEstimate,
    Rig,
    check_joint,
    check_joint_limits,
)
from hw.kinematics import RigKinematics
from hw.optics import intrinsics_for
from hw.protocols.calibration import CalibrationError, HeadCalibration
from hw.spec import SIDES, RigSpec, check_side
from hw.zoom_table import ZoomTable, ZoomTableError, split_camera_table

HEAD_PLACES = ("bus", "host", "port")


class RigConfigError(ValueError):
    """A rig config is unreadable, incomplete or wrong; the message names file, key, fix."""


@dataclass(frozen=True)
class HeadConfig:
    name: str  # "left_head", "right_head", "neck"
    calibration: HeadCalibration
    bus: str | None = None
    host: str | None = None
    port: int | None = None


@dataclass(frozen=True)
class BusConfig:
    name: str
    port: str
    baud: int


@dataclass(frozen=True)
class RigConfig:
    path: Path
    spec_path: Path | None
    poll_hz: float
    buses: dict[str, BusConfig]
    heads: dict[str, HeadConfig]  # by side ("left", "right")
    neck: HeadConfig | None
    neck_fixed_rad: float
    lenses: dict[str, dict[str, Any]]  # side -> {"driver": "head"} or {"driver": "fixed", ...}
    cameras: dict[str, dict[str, Any]]  # side -> the camera driver's table
    base: dict[str, Any] | None  # {"driver": "roboclaw", "port": ..., ...} or None
    raw: dict[str, Any] = field(repr=False, default_factory=dict)
    zoom_tables: dict[str, ZoomTable] = field(default_factory=dict)  # side -> calibrated table


def _err(path: Path, key: str, msg: str) -> RigConfigError:
    return RigConfigError(f"{path}: [{key}] {msg}" if key else f"{path}: {msg}")


def _table(doc: dict, key: str, path: Path) -> dict:
    v = doc.get(key, {})
    if not isinstance(v, dict):
        raise _err(path, key, "must be a table")
    return v


def _head(name: str, table: dict, key: str, path: Path, buses: dict) -> HeadConfig:
    if not isinstance(table, dict):
        raise _err(path, key, "must be a table")
    t = dict(table)
    place = {k: t.pop(k) for k in HEAD_PLACES if k in t}
    try:
        cal = HeadCalibration.from_table(t, where=f"{path}: {key}")
    except CalibrationError as exc:
        raise RigConfigError(str(exc)) from None
    if cal.protocol == "visca-ip":
        if "host" not in place:
            raise _err(
                path, key, 'a visca-ip head needs host = "ADDRESS" (and port, default 52381)'
            )
        if "bus" in place:
            raise _err(path, key, "a visca-ip head has host and port, not bus")
        port = place.get("port", 52381)
        if not isinstance(port, int) or isinstance(port, bool) or not 0 < port < 65536:
            raise _err(path, f"{key}.port", f"must be a UDP port 1..65535, got {port!r}")
        if not isinstance(place["host"], str) or not place["host"]:
            raise _err(path, f"{key}.host", "must be an address string")
        return HeadConfig(name, cal, host=place["host"], port=port)
    if "bus" not in place:
        known = ", ".join(sorted(buses)) or "none defined: add [buses.NAME] with port and baud"
        raise _err(path, key, f"a serial head needs bus = NAME (buses: {known})")
    if place["bus"] not in buses:
        raise _err(
            path,
            f"{key}.bus",
            f"names bus {place['bus']!r}, which has no [buses.{place['bus']}] table; "
            f"buses: {', '.join(sorted(buses)) or 'none'}",
        )
    if "host" in place or "port" in place:
        raise _err(path, key, "a serial head has bus, not host/port (the bus has the port)")
    bus = buses[place["bus"]]
    if bus.baud != cal.baud and "baud" in table:
        raise _err(path, f"{key}.baud", f"is {cal.baud} but bus {bus.name!r} runs at {bus.baud}")
    return HeadConfig(name, cal, bus=bus.name)


def load_rig_config(path: str | Path) -> RigConfig:
    """Parse and check a rig config; RigConfigError names the file, key and fix."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise RigConfigError(f"{path}: no such file; write a rig config (see README)") from None
    except OSError as exc:
        raise RigConfigError(f"{path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise RigConfigError(f"{path}: not valid TOML ({exc})") from None
    known = {"rig", "buses", "heads", "neck", "lenses", "cameras", "base"}
    unknown = set(doc) - known
    if unknown:
        raise _err(path, "", f"unknown table(s) {sorted(unknown)}; known: {sorted(known)}")
    rig = _table(doc, "rig", path)
    bad = set(rig) - {"spec", "poll_hz"}
    if bad:
        raise _err(path, "rig", f"unknown key(s) {sorted(bad)}; known: poll_hz, spec")
    poll_hz = rig.get("poll_hz", 10)
    if isinstance(poll_hz, bool) or not isinstance(poll_hz, int | float) or not 0 < poll_hz <= 200:
        raise _err(path, "rig.poll_hz", f"must be a rate in (0, 200] Hz, got {poll_hz!r}")
    spec_path = None
    if "spec" in rig:
        if not isinstance(rig["spec"], str):
            raise _err(path, "rig.spec", "must be a path string")
        spec_path = (path.parent / rig["spec"]).resolve()
        if not spec_path.is_file():
            raise _err(path, "rig.spec", f"{spec_path} does not exist")

    buses = {}
    for name, t in _table(doc, "buses", path).items():
        key = f"buses.{name}"
        if not isinstance(t, dict):
            raise _err(path, key, "must be a table with port and baud")
        if set(t) - {"port", "baud"}:
            raise _err(
                path, key, f"unknown key(s) {sorted(set(t) - {'port', 'baud'})}; known: baud, port"
            )
        if not isinstance(t.get("port"), str):
            raise _err(path, f"{key}.port", 'missing: port = "/dev/ttyUSB0" (the serial device)')
        baud = t.get("baud", 9600)
        if baud not in (2400, 4800, 9600, 19200, 38400, 57600, 115200):
            raise _err(path, f"{key}.baud", f"{baud!r} is not a standard rate (e.g. 9600)")
        buses[name] = BusConfig(name, t["port"], baud)

    heads_t = _table(doc, "heads", path)
    bad = set(heads_t) - set(SIDES)
    if bad:
        raise _err(path, "heads", f"unknown head(s) {sorted(bad)}; heads are left and right")
    heads = {
        side: _head(f"{side}_head", heads_t[side], f"heads.{side}", path, buses)
        for side in SIDES
        if side in heads_t
    }

    neck_t = dict(_table(doc, "neck", path))
    driver = neck_t.pop("driver", "fixed" if not neck_t else "head")
    neck, neck_fixed = None, 0.0
    if driver == "head":
        neck = _head("neck", neck_t, "neck", path, buses)
    elif driver == "fixed":
        if set(neck_t) - {"pan_deg"}:
            raise _err(path, "neck", "a fixed neck takes only pan_deg")
        v = neck_t.get("pan_deg", 0.0)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise _err(path, "neck.pan_deg", f"must be a number of degrees, got {v!r}")
        neck_fixed = math.radians(v)
    else:
        raise _err(path, "neck.driver", f'is {driver!r}; use "head" or "fixed"')

    lenses = {}
    for side, t in _table(doc, "lenses", path).items():
        key = f"lenses.{side}"
        if side not in SIDES:
            raise _err(path, "lenses", f"unknown lens {side!r}; lenses are left and right")
        if not isinstance(t, dict):
            raise _err(path, key, "must be a table")
        d = t.get("driver", "head")
        if d == "head":
            if side not in heads:
                raise _err(path, key, f"driver = head needs [heads.{side}]")
            if set(t) - {"driver"}:
                raise _err(
                    path, key, "a head-driven lens takes only driver (the zoom table is the head's)"
                )
        elif d == "fixed":
            f = t.get("focal_mm")
            if isinstance(f, bool) or not isinstance(f, int | float) or not f > 0:
                raise _err(path, f"{key}.focal_mm", "a fixed lens needs focal_mm > 0")
            if set(t) - {"driver", "focal_mm"}:
                raise _err(path, key, "a fixed lens takes driver and focal_mm only")
        else:
            raise _err(path, f"{key}.driver", f'is {d!r}; use "head" or "fixed"')
        lenses[side] = dict(t, driver=d)
    for side in heads:
        lenses.setdefault(side, {"driver": "head"})

    cameras, zoom_tables = {}, {}
    for side, t in _table(doc, "cameras", path).items():
        if side not in SIDES:
            raise _err(path, "cameras", f"unknown camera {side!r}; cameras are left and right")
        if not isinstance(t, dict) or "source" not in t:
            raise _err(path, f"cameras.{side}", 'needs source = "..." (device, URL, file, glob)')
        try:
            rest, table = split_camera_table(t, f"{path} [cameras.{side}.zoom_table]")
        except ZoomTableError as exc:
            raise RigConfigError(
                f"{exc}; fix it, or delete the [[cameras.{side}.zoom_table]] blocks and run "
                f"chameleon calibrate --camera {side} again"
            ) from None
        cameras[side] = rest
        if table is not None:
            size = (rest.get("width", table.width), rest.get("height", table.height))
            if size != (table.width, table.height):
                raise _err(
                    path,
                    f"cameras.{side}.zoom_table",
                    f"holds for {table.width}x{table.height} px but the camera is set to "
                    f"width = {size[0]!r}, height = {size[1]!r}; calibrate at that size",
                )
            zoom_tables[side] = table

    base = None
    base_t = dict(_table(doc, "base", path))
    if base_t:
        d = base_t.get("driver", "roboclaw")
        if d == "none":
            base = None
        elif d == "roboclaw":
            from hw.drivers.base_roboclaw import BaseCalibration

            if not isinstance(base_t.get("port"), str):
                raise _err(path, "base.port", 'missing: port = "/dev/ttyACM0"')
            try:
                BaseCalibration.from_table(base_t, where=f"{path}: base")
            except CalibrationError as exc:
                raise RigConfigError(str(exc)) from None
            base = dict(base_t, driver="roboclaw")
        else:
            raise _err(path, "base.driver", f'is {d!r}; use "roboclaw" or "none"')
    return RigConfig(
        path,
        spec_path,
        float(poll_hz),
        buses,
        heads,
        neck,
        neck_fixed,
        lenses,
        cameras,
        base,
        doc,
        zoom_tables,
    )


@dataclass
class RigDevices:
    """The opened devices of a config: heads by side, the neck head, cameras by side, the
    base; `close()` releases them all."""

    config: RigConfig
    buses: dict[str, Any] = field(default_factory=dict)
    heads: dict[str, Any] = field(default_factory=dict)
    neck: Any = None
    cameras: dict[str, Any] = field(default_factory=dict)
    base: Any = None

    def close(self) -> None:
        for dev in [self.base, *self.cameras.values(), self.neck, *self.heads.values()]:
            if dev is not None:
                try:
                    dev.close()
                except Exception:  # closing must release the rest
                    pass
        for bus in self.buses.values():
            bus.close()


def _open_head(hc: HeadConfig, buses: dict, clock) -> Any:
    if hc.calibration.protocol == "visca-ip":
        from hw.drivers.visca_ip import ViscaIpHead

        return ViscaIpHead(hc.name, hc.host, hc.port, hc.calibration, clock)
    from hw.drivers.ptz_serial import ViscaSerialHead, open_serial_head

    head = open_serial_head(hc.name, buses[hc.bus], hc.calibration, clock)
    if isinstance(head, ViscaSerialHead):
        head.initialize()
    return head


def open_devices(config: RigConfig, cameras: bool = True, clock=time.monotonic) -> RigDevices:
    """Open every configured device (buses, heads, neck, cameras, base); on a failure the
    ones already open are closed again and the error (naming the device) is raised."""
    devs = RigDevices(config)
    try:
        from hw.drivers.serial_bus import SerialBus

        for b in config.buses.values():
            devs.buses[b.name] = SerialBus(b.port, b.baud, name=f"bus {b.name}")
        for side, hc in config.heads.items():
            devs.heads[side] = _open_head(hc, devs.buses, clock)
        if config.neck is not None:
            devs.neck = _open_head(config.neck, devs.buses, clock)
        if cameras and config.cameras:
            from hw.drivers.camera import Camera, CameraConfig

            for side, t in config.cameras.items():
                t = dict(t)
                t.setdefault("name", f"{side}_camera")
                where = f"{config.path} [cameras.{side}]"
                devs.cameras[side] = Camera(CameraConfig.from_toml(t, where=where)).start()
        if config.base is not None:
            from hw.drivers.base_roboclaw import BaseCalibration, RoboClawBase

            t = config.base
            cal = BaseCalibration.from_table(t, where=f"{config.path}: base")
            bus = SerialBus(t["port"], cal.baud, name="base")
            devs.buses["__base__"] = bus
            devs.base = RoboClawBase("base", bus, cal, clock)
    except BaseException:
        devs.close()
        raise
    return devs


# --- the rig ------------------------------------------------------------------------------------


class HardwareRig(Rig):
    """The Rig of a rig config: real devices, the monotonic clock.

    Joint readings come from a `HeadPoller` at `rig.poll_hz` (heads and neck), the base's
    odometry from a poll at the same rate. A frame's joints are the history interpolated at
    its mid-exposure; when no reading after the mid-exposure has arrived yet the rig waits
    up to `bracket_wait_s` (default 1.5 poll periods) for one, so a moving head is
    interpolated rather than held (`joints_age_s` says which happened). A frame's
    intrinsics are the camera's calibrated zoom table at the frame's focal length when the
    config has one (`[[cameras.<side>.zoom_table]]`), else the spec's nominal optics.
    """

    def __init__(
        self,
        config: RigConfig,
        devices: RigDevices | None = None,
        resolution: str | None = None,
        bracket_wait_s: float | None = None,
    ):
        self.config = config
        self.spec = RigSpec.load(config.spec_path)
        missing = [s for s in SIDES if s not in config.heads]
        if missing:
            raise RigConfigError(
                f"{config.path}: a rig needs [heads.{missing[0]}] (hw check works with fewer)"
            )
        self.resolution = resolution or _resolution(config, self.spec)
        for side, table in config.zoom_tables.items():
            mode = self.spec.sensor.mode(self.resolution)
            if (table.width, table.height) != (mode.width, mode.height):
                raise RigConfigError(
                    f"{config.path}: [cameras.{side}.zoom_table] holds for "
                    f"{table.width}x{table.height} px but the rig runs at {self.resolution}; "
                    f"set width and height in [cameras.{side}] or calibrate at that size"
                )
        self.kinematics = RigKinematics(self.spec)
        self.devices = devices or open_devices(config)
        self.bracket_wait_s = 1.5 / config.poll_hz if bracket_wait_s is None else bracket_wait_s
        self._lock = threading.Lock()
        self._hist = JointHistory(maxlen_s=max(2.0, 4.0 / config.poll_hz))
        self._commanded: dict[str, float] = {}
        self._velocity: dict[str, float] = {}
        self._odometry: list = []  # (stamp, x, y, yaw), newest last, bounded
        self._base_errors: Exception | None = None
        self._seed_fixed_joints(self.now_s())
        heads = list(self.devices.heads.values())
        if self.devices.neck is not None:
            heads.append(self.devices.neck)
        self._poller = HeadPoller(heads, self._on_reading, config.poll_hz).start()
        self._stop = threading.Event()
        self._base_thread = None
        if self.devices.base is not None:
            self._base_thread = threading.Thread(
                target=self._poll_base, name="base-odometry", daemon=True
            )
            self._base_thread.start()

    # -- readings ------------------------------------------------------------------------------

    def _side_of(self, head_name: str) -> str | None:
        for side, head in self.devices.heads.items():
            if head.name == head_name:
                return side
        return None

    def _seed_fixed_joints(self, t: float) -> None:
        """Joints without a device report their fixed value at every poll."""
        with self._lock:
            if self.devices.neck is None:
                self._add(JointReading("neck_pan_rad", t, self.config.neck_fixed_rad))
            for side in SIDES:
                lens = self.config.lenses.get(side, {"driver": "head"})
                if lens["driver"] == "fixed":
                    self._add(JointReading(f"{side}_focal_mm", t, float(lens["focal_mm"])))

    def _add(self, r: JointReading) -> None:
        try:
            self._hist.add(r)
        except ValueError:  # a reading older than the newest of its joint: drop it
            pass

    def _on_reading(self, reading: HeadReading) -> None:
        if self.devices.neck is not None and reading.head == self.devices.neck.name:
            with self._lock:
                self._add(JointReading("neck_pan_rad", reading.samples[0].stamp_s, reading.pan_rad))
            self._seed_fixed_joints(reading.stamp_s)
            return
        side = self._side_of(reading.head)
        if side is None:
            return
        lens_head = self.config.lenses.get(side, {"driver": "head"})["driver"] == "head"
        with self._lock:
            for s in reading.samples:
                if s.axis == "focal" and not lens_head:
                    continue
                joint = {"pan": "pan_rad", "tilt": "tilt_rad", "focal": "focal_mm"}[s.axis]
                self._add(JointReading(f"{side}_{joint}", s.stamp_s, s.value))
        self._seed_fixed_joints(reading.stamp_s)

    def _poll_base(self) -> None:
        period = 1.0 / self.config.poll_hz
        while not self._stop.wait(period):
            try:
                o = self.devices.base.read_odometry()
            except Exception as exc:  # health reports it; the next poll tries again
                self._base_errors = exc
                continue
            self._base_errors = None
            with self._lock:
                self._odometry.append((o.stamp_s, o.x_m, o.y_m, o.yaw_rad))
                del self._odometry[:-64]

    def readings(self) -> JointHistory:
        """A snapshot of the joint history (the poller keeps adding to the rig's own)."""
        with self._lock:
            return self._hist.copy()

    # -- Rig -------------------------------------------------------------------------------------

    def now_s(self) -> float:
        return time.monotonic()

    def wait(self, duration_s: float) -> None:
        if duration_s > 0:
            time.sleep(duration_s)

    def _pose_at(self, t_s: float) -> np.ndarray:
        with self._lock:
            odo = list(self._odometry)
        if not odo:
            return np.eye(4)
        best = min(odo, key=lambda o: abs(o[0] - t_s))
        return _planar_pose(best[1], best[2], best[3])

    def frame(self, camera: str, timeout_s: float = 1.0) -> Frame:
        check_side(camera)
        if camera not in self.devices.cameras:
            raise FrameTimeout(f"{camera}_camera", f"no [cameras.{camera}] in {self.config.path}")
        cf = self.devices.cameras[camera].read(timeout_s)
        mid = cf.mid_exposure_s
        deadline = time.monotonic() + self.bracket_wait_s
        while True:
            hist = self.readings()
            latest = hist.latest()
            bracketed = all(j in latest and latest[j].stamp_s >= mid for j in JOINTS)
            if bracketed or time.monotonic() >= deadline:
                break
            time.sleep(0.005)
        try:
            joints, age = hist.at(mid)
        except LookupError as exc:
            raise DeviceTimeout(
                f"{camera}_head", f"no joint readings yet for the frame at {mid:.3f} s ({exc})"
            ) from exc
        side = camera
        table = self.config.zoom_tables.get(side)
        focal_mm = joints.focal_mm(side)
        if table is not None:
            if cf.image.shape[:2] != (table.height, table.width):
                raise DeviceFault(
                    f"{camera}_camera",
                    f"gives {cf.image.shape[1]}x{cf.image.shape[0]} frames but its zoom table "
                    f"in {self.config.path} holds for {table.width}x{table.height}; set width "
                    f"and height in [cameras.{camera}] or calibrate at the size it gives",
                )
            intrinsics = table.intrinsics(focal_mm)
        else:
            intrinsics = intrinsics_for(self.spec, focal_mm, self.resolution)
        return Frame(
            image=cf.image,
            camera=camera,
            seq=cf.seq,
            stamp_s=cf.stamp_s,
            exposure_s=cf.exposure_s,
            dropped=cf.dropped,
            joints=joints,
            joints_age_s=age,
            intrinsics=intrinsics,
            T_robot_cam=self.kinematics.T_robot_cam(joints, side),
            T_world_robot=self._pose_at(mid),
        )

    def _head_for(self, joint: str):
        """The head that moves `joint` (None: a fixed neck)."""
        if joint == "neck_pan_rad":
            return self.devices.neck
        return self.devices.heads[joint.split("_")[0]]

    def _check_device_limits(self, targets: dict[str, float]) -> None:
        """The heads' calibrated limits too (they may be narrower than the spec's)."""
        for j, v in targets.items():
            head = self._head_for(j) if not j.endswith("_mm") else None
            if head is None:
                continue
            axis = head.cal.pan if "_pan" in j else head.cal.tilt
            if not axis.contains(v):
                raise JointLimitError(
                    head.name,
                    f"{j.removesuffix('_rad')} = {math.degrees(v):g} deg is outside "
                    f"{head.name}'s calibrated limits {axis.min_deg:g}..{axis.max_deg:g} deg",
                )
        for side in SIDES:
            fj = f"{side}_focal_mm"
            if fj in targets and self.config.lenses.get(side, {}).get("driver") == "head":
                z = self.devices.heads[side].cal.zoom
                if not z.focal_min_mm - 1e-9 <= targets[fj] <= z.focal_max_mm + 1e-9:
                    raise JointLimitError(
                        f"{side}_head",
                        f"{fj} = {targets[fj]:g} mm is outside the zoom table's "
                        f"{z.focal_min_mm:g}..{z.focal_max_mm:g} mm",
                    )

    def _check_speed_caps(self, targets: dict[str, float], speeds: dict[str, float]) -> None:
        """Every cap is one its device honours (hw.drivers.speed_cap), else CommandRejected
        naming the device: a head's pan and tilt share one cap (the lower), and a zoom's
        position commands carry no speed, so a zoom cap below the lens's own speed is
        refused."""
        for name, v in speeds.items():
            check_cap_value(name, v)
        if "neck_pan_rad" in speeds and self.devices.neck is not None:
            self.devices.neck.check_speed_cap(speeds["neck_pan_rad"])
        for side in SIDES:
            caps = [speeds[j] for j in (f"{side}_pan_rad", f"{side}_tilt_rad") if j in speeds]
            if caps:
                self.devices.heads[side].check_speed_cap(min(caps))
            fj = f"{side}_focal_mm"
            top = self.spec.joint_speed_accel(fj)[0]
            if fj in speeds and speeds[fj] < top * (1 - 1e-12):
                raise CommandRejected(
                    f"{side}_head",
                    f"zoom position commands carry no speed: the lens moves at its own speed "
                    f"(up to {top:.3g} mm/s), so a speed cap of {speeds[fj]:.3g} mm/s on {fj} "
                    "cannot be honoured; drop the cap, or zoom with command_velocity",
                )

    def command(self, targets: dict[str, float], speeds: dict[str, float] | None = None) -> None:
        check_joint_limits(self.spec, targets)
        self._check_device_limits(targets)
        speeds = speeds or {}
        for name in speeds:
            if name not in targets:
                raise ValueError(f"speed given for {name!r}, which has no target")
        self._check_speed_caps(targets, speeds)  # honoured or refused before anything moves
        latest = self.readings().latest()

        def current(j: str) -> float:
            if j in self._commanded:
                return self._commanded[j]
            return latest[j].value if j in latest else 0.0

        if "neck_pan_rad" in targets:
            if self.devices.neck is None:
                if abs(targets["neck_pan_rad"] - self.config.neck_fixed_rad) > 1e-9:
                    raise CommandRejected("neck", "the neck is fixed in this rig config")
            else:
                self.devices.neck.command_position(
                    targets["neck_pan_rad"], 0.0, speeds.get("neck_pan_rad")
                )
        for side in SIDES:
            pj, tj, fj = f"{side}_pan_rad", f"{side}_tilt_rad", f"{side}_focal_mm"
            head = self.devices.heads[side]
            if pj in targets or tj in targets:
                caps = [speeds[j] for j in (pj, tj) if j in speeds]
                head.command_position(
                    targets.get(pj, current(pj)),
                    targets.get(tj, current(tj)),
                    min(caps) if caps else None,
                )
            if fj in targets:
                lens = self.config.lenses.get(side, {"driver": "head"})
                if lens["driver"] == "fixed":
                    if abs(targets[fj] - float(lens["focal_mm"])) > 1e-9:
                        raise CommandRejected(f"{side}_lens", "this lens is fixed")
                else:
                    head.command_focal(targets[fj])
        self._commanded.update({k: float(v) for k, v in targets.items()})

    def command_velocity(self, velocities: dict[str, float]) -> None:
        for j, v in velocities.items():
            check_joint(j)
            if not math.isfinite(v):
                raise ValueError(f"velocity of {j} must be finite, got {v}")
        self._velocity.update(velocities)
        for j in velocities:
            self._commanded.pop(j, None)
        if "neck_pan_rad" in velocities and self.devices.neck is not None:
            self.devices.neck.command_velocity(velocities["neck_pan_rad"], 0.0)
        for side in SIDES:
            pj, tj, fj = f"{side}_pan_rad", f"{side}_tilt_rad", f"{side}_focal_mm"
            head = self.devices.heads[side]
            if pj in velocities or tj in velocities:
                head.command_velocity(self._velocity.get(pj, 0.0), self._velocity.get(tj, 0.0))
            if fj in velocities and self.config.lenses.get(side, {}).get("driver") == "head":
                v = velocities[fj]
                head.command_zoom_velocity((v > 0) - (v < 0))

    def commanded(self) -> dict[str, float]:
        return dict(self._commanded)

    def drive(self, forward_m_s: float, yaw_rate_rad_s: float) -> None:
        if self.devices.base is None:
            if forward_m_s or yaw_rate_rad_s:
                raise CommandRejected("base", "this rig config has no base ([base] missing)")
            return
        self.devices.base.drive(forward_m_s, yaw_rate_rad_s)

    def pose_estimate(self) -> PoseEstimate:
        now = self.now_s()
        with self._lock:
            odo = self._odometry[-1] if self._odometry else None
        if odo is None:
            return PoseEstimate(now, np.eye(4), "odometry")
        return PoseEstimate(odo[0], _planar_pose(*odo[1:]), "odometry")

    def health(self) -> dict[str, DeviceHealth]:
        out = {}
        heads = dict(self.devices.heads)
        if self.devices.neck is not None:
            heads["neck"] = self.devices.neck
        for head in heads.values():
            err = self._poller.errors.get(head.name)
            c = head.counters
            out[head.name] = DeviceHealth(
                head.name,
                err is None,
                "ok" if err is None else str(err),
                c.errors,
                c.last_ok_s,
            )
        for side, cam in self.devices.cameras.items():
            h = cam.health()
            out[f"{side}_camera"] = DeviceHealth(h.device, h.ok, h.message, h.errors, h.last_ok_s)
        if self.devices.base is not None:
            b, err = self.devices.base, self._base_errors
            out["base"] = DeviceHealth(
                "base",
                err is None,
                "ok" if err is None else str(err),
                b.counters.errors,
                b.counters.last_ok_s,
            )
        return out

    def safe_stop(self) -> None:
        devices = [*self.devices.heads.values(), self.devices.neck, self.devices.base]
        for dev in devices:
            if dev is None:
                continue
            try:
                dev.stop()
            except Exception:  # never raises: stop what can be stopped
                pass

    def close(self) -> None:
        self._stop.set()
        self._poller.stop()
        if self._base_thread is not None:
            self._base_thread.join(timeout=2.0)
        self.safe_stop()
        self.devices.close()


def _planar_pose(x: float, y: float, yaw: float) -> np.ndarray:
    T = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    T[0, 3], T[1, 3] = x, y
    return T


def _resolution(config: RigConfig, spec: RigSpec) -> str:
    """The readout mode the cameras' width x height name, else the spec's 640x480."""
    sizes = {(t.get("width"), t.get("height")) for t in config.cameras.values()}
    if len(sizes) == 1:
        (w, h) = sizes.pop()
        if w and h and f"{w}x{h}" in spec.sensor.modes:
            return f"{w}x{h}"
    return "640x480"


def open_hardware_rig(path: str | Path, **kw) -> HardwareRig:
    """Load the rig config at `path` and open its rig."""
    return HardwareRig(load_rig_config(path), **kw)
