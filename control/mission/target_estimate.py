"""The target estimate the mission's behaviours share: where the target is, how sure that
is, what started the estimate, and where and when the target was last measured.

One `TargetEstimate` per mission (`MissionContext.target`). It owns the range filter
(`range_filter.RangeFilter`: a constant-velocity Kalman filter on the world position with
an outlier gate) and the rules that restart it:

- the first measurement starts it; a SEARCH detection restarts it (`fuse(reset=True)`);
- the first stereo fix restarts it: a start along one eye's ray (its range from the
  target's known size, the ground plane or the default) is looser than triangulation;
- fresh detections the filter rejects restart it where they are believable
  (`restart_if_believable`): the target could have got there since it was last
  measured, and the measurement carries its own range.

Frames and units: world frame REP-103 (x forward, y left, z up), metres; stamps in seconds
on the rig's clock.
"""

from __future__ import annotations

import numpy as np

from control.mission.measurement import Measurement
from control.mission.range_filter import FilterUpdate, RangeFilter

#: measurements rejected in a row after which the estimate distrusts what the trackers
#: hold (`keeps_rejecting`)
REJECTS_TO_RESTART = 3

#: the fastest a target may move (m/s) for a fresh detection to restart the filter, and the
#: slack (m) on top
PLAUSIBLE_SPEED_M_S = 1.0
PLAUSIBLE_SLACK_M = 0.3


class TargetEstimate:
    """The target's estimated world state, shared by the behaviours.

    `accel_sigma_m_s2`, `gate_sigma`, `unsure_frac`: the range filter's process noise
    (m/s^2), outlier gate (Mahalanobis sigma) and unsure threshold (range 1-sigma as a
    fraction of the range), as `RangeFilter` takes them. Until the first measurement
    (`known` False) there is no position; the position, velocity and covariance queries
    need one."""

    def __init__(
        self, accel_sigma_m_s2: float = 0.6, gate_sigma: float = 4.0, unsure_frac: float = 0.1
    ):
        self.accel_sigma_m_s2 = float(accel_sigma_m_s2)
        self.gate_sigma = float(gate_sigma)
        self.unsure_frac = float(unsure_frac)
        #: the range filter, None before the first measurement
        self.filter: RangeFilter | None = None
        #: what started the filter: "stereo" or "mono-<eye>" ("" before the first)
        self.source = ""
        #: world position (m) of the last accepted measurement (the filter's state just
        #: after it) and its stamp (rig s); None before the first
        self.last_seen_m: np.ndarray | None = None
        self.last_seen_s: float | None = None

    # -- what is known ------------------------------------------------------------------
    @property
    def known(self) -> bool:
        """True once a measurement has started the filter."""
        return self.filter is not None

    @property
    def ranged_by_stereo(self) -> bool:
        """True when a stereo fix (re)started the filter; False while its range comes from
        one eye's monocular range alone."""
        return self.source == "stereo"

    @property
    def position(self) -> np.ndarray:
        """World position (m) at the filter's latest stamp."""
        return self.filter.position

    def position_at(self, stamp_s: float) -> np.ndarray:
        """World position (m) predicted at `stamp_s` (rig s), the filter unchanged."""
        return self.filter.position_at(stamp_s)

    def range_from(self, origin_m: np.ndarray, stamp_s: float) -> float:
        """Distance (m) from world point `origin_m` to the position predicted at
        `stamp_s`."""
        return float(np.linalg.norm(self.position_at(stamp_s) - origin_m))

    def range_sigma(self, origin_m: np.ndarray) -> float:
        """1-sigma (m) of the position along the line from world point `origin_m`."""
        return self.filter.range_sigma(origin_m)

    def unsure(self, origin_m: np.ndarray) -> bool:
        """True while the range seen from world point `origin_m` is unsure: its 1-sigma
        above `unsure_frac` of it, or no stereo fix since the filter (re)started (one eye's
        monocular range alone is never sure)."""
        return self.filter.unsure(origin_m) or not self.ranged_by_stereo

    @property
    def rejected_in_row(self) -> int:
        """Measurements the gate rejected since the last accepted one."""
        return self.filter.rejected_in_row

    def keeps_rejecting(self) -> bool:
        """True once REJECTS_TO_RESTART or more measurements in a row were rejected: what
        is being measured is not what the estimate follows."""
        return self.filter.rejected_in_row >= REJECTS_TO_RESTART

    def could_have_reached(self, point_m: np.ndarray, now_s: float) -> bool:
        """Could the target have got from where it was last measured to world point
        `point_m` by `now_s` (rig s), at PLAUSIBLE_SPEED_M_S plus PLAUSIBLE_SLACK_M?
        True before any measurement."""
        if self.last_seen_m is None:
            return True
        dt = max(0.0, now_s - self.last_seen_s)
        gap_m = float(np.linalg.norm(point_m - self.last_seen_m))
        return gap_m <= PLAUSIBLE_SLACK_M + PLAUSIBLE_SPEED_M_S * dt

    # -- what changes it ----------------------------------------------------------------
    def predict_to(self, stamp_s: float) -> None:
        """Advance the filter to `stamp_s` (rig s) with no measurement; never backwards."""
        self.filter.predict_to(stamp_s)

    def forget_velocity(self) -> None:
        """Velocity back to 0 (0.5 m/s 1-sigma per axis), the position kept: what looks
        far apart in time said of the motion is not kept (`RangeFilter.forget_velocity`)."""
        self.filter.forget_velocity()

    def fuse(
        self, meas: Measurement | None, stamp_s: float, reset: bool = False
    ) -> FilterUpdate | None:
        """Fuse a measurement taken at `stamp_s` (rig s). The filter (re)starts on it when
        it is the first, with `reset`, or when it is the first stereo fix; otherwise the
        gate accepts or rejects it. None for no measurement."""
        if meas is None:
            return None
        # the first stereo fix replaces a start along one eye's ray (one eye's monocular
        # range, from the target's size or the ground plane, is looser than triangulation)
        reset = reset or (meas.kind == "stereo" and not self.ranged_by_stereo)
        if meas.kind == "stereo":
            self.source = "stereo"
        elif reset or self.filter is None:
            self.source = meas.kind
        if self.filter is None or reset:
            return self._restart(meas, stamp_s)
        return self._update(meas, stamp_s)

    def restart_if_believable(
        self, meas: Measurement, stamp_s: float, now_s: float, carries_own_range: bool
    ) -> FilterUpdate | None:
        """Restart the filter on `meas`, fresh detections the gate rejected, where they are
        believable: the target could have got there by `now_s` (`could_have_reached`), and
        the measurement carries its own range (stereo, or `carries_own_range`: one eye's
        ray at that eye's monocular range). One eye's ray at the filter's own range carries
        none: a filter restarted on it, thin across that ray, fuses the next ray from the
        same eye into a point near the eye. Returns the restart's update, or None (the
        filter untouched)."""
        if not self.could_have_reached(meas.point_world_m, now_s):
            return None
        if meas.kind != "stereo" and not carries_own_range:
            return None
        return self.fuse(meas, stamp_s, reset=True)

    def _restart(self, meas: Measurement, stamp_s: float) -> FilterUpdate:
        self.filter = RangeFilter(
            meas.point_world_m,
            meas.covariance_m2,
            stamp_s,
            self.accel_sigma_m_s2,
            self.gate_sigma,
            self.unsure_frac,
        )
        self.last_seen_m, self.last_seen_s = np.asarray(meas.point_world_m, float), stamp_s
        return FilterUpdate(True, 0.0, self.filter.range_sigma(meas.origin_world_m))

    def _update(self, meas: Measurement, stamp_s: float) -> FilterUpdate:
        up = self.filter.update(
            meas.point_world_m,
            meas.covariance_m2,
            stamp_s,
            meas.origin_world_m,
            gate_extra_m2=meas.gate_extra_m2,
        )
        if up.accepted:
            self.last_seen_m, self.last_seen_s = self.filter.position, stamp_s
        return up
