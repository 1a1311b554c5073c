"""The closed-loop mission against the simulated rig (pyrender, 320x240), checked against
the simulator's ground truth. The mission gets `rig_view()`: the Rig API only."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from control.aiming import predict_pose, turn_body
from control.mission import Mission, MissionConfig
from evaluation.mission_scoring import evaluate
from hw.interface import RigWrapper
from hw.motion import move_duration
from synth.scene import target_rest_position
from synth.sim_rig import SimRig

#: stated tolerances (measured values in the comments, seed 0)
BEARING_TOL_DEG = 0.15  # measured <= 0.07
BODY_TOL_DEG = 1.0  # measured <= 0.4
TRACK_MEAN_TOL_PX = 3.0  # measured 0.3-1.0; the paper reports +/-15 px
TRACK_MAX_TOL_PX = 4.0  # the paper bounds it by 15; measured <= 2.2
CENTRING_MEAN_TOL_PX = 6.0  # target off the image centre; measured 0.4-2.5


def _mission(scene, start_xy, velocity_xy=(0.0, 0.0), frames=60, seed=0, view=True, **cfg):
    rig = SimRig(scene=scene, resolution="320x240", seed=seed)
    p0 = np.asarray(start_xy, float)
    v = np.asarray(velocity_xy, float)
    rig.set_target_trajectory(lambda t: target_rest_position(rig.scene, *(p0 + v * t)))
    log = Mission(rig.rig_view() if view else rig, MissionConfig(track_frames=frames, **cfg)).run()
    rig.close()
    return log, evaluate(log, rig.truth), rig


def _xy(distance_m, azimuth_deg):
    """World (x, y) at a distance and an azimuth (right +) from the start pose."""
    a = math.radians(azimuth_deg)
    return (distance_m * math.cos(a), -distance_m * math.sin(a))


@pytest.fixture(scope="module")
def flat_right():
    return _mission("flat", _xy(4.5, 50.0), velocity_xy=(0.0, 0.12), frames=80)


@pytest.fixture(scope="module")
def sand_left():
    return _mission("sand", _xy(5.0, -45.0), velocity_xy=(0.0, -0.15), frames=80)


def _check_full_mission(log, ev, frames):
    assert log.success, log.reason
    assert [p.phase for p in log.phases] == ["SEARCH", "ALIGN", "ZOOM", "TRACK"]
    t = [log.phases[0].start_s] + [p.end_s for p in log.phases]
    assert all(b > a for a, b in zip(t, t[1:], strict=False))
    # detection: bearing from the detecting camera vs truth
    e = ev["detection"]["bearing_error_deg"]
    assert abs(e["azimuth"]) < BEARING_TOL_DEG and abs(e["elevation"]) < BEARING_TOL_DEG
    # alignment: the body's long axis points at the target (truth at the stereo check)
    assert abs(ev["alignment"]["body_error_deg"]) < BODY_TOL_DEG
    # both eyes look at it: the target's true centre near the image centre
    for uv in ev["alignment"]["eyes_center_px"].values():
        assert math.hypot(uv[0] - 159.5, uv[1] - 119.5) < 8.0
    # zoom: longer focus, the target about a quarter of the width (80 px of 320)
    assert log.zoom and log.zoom[-1].focal_mm > 1.8 * 6.0
    last = [w for w in log.zoom[-1].width_px.values() if w is not None]
    assert last and all(55.0 <= w <= 100.0 for w in last)
    # tracking against the truth of every frame
    tr = ev["tracking"]
    assert tr["frames"] == frames == len(log.track)
    assert tr["refined_px"]["rms"] < TRACK_MEAN_TOL_PX
    assert tr["refined_px"]["max"] < TRACK_MAX_TOL_PX
    assert tr["centring_px"]["rms"] < CENTRING_MEAN_TOL_PX
    assert not any(any(r.lost.values()) for r in log.track)


def test_flat_target_to_the_right(flat_right):
    log, ev, _ = flat_right
    _check_full_mission(log, ev, 80)
    assert log.detection.camera == "right" and log.detection.azimuth_rad > math.radians(35)
    assert log.alignment.gamma_rad > math.radians(35)  # turned right


def test_sand_target_to_the_left(sand_left):
    log, ev, _ = sand_left
    _check_full_mission(log, ev, 80)
    assert log.detection.camera == "left" and log.detection.azimuth_rad < -math.radians(30)
    assert log.alignment.gamma_rad < -math.radians(30)  # turned left


def test_body_follows_the_moving_target(sand_left):
    log, ev, rig = sand_left
    # the target walks towards -y (to the robot's right after the left turn): the body
    # turns with it, so its heading at the end is right of where tracking began
    yaw_rates = [r.drive[1] for r in log.track]
    assert np.mean(yaw_rates) < 0
    assert ev["tracking"]["centring_px"]["rms"] < CENTRING_MEAN_TOL_PX


def test_rig_time_per_phase_is_recorded(flat_right):
    log, _, rig = flat_right
    times = log.phase_times()
    assert set(times) == {"SEARCH", "SHIFT", "ALIGN", "ZOOM", "TRACK"}
    assert times["SHIFT"] == 0.0
    assert math.isclose(sum(times.values()), rig.now_s(), abs_tol=1e-9)
    # 80 frames at 30 fps
    assert math.isclose(times["TRACK"], 80 / 30, abs_tol=0.05)
    j = log.to_json()
    assert j["detection"]["bearing_deg"]["azimuth"] == pytest.approx(
        math.degrees(log.detection.azimuth_rad), abs=1e-5
    )
    assert len(j["track"]) == 80 and j["success"] is True


def test_target_behind_found_after_a_body_turn():
    log, ev, _ = _mission("flat", (-4.0, 0.5), frames=30)
    assert log.success, log.reason
    assert [s.found for s in log.searches] == [False, True]
    assert log.searches[1].body_turn_rad == pytest.approx(math.pi)
    assert abs(ev["alignment"]["body_error_deg"]) < BODY_TOL_DEG
    assert ev["tracking"]["refined_px"]["rms"] < TRACK_MEAN_TOL_PX


def test_no_target_searches_shifts_within_budget_and_reports_failure_cleanly():
    rig = SimRig(scene="flat", resolution="320x240", seed=0)
    rig.set_target((0.0, 0.0, -20.0))  # buried: nowhere to be seen
    cfg = MissionConfig(track_frames=10, search_budget_s=30.0, shift_budget_m=5.0)
    log = Mission(rig.rig_view(), cfg).run()
    assert not log.success and log.outcome == "no target found"
    assert log.reason.startswith("no target found in")
    phases = [p.phase for p in log.phases]
    assert set(phases) == {"SEARCH", "SHIFT"} and phases[0] == "SEARCH"
    assert len(log.vantages) >= 1 and sum(v.distance_m for v in log.vantages) <= 5.0 + 1e-6
    # searching stops at the first check past the budget: within one scan of it
    assert 30.0 <= rig.now_s() <= 30.0 + 12.0
    assert not any(s.found for s in log.searches) and not log.scan_detections
    # each transition is logged with its rig time, in order, ending the mission
    ts = [t.stamp_s for t in log.transitions]
    assert ts == sorted(ts) and log.transitions[-1].target is None
    # the searches cover the full circle from each vantage point: ahead + the rest
    assert [s.images for s in log.searches[:2]] == [6, 8]
    assert log.detection is None and not log.track
    assert rig.body.v == 0.0 and rig.body.w == 0.0  # stopped
    assert log.to_json()["detection"] is None
    rig.close()


def test_lost_target_goes_back_to_search():
    def jump(rig):
        near = target_rest_position(rig.scene, 5.0, 0.5)
        far = target_rest_position(rig.scene, 2.0, -4.0)
        # jumps while tracking: this mission tracks from 5.22 s (the ramped turns of
        # ALIGN take longer than the open-loop ones did), and is lost 1 s after the jump
        return lambda t: near if t < 5.6 else far

    rig = SimRig(scene="sand", resolution="320x240", seed=0)
    rig.set_target_trajectory(jump(rig))
    log = Mission(rig.rig_view(), MissionConfig(track_frames=60)).run()
    ev = evaluate(log, rig.truth)
    rig.close()
    assert log.success, log.reason
    assert log.reacquisitions == 1
    phases = [p.phase for p in log.phases]
    assert phases == ["SEARCH", "ALIGN", "ZOOM", "TRACK"] * 2
    assert len(log.track) == 60
    assert log.detection.azimuth_rad > math.radians(40)  # found again, to the right
    assert abs(ev["alignment"]["body_error_deg"]) < BODY_TOL_DEG
    assert ev["tracking"]["refined_px"]["rms"] < TRACK_MEAN_TOL_PX


@pytest.mark.slow
def test_same_seed_same_log_through_the_view_or_not():
    def run(view):
        log, _, _ = _mission("sand", _xy(5.0, 30.0), (0.0, 0.1), frames=30, view=view)
        return log.to_json()

    a = run(view=True)
    b = run(view=False)  # the SimRig itself: the view changes nothing
    c = run(view=True)
    assert a == b == c
    assert a["success"]


def test_turn_and_predicted_pose_match_the_body():
    rig = SimRig(scene="flat", resolution="320x240", seed=0)
    T0 = rig.pose()
    yaw_rate, dt = turn_body(rig, math.radians(30.0), math.radians(60.0))
    # a rest-to-rest trapezoid within the base's 180 deg/s^2 takes at least
    # 30/60 + 60/180 = 0.833 s (hw.motion.move_duration); the closed loop brakes at 80 %
    # of the limit and steps at 10 ms: measured 0.87 s
    least = move_duration(30.0, 60.0, rig.spec.body.max_yaw_accel_deg_s2)
    assert least == pytest.approx(0.8333, abs=1e-3)
    assert yaw_rate == pytest.approx(-math.radians(60.0)) and least <= dt < least + 0.15
    T1 = rig.pose()
    # stops within the turn's 0.05 deg tolerance of the goal (measured 0.007 deg past it)
    assert math.degrees(math.atan2(T1[1, 0], T1[0, 0])) == pytest.approx(-30.0, abs=0.05)
    for _ in range(4):  # repeated within the base's 0.5 s watchdog
        rig.drive(0.4, math.radians(15.0))
        rig.wait(0.25)
    rig.drive(0.0, 0.0)
    pred = predict_pose(T1, 0.4, math.radians(15.0), 1.0)
    np.testing.assert_allclose(pred[:2, 3], rig.pose()[:2, 3], atol=1e-6)
    assert T0[0, 3] == pytest.approx(0.0)
    rig.close()


@pytest.mark.parametrize(
    ("kw", "msg"),
    [
        ({"zoom_fill": 2.0}, "zoom_fill = 2"),
        ({"max_searches": 0}, "max_searches must be 1 or 2"),
        ({"search_mode": "spiral"}, "search_mode must be one of negative"),
        ({"track_frames": 0}, "track_frames must be >= 1"),
        ({"zoom_step_ratio": 1.0}, "zoom_step_ratio must be > 1"),
    ],
)
def test_bad_config_is_named(kw, msg):
    with pytest.raises(ValueError, match=msg):
        MissionConfig(**kw)


class _BlindEye(RigWrapper):
    """The left camera sees only grey between two rig times (a contaminated lens)."""

    def __init__(self, rig, t0_s, t1_s):
        super().__init__(rig)
        self.window = (t0_s, t1_s)

    def capture(self, cameras=("left", "right"), timeout_s=1.0):
        frames = super().capture(cameras, timeout_s)
        f = frames.get("left")
        if f is not None and self.window[0] <= f.stamp_s <= self.window[1]:
            frames["left"] = dataclasses.replace(f, image=np.full_like(f.image, 110))
        return frames


def test_one_blinded_eye_is_lost_and_recovers_while_the_other_tracks(flat_right):
    log0, _, _ = flat_right
    t_track = log0.phases[-1].start_s
    rig = SimRig(scene="flat", resolution="320x240", seed=0)
    p0, v = np.asarray(_xy(4.5, 50.0)), np.array([0.0, 0.12])
    rig.set_target_trajectory(lambda t: target_rest_position(rig.scene, *(p0 + v * t)))
    tap = _BlindEye(rig.rig_view(), t_track + 0.5, t_track + 1.2)
    log = Mission(tap, MissionConfig(track_frames=80)).run()
    ev = evaluate(log, rig.truth)
    rig.close()
    assert log.success and log.reacquisitions == 0
    lost_left = [r.lost["left"] for r in log.track]
    assert any(lost_left) and not lost_left[-1]  # lost while blind, back afterwards
    assert sum(lost_left) <= 22  # blind for 0.7 s = 21 frames; re-detected at once
    assert not any(r.lost["right"] for r in log.track)
    assert ev["tracking"]["refined_px"]["rms"] < TRACK_MEAN_TOL_PX
    assert ev["tracking"]["centring_px"]["rms"] < CENTRING_MEAN_TOL_PX


@pytest.mark.parametrize(
    "field, value",
    [
        ("align_attempts", 0),
        ("default_range_m", 0.0),
        ("gate_sigma", -0.1),
        ("shift_budget_m", -1.0),
        ("zoom_max_steps", -1),
        ("settle_timeout_s", float("nan")),
    ],
)
def test_config_refuses_values_that_would_break_the_mission(field, value):
    with pytest.raises(ValueError, match=field):
        MissionConfig(**{field: value})
