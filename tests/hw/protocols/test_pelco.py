"""Pelco-D and Pelco-P codecs against the manual's vectors (docs/hardware.md), and decoders
against encoders."""

import pytest

from hw.protocols import ChecksumError, FramingError
from hw.protocols import pelco_d as d
from hw.protocols import pelco_p as p


def h(s: str) -> bytes:
    return bytes.fromhex(s)


@pytest.mark.parametrize(
    "built, manual",
    [
        (d.move(1, pan_speed=0x20), "FF 01 00 02 20 00 23"),  # right, pan speed 0x20
        (d.zoom_tele(1), "FF 01 00 20 00 00 21"),
        (d.zoom_wide(1), "FF 01 00 40 00 00 41"),
        (d.query(1, "pan"), "FF 01 00 51 00 00 52"),
        (d.position_reply(1, "pan", 0), "FF 01 00 59 00 00 5A"),
    ],
)
def test_pelco_d_manual_vectors(built, manual):
    assert built == h(manual)


def test_pelco_d_hand_built_frames():
    # checksums summed by hand: 01+00+07+00+05 = 0D; 01+00+4B+46+50 = E2; 02+00+4D+80+E8 = 1B7
    assert d.preset_go(1, 5) == h("FF 01 00 07 00 05 0D")
    assert d.set_pan(1, 18000) == h("FF 01 00 4B 46 50 E2")  # 180.00 deg = 0x4650
    assert d.set_tilt(2, 33000) == h("FF 02 00 4D 80 E8 B7")  # 30 deg up as 36000 - 3000
    assert d.move(1, -0x3F, 0x10) == h("FF 01 00 0C 3F 10 5C")  # left + up
    assert d.move(1, 0, -0x08, zoom=1) == h("FF 01 00 30 00 08 39")  # down + tele
    assert d.stop(3) == h("FF 03 00 00 00 00 03")
    assert d.zoom_speed(1, 2) == h("FF 01 00 25 00 02 28")
    assert d.preset_set(1, 1) == h("FF 01 00 03 00 01 05")
    assert d.preset_clear(1, 1) == h("FF 01 00 05 00 01 07")
    assert d.set_zoom(1, 0x1234) == h("FF 01 00 4F 12 34 96")
    assert d.query(1, "tilt") == h("FF 01 00 53 00 00 54")
    assert d.query(1, "zoom") == h("FF 01 00 55 00 00 56")
    assert d.general_reply(1, 0) == h("FF 01 00 01")


def test_pelco_d_round_trip_and_rejects():
    for axis in ("pan", "tilt", "zoom"):
        for v in (0, 1, 12345, 35999):
            assert d.decode_position_reply(d.position_reply(7, axis, v), 7, axis) == v
    good = d.position_reply(1, "pan", 4500)
    with pytest.raises(ChecksumError):
        d.decode_position_reply(good[:-1] + bytes([good[-1] ^ 1]), 1, "pan")
    with pytest.raises(FramingError):
        d.decode_position_reply(good[:-1], 1, "pan")  # short
    with pytest.raises(FramingError):
        d.decode_position_reply(good, 2, "pan")  # another head's reply
    with pytest.raises(FramingError):
        d.decode_position_reply(good, 1, "tilt")  # another axis
    assert d.decode_general_reply(d.general_reply(4, 2), 4).alarm == 2
    with pytest.raises(ChecksumError):
        d.decode_general_reply(h("FF 01 00 02"), 1)
    with pytest.raises(ValueError):
        d.set_pan(1, 36000)
    with pytest.raises(ValueError):
        d.move(1, 0x40)


def test_pelco_d_signed_degrees():
    assert d.centideg_from_signed(-0.01) == 35999
    assert d.signed_from_centideg(35999) == pytest.approx(-0.01)
    assert d.signed_from_centideg(18000) == 180.0
    for deg in (-179.99, -45.5, 0.0, 12.34, 180.0):
        assert d.signed_from_centideg(d.centideg_from_signed(deg)) == pytest.approx(deg)


def test_pelco_p_vectors_and_xor():
    # A0^00^00^02^20^00^AF = 2D, A0^00^00^04^20^00^AF = 2B (xor by hand)
    assert p.move(0, pan_speed=0x20) == h("A0 00 00 02 20 00 AF 2D")
    assert p.move(0, pan_speed=-0x20) == h("A0 00 00 04 20 00 AF 2B")
    assert p.stop(0) == h("A0 00 00 00 00 00 AF 0F")
    cmd = p.decode(p.set_pan(5, 9000))
    assert (cmd.address, cmd.d2, cmd.word) == (5, 0x4B, 9000)
    assert p.decode_position_reply(p.position_reply(3, "tilt", 33000), 3, "tilt") == 33000
    bad = bytearray(p.stop(0))
    bad[7] ^= 0x10
    with pytest.raises(ChecksumError):
        p.decode(bytes(bad))
    with pytest.raises(FramingError):
        p.decode(p.stop(0)[:-1])
    with pytest.raises(ValueError):
        p.frame(32, 0, 0)


def test_pelco_p_d1_bit_map_is_configurable():
    vendor = p.D1Map.from_table({"focus_far": 0x02, "focus_near": 0x01})
    assert p.decode(p.focus(0, +1, vendor)).d1 == 0x02
    assert p.decode(p.focus(0, +1)).d1 == 0x01
    with pytest.raises(ValueError, match="zoom_in"):
        p.D1Map.from_table({"zoom_in": 1})
    with pytest.raises(ValueError, match="single bit"):
        p.D1Map.from_table({"focus_far": 3})
