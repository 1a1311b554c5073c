"""The physical rig: lens, sensor, geometry, joint limits and actuator limits.

Everything here is a number a datasheet or a tape measure gives. Units are SI unless the
name says otherwise (``_mm``, ``_um``, ``_deg``). Angles in a spec file are in degrees
(``_deg``), because a person writes them; code reads them in radians through the
properties. The built-in preset is the paper's hardware (Xu et al. 2023, Table 1).

A TOML file overrides any value, section by section, e.g.::

    [lens]
    focal_max_mm = 30.0
    [geometry]
    baseline_m = 0.30
    [limits.neck_pan_deg]
    min = -60
    max = 60
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

#: a camera (and its head and lens) by side; plain strings "left" / "right" are Sides
Side = Literal["left", "right"]
SIDES: tuple[Side, ...] = get_args(Side)
#: the zoom motor reaches full speed in this fraction of its wide-to-tele travel time
ZOOM_RAMP_FRACTION = 0.05


class SpecError(ValueError):
    """A rig spec value is unknown, of the wrong type, or physically impossible."""


def check_side(name: object) -> Side:
    """`name` as a Side ("left" or "right"); ValueError naming the cameras otherwise."""
    if isinstance(name, str) and name in SIDES:
        return name  # type: ignore[return-value]
    raise ValueError(f"unknown camera {name!r}; cameras are {', '.join(SIDES)}")


@dataclass(frozen=True)
class LensSpec:
    """Motorised zoom lens (avenir SSL06036M by default)."""

    focal_min_mm: float = 6.0
    focal_max_mm: float = 36.0
    min_focus_m: float = 1.3
    f_number: float = 1.6
    back_focus_mm: float = 12.5
    #: time the zoom motor takes from one end of the range to the other (s)
    zoom_travel_s: float = 3.0

    def validate(self, where: str) -> None:
        _positive(self, where, "focal_min_mm", "focal_max_mm", "min_focus_m", "f_number")
        _positive(self, where, "zoom_travel_s")
        if self.focal_max_mm < self.focal_min_mm:
            raise SpecError(
                f"{where}lens.focal_max_mm ({self.focal_max_mm}) is below "
                f"lens.focal_min_mm ({self.focal_min_mm}); the zoom range must be min <= max"
            )


@dataclass(frozen=True)
class SensorMode:
    """One readout mode: output size and binning of a centred crop of the array."""

    width: int
    height: int
    binning: int
    fps: float

    @property
    def name(self) -> str:
        return f"{self.width}x{self.height}"


def _default_modes() -> dict[str, SensorMode]:
    return {
        "320x240": SensorMode(320, 240, 4, 30.0),
        "640x480": SensorMode(640, 480, 2, 30.0),
        "1280x1024": SensorMode(1280, 1024, 1, 15.0),
    }


@dataclass(frozen=True)
class SensorSpec:
    """CMOS array (Suntime-200 by default) and its noise model.

    The 640x480 and 320x240 modes are 2x2 and 4x4 binned from the central 1280x960 of
    the array, so their effective pixels are 6.4 and 12.8 um.
    """

    pixel_um: float = 3.2
    native_width: int = 1280
    native_height: int = 1024
    modes: dict[str, SensorMode] = field(default_factory=_default_modes)
    #: electrons at saturation of one *native* pixel
    full_well_e: float = 6000.0
    #: read noise of one readout (electrons rms)
    read_noise_e: float = 4.0
    #: bits of the ADC (the delivered image is 8-bit sRGB)
    adc_bits: int = 10
    #: principal-point offset from the array centre (native pixels), from calibration
    principal_offset_px: tuple[float, float] = (0.0, 0.0)
    #: lens distortion, OpenCV plumb_bob (k1, k2, p1, p2, k3); zero for the simulator
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def validate(self, where: str) -> None:
        _positive(self, where, "pixel_um", "native_width", "native_height", "full_well_e")
        if self.read_noise_e < 0:
            raise SpecError(f"{where}sensor.read_noise_e must be >= 0, got {self.read_noise_e}")
        if not 1 <= self.adc_bits <= 16:
            raise SpecError(f"{where}sensor.adc_bits must be 1..16, got {self.adc_bits}")
        for name, m in self.modes.items():
            if m.width * m.binning > self.native_width or m.height * m.binning > self.native_height:
                raise SpecError(
                    f"{where}sensor.modes.{name}: {m.width}x{m.height} binned {m.binning}x needs "
                    f"{m.width * m.binning}x{m.height * m.binning} native pixels, the array has "
                    f"{self.native_width}x{self.native_height}"
                )

    def mode(self, name: str) -> SensorMode:
        """The readout mode called `name` ("640x480"); a clear error lists the others."""
        try:
            return self.modes[name]
        except KeyError:
            raise SpecError(
                f"unknown resolution {name!r}; this sensor has {', '.join(self.modes)}"
            ) from None


@dataclass(frozen=True)
class GeometrySpec:
    """Where things are on the robot (metres, robot frame: x forward, y left, z up).

    The robot frame sits at the midpoint of the drive axle. The neck turns about a vertical
    axis at `neck_xyz_m`; the two PTZ heads sit on the neck's beam at +/- baseline/2 (left
    is +y); each head pans about its vertical axis, tilts about a horizontal axis
    `tilt_axis_height_m` above the beam, and its optical centre is `optical_offset_m`
    (forward, left, up) from the tilt axis, in the head's moving frame.
    """

    baseline_m: float = 0.24
    neck_xyz_m: tuple[float, float, float] = (0.10, 0.0, 0.45)
    tilt_axis_height_m: float = 0.05
    optical_offset_m: tuple[float, float, float] = (0.04, 0.0, 0.0)
    wheel_radius_m: float = 0.10
    wheelbase_m: float = 0.40
    track_m: float = 0.36

    def validate(self, where: str) -> None:
        _positive(self, where, "baseline_m", "wheel_radius_m", "wheelbase_m", "track_m")


@dataclass(frozen=True)
class Range:
    """A closed interval [min, max]."""

    min: float
    max: float

    def contains(self, value: float, tol: float = 1e-9) -> bool:
        return self.min - tol <= value <= self.max + tol


#: physical bounds of the joint limits (deg): a tilt past straight up or down is not a tilt,
#: and a pan (neck or head) cannot usefully turn further than one full revolution
MAX_TILT_DEG = 90.0
MAX_PAN_RANGE_DEG = 360.0


def _check_physical(key: str, r: Range, where: str) -> None:
    """Refuse joint limits no pan-tilt head can have (degrees, as in the spec file)."""
    if key == "tilt_deg" and not (-MAX_TILT_DEG <= r.min and r.max <= MAX_TILT_DEG):
        raise SpecError(
            f"{where}limits.tilt_deg = {r.min:g}..{r.max:g} deg reaches past straight "
            f"up or down; set min and max within -{MAX_TILT_DEG:g}..{MAX_TILT_DEG:g}"
        )
    if key != "tilt_deg" and r.max - r.min > MAX_PAN_RANGE_DEG:
        raise SpecError(
            f"{where}limits.{key} = {r.min:g}..{r.max:g} deg spans {r.max - r.min:g} deg, "
            f"more than one revolution; make max - min at most {MAX_PAN_RANGE_DEG:g}"
        )


def _default_limits() -> dict[str, Range]:
    return {
        "neck_pan_deg": Range(-120.0, 120.0),
        "pan_deg": Range(-90.0, 90.0),
        "tilt_deg": Range(-60.0, 45.0),
    }


@dataclass(frozen=True)
class ActuatorSpec:
    """Speed (deg/s) and acceleration (deg/s^2) of one axis; trapezoidal profile."""

    max_speed_deg_s: float
    max_accel_deg_s2: float

    def validate(self, where: str) -> None:
        _positive(self, where, "max_speed_deg_s", "max_accel_deg_s2", section="")


def _default_actuators() -> dict[str, ActuatorSpec]:
    return {
        "neck_pan": ActuatorSpec(60.0, 240.0),
        "pan": ActuatorSpec(100.0, 400.0),
        "tilt": ActuatorSpec(80.0, 320.0),
    }


@dataclass(frozen=True)
class BodySpec:
    """The wheeled base's velocity and acceleration limits and its command watchdog.

    `max_accel_m_s2`, `max_yaw_accel_deg_s2`: how fast the base can change its forward
    speed and yaw rate (a small base: 1 m/s^2 and 180 deg/s^2, the realistic realism
    profile's `[body]` values); motion that must stop at a goal (control.aiming.turn_body)
    ramps its commands within them.

    `watchdog_s`: the base stops by itself when no drive command has come for this long
    (s); 0.5 s is ros2_control diff_drive_controller's `cmd_vel_timeout` default. A mission
    that drives for longer repeats its command (control.aiming.turn_body does).
    """

    max_forward_m_s: float = 1.0
    max_yaw_rate_deg_s: float = 90.0
    watchdog_s: float = 0.5
    max_accel_m_s2: float = 1.0
    max_yaw_accel_deg_s2: float = 180.0

    def validate(self, where: str) -> None:
        _positive(
            self,
            where,
            "max_forward_m_s",
            "max_yaw_rate_deg_s",
            "watchdog_s",
            "max_accel_m_s2",
            "max_yaw_accel_deg_s2",
        )


@dataclass(frozen=True)
class RigSpec:
    """The whole rig. Build with `RigSpec()` (the paper's preset) or `RigSpec.load(path)`."""

    name: str = "xu2023"
    lens: LensSpec = field(default_factory=LensSpec)
    sensor: SensorSpec = field(default_factory=SensorSpec)
    geometry: GeometrySpec = field(default_factory=GeometrySpec)
    #: joint limits in degrees: neck_pan_deg, pan_deg and tilt_deg (both eyes)
    limits: dict[str, Range] = field(default_factory=_default_limits)
    #: per-axis actuator limits: neck_pan, pan, tilt
    actuators: dict[str, ActuatorSpec] = field(default_factory=_default_actuators)
    body: BodySpec = field(default_factory=BodySpec)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, where: str = "") -> None:
        self.lens.validate(where)
        self.sensor.validate(where)
        self.geometry.validate(where)
        self.body.validate(where)
        for key in ("neck_pan_deg", "pan_deg", "tilt_deg"):
            if key not in self.limits:
                raise SpecError(f"{where}limits.{key} is missing")
            r = self.limits[key]
            if r.max < r.min:
                raise SpecError(f"{where}limits.{key}: max ({r.max}) is below min ({r.min})")
            _check_physical(key, r, where)
        for key in ("neck_pan", "pan", "tilt"):
            if key not in self.actuators:
                raise SpecError(f"{where}actuators.{key} is missing")
            self.actuators[key].validate(f"{where}actuators.{key}.")

    @classmethod
    def load(cls, path: str | Path | None = None) -> RigSpec:
        """The paper's preset, overridden by the TOML file at `path` (if given)."""
        if path is None:
            return cls()
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise SpecError(f"rig spec file {path} does not exist") from None
        except (OSError, UnicodeDecodeError) as exc:  # a folder, unreadable, not text
            why = getattr(exc, "strerror", None) or type(exc).__name__
            raise SpecError(f"cannot read rig spec file {path} ({why}); give a TOML file") from None
        except tomllib.TOMLDecodeError as exc:
            raise SpecError(f"{path}: not valid TOML: {exc}") from None
        try:
            spec = _merge(cls(), data, "")
            spec.validate(f"{path}: ")
        except SpecError as exc:
            msg = str(exc)
            raise SpecError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None
        return spec

    def joint_limits_rad(self, joint: str) -> tuple[float, float]:
        """Limits of a joint name from `hw.interface.JOINTS` (rad, or mm for focal)."""
        if joint.endswith("_focal_mm"):
            return self.lens.focal_min_mm, self.lens.focal_max_mm
        key = (
            "neck_pan_deg"
            if joint.startswith("neck")
            else ("pan_deg" if "_pan" in joint else "tilt_deg")
        )
        r = self.limits[key]
        return math.radians(r.min), math.radians(r.max)

    def clamp_joint(self, joint: str, value: float) -> float:
        """`value` (rad, or mm for a zoom) clipped to the joint's limits."""
        lo, hi = self.joint_limits_rad(joint)
        return min(max(float(value), lo), hi)

    def joint_speed_accel(self, joint: str) -> tuple[float, float]:
        """(max speed, max acceleration) of a joint name from `hw.interface.JOINTS`: rad/s
        and rad/s^2, or mm/s and mm/s^2 for a zoom. The zoom motor ramps up and down in
        `ZOOM_RAMP_FRACTION` of its travel time each, so that a rest-to-rest move over the
        whole range (hw.motion) takes exactly `lens.zoom_travel_s`."""
        if joint.endswith("_focal_mm"):
            lens = self.lens
            span = max(lens.focal_max_mm - lens.focal_min_mm, 1e-9)
            speed = span / (lens.zoom_travel_s * (1.0 - ZOOM_RAMP_FRACTION))
            return speed, speed / (ZOOM_RAMP_FRACTION * lens.zoom_travel_s)
        act = self.actuator(joint)
        return math.radians(act.max_speed_deg_s), math.radians(act.max_accel_deg_s2)

    def actuator(self, joint: str) -> ActuatorSpec:
        """Actuator limits of a joint name (``left_pan_rad`` -> ``pan``)."""
        if joint.startswith("neck"):
            return self.actuators["neck_pan"]
        return self.actuators["pan" if "_pan" in joint else "tilt"]


# --- merging a TOML table into the frozen dataclasses, with errors that name the key ---


def _merge(obj: Any, data: Any, path: str) -> Any:
    if dataclasses.is_dataclass(obj):
        if not isinstance(data, dict):
            raise SpecError(f"{path or 'top level'} must be a table, got {type(data).__name__}")
        fields = {f.name: f for f in dataclasses.fields(obj)}
        changes = {}
        for key, value in data.items():
            if key not in fields:
                raise SpecError(f"unknown key {path}{key!s}; known keys here: {', '.join(fields)}")
            changes[key] = _merge(getattr(obj, key), value, f"{path}{key}.")
        try:
            return (
                dataclasses.replace(obj, **changes)
                if not isinstance(obj, RigSpec)
                else (_replace_unvalidated(obj, changes))
            )
        except SpecError:
            raise
        except TypeError as exc:
            raise SpecError(f"{path.rstrip('.')}: {exc}") from None
    if isinstance(obj, dict):
        if not isinstance(data, dict):
            raise SpecError(f"{path.rstrip('.')} must be a table, got {type(data).__name__}")
        out = dict(obj)
        for key, value in data.items():
            if key in obj:
                out[key] = _merge(obj[key], value, f"{path}{key}.")
            else:
                proto = next(iter(obj.values()), None)
                if proto is None or not dataclasses.is_dataclass(proto):
                    raise SpecError(f"unknown key {path}{key}; known keys: {', '.join(obj)}")
                out[key] = _build(type(proto), value, f"{path}{key}.")
        return out
    return _coerce(obj, data, path.rstrip("."))


def _build(cls: type, data: Any, path: str) -> Any:
    if not isinstance(data, dict):
        raise SpecError(f"{path.rstrip('.')} must be a table, got {type(data).__name__}")
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = set(data) - set(names)
    missing = set(names) - set(data)
    if unknown:
        raise SpecError(f"unknown key {path}{sorted(unknown)[0]}; known keys: {', '.join(names)}")
    if missing:
        raise SpecError(f"{path.rstrip('.')} needs {', '.join(sorted(missing))}")
    types = {f.name: f.type for f in dataclasses.fields(cls)}
    kwargs = {}
    for k, v in data.items():
        proto = 0 if types[k] in ("int", int) else 0.0
        kwargs[k] = _coerce(proto, v, f"{path}{k}")
    return cls(**kwargs)


def _coerce(proto: Any, value: Any, path: str) -> Any:
    if isinstance(proto, bool):
        if not isinstance(value, bool):
            raise SpecError(f"{path} must be true or false, got {value!r}")
        return value
    if isinstance(proto, int) and not isinstance(proto, bool):
        if isinstance(value, bool) or not isinstance(value, int):
            raise SpecError(f"{path} must be an integer, got {value!r}")
        return value
    if isinstance(proto, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SpecError(f"{path} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise SpecError(f"{path} must be finite, got {value!r}")
        return float(value)
    if isinstance(proto, str):
        if not isinstance(value, str):
            raise SpecError(f"{path} must be a string, got {value!r}")
        return value
    if isinstance(proto, tuple):
        if not isinstance(value, list) or len(value) != len(proto):
            raise SpecError(f"{path} must be a list of {len(proto)} numbers, got {value!r}")
        return tuple(
            _coerce(p, v, f"{path}[{i}]") for i, (p, v) in enumerate(zip(proto, value, strict=True))
        )
    raise SpecError(f"{path} cannot be set from a spec file")


def _replace_unvalidated(spec: RigSpec, changes: dict) -> RigSpec:
    """`dataclasses.replace` for RigSpec, whose validation `load` runs with the file name."""
    new = object.__new__(RigSpec)
    for f in dataclasses.fields(RigSpec):
        object.__setattr__(new, f.name, changes.get(f.name, getattr(spec, f.name)))
    return new


def _positive(obj: Any, where: str, *names: str, section: str | None = None) -> None:
    if section is None:
        section = type(obj).__name__.replace("Spec", "").lower() + "."
    for name in names:
        value = getattr(obj, name)
        if not value > 0:
            raise SpecError(f"{where}{section}{name} must be > 0, got {value}")
