"""Serial PTZ drivers (Pelco-D, Pelco-P, VISCA) against the emulated heads on a pty:
positions, velocities, zoom, two heads on one bus, and the faults."""

import math
import time

import pytest

from hw.devices import HeadPoller
from hw.drivers.ptz_serial import PelcoHead, ViscaSerialHead
from hw.drivers.serial_bus import SerialBus
from hw.errors import CommandRejected, DeviceFault, DeviceTimeout
from hw.protocols.calibration import HeadCalibration
from synth.emulators.ptz import SerialPtzEmulator

# Pelco counts are hundredths of a degree: a reading is within half a count (0.005 deg)
# of the true angle; 0.01 deg leaves a margin for the rounding of the command too.
PELCO_TOL = math.radians(0.01)
# VISCA at 14.4 counts/deg: one count is 0.07 deg; a command and its reading each round
VISCA_TOL = math.radians(1.0 / 14.4)


def cal(protocol, **kw):
    return HeadCalibration.from_table({"model": protocol, **kw})


@pytest.fixture
def pelco():
    with SerialPtzEmulator("pelco-d", [1, 2], wire_baud=9600) as emu:
        bus = SerialBus(emu.device, 9600)
        yield emu, bus
        bus.close()


def test_pelco_d_absolute_move_reads_back_once_arrived(pelco, until):
    emu, bus = pelco
    head = PelcoHead("left_head", bus, cal("pelco-d", address=1, timeout_s=0.2))
    pan, tilt = math.radians(20.0), math.radians(-8.0)
    head.command_position(pan, tilt)
    reading = until(
        lambda: (
            (r := head.read_position())
            and abs(r.pan_rad - pan) < PELCO_TOL
            and abs(r.tilt_rad - tilt) < PELCO_TOL
            and r
        ),
        3.0,
    )
    assert reading, "head did not arrive within 3 s (a 20 deg move takes 0.45 s)"
    # the emulated head, not just the driver's conversion, is there
    assert emu.heads[1].position("pan") == pytest.approx(pan, abs=PELCO_TOL)
    assert emu.heads[1].position("tilt") == pytest.approx(tilt, abs=PELCO_TOL)
    stamps = [s.stamp_s for s in reading.samples]
    assert stamps == sorted(stamps) and all(s.round_trip_s > 0 for s in reading.samples)
    head.command_focal(21.0)
    # 65535 counts over 30 mm: one count is 0.0005 mm
    assert until(lambda: abs(head.read_position().focal_mm - 21.0) < 0.002, 4.0)
    assert head.counters.errors == 0


def test_pelco_d_velocity_signs_and_stop(pelco, until):
    emu, bus = pelco
    head = PelcoHead("left_head", bus, cal("pelco-d", address=1))
    start = head.read_position()
    head.command_velocity(math.radians(30.0), math.radians(20.0))  # right and up
    time.sleep(0.4)
    head.stop()
    time.sleep(0.3)  # braking from 30 deg/s at 400 deg/s^2 takes 0.075 s
    a = head.read_position()
    time.sleep(0.1)
    b = head.read_position()
    assert a.pan_rad > start.pan_rad + math.radians(
        5
    ) and a.tilt_rad > start.tilt_rad + math.radians(3)
    assert b.pan_rad == pytest.approx(a.pan_rad, abs=PELCO_TOL)  # stopped
    # the speed code 30/100*63 = 19 means 30.2 deg/s: 0.4 s at it, plus the ramps, gives
    # about 12 deg; the bus exchanges add a little either way
    assert math.degrees(a.pan_rad - start.pan_rad) == pytest.approx(12.0, abs=3.0)


def test_two_heads_share_one_bus_through_a_poller(pelco, until):
    emu, bus = pelco
    left = PelcoHead("left_head", bus, cal("pelco-d", address=1))
    right = PelcoHead("right_head", bus, cal("pelco-d", address=2))
    got = []
    poller = HeadPoller([left, right], got.append, rate_hz=10.0).start()
    try:
        left.command_position(math.radians(-10.0), 0.0)
        right.command_position(math.radians(15.0), math.radians(5.0))

        def arrived():
            last = {r.head: r for r in got[-4:]}
            return (
                len(last) == 2
                and abs(last["left_head"].pan_rad - math.radians(-10.0)) < PELCO_TOL
                and abs(last["right_head"].pan_rad - math.radians(15.0)) < PELCO_TOL
            )

        assert until(arrived, 3.0)
    finally:
        poller.stop()
    for name in ("left_head", "right_head"):
        stamps = [r.stamp_s for r in got if r.head == name]
        assert len(stamps) >= 3 and all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
    assert left.counters.errors == right.counters.errors == 0
    assert not poller.errors


def test_garbled_and_short_replies_are_rejected_counted_and_retried(pelco):
    emu, bus = pelco
    head = PelcoHead("left_head", bus, cal("pelco-d", address=1, timeout_s=0.1, retries=2))
    emu.faults.garble_next = 1
    r = head.read_position()
    assert head.counters.garbled == 1 and head.counters.retries == 1
    assert r.pan_rad == pytest.approx(0.0, abs=PELCO_TOL)
    emu.faults.truncate_next = 1
    head.read_position()
    assert head.counters.garbled == 2 and head.counters.retries == 2


def test_no_reply_times_out_and_retries(pelco):
    emu, bus = pelco
    head = PelcoHead("left_head", bus, cal("pelco-d", address=1, timeout_s=0.1, retries=2))
    emu.faults.drop_next = 2
    head.read_position()  # pan's query: two tries lost, the third answered
    assert head.counters.timeouts == 2 and head.counters.retries == 2


def test_a_head_that_stops_answering_raises_naming_it(pelco):
    emu, bus = pelco
    head = PelcoHead("right_head", bus, cal("pelco-d", address=2, timeout_s=0.1, retries=1))
    head.read_position()
    emu.faults.muted.add(2)
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout, match="right_head") as info:
        head.read_position()
    assert info.value.device == "right_head"
    assert time.monotonic() - t0 < 0.5  # two tries of 0.1 s, and a bit
    assert head.counters.timeouts == 2
    with pytest.raises(DeviceTimeout):
        head.command_position(0.1, 0.0)  # general replies missing too
    # the other head on the bus still answers
    PelcoHead("left_head", bus, cal("pelco-d", address=1)).read_position()


def test_only_garbled_replies_raise_device_fault(pelco):
    emu, bus = pelco
    head = PelcoHead("left_head", bus, cal("pelco-d", address=1, timeout_s=0.1, retries=1))
    emu.faults.garble_next = 2
    with pytest.raises(DeviceFault, match="left_head"):
        head.read_position()


def test_out_of_limit_commands_name_head_axis_and_limits(pelco):
    emu, bus = pelco
    head = PelcoHead("left_head", bus, cal("pelco-d", address=1))
    with pytest.raises(ValueError, match=r"left_head: tilt 70.000 deg .*\[-30.000, 60.000\]"):
        head.command_position(0.0, math.radians(70.0))
    with pytest.raises(ValueError, match="focal length 50.000 mm"):
        head.command_focal(50.0)


def test_pelco_p_absolute_move():
    with SerialPtzEmulator("pelco-p", [0], wire_baud=9600) as emu:
        bus = SerialBus(emu.device, 9600)
        try:
            head = PelcoHead("left_head", bus, cal("pelco-p", address=0))
            head.command_position(math.radians(-30.0), math.radians(12.5))
            deadline = time.monotonic() + 3.0
            while time.monotonic() < deadline:
                r = head.read_position()
                if abs(r.pan_rad - math.radians(-30.0)) < PELCO_TOL:
                    break
                time.sleep(0.05)
            assert r.pan_rad == pytest.approx(math.radians(-30.0), abs=PELCO_TOL)
            assert r.tilt_rad == pytest.approx(math.radians(12.5), abs=PELCO_TOL)
            head.set_preset(3)
            head.command_position(0.0, 0.0)
            time.sleep(0.8)  # 30 deg at 100 deg/s, 400 deg/s^2: 0.55 s, and a margin
            assert abs(head.read_position().pan_rad) < PELCO_TOL
            head.go_preset(3)
            time.sleep(0.8)
            assert head.read_position().pan_rad == pytest.approx(math.radians(-30.0), abs=PELCO_TOL)
        finally:
            bus.close()


def test_visca_serial_move_zoom_completion_and_rejection(until):
    narrow = cal("visca", pan={"min_deg": -10.0, "max_deg": 10.0})
    with SerialPtzEmulator("visca", calibrations={1: narrow}, wire_baud=9600) as emu:
        bus = SerialBus(emu.device, 9600)
        try:
            head = ViscaSerialHead("left_head", bus, cal("visca", timeout_s=0.2))
            head.initialize()
            head.command_position(math.radians(8.0), math.radians(-5.0), math.radians(50.0))
            assert until(
                lambda: abs(head.read_position().pan_rad - math.radians(8.0)) < VISCA_TOL, 3.0
            )
            # the completion arrives once the head is there: the emulator sends it from its
            # serve loop after the arrival, so it may come after the reading that showed the
            # head there (on a loaded machine): each read drains the replies that came
            assert until(lambda: head.read_position() and 1 in head.completed, 2.0)
            head.command_focal(12.0)
            assert until(lambda: abs(head.read_position().focal_mm - 12.0) < 0.01, 4.0)
            # the head's limits are narrower than the driver's: "not executable"
            with pytest.raises(CommandRejected, match="not executable"):
                head.command_position(math.radians(20.0), 0.0)
            head.command_velocity(math.radians(-20.0), 0.0)
            time.sleep(0.3)
            head.stop()
            assert head.read_position().pan_rad < math.radians(8.0) - math.radians(3.0)
            assert head.counters.rejected == 1 and head.counters.garbled == 0
        finally:
            bus.close()


def test_pelco_d_presets_and_continuous_zoom(pelco, until):
    emu, bus = pelco
    head = PelcoHead("left_head", bus, cal("pelco-d", address=1))
    head.command_position(math.radians(12.0), math.radians(4.0))
    assert until(lambda: abs(head.read_position().pan_rad - math.radians(12.0)) < PELCO_TOL, 3.0)
    head.set_preset(7)
    head.command_position(0.0, 0.0)
    assert until(lambda: abs(head.read_position().pan_rad) < PELCO_TOL, 3.0)
    head.go_preset(7)
    r = until(
        lambda: (
            (r := head.read_position()) and abs(r.pan_rad - math.radians(12.0)) < PELCO_TOL and r
        ),
        3.0,
    )
    assert r and r.tilt_rad == pytest.approx(math.radians(4.0), abs=PELCO_TOL)
    f0 = head.read_position().focal_mm
    head.command_zoom_velocity(+1)
    time.sleep(0.5)
    head.command_zoom_velocity(0)
    time.sleep(0.2)
    f1 = head.read_position().focal_mm
    time.sleep(0.1)
    assert f1 > f0 + 1.0  # 30 mm in 3 s at full speed: ~4.5 mm in 0.5 s, less the ramps
    assert head.read_position().focal_mm == pytest.approx(f1, abs=0.002)  # stopped
