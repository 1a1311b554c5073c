"""The body's attitude on the terrain, in REP-103 signs, and the vibration."""

import math

import numpy as np
import pytest

from hw.spec import RigSpec
from synth.body import Body
from synth.compiled import Heightfield


def _ramp(gx: float, gy: float) -> Heightfield:
    xs = np.arange(-20, 21) * 0.5
    X, Y = np.meshgrid(xs, xs)
    return Heightfield(-10.0, -10.0, 0.5, 0.5, gx * X + gy * Y)


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, -135.0])
def test_climbing_lifts_the_nose_and_a_higher_left_side_rolls_right_down(yaw_deg):
    spec = RigSpec()
    yaw = math.radians(yaw_deg)
    # terrain rising along the robot's heading by 10 %: the nose points up by atan(0.1)
    body = Body(
        spec, _ramp(0.1 * math.cos(yaw), 0.1 * math.sin(yaw)), seed=0, start_xy_yaw=(0.0, 0.0, yaw)
    )
    R = body.pose_estimate()[:3, :3]
    assert math.asin(R[2, 0]) == pytest.approx(math.atan(0.1), abs=1e-9)  # forward axis up
    assert R[2, 1] == pytest.approx(0.0, abs=1e-12)
    # terrain rising to the robot's left: the left axis points up, a positive roll
    left = yaw + math.pi / 2
    body = Body(
        spec,
        _ramp(0.1 * math.cos(left), 0.1 * math.sin(left)),
        seed=0,
        start_xy_yaw=(0.0, 0.0, yaw),
    )
    R = body.pose_estimate()[:3, :3]
    roll = math.atan2(R[2, 1], R[2, 2])
    assert roll == pytest.approx(math.atan(0.1), abs=1e-9)
    # the robot frame sits a wheel radius above the ground under the axle midpoint
    assert body.pose_estimate()[2, 3] == pytest.approx(spec.geometry.wheel_radius_m, abs=1e-9)


def test_vibration_grows_with_speed_and_stops_at_rest():
    spec = RigSpec()
    body = Body(spec, _ramp(0.0, 0.0), seed=0, vibration_rad=math.radians(0.35))
    ts = np.linspace(0, 2, 400)
    rest = max(abs(body.vibration(t)[1]) for t in ts)
    body.set_velocity(1.0, 0.0)
    moving = max(abs(body.vibration(t)[1]) for t in ts)
    assert rest == 0.0 and moving > math.radians(0.2)
