"""Trapezoidal motion profiles: how long a move takes and where the axis is meanwhile.

Units are whatever the caller uses consistently (rad, rad/s, rad/s^2 for joints; mm,
mm/s for a zoom). The planner uses `move_duration` to cost a scan; the simulator's
actuators follow `MoveProfile`, which also handles a new goal given mid-move (the axis
keeps its velocity and the profile is time-optimal under the limits).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass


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
    if d <= max_speed**2 / max_accel:
        return 2.0 * math.sqrt(d / max_accel)
    return d / max_speed + max_speed / max_accel


@dataclass(frozen=True)
class MoveProfile:
    """Piecewise-constant-acceleration move starting at `t0_s` (absolute time).

    `segments` holds (start time, position, velocity, acceleration) per phase; after the
    last phase the axis rests at `goal`.
    """

    t0_s: float
    goal: float
    segments: tuple[tuple[float, float, float, float], ...]
    end_s: float

    @classmethod
    def plan(
        cls,
        t0_s: float,
        start: float,
        velocity: float,
        goal: float,
        max_speed: float,
        max_accel: float,
    ) -> MoveProfile:
        """Time-optimal move from (start, velocity) to rest at `goal`."""
        if max_speed <= 0 or max_accel <= 0:
            raise ValueError("max_speed and max_accel must be > 0")
        segs: list[tuple[float, float, float, float]] = []
        t, p, v = t0_s, start, float(velocity)
        a = max_accel
        if abs(v) > max_speed:
            # a lower speed cap than the current speed: slow down to it at max_accel first
            tb = (abs(v) - max_speed) / a
            segs.append((t, p, v, -math.copysign(a, v)))
            v_new = math.copysign(max_speed, v)
            p += (v + v_new) / 2 * tb
            t += tb
            v = v_new
        d = goal - p
        sgn = 1.0 if d > 0 else (-1.0 if d < 0 else (1.0 if v < 0 else -1.0))
        # work in the goal's direction: u = sgn * v is the speed towards the goal
        u = sgn * v
        dist = abs(d)
        if u < 0 or (u > 0 and u * u / (2 * a) > dist):
            # moving away, or cannot stop in time: brake to rest first
            tb = abs(v) / a
            segs.append((t, p, v, -math.copysign(a, v)))
            p += v * tb / 2
            t += tb
            v = 0.0
            d = goal - p
            dist = abs(d)
            sgn = 1.0 if d >= 0 else -1.0
            u = 0.0
        if dist > 1e-15:
            vp = min(max_speed, math.sqrt(a * dist + u * u / 2))
            t_acc = (vp - u) / a
            d_acc = (vp * vp - u * u) / (2 * a)
            d_dec = vp * vp / (2 * a)
            t_cr = max(dist - d_acc - d_dec, 0.0) / vp
            segs.append((t, p, sgn * u, sgn * a))
            p += sgn * d_acc
            t += t_acc
            if t_cr > 0:
                segs.append((t, p, sgn * vp, 0.0))
                p += sgn * vp * t_cr
                t += t_cr
            segs.append((t, p, sgn * vp, -sgn * a))
            t += vp / a
        return cls(t0_s, goal, tuple(segs), t)

    @classmethod
    def at_rest(cls, t0_s: float, position: float) -> MoveProfile:
        return cls(t0_s, position, (), t0_s)

    def at(self, t_s: float) -> tuple[float, float]:
        """(position, velocity) at absolute time `t_s`."""
        if t_s >= self.end_s or not self.segments:
            return self.goal, 0.0
        if t_s <= self.t0_s:
            return self.segments[0][1], self.segments[0][2]
        i = bisect.bisect_right([s[0] for s in self.segments], t_s) - 1
        ts, p, v, a = self.segments[i]
        dt = t_s - ts
        return p + v * dt + 0.5 * a * dt * dt, v + a * dt

    def settled(self, t_s: float) -> bool:
        return t_s >= self.end_s


def profile_position(
    t: float, start: float, goal: float, max_speed: float, max_accel: float
) -> tuple[float, float]:
    """(position, velocity) `t` seconds into a rest-to-rest move from `start` to `goal`."""
    return MoveProfile.plan(0.0, start, 0.0, goal, max_speed, max_accel).at(t)
