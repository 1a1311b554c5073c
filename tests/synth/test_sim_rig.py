"""The simulated rig through the rig interface: timing, zoom, body, truth, determinism."""

import math

import cv2
import numpy as np
import pytest

from hw.interface import JointLimitError, JointState, TruthRequest
from hw.kinematics import pixel_to_bearing
from hw.motion import MoveProfile, move_duration
from hw.transforms import invert_T
from synth.sim_rig import SimRig


@pytest.fixture(scope="module")
def sand_rig():
    rig = SimRig("sand", "320x240", seed=0)
    yield rig
    rig.close()


def test_forty_degree_pan_step_takes_its_profile_time():
    rig = SimRig("flat", "320x240", seed=0)
    act = rig.spec.actuator("left_pan_rad")
    expect = move_duration(
        math.radians(40), math.radians(act.max_speed_deg_s), math.radians(act.max_accel_deg_s2)
    )
    rig.command({"left_pan_rad": math.radians(40)})
    rig.wait(expect - 0.002)
    st = rig.state()
    assert not st.settled["left_pan_rad"]
    assert st.settled["right_pan_rad"]
    assert 39.0 < math.degrees(st.positions.left_pan_rad) < 40.0
    rig.wait(0.004)
    st = rig.state()
    assert st.settled["left_pan_rad"] and st.all_settled
    assert math.degrees(st.positions.left_pan_rad) == pytest.approx(40.0, abs=1e-9)
    assert st.velocities["left_pan_rad"] == 0.0


def test_out_of_limit_command_names_joint_and_moves_nothing():
    rig = SimRig("flat", "320x240", seed=0)
    with pytest.raises(JointLimitError, match=r"left_tilt = 70 deg .* -60\.\.45 deg"):
        rig.command({"left_pan_rad": 0.3, "left_tilt_rad": math.radians(70)})
    with pytest.raises(JointLimitError, match=r"right_focal_mm = 40 mm .* 6\.\.36 mm"):
        rig.command({"right_focal_mm": 40.0})
    rig.wait(1.0)
    assert rig.state().positions == JointState()


def test_frames_at_30fps_and_mid_zoom_focal_length():
    rig = SimRig("flat", "320x240", seed=0, sensor_noise=False)
    rig.command({"left_focal_mm": 36.0})
    stamps, focals = [], []
    for _ in range(6):
        f = rig.capture(("left",), TruthRequest(target=False))["left"]
        stamps.append(f.stamp_s)
        focals.append(f.intrinsics.focal_mm)
        assert f.joints.left_focal_mm == f.intrinsics.focal_mm
        assert f.intrinsics.fx == pytest.approx(f.intrinsics.focal_mm * 1e-3 / 12.8e-6)
    np.testing.assert_allclose(np.diff(stamps), 1 / 30, atol=1e-12)
    assert focals[0] == 6.0 and all(np.diff(focals) > 0) and focals[-1] < 36.0
    # the focal length of each frame is the zoom's profile at the start of its exposure
    speed, accel = rig.spec.joint_speed_accel("left_focal_mm")
    profile = MoveProfile.plan(0.0, 6.0, 0.0, 36.0, speed, accel)
    np.testing.assert_allclose(focals, [profile.at(t)[0] for t in stamps], atol=1e-12)


def test_zoom_travels_its_whole_range_in_the_lens_travel_time():
    rig = SimRig("flat", "320x240", seed=0)
    travel = rig.spec.lens.zoom_travel_s
    rig.command({"right_focal_mm": 36.0})
    rig.wait(travel - 1e-3)
    assert not rig.state().settled["right_focal_mm"]
    rig.wait(2e-3)
    assert rig.state().settled["right_focal_mm"]
    assert rig.state().positions.right_focal_mm == 36.0


def test_body_drives_and_follows_terrain():
    rig = SimRig("flat", "320x240", seed=0)
    rig.drive(0.5, 0.0)
    rig.wait(2.0)
    np.testing.assert_allclose(
        rig.pose()[:3, 3], [1.0, 0.0, rig.spec.geometry.wheel_radius_m], atol=1e-9
    )
    rig.drive(0.5, math.radians(45))
    rig.wait(2.0)  # a quarter circle of radius v/w
    R = 0.5 / math.radians(45)
    np.testing.assert_allclose(rig.pose()[:2, 3], [1.0 + R, R], atol=1e-9)
    with pytest.raises(ValueError, match="forward speed 3 m/s"):
        rig.drive(3.0, 0.0)

    sand = SimRig("sand", "320x240", seed=0)
    sand.drive(0.8, 0.0)
    zs, rolls = [], []
    for _ in range(20):
        sand.wait(0.1)
        T = sand.pose()
        zs.append(T[2, 3] - float(sand.scene.terrain.height_at(T[0, 3], T[1, 3])))
        rolls.append(math.atan2(T[2, 1], T[2, 2]))
        # vibration: the true pose shakes about the estimate on sand
    assert np.allclose(zs, sand.spec.geometry.wheel_radius_m, atol=0.03)
    assert np.ptp(rolls) > math.radians(0.3)
    shake = [
        np.degrees(
            np.arccos(
                np.clip((np.trace(sand.true_pose()[:3, :3].T @ sand.pose()[:3, :3]) - 1) / 2, -1, 1)
            )
        )
    ]
    assert shake[0] > 0.01
    flat_shake = rig.true_pose() - rig.pose()
    assert np.abs(flat_shake).max() == 0.0


def test_truth_agrees_with_cv2_and_bearing_inverts(sand_rig):
    rig = sand_rig
    rig.command(
        {
            "left_pan_rad": math.radians(-4),
            "right_pan_rad": math.radians(8),
            "left_tilt_rad": math.radians(-6),
            "right_tilt_rad": math.radians(-3),
            "neck_pan_rad": math.radians(-3),
        }
    )
    rig.wait(1.0)
    frames = rig.capture()
    for side, f in frames.items():
        t = f.truth
        assert t.target.visible
        T_cam_world = invert_T(t.T_world_cam)
        rvec, _ = cv2.Rodrigues(T_cam_world[:3, :3])
        uv, _ = cv2.projectPoints(
            np.array([t.target_position_world_m]),
            rvec,
            T_cam_world[:3, 3],
            f.intrinsics.K,
            np.zeros(5),
        )
        np.testing.assert_allclose(t.target.center_px, uv[0, 0], atol=1e-9)
        # bearing from the truth's pixel through the frame's joint state matches the truth
        # (the truth uses the true pose; the camera chain in the robot frame is the same)
        az, el = pixel_to_bearing(np.array([t.target.center_px]), f.T_robot_cam, f.intrinsics)
        assert math.degrees(az[0]) == pytest.approx(math.degrees(t.target.azimuth_rad), abs=1e-6)
        assert math.degrees(el[0]) == pytest.approx(math.degrees(t.target.elevation_rad), abs=1e-6)
        assert t.mask is None and t.depth_m is None  # cheap truth renders nothing extra
        np.testing.assert_allclose(f.T_robot_cam, rig.kinematics.T_robot_cam(f.joints, side))


def test_occluded_target_is_not_visible():
    rig = SimRig("flat", "320x240", seed=0, sensor_noise=False)
    box = next(p for p in rig.scene.parts if p.name == "object0")  # the 0.45 m box
    bx, by, bz = box.T_world_part[:3, 3]
    cam = rig.kinematics.T_robot_cam(JointState(), "left")[:3, 3]
    # put the target right behind the box on the left camera's line of sight
    d = np.array([bx, by, bz]) - cam
    behind = cam + d * (1 + 1.2 / np.linalg.norm(d))
    behind[2] = bz
    rig.set_target(tuple(behind))
    az = math.atan2(-(by - cam[1]), bx - cam[0])
    rig.command({"left_pan_rad": az, "left_tilt_rad": math.atan2(bz - cam[2], bx - cam[0])})
    rig.wait(2.0)
    f = rig.capture(("left",), TruthRequest(mask=True))["left"]
    cheap = rig.capture(("left",))["left"]
    assert not f.truth.mask.any()
    assert not f.truth.target.visible and not cheap.truth.target.visible
    # in plain view it is visible, by the mask and by the cheap estimate alike
    rig.set_target((4.0, -1.0, 0.15))
    rig.command({"left_pan_rad": math.atan2(1.0 + cam[1], 4.0 - cam[0]), "left_tilt_rad": -0.05})
    rig.wait(2.0)
    f = rig.capture(("left",), TruthRequest(mask=True))["left"]
    cheap = rig.capture(("left",))["left"]
    assert f.truth.mask.sum() > 20 and f.truth.target.visible and cheap.truth.target.visible
    assert cheap.truth.target.visible_fraction == pytest.approx(1.0)


def test_same_seed_same_frames_other_seed_other_noise():
    def run(seed):
        rig = SimRig("sand", "320x240", seed=seed)
        rig.drive(0.5, 0.1)
        rig.command({"left_pan_rad": 0.2})
        out = [rig.capture() for _ in range(3)]
        rig.close()
        return out

    a, b, c = run(0), run(0), run(1)
    for fa, fb, fc in zip(a, b, c, strict=True):
        for s in ("left", "right"):
            assert fa[s].image.tobytes() == fb[s].image.tobytes()
            np.testing.assert_array_equal(fa[s].truth.T_world_robot, fb[s].truth.T_world_robot)
            assert fa[s].image.tobytes() != fc[s].image.tobytes()


def test_target_below_the_ground_is_hidden_by_terrain():
    rig = SimRig("flat", "320x240", seed=0, sensor_noise=False)
    rig.set_target((4.0, 0.0, -0.4))  # buried: the floor hides it
    rig.command({"left_tilt_rad": math.radians(-10)})
    rig.wait(1.0)
    f = rig.capture(("left",), TruthRequest(mask=True))["left"]
    cheap = rig.capture(("left",))["left"]
    assert 0 <= f.truth.target.center_px[0] < 320 and 0 <= f.truth.target.center_px[1] < 240
    assert not f.truth.mask.any()
    assert not cheap.truth.target.visible and cheap.truth.target.bbox_px is None


def test_illumination_scales_the_light_not_the_geometry():
    rig = SimRig("flat", "320x240", seed=0, sensor_noise=False)
    a = rig.capture(("left",))["left"]
    rig.set_illumination(0.5)
    b = rig.capture(("left",))["left"]
    assert b.truth.target.center_px == a.truth.target.center_px
    from synth.sensor import srgb_decode

    la, lb = srgb_decode(a.image / 255.0).mean(), srgb_decode(b.image / 255.0).mean()
    assert lb / la == pytest.approx(0.5, rel=0.03)
    with pytest.raises(ValueError, match="illumination"):
        rig.set_illumination(-1.0)


def test_speed_caps_and_bad_speeds_move_nothing():
    rig = SimRig("flat", "320x240", seed=0)
    with pytest.raises(ValueError, match="speed for right_pan_rad"):
        rig.command({"left_pan_rad": 0.5, "right_pan_rad": 0.5}, {"right_pan_rad": -1.0})
    rig.wait(1.0)
    assert rig.state().positions == JointState()
    # a speed cap slows the move: 20 deg at 10 deg/s takes about 2 s
    rig.command({"left_pan_rad": math.radians(20)}, {"left_pan_rad": math.radians(10)})
    rig.wait(1.5)
    assert not rig.state().settled["left_pan_rad"]
    assert abs(rig.state().velocities["left_pan_rad"]) <= math.radians(10) + 1e-12
    rig.wait(1.0)
    assert rig.state().settled["left_pan_rad"]


def test_cheap_truth_agrees_with_the_mask():
    """Without a mask, visibility and bbox come from surface samples: within 1 px."""
    from synth.truth import target_truth
    from synth.views import aim_eyes, ground_point_ahead

    rig = SimRig("sand", "320x240", seed=3)
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(12):
        t = ground_point_ahead(rig.scene, rng, (2.5, 12.0))
        rig.set_target(t)
        aim_eyes(rig, t, offset_rad=tuple(np.radians(rng.uniform([-12, -8], [12, 8]))))
        f = rig.capture(("left",), TruthRequest(mask=True))["left"]
        cheap = target_truth(
            rig.scene,
            np.array(f.truth.target_position_world_m),
            f.truth.T_world_robot,
            f.truth.T_world_cam,
            f.intrinsics,
        )
        assert cheap.visible == f.truth.target.visible
        if cheap.visible:
            checked += 1
            diff = np.subtract(cheap.bbox_px, f.truth.target.bbox_px)
            assert np.abs(diff).max() <= 1, (cheap.bbox_px, f.truth.target.bbox_px)
    rig.close()
    assert checked >= 8
