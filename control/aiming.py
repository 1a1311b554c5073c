"""Pointing the eyes and turning the body, through the rig interface only.

Frames: robot and world REP-103 (x forward, y left, z up); angles in the paper's signs
(pan right +, tilt up +, neck right +, azimuth right +); radians inside.
"""

from __future__ import annotations

import math

import numpy as np

from hw.interface import Rig, check_joint_limits
from hw.transforms import apply_T, invert_T, wrap_angle_rad


def command_checked(rig: Rig, targets: dict[str, float]) -> None:
    check_joint_limits(rig.spec, targets)
    rig.command(targets)


def world_to_robot(T_world_robot: np.ndarray, p_world: np.ndarray) -> np.ndarray:
    return apply_T(invert_T(T_world_robot), np.asarray(p_world, float))


def robot_to_world(T_world_robot: np.ndarray, p_robot: np.ndarray) -> np.ndarray:
    return apply_T(T_world_robot, np.asarray(p_robot, float))


def azimuth_from_body(p_robot: np.ndarray) -> float:
    """Azimuth (rad, right +) of a robot-frame point from the body's long axis, seen from
    the robot frame's origin (the drive axle's midpoint, the body's turning centre)."""
    return math.atan2(-float(p_robot[1]), float(p_robot[0]))


#: how close (rad) the estimated yaw must come to the goal for a turn to end: 0.05 deg
TURN_TOLERANCE_RAD = math.radians(0.05)
#: control period (s) of a turn: how often the pose estimate is read and drive() re-sent
TURN_STEP_S = 0.01
#: the yaw rate (rad/s) of the pose estimate below which the body counts as stopped: a
#: gyro-fused heading moves when the body does not (its bias, up to 1 deg/s uncalibrated,
#: and its noise), so "the estimate changed" does not say "the body turns"; stopping from
#: this rate overshoots by w^2 / (2 a), under 0.02 deg at the base's acceleration limit
STOPPED_RATE_RAD_S = math.radians(2.0)
#: the deceleration planned (a share of the base's limit), so the wheels, which lag the
#: command by one ramp step, can follow it and the turn does not overshoot
TURN_DECEL_SHARE = 0.8


def _yaw(T_world_robot: np.ndarray) -> float:
    return math.atan2(float(T_world_robot[1, 0]), float(T_world_robot[0, 0]))


def turn_body(
    rig: Rig,
    angle_rad: float,
    rate_rad_s: float,
    tolerance_rad: float = TURN_TOLERANCE_RAD,
) -> tuple[float, float]:
    """Turn the body on the spot by `angle_rad` (right +) at up to `rate_rad_s` (> 0) and
    stop, closing the loop on the rig's pose estimate (odometry): the yaw-rate command
    ramps up and down within the base's `spec.body.max_yaw_accel_deg_s2` (a trapezoid
    that brakes as the estimated yaw nears the goal) and is re-sent every `TURN_STEP_S`
    (well within `spec.body.watchdog_s`) until the estimated yaw is within
    `tolerance_rad` of the goal and the body has stopped. What the pose estimate does not
    see (wheels slipping on sand) is left for a look with the eyes to correct. Returns
    (peak yaw-rate command rad/s, REP-103 left +; duration s of rig time)."""
    if not rate_rad_s > 0:
        raise ValueError(f"turn rate must be > 0 rad/s, got {rate_rad_s}")
    body = rig.spec.body
    rate = min(rate_rad_s, math.radians(body.max_yaw_rate_deg_s))
    accel = math.radians(body.max_yaw_accel_deg_s2)
    step = min(TURN_STEP_S, 0.5 * body.watchdog_s)
    t0 = rig.now_s()
    sent: list[tuple[float, float]] = []  # (rig time s, yaw-rate command rad/s) sent
    est = rig.pose_estimate()
    goal = _yaw(est.T_world_robot) - angle_rad  # right + is yaw (left +) down
    # a stop from the lowest speed overshoots by w^2 / (2 a): at most the tolerance
    w_min = min(rate, math.sqrt(2.0 * accel * tolerance_rad))
    # the longest a turn may take: the trapezoid's time, twice, and a second of slack
    budget = 2.0 * (abs(angle_rad) / rate + 2.0 * rate / accel) + 1.0
    w_cmd = peak = 0.0
    last_stamp, last_raw, moving = est.stamp_s, _yaw(est.T_world_robot), False
    while rig.now_s() - t0 < budget:
        est = rig.pose_estimate()
        raw = _yaw(est.T_world_robot)
        if est.stamp_s > last_stamp:  # a new odometry reading: is the body turning?
            turning = abs(wrap_angle_rad(raw - last_raw)) / (est.stamp_s - last_stamp)
            moving = turning > STOPPED_RATE_RAD_S
            last_stamp, last_raw = est.stamp_s, raw
        # a hardware rig's odometry is polled (tens of ms old): add the turn the commands
        # sent since its stamp will have made, so the loop does not overshoot (zero for a
        # simulated rig, whose estimate is stamped now)
        yaw = raw + _commanded_turn(sent, est.stamp_s, rig.now_s())
        err = wrap_angle_rad(goal - yaw)
        moving = moving or w_cmd != 0.0
        if abs(err) <= tolerance_rad:
            if w_cmd == 0.0 and not moving:
                break
            w_goal = 0.0
        else:
            brake = math.sqrt(2.0 * TURN_DECEL_SHARE * accel * abs(err))
            w_goal = math.copysign(max(min(rate, brake), w_min), err)
        # ramp the command itself within the base's acceleration limit
        w_cmd = float(np.clip(w_goal, w_cmd - accel * step, w_cmd + accel * step))
        if abs(w_cmd) < 1e-9:
            w_cmd = 0.0
        if abs(w_cmd) > abs(peak):
            peak = w_cmd
        rig.drive(0.0, w_cmd)
        sent.append((rig.now_s(), w_cmd))
        rig.wait(step)
    rig.drive(0.0, 0.0)
    return peak, rig.now_s() - t0


def _commanded_turn(sent: list[tuple[float, float]], since_s: float, now_s: float) -> float:
    """Yaw (rad, left +) the yaw-rate commands `sent` [(t s, rad/s)] turn between `since_s`
    and `now_s`, each command holding until the next."""
    total = 0.0
    for i, (t, w) in enumerate(sent):
        t_end = sent[i + 1][0] if i + 1 < len(sent) else now_s
        a, b = max(t, since_s), min(t_end, now_s)
        if b > a:
            total += w * (b - a)
    return total


def predict_pose(
    T_world_robot: np.ndarray, forward_m_s: float, yaw_rate_rad_s: float, dt_s: float
) -> np.ndarray:
    """The planar pose after driving (forward m/s, yaw rate rad/s left +) for `dt_s`:
    unicycle arc from `T_world_robot`, attitude kept."""
    w, v = yaw_rate_rad_s, forward_m_s
    dth = w * dt_s
    if abs(w) < 1e-9:
        dx, dy = v * dt_s, 0.0
    else:
        dx, dy = v / w * math.sin(dth), v / w * (1.0 - math.cos(dth))
    c, s = math.cos(dth), math.sin(dth)
    delta = np.array([[c, -s, 0.0, dx], [s, c, 0.0, dy], [0.0, 0.0, 1.0, 0.0], [0, 0, 0, 1.0]])
    return T_world_robot @ delta
