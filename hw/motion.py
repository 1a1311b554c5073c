"""Trapezoidal motion profiles: how long a move takes and where the axis is meanwhile.

Units are whatever the caller uses consistently (rad, rad/s, rad/s^2 for joints; mm,
mm/s for a zoom). The planner uses `move_duration` to cost a scan; the simulator's
actuators follow `profile_position`.
"""

from __future__ import annotations

import math


def move_duration(distance: float, max_speed: float, max_accel: float) -> float:
    """Time (s) of a rest-to-rest move of |distance| under speed and acceleration limits.

    Triangular when the axis cannot reach `max_speed`: t = 2*sqrt(d/a); trapezoidal
    otherwise: t = d/v + v/a.
    """
    d = abs(distance)
    if d == 0.0:
        return 0.0
    if max_speed <= 0 or max_accel <= 0:
        raise ValueError("max_speed and max_accel must be > 0")
    d_ramp = max_speed**2 / max_accel  # accelerate to v and back down
    if d <= d_ramp:
        return 2.0 * math.sqrt(d / max_accel)
    return d / max_speed + max_speed / max_accel


def profile_position(
    t: float, start: float, goal: float, max_speed: float, max_accel: float
) -> tuple[float, float]:
    """(position, velocity) at time `t` (s) after a rest-to-rest move from `start` to `goal`
    began; clamps to `goal` at rest once the move is over."""
    d = goal - start
    dist = abs(d)
    if dist == 0.0 or t <= 0.0:
        return (start if t <= 0.0 else goal), 0.0
    sgn = 1.0 if d > 0 else -1.0
    total = move_duration(dist, max_speed, max_accel)
    if t >= total:
        return goal, 0.0
    v_peak = min(max_speed, math.sqrt(dist * max_accel))
    t_acc = v_peak / max_accel
    t_cruise = total - 2.0 * t_acc
    if t < t_acc:
        s, v = 0.5 * max_accel * t * t, max_accel * t
    elif t < t_acc + t_cruise:
        s, v = 0.5 * max_accel * t_acc**2 + v_peak * (t - t_acc), v_peak
    else:
        tr = total - t
        s, v = dist - 0.5 * max_accel * tr * tr, max_accel * tr
    return start + sgn * s, sgn * v
