"""HardwareRig from a rig config against emulated heads (one Pelco-D bus), a fixed neck
and an emulated RoboClaw: the Rig interface through real bytes on ptys."""

import math
import time

import pytest

from hw.errors import DeviceTimeout, FrameTimeout, JointLimitError
from hw.hardware_rig import HardwareRig, load_rig_config
from synth.emulators.base import RoboClawEmulator
from synth.emulators.ptz import SerialPtzEmulator

CONFIG = """
[rig]
poll_hz = 20
[buses.ptz]
port = "{ptz}"
[heads.left]
bus = "ptz"
model = "pelco-d"
address = 1
timeout_s = 0.1
retries = 1
[heads.right]
bus = "ptz"
model = "pelco-d"
address = 2
timeout_s = 0.1
retries = 1
[neck]
driver = "fixed"
pan_deg = 0
[lenses.right]
driver = "fixed"
focal_mm = 8.0
[base]
port = "{base}"
watchdog_s = 0.3
"""
TOL = math.radians(0.02)  # two Pelco counts


@pytest.fixture
def rig(tmp_path):
    with SerialPtzEmulator("pelco-d", [1, 2], wire_baud=9600) as ptz, RoboClawEmulator() as base:
        f = tmp_path / "rig.toml"
        f.write_text(CONFIG.format(ptz=ptz.device, base=base.device))
        r = HardwareRig(load_rig_config(f))
        try:
            yield r, ptz, base
        finally:
            r.close()


def test_command_settle_and_readings(rig):
    r, ptz, base = rig
    targets = {"left_pan_rad": math.radians(15.0), "right_tilt_rad": math.radians(-10.0)}
    r.command(targets | {"left_focal_mm": 12.0})
    # settled within the tolerances asserted below (the defaults, 0.2 deg and 0.1 mm, let
    # an axis still creeping in count as arrived): one Pelco count, a tenth of TOL's mm
    assert r.wait_settled(timeout_s=5.0, tol_rad=TOL / 2, tol_mm=0.002)
    st = r.state()
    assert st.positions.left_pan_rad == pytest.approx(targets["left_pan_rad"], abs=TOL)
    assert st.positions.right_tilt_rad == pytest.approx(targets["right_tilt_rad"], abs=TOL)
    assert st.positions.left_focal_mm == pytest.approx(12.0, abs=0.01)
    assert st.positions.right_focal_mm == 8.0 and st.positions.neck_pan_rad == 0.0
    # two heads, 3 queries each at 9600 baud (15 ms each): a cycle of ~90 ms, so no
    # reading is older than two cycles
    assert max(st.ages_s.values()) < 0.2
    hist = r.readings()
    ts, vs = hist.series("left_pan_rad")
    assert len(ts) > 5 and all(b > a for a, b in zip(ts, ts[1:], strict=False))
    assert r.health()["left_head"].ok and r.health()["base"].ok


def test_limits_are_checked_before_anything_moves(rig):
    r, ptz, base = rig
    with pytest.raises(JointLimitError, match="left_tilt = -45 deg is outside left_head's"):
        r.command({"left_pan_rad": 0.3, "left_tilt_rad": math.radians(-45.0)})
    with pytest.raises(JointLimitError, match="tilt"):
        r.command({"left_tilt_rad": math.radians(80.0)})  # the spec's limits
    time.sleep(0.2)
    assert ptz.heads[1].position("pan") == 0.0  # nothing moved


def test_velocity_drive_and_pose(rig):
    r, ptz, base = rig
    r.command_velocity({"left_pan_rad": math.radians(20.0)})
    time.sleep(0.3)
    r.command_velocity({"left_pan_rad": 0.0})
    assert ptz.heads[1].position("pan") > math.radians(3.0)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 0.4:
        r.drive(0.2, 0.0)
        time.sleep(0.05)
    time.sleep(0.5)  # drive stops: the watchdog stops the base
    assert base.controller.speeds == [0, 0]
    pose = r.pose_estimate()
    assert pose.source == "odometry" and 0.05 < pose.T_world_robot[0, 3] < 0.15
    with pytest.raises(FrameTimeout, match="left_camera"):
        r.frame("left")


def test_a_silent_head_is_named_and_safe_stop_never_raises(rig):
    r, ptz, base = rig
    ptz.faults.muted.add(2)
    deadline = time.monotonic() + 2.0
    while r.health()["right_head"].ok and time.monotonic() < deadline:
        time.sleep(0.05)
    h = r.health()["right_head"]
    assert not h.ok and "right_head" in h.message
    with pytest.raises(DeviceTimeout, match="right_head"):
        r.command({"right_pan_rad": 0.1})
    r.safe_stop()
    assert r.health()["left_head"].ok
