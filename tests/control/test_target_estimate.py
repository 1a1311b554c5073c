"""The target estimate (control.mission.target_estimate) against hand derivations: what
starts and restarts its filter, its gate and the count of rejections in a row, where and
when the target was last measured, what is believable, and when the range is unsure.

The measurements here are taken at the filter's own stamp, so no prediction step enters:
the Kalman update is then the textbook one on the position block, x' = x + P (P + R)^-1
(z - x), with the velocity untouched (its prior is uncorrelated with the position)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from control.mission.measurement import Measurement
from control.mission.target_estimate import (
    PLAUSIBLE_SLACK_M,
    PLAUSIBLE_SPEED_M_S,
    REJECTS_TO_RESTART,
    TargetEstimate,
)

ORIGIN = np.zeros(3)


def meas(point, sigma_m: float, kind: str = "stereo", gate_extra_m: float | None = None):
    """An isotropic measurement at world `point` (m), 1-sigma `sigma_m` per axis, seen from
    the world origin."""
    extra = None if gate_extra_m is None else np.eye(3) * gate_extra_m**2
    return Measurement(np.array(point, float), np.eye(3) * sigma_m**2, ORIGIN, kind, extra)


def started(point=(5.0, 0.0, 0.0), sigma_m: float = 0.05, kind: str = "stereo", **kw):
    est = TargetEstimate(**kw)
    est.fuse(meas(point, sigma_m, kind), 0.0)
    return est


def test_nothing_is_known_before_the_first_measurement():
    est = TargetEstimate()
    assert not est.known and not est.ranged_by_stereo and est.source == ""
    assert est.last_seen_m is None and est.last_seen_s is None
    assert est.fuse(None, 0.0) is None and not est.known


def test_the_first_measurement_starts_the_filter_on_it():
    est = TargetEstimate()
    up = est.fuse(meas((5.0, 1.0, 0.2), 0.05, "mono-left"), 2.5)
    # isotropic 0.05 m: 0.05 m along any line, the line to the origin included
    assert up.accepted and up.distance_sigma == 0.0
    assert up.range_sigma_m == pytest.approx(0.05)
    assert est.known and est.source == "mono-left" and not est.ranged_by_stereo
    np.testing.assert_array_equal(est.position, [5.0, 1.0, 0.2])
    np.testing.assert_array_equal(est.last_seen_m, [5.0, 1.0, 0.2])
    assert est.last_seen_s == 2.5


def test_the_first_stereo_fix_replaces_a_start_along_one_eyes_ray():
    est = started((5.0, 0.0, 0.0), 1.0, "mono-right")
    # 3 m off a 1 m-sigma start with a 0.05 m measurement: 3 / sqrt(1 + 0.0025) = 3.0
    # sigma, inside a 4-sigma gate, so a plain update would move the state by
    # 1 / 1.0025 of the way; the first stereo fix replaces it instead
    up = est.fuse(meas((8.0, 0.0, 0.0), 0.05), 0.0)
    assert up.accepted and up.distance_sigma == 0.0
    np.testing.assert_array_equal(est.position, [8.0, 0.0, 0.0])
    assert est.source == "stereo" and est.ranged_by_stereo


def test_a_second_stereo_fix_is_fused_not_restarted():
    est = started((5.0, 0.0, 0.0), 0.05)
    up = est.fuse(meas((5.1, 0.0, 0.0), 0.05), 0.0)
    # equal P and R: the gain is 1/2, the state moves half way; the innovation is
    # 0.1 / sqrt(2 * 0.05^2) = 1.414 sigma; after it P = 0.05^2 / 2 on each axis
    assert up.accepted and up.distance_sigma == pytest.approx(0.1 / math.sqrt(0.005))
    assert est.position[0] == pytest.approx(5.05)
    assert up.range_sigma_m == pytest.approx(0.05 / math.sqrt(2))
    # the last sighting is the state after the update, at the measurement's stamp
    assert est.last_seen_m[0] == pytest.approx(5.05) and est.last_seen_s == 0.0


def test_one_eyes_ray_after_a_stereo_fix_is_fused_and_the_source_kept():
    est = started((5.0, 0.0, 0.0), 0.05)
    est.fuse(meas((5.05, 0.0, 0.0), 0.05, "mono-left"), 0.0)
    assert est.position[0] == pytest.approx(5.025) and est.ranged_by_stereo


def test_a_search_detection_restarts_whatever_started_the_filter():
    est = started((5.0, 0.0, 0.0), 0.05)
    up = est.fuse(meas((2.0, 3.0, 0.0), 0.5, "mono-left"), 1.0, reset=True)
    assert up.accepted and up.distance_sigma == 0.0 and up.range_sigma_m == pytest.approx(0.5)
    np.testing.assert_array_equal(est.position, [2.0, 3.0, 0.0])
    assert est.source == "mono-left" and not est.ranged_by_stereo and est.last_seen_s == 1.0


def test_the_gate_rejects_keeps_the_state_and_counts_the_rejections_in_a_row():
    est = started((0.0, 0.0, 0.0), 0.05, gate_sigma=5.0)
    # 0.5 m off with P = R = 0.05^2: 0.5 / sqrt(0.005) = 7.07 sigma, beyond a 5-sigma gate
    far = meas((0.5, 0.0, 0.0), 0.05)
    for k in range(1, REJECTS_TO_RESTART + 1):
        up = est.fuse(far, 0.0)
        assert not up.accepted and up.distance_sigma == pytest.approx(0.5 / math.sqrt(0.005))
        assert est.rejected_in_row == k
        assert est.keeps_rejecting() == (k >= REJECTS_TO_RESTART)
        np.testing.assert_array_equal(est.position, ORIGIN)
        np.testing.assert_array_equal(est.last_seen_m, ORIGIN)
    # 0.2 m off: 2.83 sigma, accepted, and the count starts again
    assert est.fuse(meas((0.2, 0.0, 0.0), 0.05), 0.0).accepted
    assert est.rejected_in_row == 0 and not est.keeps_rejecting()


def test_the_gate_allowance_rides_on_the_measurement_and_widens_the_gate_only():
    est = started((0.0, 0.0, 0.0), 0.05, gate_sigma=5.0)
    up = est.fuse(meas((0.5, 0.0, 0.0), 0.05, gate_extra_m=0.2), 0.0)
    # the gate sees 0.5 / sqrt(0.005 + 0.04) = 2.36 sigma; the update weighs by P and R
    # alone: half way
    assert up.accepted and up.distance_sigma == pytest.approx(0.5 / math.sqrt(0.045))
    assert est.position[0] == pytest.approx(0.25)


def test_could_have_reached_is_a_slack_plus_a_top_speed():
    est = started((1.0, 2.0, 0.0), 0.05)  # last seen there at t = 0
    assert est.last_seen_s == 0.0
    dt = 1.5
    reach = PLAUSIBLE_SLACK_M + PLAUSIBLE_SPEED_M_S * dt
    direction = np.array([0.6, -0.8, 0.0])  # a unit vector
    near = np.array([1.0, 2.0, 0.0]) + direction * (reach - 1e-6)
    beyond = np.array([1.0, 2.0, 0.0]) + direction * (reach + 1e-6)
    assert est.could_have_reached(near, dt) and not est.could_have_reached(beyond, dt)
    # a clock before the last sighting counts as no time at all: the slack alone
    assert est.could_have_reached(np.array([1.0 + 0.29, 2.0, 0.0]), -5.0)
    assert not est.could_have_reached(np.array([1.0 + 0.31, 2.0, 0.0]), -5.0)
    assert TargetEstimate().could_have_reached(np.array([99.0, 0.0, 0.0]), 0.0)


def test_a_believable_stereo_detection_restarts_the_filter():
    est = started((5.0, 0.0, 0.0), 0.05)  # last seen at (5, 0, 0) at t = 0
    fresh = meas((5.7, 0.0, 0.0), 0.05)  # 0.7 / sqrt(0.005) = 9.9 sigma: rejected
    assert not est.fuse(fresh, 0.0).accepted
    # 0.7 m by t = 0.5 s is within 0.3 m + 1 m/s * 0.5 s: believed
    up = est.restart_if_believable(fresh, 0.0, 0.5, carries_own_range=False)
    assert up is not None and up.accepted and up.distance_sigma == 0.0
    np.testing.assert_array_equal(est.position, [5.7, 0.0, 0.0])
    np.testing.assert_array_equal(est.last_seen_m, [5.7, 0.0, 0.0])
    assert est.rejected_in_row == 0 and est.ranged_by_stereo


def test_an_unreachable_detection_is_not_believed():
    est = started((5.0, 0.0, 0.0), 0.05)
    fresh = meas((7.0, 0.0, 0.0), 0.05)  # 2 m by t = 0.5 s: beyond 0.3 m + 0.5 m
    assert not est.fuse(fresh, 0.0).accepted
    assert est.restart_if_believable(fresh, 0.0, 0.5, carries_own_range=False) is None
    np.testing.assert_array_equal(est.position, [5.0, 0.0, 0.0])
    assert est.rejected_in_row == 1


def test_one_eyes_detection_is_believed_only_with_its_own_range():
    est = started((5.0, 0.0, 0.0), 0.05)
    ray = meas((5.6, 0.0, 0.0), 0.05, "mono-right")  # 8.5 sigma: rejected
    assert not est.fuse(ray, 0.0).accepted
    # at the filter's own range, one eye's ray carries no range: not believed
    assert est.restart_if_believable(ray, 0.0, 0.5, carries_own_range=False) is None
    np.testing.assert_array_equal(est.position, [5.0, 0.0, 0.0])
    assert est.ranged_by_stereo
    up = est.restart_if_believable(ray, 0.0, 0.5, carries_own_range=True)
    assert up is not None and up.accepted
    np.testing.assert_array_equal(est.position, [5.6, 0.0, 0.0])
    assert est.source == "mono-right" and not est.ranged_by_stereo


def test_unsure_while_the_range_is_loose_or_comes_from_one_eye_alone():
    # 5 m out with unsure_frac 0.1: unsure above a 0.5 m range 1-sigma
    assert not started((5.0, 0.0, 0.0), 0.45, unsure_frac=0.1).unsure(ORIGIN)
    assert started((5.0, 0.0, 0.0), 0.55, unsure_frac=0.1).unsure(ORIGIN)
    # however tight, one eye's monocular range alone is never sure
    mono = started((5.0, 0.0, 0.0), 0.01, "mono-left", unsure_frac=0.1)
    assert mono.range_sigma(ORIGIN) == pytest.approx(0.01) and mono.unsure(ORIGIN)


def test_range_from_a_point_at_a_later_stamp_follows_the_velocity():
    est = started((5.0, 0.0, 0.0), 0.05)
    est.filter.x[3:] = [0.0, 0.4, 0.0]  # 0.4 m/s to the left
    # at t = 2.5 s: (5, 1, 0), 5.099 m from the origin, sqrt(4^2 + 1^2) from (1, 0, 0)
    assert est.range_from(ORIGIN, 2.5) == pytest.approx(math.hypot(5.0, 1.0))
    assert est.range_from(np.array([1.0, 0.0, 0.0]), 2.5) == pytest.approx(math.hypot(4, 1))
    np.testing.assert_allclose(est.position_at(2.5), [5.0, 1.0, 0.0])
    np.testing.assert_array_equal(est.position, [5.0, 0.0, 0.0])  # the filter unchanged


def test_forget_velocity_keeps_the_position():
    est = started((5.0, 0.0, 0.0), 0.05)
    est.filter.x[3:] = [0.3, -0.2, 0.0]
    est.forget_velocity()
    np.testing.assert_array_equal(est.position, [5.0, 0.0, 0.0])
    np.testing.assert_array_equal(est.filter.velocity, ORIGIN)
    assert est.filter.P[3, 3] == pytest.approx(0.25)


def test_predict_to_moves_the_filter_clock_forward_only():
    est = started((5.0, 0.0, 0.0), 0.05)
    est.filter.x[3:] = [0.2, 0.0, 0.0]
    est.predict_to(1.0)
    assert est.position[0] == pytest.approx(5.2) and est.filter.t == 1.0
    est.predict_to(0.5)  # backwards: nothing
    assert est.position[0] == pytest.approx(5.2) and est.filter.t == 1.0


def test_a_later_measurement_is_weighed_by_the_predicted_covariance():
    # start at the origin with 0.1 m 1-sigma (velocity prior 0.5 m/s, vertical 1e-3 m/s),
    # white acceleration 0.6 m/s^2; a 0.1 m-sigma measurement 0.2 s later, 0.3 m ahead
    # and 0.1 m up. Predicted: P_xx = 0.1^2 + dt^2 0.5^2 + q^2 dt^4 / 4 = 0.020144,
    # P_vx = dt 0.5^2 + q^2 dt^3 / 2 = 0.05144; vertically no process noise,
    # P_zz = 0.1^2 + dt^2 1e-6. Gains P / (P + 0.1^2).
    est = TargetEstimate(accel_sigma_m_s2=0.6, gate_sigma=10.0)
    est.fuse(meas((0.0, 0.0, 0.0), 0.1), 0.0)
    dt, q2 = 0.2, 0.6**2
    p_xx = 0.01 + dt**2 * 0.25 + q2 * dt**4 / 4
    p_vx = dt * 0.25 + q2 * dt**3 / 2
    p_zz = 0.01 + dt**2 * 1e-6
    up = est.fuse(meas((0.3, 0.0, 0.1), 0.1), dt)
    assert up.accepted
    assert up.distance_sigma == pytest.approx(
        math.hypot(0.3 / math.sqrt(p_xx + 0.01), 0.1 / math.sqrt(p_zz + 0.01))
    )
    assert est.position[0] == pytest.approx(0.3 * p_xx / (p_xx + 0.01))
    assert est.position[2] == pytest.approx(0.1 * p_zz / (p_zz + 0.01))
    assert est.filter.velocity[0] == pytest.approx(0.3 * p_vx / (p_xx + 0.01))
    assert est.filter.velocity[2] == 0.0  # the target rolls on the ground
    assert est.last_seen_s == dt
