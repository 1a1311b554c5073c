"""Joint readings as devices report them, from the true joint trajectory.

Each joint is read on its own schedule (`poll_times`): the neck at `neck_poll_hz`; each
PTZ head at `*_head_poll_hz`, its pan, tilt and zoom queries `head_query_spacing_s` apart,
the right head half a cycle after the left (both share one bus). A reading reports the
encoder at the sampling time t and is stamped on arrival, t + latency: the driver cannot
tell how old it is. Its value is the true position plus the backlash offset (the encoder
sits on the motor side, ahead of the camera by half the play in the direction of the
last move), plus encoder noise, quantised to the protocol's step.

Readings are deterministic and independent of how time is chunked: each joint draws its
noise from its own generator in poll order, and the backlash direction is tracked per
joint in poll order.

Disabled, the model reads every joint exactly at every rig tick (`tick_s`), no latency.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from hw.interface import JOINTS
from synth.realism.profile import JointsProfile

#: a reading: (joint name, stamp s on the rig clock, value rad or mm)
Reading = tuple[str, float, float]

#: motion smaller than this between two polls does not change the backlash side (rad, mm)
_MOTION_EPS = 1e-9


class JointReadingModel:
    """Turns a true trajectory into stamped readings. `true_at(t_s)` gives the true joint
    positions at t (a dict or an object with the JOINTS attributes)."""

    def __init__(self, profile: JointsProfile, seed: int, tick_s: float):
        if not tick_s > 0:
            raise ValueError(f"tick_s must be > 0, got {tick_s}")
        self.p = profile
        self.tick_s = float(tick_s)
        self._rng = {j: np.random.default_rng([seed, 31, i]) for i, j in enumerate(JOINTS)}
        self._next_k = dict.fromkeys(JOINTS, 0)
        self._last_true: dict[str, float | None] = dict.fromkeys(JOINTS)
        self._dir = dict.fromkeys(JOINTS, 0.0)
        #: (joint, poll period s, phase s, latency s) in JOINTS order: the schedule, worked
        #: out once (readings_until runs at every rig tick)
        self._schedule = [(j, *self.period_phase(j), self.latency_s(j)) for j in JOINTS]
        self._qbn = {j: self._quantum_backlash_noise(j) for j in JOINTS}

    # --- the schedule ------------------------------------------------------------------

    def period_phase(self, joint: str) -> tuple[float, float]:
        """(poll period s, phase s) of `joint`: its k-th sample is at phase + k * period."""
        if not self.p.enabled:
            return self.tick_s, 0.0
        if joint.startswith("neck"):
            return 1.0 / self.p.neck_poll_hz, 0.0
        side, _, kind = joint.partition("_")
        hz = self.p.left_head_poll_hz if side == "left" else self.p.right_head_poll_hz
        period = 1.0 / hz
        slot = {"pan": 0, "tilt": 1, "focal": 2}[kind.split("_")[0]]
        phase = slot * self.p.head_query_spacing_s + (0.5 * period if side == "right" else 0.0)
        return period, phase

    def latency_s(self, joint: str) -> float:
        if not self.p.enabled:
            return 0.0
        return self.p.neck_latency_s if joint.startswith("neck") else self.p.head_latency_s

    def _quantum_backlash_noise(self, joint: str) -> tuple[float, float, float]:
        p = self.p
        if joint.endswith("_mm"):
            return p.zoom_quantum_mm, 0.0, p.zoom_noise_mm
        if joint.startswith("neck"):
            return (
                math.radians(p.neck_quantum_deg),
                math.radians(p.neck_backlash_deg),
                math.radians(p.neck_noise_deg),
            )
        return (
            math.radians(p.pan_tilt_quantum_deg),
            math.radians(p.head_backlash_deg),
            math.radians(p.head_noise_deg),
        )

    # --- readings ------------------------------------------------------------------------

    def readings_until(
        self, t_s: float, true_at: Callable[[float], object], by_sample: bool = False
    ) -> list[Reading]:
        """Every reading stamped at or before `t_s` not returned before, sorted by stamp
        (ties in JOINTS order). `by_sample`: every reading whose encoder was read at or
        before `t_s` instead (its stamp may lie ahead: a simulator measures while the
        state is current and delivers the reading at its stamp)."""
        out: list[Reading] = []
        for joint, period, phase, lat in self._schedule:
            due = 0.0 if by_sample else lat
            while True:
                k = self._next_k[joint]
                t_sample = phase + k * period
                if t_sample + due > t_s + 1e-12:
                    break
                self._next_k[joint] = k + 1
                out.append((joint, t_sample + lat, self._measure(joint, t_sample, true_at)))
        out.sort(key=lambda r: (r[1], JOINTS.index(r[0])))
        return out

    def _measure(self, joint: str, t_sample: float, true_at: Callable[[float], object]) -> float:
        truth = true_at(t_sample)
        value = float(truth[joint] if isinstance(truth, dict) else getattr(truth, joint))
        if not self.p.enabled:
            return value
        q, backlash, noise = self._qbn[joint]
        last = self._last_true[joint]
        if last is not None and abs(value - last) > _MOTION_EPS:
            self._dir[joint] = math.copysign(1.0, value - last)
        self._last_true[joint] = value
        reading = value + 0.5 * backlash * self._dir[joint]
        if noise > 0:
            reading += noise * float(self._rng[joint].standard_normal())
        if q > 0:
            reading = round(reading / q) * q
        return reading


def poll_rate_hz(profile: JointsProfile, joint: str) -> float:
    """How often `joint` is read (Hz) under an enabled profile."""
    m = JointReadingModel(profile, 0, 1.0)
    return 1.0 / m.period_phase(joint)[0]
