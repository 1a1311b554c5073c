"""Speed caps of absolute head moves, one rule for every head driver: a cap is honoured
(the protocol carries a speed, and the code sent is the fastest one not above the cap)
or refused before anything moves, with a `CommandRejected` that says why.

- VISCA carries a speed code per axis in its absolute move: the code sent is the fastest
  whose speed (`AxisCalibration.speed_rad_s`) is at most the cap; a cap below the slowest
  code's speed is refused.
- Pelco-D and Pelco-P absolute moves (Set Pan / Set Tilt position) carry no speed: the
  unit moves at its own speed, at most the calibration's `max_speed_deg_s`. A cap at or
  above that is honoured as it is; a lower one is refused (`command_velocity` drives at
  a chosen speed).
"""

from __future__ import annotations

import math

from hw.errors import CommandRejected
from hw.protocols.calibration import AxisCalibration, HeadCalibration


def check_cap_value(head: str, speed_rad_s: float) -> None:
    """A cap must be a finite speed > 0 (rad/s)."""
    if not (math.isfinite(speed_rad_s) and speed_rad_s > 0):
        raise ValueError(f"{head}: a speed cap must be a finite speed > 0 rad/s, got {speed_rad_s}")


def cap_code(head: str, axis: str, cal: AxisCalibration, speed_rad_s: float) -> int:
    """The fastest speed code of `cal` whose speed is at most `speed_rad_s`; CommandRejected
    when even the slowest code is faster."""
    check_cap_value(head, speed_rad_s)
    lo = max(1, cal.min_speed_code)
    for code in range(cal.max_speed_code, lo - 1, -1):
        if cal.speed_rad_s(code) <= speed_rad_s * (1 + 1e-12):
            return code
    raise CommandRejected(
        head,
        f"a speed cap of {math.degrees(speed_rad_s):.3g} deg/s cannot be honoured: the "
        f"slowest {axis} speed code ({lo}) moves at {math.degrees(cal.speed_rad_s(lo)):.3g} deg/s",
    )


def check_pelco_cap(head: str, cal: HeadCalibration, speed_rad_s: float) -> None:
    """Refuse a cap a Pelco absolute move cannot keep (below the unit's own top speed)."""
    check_cap_value(head, speed_rad_s)
    top = max(cal.pan.max_speed_deg_s, cal.tilt.max_speed_deg_s)
    if math.degrees(speed_rad_s) < top * (1 - 1e-12):
        raise CommandRejected(
            head,
            f"{cal.protocol} absolute moves carry no speed: the head moves at its own speed "
            f"(up to {top:g} deg/s), so a speed cap of {math.degrees(speed_rad_s):.3g} deg/s "
            "cannot be honoured; drop the cap, or move with command_velocity",
        )


def visca_speed_codes(
    head: str, cal: HeadCalibration, speed_rad_s: float | None
) -> tuple[int, int]:
    """(pan, tilt) speed codes of a VISCA absolute move: the top codes without a cap, else
    the fastest codes not above it (CommandRejected when the slowest is too fast)."""
    if speed_rad_s is None:
        return cal.pan.max_speed_code, cal.tilt.max_speed_code
    return cap_code(head, "pan", cal.pan, speed_rad_s), cap_code(
        head, "tilt", cal.tilt, speed_rad_s
    )
