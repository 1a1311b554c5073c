"""Simulated joints: pan, tilt and neck axes and the zoom, moving in simulated time.

Each axis follows a time-optimal trapezoidal profile (hw.motion.MoveProfile) under its
speed and acceleration limits and reports settled once it rests at its goal. The zoom
travels its whole focal range in `lens.zoom_travel_s` (short ramps included: see
RigSpec.joint_speed_accel), so a frame exposed mid-zoom sees an intermediate focal length.
"""

from __future__ import annotations

import math

from hw.interface import JOINTS, JointState, RigState, check_joint_limits
from hw.motion import MoveProfile
from hw.spec import RigSpec


class Axis:
    """One joint with a speed/acceleration-limited profile."""

    def __init__(self, position: float, max_speed: float, max_accel: float):
        self.max_speed = max_speed
        self.max_accel = max_accel
        self.profile = MoveProfile.at_rest(0.0, position)

    def command(self, now_s: float, goal: float, max_speed: float | None = None) -> None:
        p, v = self.profile.at(now_s)
        speed = self.max_speed if max_speed is None else min(max_speed, self.max_speed)
        if speed <= 0:
            raise ValueError(f"speed must be > 0, got {max_speed}")
        self.profile = MoveProfile.plan(now_s, p, v, goal, speed, self.max_accel)

    def at(self, t_s: float) -> tuple[float, float]:
        return self.profile.at(t_s)

    def settled(self, t_s: float) -> bool:
        return self.profile.settled(t_s)


class JointSet:
    """All seven joints of the rig (names from hw.interface.JOINTS)."""

    def __init__(self, spec: RigSpec, initial: JointState | None = None):
        self.spec = spec
        initial = initial or JointState(
            left_focal_mm=spec.lens.focal_min_mm, right_focal_mm=spec.lens.focal_min_mm
        )
        check_joint_limits(spec, initial.as_dict())
        self.axes: dict[str, Axis] = {
            name: Axis(value, *spec.joint_speed_accel(name))
            for name, value in initial.as_dict().items()
        }

    def command(
        self, now_s: float, targets: dict[str, float], speeds: dict[str, float] | None = None
    ) -> None:
        check_joint_limits(self.spec, targets)
        speeds = speeds or {}
        for name, v in speeds.items():
            if name not in targets:
                raise ValueError(f"speed given for {name!r}, which has no target")
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"speed for {name} must be > 0, got {v}")
        for name, goal in targets.items():
            self.axes[name].command(now_s, float(goal), speeds.get(name))

    def positions(self, t_s: float) -> JointState:
        return JointState(**{n: self.axes[n].at(t_s)[0] for n in JOINTS})

    def state(self, t_s: float) -> RigState:
        return RigState(
            stamp_s=t_s,
            positions=self.positions(t_s),
            velocities={n: self.axes[n].at(t_s)[1] for n in JOINTS},
            settled={n: self.axes[n].settled(t_s) for n in JOINTS},
        )
