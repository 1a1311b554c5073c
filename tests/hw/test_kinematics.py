"""The kinematic chain against independent code, and the inverse (pixel -> bearing)."""

import math

import cv2
import numpy as np
import pytest

from hw.interface import JointState
from hw.kinematics import (
    RigKinematics,
    bearing_of_direction,
    direction_of_bearing,
    pixel_to_bearing,
    project_world,
)
from hw.optics import intrinsics_for
from hw.spec import RigSpec
from hw.transforms import R_BODY_OPTICAL, invert_T, pose_from_xyz_rpy

SPEC = RigSpec()
KIN = RigKinematics(SPEC)


def _random_state(rng):
    d = np.radians
    return JointState(
        neck_pan_rad=d(rng.uniform(-120, 120)),
        left_pan_rad=d(rng.uniform(-90, 90)),
        left_tilt_rad=d(rng.uniform(-60, 45)),
        right_pan_rad=d(rng.uniform(-90, 90)),
        right_tilt_rad=d(rng.uniform(-60, 45)),
        left_focal_mm=rng.uniform(6, 36),
        right_focal_mm=rng.uniform(6, 36),
    )


def test_optical_frame_constant():
    # optical z (forward) is body x, optical x (right) is body -y, optical y (down) is -z
    np.testing.assert_array_equal(R_BODY_OPTICAL @ [0, 0, 1], [1, 0, 0])
    np.testing.assert_array_equal(R_BODY_OPTICAL @ [1, 0, 0], [0, -1, 0])
    np.testing.assert_array_equal(R_BODY_OPTICAL @ [0, 1, 0], [0, 0, -1])
    assert np.linalg.det(R_BODY_OPTICAL) == pytest.approx(1.0)


def test_paper_signs_pan_right_tilt_up():
    j = JointState(left_pan_rad=math.radians(30), left_tilt_rad=math.radians(15))
    T = KIN.T_robot_cam(j, "left")
    az, el = bearing_of_direction((T[:3, :3] @ [0, 0, 1])[None])
    assert math.degrees(az[0]) == pytest.approx(30)
    assert math.degrees(el[0]) == pytest.approx(15)
    # neck right moves both eyes right, and the left eye is on the robot's left (+y)
    j = JointState(neck_pan_rad=math.radians(20))
    TL, TR = KIN.T_robot_cam(j, "left"), KIN.T_robot_cam(j, "right")
    az, _ = bearing_of_direction((TL[:3, :3] @ [0, 0, 1])[None])
    assert math.degrees(az[0]) == pytest.approx(20)
    assert (
        KIN.T_robot_cam(JointState(), "left")[1, 3] > KIN.T_robot_cam(JointState(), "right")[1, 3]
    )
    assert np.linalg.norm(TL[:3, 3] - TR[:3, 3]) == pytest.approx(SPEC.geometry.baseline_m)


def test_projection_agrees_with_cv2_project_points():
    rng = np.random.default_rng(0)
    for _ in range(50):
        j = _random_state(rng)
        side = rng.choice(["left", "right"])
        T_world_robot = pose_from_xyz_rpy(*rng.normal(size=3), *rng.normal(scale=0.1, size=3))
        T_world_cam = KIN.T_world_cam(T_world_robot, j, side)
        intr = intrinsics_for(SPEC, j.focal_mm(side), "640x480")
        # points in front of the camera
        p_cam = np.column_stack(
            [rng.uniform(-2, 2, 20), rng.uniform(-2, 2, 20), rng.uniform(1, 30, 20)]
        )
        p_world = p_cam @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
        T_cam_world = invert_T(T_world_cam)
        rvec, _ = cv2.Rodrigues(T_cam_world[:3, :3])
        uv_cv, _ = cv2.projectPoints(p_world, rvec, T_cam_world[:3, 3], intr.K, np.zeros(5))
        np.testing.assert_allclose(
            project_world(p_world, T_world_cam, intr), uv_cv[:, 0], atol=1e-7
        )


def test_pixel_bearing_round_trip_random_states():
    rng = np.random.default_rng(1)
    for _ in range(200):
        j = _random_state(rng)
        side = rng.choice(["left", "right"])
        T = KIN.T_robot_cam(j, side)
        intr = intrinsics_for(SPEC, j.focal_mm(side), "320x240")
        uv = rng.uniform([0, 0], [320, 240], size=(5, 2))
        az, el = pixel_to_bearing(uv, T, intr)
        # a point along each bearing from the optical centre projects back onto the pixel
        pts = np.array(
            [T[:3, 3] + 7.0 * direction_of_bearing(a, e) for a, e in zip(az, el, strict=True)]
        )
        p_cam = (pts - T[:3, 3]) @ T[:3, :3]
        np.testing.assert_allclose(intr.project(p_cam), uv, atol=1e-8)


def test_bearing_of_direction_inverse():
    rng = np.random.default_rng(2)
    for _ in range(100):
        a, e = rng.uniform(-math.pi, math.pi), rng.uniform(-1.5, 1.5)
        az, el = bearing_of_direction(direction_of_bearing(a, e)[None])
        assert az[0] == pytest.approx(a, abs=1e-12)
        assert el[0] == pytest.approx(e, abs=1e-12)


@pytest.mark.parametrize("offset", [(0.04, 0.0, 0.0), (0.03, 0.02, -0.015)])
def test_look_at_puts_the_point_on_the_optical_axis(offset):
    import dataclasses

    spec = RigSpec()
    spec = dataclasses.replace(
        spec, geometry=dataclasses.replace(spec.geometry, optical_offset_m=offset)
    )
    kin = RigKinematics(spec)
    rng = np.random.default_rng(4)
    for _ in range(100):
        side = str(rng.choice(["left", "right"]))
        neck = math.radians(rng.uniform(-60, 60))
        p = np.array([rng.uniform(1.5, 20), rng.uniform(-8, 8), rng.uniform(-1, 2)])
        pan, tilt = kin.look_at(p, side, neck)
        j = JointState(neck_pan_rad=neck).with_(
            **{f"{side}_pan_rad": pan, f"{side}_tilt_rad": tilt}
        )
        intr = intrinsics_for(spec, 36.0, "1280x1024")
        T = kin.T_robot_cam(j, side)
        uv = intr.project(((p - T[:3, 3]) @ T[:3, :3])[None])[0]
        np.testing.assert_allclose(uv, [intr.cx, intr.cy], atol=1e-6)


def test_aim_targets_clamps_to_the_limits_and_adds_the_offset():
    kin = RigKinematics(RigSpec())
    p = np.array([5.0, 0.5, 0.2])
    t = kin.aim_targets(p, offset_rad=(0.01, -0.02))
    for side in ("left", "right"):
        pan, tilt = kin.look_at(p, side)
        assert t[f"{side}_pan_rad"] == pytest.approx(pan + 0.01)
        assert t[f"{side}_tilt_rad"] == pytest.approx(tilt - 0.02)
    behind_right = kin.aim_targets(np.array([-0.5, -5.0, 0.5]), sides=("right",))
    assert set(behind_right) == {"right_pan_rad", "right_tilt_rad"}
    assert behind_right["right_pan_rad"] == pytest.approx(math.radians(90))  # clamped


def test_chain_against_an_independent_trigonometric_model():
    """Optical centre and axis written out by hand from the geometry (default spec: the
    optical centre lies ahead of the tilt axis), not through the transform chain."""
    g = SPEC.geometry
    rng = np.random.default_rng(9)
    for _ in range(100):
        j = _random_state(rng)
        for side, sign in (("left", 1.0), ("right", -1.0)):
            neck, pan, tilt = j.neck_pan_rad, j.pan_rad(side), j.tilt_rad(side)
            az = neck + pan  # right positive
            # the head's pan axis: on the beam, which the neck turns about its axis
            mount = np.array(g.neck_xyz_m) + sign * g.baseline_m / 2 * np.array(
                [math.sin(neck), math.cos(neck), 0.0]
            )
            axis = np.array(
                [math.cos(tilt) * math.cos(az), -math.cos(tilt) * math.sin(az), math.sin(tilt)]
            )
            centre = mount + [0.0, 0.0, g.tilt_axis_height_m] + g.optical_offset_m[0] * axis
            T = KIN.T_robot_cam(j, side)
            np.testing.assert_allclose(T[:3, 3], centre, atol=1e-12)
            np.testing.assert_allclose(T[:3, 2], axis, atol=1e-12)  # optical z
            # optical x (image right) stays horizontal: pan and tilt introduce no roll
            assert abs(T[2, 0]) < 1e-12
