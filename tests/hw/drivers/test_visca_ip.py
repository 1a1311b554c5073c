"""The VISCA-over-IP driver against the emulated camera on UDP 127.0.0.1: moves, zoom,
retransmits with the same sequence number, a sequence error, and a silent camera."""

import math
import time

import pytest

from hw.drivers.visca_ip import ViscaIpHead
from hw.errors import CommandRejected, DeviceTimeout
from hw.protocols.calibration import HeadCalibration
from synth.emulators.ptz import ViscaIpEmulator

TOL = math.radians(1.0 / 14.4)  # one count at 14.4 counts/deg


def cal(**kw):
    return HeadCalibration.from_table({"model": "visca-ip", "timeout_s": 0.15, **kw})


@pytest.fixture
def emu():
    with ViscaIpEmulator(port=0) as e:
        yield e


@pytest.mark.slow
def test_move_zoom_and_inquiries(emu, until):
    head = ViscaIpHead("left_head", emu.address, emu.port, cal())
    try:
        head.command_position(math.radians(-25.0), math.radians(10.0), math.radians(80.0))
        assert until(lambda: abs(head.read_position().pan_rad - math.radians(-25.0)) < TOL, 3.0)
        r = head.read_position()
        assert r.tilt_rad == pytest.approx(math.radians(10.0), abs=TOL)
        assert emu.head.position("pan") == pytest.approx(math.radians(-25.0), abs=TOL)
        assert until(lambda: 1 in head.drain(), 1.0)  # the completion, once arrived
        head.command_focal(30.0)
        assert until(lambda: abs(head.read_position().focal_mm - 30.0) < 0.01, 4.0)
        assert head.counters.errors == 0
    finally:
        head.close()


def test_lost_reply_is_retransmitted_with_the_same_sequence_number(emu):
    head = ViscaIpHead("left_head", emu.address, emu.port, cal())
    try:
        before = emu.requests
        emu.faults.drop_next = 1  # the ACK is lost
        head.command_position(math.radians(5.0), 0.0)
        assert head.counters.timeouts == 1 and head.counters.retries == 1
        assert emu.requests - before == 2  # the same message twice ...
        assert emu.last_seq == head.sequence  # ... under one sequence number
    finally:
        head.close()


def test_sequence_error_resets_and_retries(emu):
    head = ViscaIpHead("left_head", emu.address, emu.port, cal())
    try:
        emu.last_seq = head.sequence + 1000  # the camera believes it is further on
        head.read_position()
        assert emu.last_seq is not None and emu.last_seq < 10
    finally:
        head.close()


def test_rejected_and_silent(emu):
    narrow = HeadCalibration.from_table(
        {"model": "visca-ip", "tilt": {"min_deg": -5.0, "max_deg": 5.0}}
    )
    emu.head.cal = narrow
    head = ViscaIpHead("right_head", emu.address, emu.port, cal(retries=1))
    try:
        with pytest.raises(CommandRejected, match="right_head: VISCA command not executable"):
            head.command_position(0.0, math.radians(20.0))
        emu.faults.muted.add(1)
        t0 = time.monotonic()
        with pytest.raises(DeviceTimeout, match="right_head"):
            head.read_position()
        assert time.monotonic() - t0 < 0.6
    finally:
        head.close()
