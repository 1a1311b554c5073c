"""The alignment turn closes the loop on what the rig reports (its pose estimate and a
look with the eyes), never on the commanded rate or on truth: a base that turns slower
than commanded, or wheels that slip unseen by odometry, still end aligned."""

from __future__ import annotations

import math

import numpy as np
import pytest

from control.aiming import turn_body
from control.mission import Mission, MissionConfig
from evaluation.mission_scoring import evaluate
from hw.interface import RigWrapper
from synth.realism.profile import load_realism
from synth.scene import target_rest_position
from synth.sim_rig import SimRig


class _SlowBase(RigWrapper):
    """A base whose wheels turn `share` of the commanded yaw rate (worn gears, a low
    battery); its odometry, counting the wheels, sees the slower turn."""

    def __init__(self, inner, share: float = 0.8):
        super().__init__(inner)
        self.share = share

    def drive(self, forward_m_s: float, yaw_rate_rad_s: float) -> None:
        self.inner.drive(forward_m_s, self.share * yaw_rate_rad_s)


def _true_yaw_deg(sim: SimRig) -> float:
    T = sim.true_pose()
    return math.degrees(math.atan2(T[1, 0], T[0, 0]))


@pytest.mark.parametrize("realism", ["ideal", "realistic"])
def test_turn_ends_at_the_goal_on_a_base_20_percent_slow(realism):
    sim = SimRig(scene="flat", resolution="320x240", seed=0, realism=load_realism(realism))
    rig = _SlowBase(sim.rig_view())
    turn_body(rig, math.radians(40.0), math.radians(60.0))
    est = rig.pose()
    est_deg = math.degrees(math.atan2(est[1, 0], est[0, 0]))
    # open loop (40 deg at 60 deg/s for 0.667 s) this base would turn 32 deg; closed on the
    # pose estimate it stops within the 0.05 deg turn tolerance (measured 0.007 ideal)
    assert est_deg == pytest.approx(-40.0, abs=0.06)
    # truth: ideal odometry is exact; on the realistic rig the heading comes from the gyro,
    # which sees the flat floor's 3 % yaw slip (1.2 deg) the wheels would miss, and errs by
    # its bias (at most 0.1 deg/s over the ~1 s turn) and noise: measured -40.05 deg
    assert _true_yaw_deg(sim) == pytest.approx(-40.0, abs=0.15)
    sim.close()


def test_mission_on_a_slow_base_ends_aligned():
    sim = SimRig(scene="flat", resolution="320x240", seed=0)
    p0 = np.array([4.0 * math.cos(math.radians(35.0)), -4.0 * math.sin(math.radians(35.0))])
    sim.set_target_trajectory(lambda t: target_rest_position(sim.scene, *p0))
    log = Mission(_SlowBase(sim.rig_view()), MissionConfig(track_frames=5)).run()
    sim.close()
    ev = evaluate(log, sim.truth)
    assert log.success, log.reason
    # the target 35 deg right: open loop, this base would stop 7 deg short; the ideal
    # rig's figure is -0.25 deg (README), 1 deg is issue 11's bound for the ideal profile
    assert abs(ev["alignment"]["body_error_deg"]) < 1.0
