"""The randomisation config of a dataset: the shipped defaults plus a user file's overrides.

`default_config.toml` (beside this module) holds every key with its documented range; a
user file (`--config FILE`) may set any of them and nothing else. The defaults define the
schema: a key's kind follows its default (a [min, max] range, a fraction in [0, 1], an
integer, a list of shape names), and `LIMITS` bounds each range. Errors name the file and
the key and say what is allowed.
"""

from __future__ import annotations

import copy
import difflib
import math
import tomllib
from pathlib import Path
from typing import Any

from hw.numbers import is_finite_number

DEFAULT_CONFIG_PATH = Path(__file__).resolve().parent / "default_config.toml"
SHAPES = ("sphere", "box", "cylinder")

#: bounds of each range key (both ends must lie inside)
LIMITS: dict[str, tuple[float, float]] = {
    "target.size_m": (0.05, 2.0),
    "target.red": (0.0, 1.0),
    "target.green": (0.0, 1.0),
    "target.blue": (0.0, 1.0),
    "target.distance_m": (0.5, 150.0),
    "target.azimuth_deg": (-180.0, 180.0),
    "target.occluder_gap_m": (0.0, 10.0),
    "target.occluder_offset": (0.0, 3.0),
    "distractors.count": (0, 100),
    "distractors.size_m": (0.02, 5.0),
    "distractors.distance_m": (0.5, 150.0),
    "distractors.azimuth_deg": (-180.0, 180.0),
    "distractors.reddish_red": (0.0, 1.0),
    "distractors.reddish_green_of_red": (0.0, 1.0),
    "distractors.reddish_blue_of_red": (0.0, 1.0),
    "distractors.other_albedo": (0.0, 1.0),
    "light.sun_azimuth_deg": (-360.0, 720.0),
    "light.sun_elevation_deg": (1.0, 90.0),
    "light.sun_irradiance_scale": (0.0, 5.0),
    "light.ambient_scale": (0.0, 5.0),
    "light.sky_scale": (0.0, 5.0),
    "terrain.roughness_scale": (0.0, 10.0),
    "robot.x_m": (-100.0, 100.0),
    "robot.y_m": (-100.0, 100.0),
    "robot.yaw_deg": (-180.0, 180.0),
    "rig.tracking.focal_mm": (1.0, 1000.0),
    "rig.tracking.offset": (0.0, 10.0),
    "rig.tracking.neck_deg": (-180.0, 180.0),
    "rig.search.focal_mm": (1.0, 1000.0),
    "rig.search.neck_deg": (-180.0, 180.0),
    "rig.search.pan_deg": (-180.0, 180.0),
    "rig.search.tilt_deg": (-90.0, 90.0),
}
#: integer keys and their bounds
INTEGERS: dict[str, tuple[int, int]] = {"scene.views_per_variant": (1, 1000)}
#: ranges whose ends are integers
INTEGER_RANGES = {"distractors.count"}


class ConfigError(ValueError):
    """A config file is unreadable or a key in it is unknown or out of range."""


def load_config(path: str | Path | None = None) -> dict[str, Any]:
    """The defaults, overridden by the TOML file at `path` (if any), validated."""
    default = _read(DEFAULT_CONFIG_PATH)
    if path is None:
        return default
    user = _read(Path(path))
    merged = copy.deepcopy(default)
    _merge(merged, default, user, "", str(path))
    _check_distractor_colours(merged, str(path))
    return merged


def target_colour_limits(cfg: dict) -> tuple[float, float]:
    """The largest green/red and blue/red of a target-coloured albedo (linear RGB): the
    target's own largest (its green and blue maxima over its red minimum) times
    1 + distractors.target_colour_gap."""
    t, f = cfg["target"], 1.0 + cfg["distractors"]["target_colour_gap"]
    red = t["red"][0]
    if red <= 0.0:
        return math.inf, math.inf
    return f * t["green"][1] / red, f * t["blue"][1] / red


def _check_distractor_colours(cfg: dict, file: str) -> None:
    """Distractors must be able to get a colour that is not the target's: the largest
    green/red or blue/red their ranges reach must pass `target_colour_limits`."""
    dc = cfg["distractors"]
    if dc["count"][1] == 0:
        return
    lg, lb = target_colour_limits(cfg)
    kinds = []
    if dc["reddish"] > 0:
        kinds.append(("reddish", dc["reddish_green_of_red"][1], dc["reddish_blue_of_red"][1]))
    if dc["reddish"] < 1:
        lo, hi = dc["other_albedo"]
        top = math.inf if lo <= 0 else hi / lo
        kinds.append(("other", top, top))
    for kind, g, b in kinds:
        if not (g > lg or b > lb):
            raise ConfigError(
                f"{file}: {kind} distractors can only be the target's colour (green/red up "
                f"to {g:.3g}, blue/red up to {b:.3g}; the target's, grown by "
                f"distractors.target_colour_gap, reach {lg:.3g} and {lb:.3g}): narrow "
                f"target.green/blue, widen the distractors' ranges or lower target_colour_gap"
            )


def _read(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise ConfigError(f"config file {path} does not exist")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def _merge(out: dict, default: dict, user: dict, prefix: str, file: str) -> None:
    for key, value in user.items():
        name = f"{prefix}{key}"
        if key not in default:
            close = difflib.get_close_matches(key, list(default), n=1)
            hint = f" (did you mean {prefix}{close[0]!r}?)" if close else ""
            known = ", ".join(sorted(default))
            raise ConfigError(f"{file}: {name} is not a known key{hint}; known here: {known}")
        d = default[key]
        if isinstance(d, dict):
            if not isinstance(value, dict):
                raise ConfigError(f"{file}: {name} must be a table ([{name}])")
            _merge(out[key], d, value, f"{name}.", file)
        else:
            out[key] = _check(name, d, value, file)


def _check(name: str, default: Any, value: Any, file: str) -> Any:
    """`value` for key `name`, checked against the kind of its default."""

    def bad(what: str) -> ConfigError:
        return ConfigError(f"{file}: {name} {what}, got {value!r}")

    if name in INTEGERS:
        lo, hi = INTEGERS[name]
        if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
            raise bad(f"must be an integer {lo}..{hi}")
        return value
    if isinstance(default, list) and default and isinstance(default[0], str):
        if (
            not isinstance(value, list)
            or not value
            or any(v not in SHAPES for v in value)
            or len(set(value)) != len(value)
        ):
            raise bad(f"must be a non-empty list of distinct shapes from {list(SHAPES)}")
        return list(value)
    if isinstance(default, list):
        lo, hi = LIMITS[name]
        if not (isinstance(value, list) and len(value) == 2 and all(map(is_finite_number, value))):
            raise bad("must be a range [min, max] of two numbers")
        if name in INTEGER_RANGES and not all(isinstance(v, int) for v in value):
            raise bad("must be a range [min, max] of two integers")
        if not (lo <= value[0] <= value[1] <= hi):
            raise bad(f"must have {lo:g} <= min <= max <= {hi:g}")
        return list(value)
    if is_finite_number(default):  # a fraction
        if not is_finite_number(value) or not 0.0 <= value <= 1.0:
            raise bad("must be a fraction in [0, 1]")
        return float(value)
    raise AssertionError(f"no kind for default of {name}")  # the shipped file is wrong


def validate_defaults() -> None:
    """Check the shipped file against its own schema (a test calls this)."""
    default = _read(DEFAULT_CONFIG_PATH)
    merged = copy.deepcopy(default)
    _merge(merged, default, default, "", str(DEFAULT_CONFIG_PATH))
    _check_distractor_colours(merged, str(DEFAULT_CONFIG_PATH))
