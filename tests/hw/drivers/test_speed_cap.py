"""Speed caps of absolute head moves (hw.drivers.speed_cap) through the drivers and the
emulated heads: VISCA sends the fastest speed code not above the cap, Pelco-D refuses a
cap below the unit's own speed, and a refused cap sends nothing. Codes worked by hand."""

import math

import pytest

from hw.drivers.ptz_serial import PelcoHead
from hw.drivers.serial_bus import SerialBus
from hw.drivers.visca_ip import ViscaIpHead
from hw.errors import CommandRejected
from hw.protocols.calibration import HeadCalibration
from synth.emulators.ptz import SerialPtzEmulator, ViscaIpEmulator


def test_visca_sends_the_fastest_code_not_above_the_cap(until):
    # the VISCA-IP preset: pan 100 deg/s over 0x18 = 24 codes (4.167 deg/s a code), tilt
    # 80 deg/s over 0x14 = 20 codes (4 deg/s a code). A cap of 11 deg/s: pan 11 / 4.167
    # = 2.64 -> code 2 (8.33 deg/s), tilt 11 / 4 = 2.75 -> code 2 (8 deg/s); rounding
    # would send 3 (12.5 and 12 deg/s), faster than the cap
    with ViscaIpEmulator(port=0) as emu:
        cal = HeadCalibration.from_table({"model": "visca-ip", "timeout_s": 0.15})
        head = ViscaIpHead("right_head", emu.address, emu.port, cal)
        try:
            head.command_position(math.radians(3.0), math.radians(2.0), math.radians(11.0))
            pkt = emu.last_payload  # 8x 01 06 02 VV WW pan(4) tilt(4) FF
            assert pkt[:4] == bytes([0x81, 0x01, 0x06, 0x02]) and (pkt[4], pkt[5]) == (2, 2)
            # the emulated head cruises at the code's speed, never above the cap
            top = {"pan": 0.0, "tilt": 0.0}

            def arrived():
                for axis in top:
                    top[axis] = max(top[axis], abs(emu.head.velocity(axis)))
                return emu.head.arrived("pan") and emu.head.arrived("tilt")

            assert until(arrived, 3.0)
            assert top["pan"] <= math.radians(100.0 * 2 / 24) + 1e-12
            assert top["tilt"] <= math.radians(80.0 * 2 / 20) + 1e-12
            # below the slowest code (1: 4.17 deg/s pan) the cap is refused, nothing sent
            sent = emu.requests
            with pytest.raises(CommandRejected, match=r"right_head: .*slowest pan speed code"):
                head.command_position(0.0, 0.0, math.radians(3.0))
            assert emu.requests == sent
        finally:
            head.close()


def test_pelco_refuses_a_cap_below_its_own_speed_and_sends_nothing(until):
    with SerialPtzEmulator("pelco-d", [1], wire_baud=9600) as emu:
        bus = SerialBus(emu.device, 9600)
        cal = HeadCalibration.from_table({"model": "pelco-d", "address": 1, "timeout_s": 0.2})
        head = PelcoHead("left_head", bus, cal)
        try:
            with pytest.raises(
                CommandRejected, match=r"left_head: pelco-d absolute moves carry no speed.*100"
            ):
                head.command_position(math.radians(5.0), 0.0, math.radians(30.0))
            assert emu.requests == 0
            with pytest.raises(ValueError, match="finite speed > 0"):
                head.command_position(math.radians(5.0), 0.0, -1.0)
            # a cap at the unit's top speed (the preset's 100 deg/s) is kept as it is
            head.command_position(math.radians(5.0), 0.0, math.radians(100.0))
            assert until(lambda: abs(emu.heads[1].position("pan") - math.radians(5.0)) < 1e-4, 3.0)
        finally:
            bus.close()
