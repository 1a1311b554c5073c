"""The base's planar motion as it is and as odometry sees it.

The wheels' velocity (forward m/s, yaw rad/s) ramps toward the commanded one at the
acceleration limits (no steps). The body moves (1 - slip) of the wheels' forward speed and
(1 - yaw_slip) of their yaw rate (slip by ground: sand or flat). Odometry integrates the
wheels, and its heading drifts by a per-unit rate (rad per metre driven, drawn within
+/- `heading_drift_deg_per_m`): unequal wheel radii.

With a gyro (`GyroProfile` enabled) the pose estimate's heading integrates the gyro's
reading of the body's true yaw rate (plus its per-unit bias and white noise) instead of
the wheels' yaw, and its position the wheels' distance along that heading: the fusion a
base's EKF makes of wheels and a yaw gyro.

Disabled: the wheels follow commands at once, nothing slips, odometry is exact.
"""

from __future__ import annotations

import math

import numpy as np

from synth.realism.profile import BodyProfile, GyroProfile

#: longest integration step inside a velocity ramp (s); arcs are exact outside ramps
_RAMP_STEP_S = 0.002


class PlanarMotion:
    """True and odometry planar poses (x m, y m, yaw rad) of the base over time."""

    def __init__(
        self,
        profile: BodyProfile,
        ground: str,
        start_xy_yaw: tuple[float, float, float],
        seed: int,
        unit_seed: int = 0,
        gyro: GyroProfile | None = None,
    ):
        self.p = profile
        on = profile.enabled
        sand = ground == "sand"
        self.slip = (profile.slip_sand if sand else profile.slip_flat) if on else 0.0
        self.yaw_slip = (profile.yaw_slip_sand if sand else profile.yaw_slip_flat) if on else 0.0
        rng = np.random.default_rng([seed, unit_seed, 53])
        u = float(rng.uniform(-1.0, 1.0))
        self.drift_rad_per_m = u * profile.heading_drift_rad_per_m if on else 0.0
        self.max_accel = profile.max_accel_m_s2 if on else math.inf
        self.max_yaw_accel = profile.max_yaw_accel_rad_s2 if on else math.inf
        self.t_s = 0.0
        self.true = [float(v) for v in start_xy_yaw]
        self.odom = [float(v) for v in start_xy_yaw]
        self.wheel_v = 0.0
        self.wheel_w = 0.0
        self.cmd_v = 0.0
        self.cmd_w = 0.0
        self.odometer_m = 0.0
        self.gyro = gyro is not None and gyro.enabled
        g_rng = np.random.default_rng([seed, unit_seed, 59])
        self.gyro_bias_rad_s = (
            math.radians(float(g_rng.uniform(-1.0, 1.0)) * gyro.bias_spread_deg_s)
            if self.gyro
            else 0.0
        )
        self.gyro_noise_rad_rt_s = (
            math.radians(gyro.noise_density_deg_s_rt_hz) if self.gyro else 0.0
        )
        self._gyro_rng = np.random.default_rng([seed, 61])

    def command(self, forward_m_s: float, yaw_rate_rad_s: float) -> None:
        self.cmd_v, self.cmd_w = float(forward_m_s), float(yaw_rate_rad_s)
        if not self.p.enabled:
            self.wheel_v, self.wheel_w = self.cmd_v, self.cmd_w

    def body_velocity(self) -> tuple[float, float]:
        """The body's true (forward m/s, yaw rad/s) now."""
        return self.wheel_v * (1.0 - self.slip), self.wheel_w * (1.0 - self.yaw_slip)

    def advance_to(self, t_s: float) -> None:
        dt = t_s - self.t_s
        if dt <= 0:
            return
        t = self.t_s
        while t < t_s - 1e-15:
            ramp_end = t + max(self._time_to_reach(), 0.0)
            if ramp_end > t + 1e-15:
                h = min(_RAMP_STEP_S, ramp_end - t, t_s - t)
                v0, w0 = self.wheel_v, self.wheel_w
                self._ramp(h)
                # midpoint velocities over the step: the ramp is linear in time
                self._integrate(0.5 * (v0 + self.wheel_v), 0.5 * (w0 + self.wheel_w), h)
                t += h
            else:
                self.wheel_v, self.wheel_w = self.cmd_v, self.cmd_w
                self._integrate(self.wheel_v, self.wheel_w, t_s - t)
                t = t_s
        self.t_s = t_s

    def _time_to_reach(self) -> float:
        tv = abs(self.cmd_v - self.wheel_v) / self.max_accel if self.max_accel < math.inf else 0.0
        tw = (
            abs(self.cmd_w - self.wheel_w) / self.max_yaw_accel
            if self.max_yaw_accel < math.inf
            else 0.0
        )
        return max(tv, tw)

    def _ramp(self, h: float) -> None:
        def step(cur, goal, a):
            d = goal - cur
            return goal if abs(d) <= a * h else cur + math.copysign(a * h, d)

        self.wheel_v = step(self.wheel_v, self.cmd_v, self.max_accel)
        self.wheel_w = step(self.wheel_w, self.cmd_w, self.max_yaw_accel)

    def _integrate(self, v_wheel: float, w_wheel: float, h: float) -> None:
        w_true = w_wheel * (1.0 - self.yaw_slip)
        _arc(self.true, v_wheel * (1.0 - self.slip), w_true, h)
        if self.gyro:  # the gyro's mean rate over the step: truth + bias + white noise
            noise = self.gyro_noise_rad_rt_s / math.sqrt(h) * float(self._gyro_rng.normal())
            _arc(self.odom, v_wheel, w_true + self.gyro_bias_rad_s + noise, h)
        else:
            _arc(self.odom, v_wheel, w_wheel + self.drift_rad_per_m * abs(v_wheel), h)
        self.odometer_m += abs(v_wheel * (1.0 - self.slip)) * h

    def extrapolate_true(self, t_s: float) -> tuple[float, float, float]:
        """True planar pose at a time near now (either side), at the current velocity: for
        poses within one exposure."""
        pose = list(self.true)
        v, w = self.body_velocity()
        _arc(pose, v, w, t_s - self.t_s)
        return pose[0], pose[1], pose[2]


def _arc(pose: list[float], v: float, w: float, h: float) -> None:
    """Advance (x, y, yaw) in place along an exact unicycle arc for h seconds."""
    x, y, yaw = pose
    if abs(w) < 1e-12:
        pose[0] = x + v * h * math.cos(yaw)
        pose[1] = y + v * h * math.sin(yaw)
    else:
        yaw1 = yaw + w * h
        pose[0] = x + v / w * (math.sin(yaw1) - math.sin(yaw))
        pose[1] = y - v / w * (math.cos(yaw1) - math.cos(yaw))
        pose[2] = yaw1
