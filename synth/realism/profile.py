"""The realism profile: which errors a simulated rig makes, and how large they are.

A profile is a TOML file with one table per error source (``[joints]``, ``[commands]``,
``[lens]``, ``[calibration]``, ``[exposure]``, ``[body]``, ``[time]``, ``[sensor]``); each
table has ``enabled`` and its numbers. Three presets ship in ``synth/realism/presets``:
``ideal`` (every source off: the simulator of geometry tests), ``realistic`` (the
default of missions, datasets and validation; every number there says where it comes
from) and ``pessimistic`` (the bad end of the same published figures, each cited as
``cite: SOURCE: FIGURE -> VALUE`` or named an assumption). A user file names a base preset
and overrides keys::

    base = "realistic"
    unit_seed = 3            # another physical unit: other per-unit calibration errors
    [joints]
    head_latency_s = 0.05

Units are SI with degrees at the edge (``_deg`` keys, read in radians through the
``*_rad`` properties). Unknown keys, wrong types and impossible values are refused with a
`RealismError` naming the key and the file.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

PRESET_DIR = Path(__file__).parent / "presets"
PRESETS = ("ideal", "realistic", "pessimistic")


class RealismError(ValueError):
    """A realism profile is unknown, or one of its keys is unknown, mistyped or impossible."""


def _num(lo: float | None = 0.0, hi: float | None = None, lo_open: bool = False) -> Any:
    """A float field with its allowed range (checked on load)."""
    return field(metadata={"lo": lo, "hi": hi, "lo_open": lo_open})


def _int(lo: int | None = 0, hi: int | None = None) -> Any:
    return field(metadata={"lo": lo, "hi": hi, "int": True})


@dataclass(frozen=True)
class JointsProfile:
    """How the rig reads its joints: stamped readings, polled, late, quantised, with play.

    Each PTZ head is polled for pan, tilt and zoom in turn, `head_query_spacing_s` apart,
    `*_head_poll_hz` times a second; the neck controller is read at `neck_poll_hz`. A
    reading is stamped when it reaches the rig, `*_latency_s` after the encoder was read.
    Disabled: every joint is read exactly at every rig tick.
    """

    enabled: bool
    left_head_poll_hz: float = _num(lo_open=True)
    right_head_poll_hz: float = _num(lo_open=True)
    head_query_spacing_s: float = _num()
    neck_poll_hz: float = _num(lo_open=True)
    head_latency_s: float = _num()
    neck_latency_s: float = _num()
    pan_tilt_quantum_deg: float = _num()
    neck_quantum_deg: float = _num()
    zoom_quantum_mm: float = _num()
    head_backlash_deg: float = _num()
    neck_backlash_deg: float = _num()
    head_noise_deg: float = _num()
    neck_noise_deg: float = _num()
    zoom_noise_mm: float = _num()


@dataclass(frozen=True)
class CommandsProfile:
    """How the rig's commands reach the joints: late, quantised, ignored when tiny."""

    enabled: bool
    head_latency_s: float = _num()
    neck_latency_s: float = _num()
    zoom_latency_s: float = _num()
    pan_tilt_quantum_deg: float = _num()
    head_deadband_deg: float = _num()
    neck_deadband_deg: float = _num()
    zoom_deadband_mm: float = _num()


@dataclass(frozen=True)
class LensProfile:
    """The zoom lens as built: a non-linear position-to-focal-length curve that the rig
    knows only at `curve_calibration_points` zoom stops (linear in between), a principal
    point that wanders with zoom, and a radial distortion the rig knows and corrects."""

    enabled: bool
    curve_bow: float = _num(0.0, 1.0)
    curve_calibration_points: int = _int(0)
    principal_wander_px: float = _num()
    distortion_k1: float = _num(-1.0, 1.0)
    distortion_k2: float = _num(-1.0, 1.0)


@dataclass(frozen=True)
class CalibrationProfile:
    """Per-unit differences between the rig as built (drawn by the renderer) and the
    nominal rig perception is given, each drawn uniformly within +/- its spread."""

    enabled: bool
    focal_spread: float = _num(0.0, 0.5)
    principal_point_spread_px: float = _num()
    k1_spread: float = _num(0.0, 1.0)
    k2_spread: float = _num(0.0, 1.0)
    mount_spread_deg: float = _num(0.0, 10.0)
    baseline_spread_m: float = _num(0.0, 0.1)

    @property
    def mount_spread_rad(self) -> float:
        return math.radians(self.mount_spread_deg)


@dataclass(frozen=True)
class ExposureProfile:
    """When and how long each camera exposes: exposure time (motion blur), rolling-shutter
    readout, left-right offset and jitter, dropped frames."""

    enabled: bool
    exposure_s: float = _num(0.0, 1.0)
    readout_s: float = _num(0.0, 1.0)
    lr_offset_spread_s: float = _num(0.0, 1.0)
    jitter_s: float = _num(0.0, 0.1)
    drop_probability: float = _num(0.0, 0.5)
    blur_samples_max: int = _int(1, 64)
    blur_px_per_sample: float = _num(lo_open=True)


@dataclass(frozen=True)
class BodyProfile:
    """The base as odometry sees it: wheels slip on sand, heading drifts; and as it moves:
    accelerations are limited, so velocities ramp instead of stepping."""

    enabled: bool
    slip_sand: float = _num(0.0, 0.9)
    slip_flat: float = _num(0.0, 0.9)
    yaw_slip_sand: float = _num(0.0, 0.9)
    yaw_slip_flat: float = _num(0.0, 0.9)
    heading_drift_deg_per_m: float = _num()
    max_accel_m_s2: float = _num(lo_open=True)
    max_yaw_accel_deg_s2: float = _num(lo_open=True)

    @property
    def heading_drift_rad_per_m(self) -> float:
        return math.radians(self.heading_drift_deg_per_m)

    @property
    def max_yaw_accel_rad_s2(self) -> float:
        return math.radians(self.max_yaw_accel_deg_s2)


@dataclass(frozen=True)
class TimeProfile:
    """Whether computing costs rig time: the measured wall time of perception and control,
    times `compute_scale` (this machine against the robot's computer), is added to the
    rig clock."""

    enabled: bool
    compute_scale: float = _num()


@dataclass(frozen=True)
class SensorProfile:
    """Keyword arguments of the sensor model (synth.sensor.SensorModel): the noise of a
    1/3" CMOS stream - full well, read noise, ADC bits, dark current, pixel response
    non-uniformity, how many native pixels one output pixel averages (0: the readout
    mode's whole b x b binning) - and JPEG compression as IP cameras deliver it
    (`jpeg_quality` 0 = none)."""

    enabled: bool
    full_well_e: float = _num(lo_open=True)
    read_noise_e: float = _num()
    adc_bits: int = _int(1, 16)
    dark_current_e_per_s: float = _num()
    prnu_fraction: float = _num(0.0, 0.2)
    pixels_averaged: int = _int(0, 64)
    jpeg_quality: int = _int(0, 100)


SECTIONS: dict[str, type] = {
    "joints": JointsProfile,
    "commands": CommandsProfile,
    "lens": LensProfile,
    "calibration": CalibrationProfile,
    "exposure": ExposureProfile,
    "body": BodyProfile,
    "time": TimeProfile,
    "sensor": SensorProfile,
}


@dataclass(frozen=True)
class RealismProfile:
    """A whole profile: its name, the per-unit seed and one section per error source."""

    name: str
    unit_seed: int
    joints: JointsProfile
    commands: CommandsProfile
    lens: LensProfile
    calibration: CalibrationProfile
    exposure: ExposureProfile
    body: BodyProfile
    time: TimeProfile
    sensor: SensorProfile

    def enabled_sources(self) -> tuple[str, ...]:
        return tuple(s for s in SECTIONS if getattr(self, s).enabled)

    def only(self, *sources: str, name: str | None = None) -> RealismProfile:
        """This profile with every section but `sources` switched off (the error budget's
        "one source alone"); `name` defaults to e.g. ``realistic[joints]``."""
        for s in sources:
            if s not in SECTIONS:
                raise RealismError(f"unknown error source {s!r}; known: {', '.join(SECTIONS)}")
        changes = {s: dataclasses.replace(getattr(self, s), enabled=s in sources) for s in SECTIONS}
        return dataclasses.replace(
            self, name=name or f"{self.name}[{','.join(sources) or 'none'}]", **changes
        )

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def load_realism(name_or_path: str | Path, overrides: dict | None = None) -> RealismProfile:
    """A preset by name (PRESETS) or a TOML file, with optional `overrides`: a nested
    dict (``{"joints": {"head_latency_s": 0.05}}``) or dotted keys
    (``{"joints.head_latency_s": 0.05}``). RealismError names the key and the file."""
    text = str(name_or_path)
    if text in PRESETS:
        path = PRESET_DIR / f"{text}.toml"
        profile = _from_table(_read(path), path, base=None, name=text)
    else:
        path = Path(text)
        if not path.suffix == ".toml" and not path.exists():
            raise RealismError(
                f"unknown realism profile {text!r}: give {' or '.join(PRESETS)}, or a .toml file"
            )
        data = _read(path)
        base_name = data.pop("base", "realistic")
        if base_name not in PRESETS:
            raise RealismError(
                f"{path}: base = {base_name!r} is not a preset; use {' or '.join(PRESETS)}"
            )
        base = load_realism(base_name)
        profile = _from_table(data, path, base=base, name=path.stem)
    if overrides:
        profile = _from_table(
            _nest(overrides), Path("<overrides>"), base=profile, name=profile.name
        )
    return profile


def _read(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise RealismError(f"realism profile file {path} does not exist") from None
    except IsADirectoryError:
        raise RealismError(f"realism profile {path} is a directory, not a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise RealismError(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise RealismError(f"{path}: not a text file") from None


def _nest(overrides: dict) -> dict:
    out: dict = {}
    for key, value in overrides.items():
        if isinstance(value, dict):
            out.setdefault(key, {}).update(value)
            continue
        head, _, tail = str(key).partition(".")
        if tail:
            out.setdefault(head, {})[tail] = value
        else:
            out[head] = value
    return out


def _from_table(data: dict, path: Path, base: RealismProfile | None, name: str) -> RealismProfile:
    """Build (base None: every key required) or override (`base`) a profile from a table."""
    data = dict(data)
    known = ("unit_seed", *SECTIONS) if base is not None else ("unit_seed", *SECTIONS)
    for key in data:
        if key not in known:
            raise RealismError(
                f"{path}: unknown key {key!r}; known top-level keys: base, {', '.join(known)}"
            )
    kwargs: dict[str, Any] = {"name": name}
    if "unit_seed" in data:
        kwargs["unit_seed"] = _check_value(
            data["unit_seed"], "unit_seed", path, {"int": True, "lo": 0, "hi": None}, int
        )
    elif base is None:
        raise RealismError(f"{path}: unit_seed is missing")
    else:
        kwargs["unit_seed"] = base.unit_seed
    for section, cls in SECTIONS.items():
        table = data.get(section)
        if table is None:
            if base is None:
                raise RealismError(f"{path}: the [{section}] table is missing")
            kwargs[section] = getattr(base, section)
            continue
        if not isinstance(table, dict):
            raise RealismError(f"{path}: {section} must be a table ([{section}]), got {table!r}")
        kwargs[section] = _section(cls, table, path, section, getattr(base, section, None))
    return RealismProfile(**kwargs)


def _section(cls: type, table: dict, path: Path, section: str, base: Any) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in table:
        if key not in fields:
            raise RealismError(
                f"{path}: unknown key {section}.{key}; known keys in [{section}]: "
                f"{', '.join(fields)}"
            )
    values = {}
    for fname, f in fields.items():
        key = f"{section}.{fname}"
        if fname in table:
            values[fname] = _check_value(table[fname], key, path, f.metadata, f.type)
        elif base is not None:
            values[fname] = getattr(base, fname)
        else:
            raise RealismError(f"{path}: {key} is missing (a preset gives every key)")
    return cls(**values)


def _check_value(value: Any, key: str, path: Path, meta: Any, ftype: Any) -> Any:
    where = f"{path}: {key}"
    if ftype in (bool, "bool"):
        if not isinstance(value, bool):
            raise RealismError(f"{where} must be true or false, got {value!r}")
        return value
    is_int = bool(meta.get("int")) if meta else ftype in (int, "int")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RealismError(
            f"{where} must be {'an integer' if is_int else 'a number'}, got {value!r}"
        )
    if is_int and not isinstance(value, int):
        raise RealismError(f"{where} must be an integer, got {value!r}")
    if not math.isfinite(value):
        raise RealismError(f"{where} must be finite, got {value!r}")
    lo, hi = (meta or {}).get("lo"), (meta or {}).get("hi")
    lo_open = (meta or {}).get("lo_open", False)
    if lo is not None and (value <= lo if lo_open else value < lo):
        rel = ">" if lo_open else ">="
        raise RealismError(f"{where} must be {rel} {lo}, got {value!r}")
    if hi is not None and value > hi:
        raise RealismError(f"{where} must be <= {hi}, got {value!r}")
    return int(value) if is_int else float(value)
