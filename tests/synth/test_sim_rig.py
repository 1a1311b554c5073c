"""The simulated rig through the rig interface: timing, cameras, joint readings, body,
watchdog, truth by frame, determinism. Expected values come from hand derivations (in the
comments) or from OpenCV, never from the functions the simulator itself calls."""

import math

import cv2
import numpy as np
import pytest

from hw.errors import FrameTimeout, JointLimitError
from hw.interface import JOINTS, JointState
from hw.transforms import invert_T
from synth.ground_truth import TruthRequest
from synth.sim_rig import SimRig


@pytest.fixture(scope="module")
def sand_rig():
    rig = SimRig("sand", "320x240", seed=0)
    yield rig
    rig.close()


def _deg(rig, joint, t):
    return math.degrees(rig.readings().value_at(joint, t)[0])


def test_forty_degree_pan_step_by_hand_and_settled_from_readings():
    # pan: 100 deg/s, 400 deg/s^2. 40 deg > v^2/a = 25 deg, so a trapezoid: 0.25 s up to
    # speed (12.5 deg), 0.15 s at 100 deg/s (15 deg), 0.25 s down (12.5 deg): 0.65 s.
    rig = SimRig("flat", "320x240", seed=0)
    rig.command({"left_pan_rad": math.radians(40)})
    rig.wait(1.0)
    assert _deg(rig, "left_pan_rad", 0.25) == pytest.approx(12.5, abs=1e-9)
    assert _deg(rig, "left_pan_rad", 0.40) == pytest.approx(27.5, abs=1e-9)
    # 0.5 s: 27.5 + 100 * 0.1 - 400 * 0.1^2 / 2 = 35.5 deg
    assert _deg(rig, "left_pan_rad", 0.50) == pytest.approx(35.5, abs=1e-9)
    assert _deg(rig, "left_pan_rad", 0.64) < 40.0
    assert _deg(rig, "left_pan_rad", 0.65) == pytest.approx(40.0, abs=1e-9)
    assert _deg(rig, "right_pan_rad", 0.5) == 0.0
    # settledness comes from the readings: at rest for the 0.05 s window, on target
    rig2 = SimRig("flat", "320x240", seed=0)
    rig2.command({"left_pan_rad": math.radians(40)})
    assert not rig2.settled()
    assert rig2.wait_settled(timeout_s=2.0)
    # first poll (every 1/30 s) after 0.65 s + 0.05 s window
    assert 0.70 - 1e-9 <= rig2.now_s() <= 0.70 + 1 / 30 + 1e-9
    st = rig2.state()
    assert math.degrees(st.positions.left_pan_rad) == pytest.approx(40.0, abs=1e-9)
    assert st.ages_s["left_pan_rad"] == 0.0  # ideal: read at every rig tick, no latency
    assert not hasattr(st, "velocities") and not hasattr(st, "settled")


def test_out_of_limit_command_names_joint_and_moves_nothing():
    rig = SimRig("flat", "320x240", seed=0)
    with pytest.raises(JointLimitError, match=r"left_tilt = 70 deg .* -60\.\.45 deg"):
        rig.command({"left_pan_rad": 0.3, "left_tilt_rad": math.radians(70)})
    with pytest.raises(JointLimitError, match=r"right_focal_mm = 40 mm .* 6\.\.36 mm"):
        rig.command({"right_focal_mm": 40.0})
    rig.wait(1.0)
    assert rig.state().positions == JointState()


def test_cameras_stream_at_30fps_and_frames_carry_the_zoom_at_mid_exposure():
    rig = SimRig("flat", "320x240", seed=0, sensor_noise=False)
    rig.command({"left_focal_mm": 36.0})
    frames = [rig.frame("left") for _ in range(6)]
    assert [f.seq for f in frames] == list(range(6))
    assert all(f.camera == "left" and f.dropped == 0 for f in frames)
    assert all(f.exposure_s == pytest.approx(1 / 60) for f in frames)
    np.testing.assert_allclose([f.stamp_s for f in frames], np.arange(6) / 30, atol=1e-12)
    # the clock stands at the end of the last exposure
    assert rig.now_s() == pytest.approx(5 / 30 + 1 / 60)
    # zoom by hand: 30 mm in 3 s, ramps 5 % of it each: v = 30 / 2.85 mm/s, a = v / 0.15
    v = 30.0 / (3.0 * 0.95)
    a = v / 0.15

    def focal(t):
        return 6 + 0.5 * a * t * t if t <= 0.15 else 6 + 0.5 * a * 0.15**2 + v * (t - 0.15)

    for f in frames:
        assert f.mid_exposure_s == pytest.approx(f.stamp_s + 1 / 120)
        assert f.joints.left_focal_mm == pytest.approx(focal(f.mid_exposure_s), abs=1e-9)
        assert f.intrinsics.focal_mm == f.joints.left_focal_mm
        assert f.intrinsics.fx == pytest.approx(f.intrinsics.focal_mm * 1e-3 / 12.8e-6)
        assert f.joints_age_s == 0.0
    # the right camera streams on its own: its first frame is seq 0, the exposure that
    # ends at or after now
    r = rig.frame("right")
    assert r.seq == 0 and r.stamp_s == pytest.approx(5 / 30)
    # both eyes of a pair share the exposure under ideal
    pair = rig.capture_pair()
    assert pair.skew_s == 0.0 and pair.left.seq == 6 and pair.right.seq == 1


def test_frame_timeout_when_the_camera_is_slower_than_asked():
    rig = SimRig("flat", "1280x1024", seed=0)  # 15 fps: the next frame is up to 1/15 s away
    rig.frame("left")
    t = rig.now_s()
    with pytest.raises(FrameTimeout, match="left_camera: no frame within 0.01 s"):
        rig.frame("left", timeout_s=0.01)
    assert rig.now_s() == pytest.approx(t + 0.01)


def test_zoom_travels_its_whole_range_in_the_lens_travel_time():
    rig = SimRig("flat", "320x240", seed=0)
    rig.command({"right_focal_mm": 36.0})
    rig.wait(3.0 - 1e-3)
    assert rig.state().positions.right_focal_mm < 36.0
    rig.wait(2e-3)
    assert rig.state().positions.right_focal_mm == 36.0


def test_velocity_mode_moves_at_the_speed_and_stops():
    # 20 deg/s on a 400 deg/s^2 pan: up to speed in 0.05 s (0.5 deg), then 20 deg/s
    rig = SimRig("flat", "320x240", seed=0)
    rig.command_velocity({"right_pan_rad": math.radians(20)})
    assert "right_pan_rad" not in rig.commanded()
    rig.wait(1.0)
    assert math.degrees(rig.state().positions.right_pan_rad) == pytest.approx(
        0.5 + 20 * 0.95, abs=1e-9
    )
    # 0 stops: braking from 20 deg/s at 400 deg/s^2 takes 0.05 s and 0.5 deg
    rig.command_velocity({"right_pan_rad": 0.0})
    rig.wait(0.2)
    assert math.degrees(rig.state().positions.right_pan_rad) == pytest.approx(20.0, abs=1e-9)
    # the end stop holds: 90 deg
    rig.command_velocity({"right_pan_rad": math.radians(100)})
    rig.wait(3.0)
    assert math.degrees(rig.state().positions.right_pan_rad) == pytest.approx(90.0, abs=1e-9)
    with pytest.raises(ValueError, match="unknown joint"):
        rig.command_velocity({"right_roll_rad": 1.0})


def test_body_odometry_by_hand_and_the_watchdog():
    rig = SimRig("flat", "320x240", seed=0)
    for _ in range(8):  # 2 s at 0.5 m/s, the command repeated within the 0.5 s watchdog
        rig.drive(0.5, 0.0)
        rig.wait(0.25)
    est = rig.pose_estimate()
    assert est.source == "odometry+inclinometer" and est.stamp_s == pytest.approx(2.0)
    np.testing.assert_allclose(est.T_world_robot[:3, 3], [1.0, 0.0, 0.1], atol=1e-9)
    # a quarter circle of radius v / w = 0.5 / (pi/4): from (1, 0) heading +x to (1+R, R)
    for _ in range(8):
        rig.drive(0.5, math.radians(45))
        rig.wait(0.25)
    R = 0.5 / math.radians(45)
    np.testing.assert_allclose(rig.pose()[:2, 3], [1.0 + R, R], atol=1e-9)
    # the watchdog: one drive command and silence moves the body for 0.5 s only
    rig.drive(0.4, 0.0)  # heading +y now
    rig.wait(3.0)
    np.testing.assert_allclose(rig.pose()[:2, 3], [1.0 + R, R + 0.2], atol=1e-9)
    np.testing.assert_allclose(rig.true_pose(), rig.pose(), atol=1e-12)  # flat, rigid floor
    with pytest.raises(ValueError, match="forward speed 3 m/s"):
        rig.drive(3.0, 0.0)


def test_sand_pose_estimate_uses_no_map():
    sand = SimRig("sand", "320x240", seed=0)
    z0 = sand.pose()[2, 3]
    g = sand.spec.geometry
    zs, shake = [], []
    for _ in range(20):
        sand.drive(0.8, 0.0)
        sand.wait(0.1)
        T, Tt = sand.pose(), sand.true_pose()
        # the estimate keeps the start height; the truth rides the terrain
        assert T[2, 3] == z0
        zs.append(Tt[2, 3])
        # the inclinometer: the estimate's attitude is the wheels' plane, by hand from the
        # terrain heights under the four wheels (front-left, front-right, rear-l, rear-r)
        c, s = T[0, 0] / math.hypot(T[0, 0], T[1, 0]), T[1, 0] / math.hypot(T[0, 0], T[1, 0])
        hx, hy = g.wheelbase_m / 2, g.track_m / 2
        wx = [T[0, 3] + lx * c - ly * s for lx, ly in ((hx, hy), (hx, -hy), (-hx, hy), (-hx, -hy))]
        wy = [T[1, 3] + lx * s + ly * c for lx, ly in ((hx, hy), (hx, -hy), (-hx, hy), (-hx, -hy))]
        h = sand.scene.terrain.height_at(np.array(wx), np.array(wy))
        pitch = math.atan2((h[2] + h[3]) / 2 - (h[0] + h[1]) / 2, g.wheelbase_m)
        assert math.asin(-T[2, 0]) == pytest.approx(pitch, abs=1e-9)
        ang = np.arccos(np.clip((np.trace(Tt[:3, :3].T @ T[:3, :3]) - 1) / 2, -1, 1))
        shake.append(math.degrees(ang))
    assert np.ptp(zs) > 0.005  # the sand is not flat: the height estimate is off by that
    assert max(shake) > 0.01  # vibration shakes the true pose about the estimate


def test_truth_by_frame_agrees_with_cv2_and_a_hand_kinematic_model(sand_rig):
    rig = sand_rig
    deg = math.radians
    joints = {
        "left_pan_rad": deg(-4),
        "right_pan_rad": deg(8),
        "left_tilt_rad": deg(-6),
        "right_tilt_rad": deg(-3),
        "neck_pan_rad": deg(-3),
    }
    rig.command(joints)
    rig.wait(1.0)
    frames = rig.capture()
    g = rig.spec.geometry
    for side, f in frames.items():
        t = rig.truth(f)
        assert rig.truth((side, f.seq)) is t
        assert t.target.visible
        T_cam_world = invert_T(t.T_world_cam)
        rvec, _ = cv2.Rodrigues(T_cam_world[:3, :3])
        uv, _ = cv2.projectPoints(
            np.array([t.target_position_world_m]), rvec, T_cam_world[:3, 3], t.intrinsics.K,
            np.zeros(5),
        )  # fmt: skip
        np.testing.assert_allclose(t.target.center_px, uv[0, 0], atol=1e-9)
        # the camera in the robot frame by hand: yaw psi = -(neck + pan) (right +), tilt up +;
        # the head on the neck beam at +-baseline/2 (left +y), the tilt axis above it, the
        # optical centre 4 cm forward along the axis
        n, p, tl = joints["neck_pan_rad"], joints[f"{side}_pan_rad"], joints[f"{side}_tilt_rad"]
        psi = -(n + p)
        y = (1 if side == "left" else -1) * g.baseline_m / 2
        head = np.array(g.neck_xyz_m) + [-y * math.sin(-n), y * math.cos(-n), g.tilt_axis_height_m]
        fwd = np.array([math.cos(tl) * math.cos(psi), math.cos(tl) * math.sin(psi), math.sin(tl)])
        right = np.array([math.sin(psi), -math.cos(psi), 0.0])
        np.testing.assert_allclose(
            f.T_robot_cam[:3, 3], head + g.optical_offset_m[0] * fwd, atol=1e-12
        )
        np.testing.assert_allclose(f.T_robot_cam[:3, 2], fwd, atol=1e-12)  # optical axis
        np.testing.assert_allclose(f.T_robot_cam[:3, 0], right, atol=1e-12)  # image x
        # ideal: what the rig reports is the truth
        np.testing.assert_allclose(t.T_robot_cam, f.T_robot_cam, atol=1e-15)
        assert t.intrinsics == f.intrinsics and t.joints == f.joints
        assert t.mask is None and t.depth_m is None  # cheap truth renders nothing extra
    with pytest.raises(KeyError, match="no truth"):
        rig.truth(("left", 10_000))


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
    _, ft = rig.capture_truth(("left",), TruthRequest(mask=True))
    _, cheap = rig.capture_truth(("left",))
    assert not ft["left"].mask.any()
    assert not ft["left"].target.visible and not cheap["left"].target.visible
    # in plain view it is visible, by the mask and by the cheap estimate alike
    rig.set_target((4.0, -1.0, 0.15))
    rig.command({"left_pan_rad": math.atan2(1.0 + cam[1], 4.0 - cam[0]), "left_tilt_rad": -0.05})
    rig.wait(2.0)
    _, ft = rig.capture_truth(("left",), TruthRequest(mask=True))
    _, cheap = rig.capture_truth(("left",))
    assert ft["left"].mask.sum() > 20 and ft["left"].target.visible
    assert cheap["left"].target.visible
    assert cheap["left"].target.visible_fraction == pytest.approx(1.0)


def test_same_seed_same_frames_other_seed_other_noise():
    def run(seed):
        rig = SimRig("sand", "320x240", seed=seed)
        rig.drive(0.5, 0.1)
        rig.command({"left_pan_rad": 0.2})
        out = [rig.capture() for _ in range(3)]
        truths = [rig.truth(f["left"]).T_world_robot for f in out]
        rig.close()
        return out, truths

    (a, ta), (b, tb), (c, _) = run(0), run(0), run(1)
    for fa, fb, fc in zip(a, b, c, strict=True):
        for s in ("left", "right"):
            assert fa[s].image.tobytes() == fb[s].image.tobytes()
            assert fa[s].image.tobytes() != fc[s].image.tobytes()
    for x, y in zip(ta, tb, strict=True):
        np.testing.assert_array_equal(x, y)


def test_target_below_the_ground_is_hidden_by_terrain():
    rig = SimRig("flat", "320x240", seed=0, sensor_noise=False)
    rig.set_target((4.0, 0.0, -0.4))  # buried: the floor hides it
    rig.command({"left_tilt_rad": math.radians(-10)})
    rig.wait(1.0)
    _, ft = rig.capture_truth(("left",), TruthRequest(mask=True))
    _, cheap = rig.capture_truth(("left",))
    t = ft["left"].target
    assert 0 <= t.center_px[0] < 320 and 0 <= t.center_px[1] < 240
    assert not ft["left"].mask.any()
    assert not cheap["left"].target.visible and cheap["left"].target.bbox_px is None


def test_illumination_scales_the_light_not_the_geometry():
    rig = SimRig("flat", "320x240", seed=0, sensor_noise=False)
    a = rig.frame("left")
    rig.set_illumination(0.5)
    b = rig.frame("left")
    assert rig.truth(b).target.center_px == rig.truth(a).target.center_px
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
    # a speed cap slows the move: 20 deg at 10 deg/s (0.025 s ramps) takes 2.025 s
    rig.command({"left_pan_rad": math.radians(20)}, {"left_pan_rad": math.radians(10)})
    rig.wait(1.5)
    assert not rig.settled()
    ts, vs = rig.readings().series("left_pan_rad")
    speed = np.diff(vs) / np.diff(ts)
    assert np.abs(speed).max() <= math.radians(10) + 1e-9
    rig.wait(1.0)
    assert rig.settled() and rig.commanded()["left_pan_rad"] == math.radians(20)


def test_health_and_safe_stop():
    rig = SimRig("flat", "320x240", seed=0)
    assert all(h.ok for h in rig.health().values()) and "left_camera" in rig.health()
    rig.command({"left_pan_rad": math.radians(80)})
    rig.drive(0.5, 0.0)
    rig.wait(0.3)  # pan at 100 deg/s after 0.25 s of ramp
    rig.safe_stop()
    p0 = rig.state().positions.left_pan_rad
    x0 = rig.pose()[0, 3]
    rig.wait(1.0)
    # braking from 100 deg/s at 400 deg/s^2: 0.25 s and 12.5 deg; the body stops at once
    assert math.degrees(rig.state().positions.left_pan_rad - p0) == pytest.approx(12.5, abs=1e-6)
    assert rig.pose()[0, 3] == x0
    assert set(rig.readings().joints()) == set(JOINTS)


def test_an_injected_fault_shows_in_health_until_cleared_and_readings_are_snapshots():
    rig = SimRig("flat", "320x240", seed=0)
    rig.wait(0.5)
    rig.inject_fault("right_head", "no reply after 2 tries")
    rig.wait(0.25)
    h = rig.health()["right_head"]
    # not ok, saying why, last answered when the fault came (0.5 s), one error
    assert (h.ok, h.message, h.last_ok_s, h.errors) == (False, "no reply after 2 tries", 0.5, 1)
    assert all(d.ok for name, d in rig.health().items() if name != "right_head")
    rig.clear_fault("right_head")
    assert rig.health()["right_head"].ok
    with pytest.raises(ValueError, match="unknown device 'middle_head'; devices are left_head"):
        rig.inject_fault("middle_head", "x")
    # readings() is a snapshot: 0.1 s later it still holds what it held, while the rig
    # read on: 10 ticks (0.01 s) and 3 mid-exposures (k / 30 + 1 / 120 s: 0.758, 0.792
    # and 0.825 s) in (0.75, 0.85] s
    snap = rig.readings()
    n = len(snap.series("left_pan_rad")[0])
    rig.wait(0.1)
    assert len(snap.series("left_pan_rad")[0]) == n
    assert len(rig.readings().series("left_pan_rad")[0]) == n + 13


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
        _, ft = rig.capture_truth(("left",), TruthRequest(mask=True))
        tr = ft["left"]
        cheap = target_truth(
            rig.scene,
            np.array(tr.target_position_world_m),
            tr.T_world_robot,
            tr.T_world_cam,
            tr.intrinsics,
        )
        assert cheap.visible == tr.target.visible
        if cheap.visible:
            checked += 1
            diff = np.subtract(cheap.bbox_px, tr.target.bbox_px)
            assert np.abs(diff).max() <= 1, (cheap.bbox_px, tr.target.bbox_px)
    rig.close()
    assert checked >= 8
