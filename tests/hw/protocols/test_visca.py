"""VISCA and VISCA-over-IP codecs against the manual's vectors (docs/hardware.md; Sony
SRG-300H "Command List" for the IP header and control messages)."""

import pytest

from hw.protocols import FramingError
from hw.protocols import visca as v
from hw.protocols import visca_ip as vip


def h(s: str) -> bytes:
    return bytes.fromhex(s)


@pytest.mark.parametrize(
    "built, manual",
    [
        (v.if_clear(1), "81 01 00 01 FF"),
        (v.if_clear_broadcast(), "88 01 00 01 FF"),
        (v.address_set(), "88 30 01 FF"),
        (v.pan_tilt_drive(1, 0, +1, 0x05, 0x06), "81 01 06 01 05 06 03 01 FF"),  # up
        (v.pan_tilt_drive(1, -1, -1, 0x18, 0x14), "81 01 06 01 18 14 01 02 FF"),  # left-down
        (v.pan_tilt_stop(2), "82 01 06 01 01 01 03 03 FF"),
        (v.pan_tilt_home(1), "81 01 06 04 FF"),
        (v.zoom_stop(1), "81 01 04 07 00 FF"),
        (v.zoom_tele(1), "81 01 04 07 02 FF"),
        (v.zoom_wide(1), "81 01 04 07 03 FF"),
        (v.zoom_variable(1, +1, 5), "81 01 04 07 25 FF"),
        (v.zoom_variable(1, -1, 7), "81 01 04 07 37 FF"),
        (v.zoom_direct(1, 0x4000), "81 01 04 47 04 00 00 00 FF"),
        (v.zoom_inquiry(1), "81 09 04 47 FF"),
        (v.pan_tilt_inquiry(1), "81 09 06 12 FF"),
        # pan -1440 = 0xFA60, tilt +286 = 0x011E, one nibble a byte
        (
            v.pan_tilt_absolute(1, -1440, 286, 0x18, 0x14),
            "81 01 06 02 18 14 0F 0A 06 00 00 01 01 0E FF",
        ),
        (v.pan_tilt_relative(1, 16, -1, 1, 1), "81 01 06 03 01 01 00 00 01 00 0F 0F 0F 0F FF"),
        (v.ack(1, 1), "90 41 FF"),
        (v.completion(1, 2), "90 52 FF"),
        (v.error(1, 0x02), "90 60 02 FF"),
        (v.zoom_answer(1, 0x1234), "90 50 01 02 03 04 FF"),
        (v.pan_tilt_answer(1, -1, 2), "90 50 0F 0F 0F 0F 00 00 00 02 FF"),
    ],
)
def test_visca_vectors(built, manual):
    assert built == h(manual)


def test_visca_replies_decode():
    assert v.decode_reply(h("90 41 FF")) == v.Reply(1, "ack", 1)
    assert v.decode_reply(h("A0 52 FF")) == v.Reply(2, "completion", 2)
    err = v.decode_reply(h("90 61 41 FF"))
    assert (err.kind, err.socket, err.code, err.message) == (
        "error",
        1,
        0x41,
        "command not executable",
    )
    for code, text in [(1, "length"), (2, "syntax"), (3, "buffer full"), (4, "cancelled")]:
        assert text in v.decode_reply(v.error(1, code)).message
    assert v.decode_reply(h("90 60 05 FF")).message == "no socket"
    ans = v.decode_reply(h("90 50 0F 0A 06 00 00 01 01 0E FF"))
    assert v.parse_pan_tilt_answer(ans) == (-1440, 286)
    assert v.parse_zoom_answer(v.decode_reply(v.zoom_answer(1, 0x4000))) == 0x4000
    for bad in ["90 41", "90 41 FE", "80 41 FF", "90 FF 41 FF", "90 70 FF"]:
        with pytest.raises(FramingError):
            v.decode_reply(h(bad))
    with pytest.raises(FramingError):  # a nibble byte with its high nibble set
        v.parse_zoom_answer(v.decode_reply(h("90 50 10 00 00 00 FF")))


def test_visca_packets_and_split():
    buf = bytearray(h("90 41 FF 90 51 FF 90 50 00"))
    assert v.split_packets(buf) == [h("90 41 FF"), h("90 51 FF")]
    assert bytes(buf) == h("90 50 00")
    pk = v.decode_packet(v.zoom_direct(3, 100))
    assert pk.camera == 3 and pk.body[:3] == h("01 04 47")
    for val in (-32768, -1, 0, 1, 32767):
        assert v.from_nibbles(v.nibbles(val, signed=True), signed=True) == val
    with pytest.raises(ValueError):
        v.nibbles(40000, signed=True)
    with pytest.raises(ValueError):
        v.pan_tilt_drive(1, 1, 0, 0x19, 1)


def test_visca_ip_header():
    # type 01 00, length 00 05, sequence 00 00 00 01, then IF_Clear-like 5 bytes
    assert vip.encode(vip.COMMAND, 1, v.if_clear(1)) == h("01 00 00 05 00 00 00 01 81 01 00 01 FF")
    assert vip.encode(vip.CONTROL, 0, vip.RESET) == h("02 00 00 01 00 00 00 00 01")
    msg = vip.decode(h("01 11 00 03 FF FF FF FF 90 41 FF"))
    assert (msg.kind, msg.sequence, msg.payload) == (vip.REPLY, 0xFFFFFFFF, h("90 41 FF"))
    assert vip.next_sequence(0xFFFFFFFF) == 0
    for bad in [
        "01 00 00 05 00 00 00",
        "01 00 00 04 00 00 00 01 81 01 00 01 FF",
        "03 00 00 01 00 00 00 00 01",
    ]:
        with pytest.raises(FramingError):
            vip.decode(h(bad))
