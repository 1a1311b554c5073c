"""PTZ heads over serial: Pelco-D, Pelco-P and VISCA, several heads on one `SerialBus`.

Every conversion between radians and protocol units goes through the head's
`HeadCalibration`. Position readings are stamped, on the driver's clock, at the moment
the query's last byte reached the device (send time + bytes x 10 / baud): the earliest the
device can sample, which the emulator does; a real unit adds its processing time.
Pelco's absolute commands carry no speed: the unit moves at its
own speed, so `command_position` refuses a speed cap below it (hw.drivers.speed_cap);
VISCA sends the fastest speed code not above the cap.

VISCA replies come in two steps: an ACK when a command is accepted and a completion when
it is done (for absolute moves: when the head arrives). The driver waits for the ACK (or
an error, raised as CommandRejected) and records completions whenever they arrive, in
`completed` (socket -> stamp).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from hw.devices import AxisReading, DeviceCounters, HeadReading, PanTiltHead
from hw.drivers.serial_bus import SerialBus
from hw.drivers.speed_cap import check_pelco_cap, visca_speed_codes
from hw.errors import CommandRejected, DeviceFault, DeviceTimeout
from hw.protocols import ProtocolError
from hw.protocols import pelco_d as pd
from hw.protocols import pelco_p as pp
from hw.protocols import visca as vc
from hw.protocols.calibration import HeadCalibration


def _check(name: str, axis: str, value: float, lo: float, hi: float, unit: str = "deg") -> None:
    if not (math.isfinite(value) and lo - 1e-9 <= value <= hi + 1e-9):
        conv = math.degrees if unit == "deg" else float
        raise ValueError(
            f"{name}: {axis} {conv(value):.3f} {unit} is outside its limits "
            f"[{conv(lo):.3f}, {conv(hi):.3f}] {unit}"
        )


class _SerialHead(PanTiltHead):
    def __init__(self, name: str, bus: SerialBus, cal: HeadCalibration, clock: Callable = None):
        self.name = name
        self.bus = bus
        self.cal = cal
        self.clock = clock or time.monotonic
        self.counters = DeviceCounters()

    def _stamp(self, t_send: float, t_reply: float, request_len: int) -> float:
        """When the device sampled: once the request's last byte reached it (10 bits a
        byte at the bus's baud), never after the reply came."""
        return min(t_reply, t_send + request_len * 10.0 / self.bus.baud)

    def _check_position(self, pan_rad: float, tilt_rad: float) -> None:
        _check(self.name, "pan", pan_rad, self.cal.pan.min_rad, self.cal.pan.max_rad)
        _check(self.name, "tilt", tilt_rad, self.cal.tilt.min_rad, self.cal.tilt.max_rad)

    def _check_focal(self, focal_mm: float) -> None:
        z = self.cal.zoom
        _check(self.name, "focal length", focal_mm, z.focal_min_mm, z.focal_max_mm, "mm")


class PelcoHead(_SerialHead):
    """A Pelco-D or Pelco-P head (`cal.protocol`) at `cal.address` on `bus`."""

    def __init__(self, name: str, bus: SerialBus, cal: HeadCalibration, clock: Callable = None):
        if cal.protocol not in ("pelco-d", "pelco-p"):
            raise ValueError(f"{name}: PelcoHead needs a pelco-d/pelco-p calibration")
        super().__init__(name, bus, cal, clock)
        self.codec = pd if cal.protocol == "pelco-d" else pp
        self.reply_len = pd.FRAME_LEN if cal.protocol == "pelco-d" else pp.FRAME_LEN
        self._zoom_dir = 0
        self._pan_code = 0
        self._tilt_code = 0

    def _command(self, frame: bytes) -> None:
        if self.cal.protocol == "pelco-d" and self.cal.general_reply:
            self.bus.exchange(
                self.name,
                frame,
                pd.GENERAL_REPLY_LEN,
                lambda r: pd.decode_general_reply(r, self.cal.address),
                self.counters,
                self.cal.timeout_s,
                self.cal.retries,
            )
        else:
            self.bus.send(frame)

    def _query(self, axis: str) -> tuple[int, float, float]:
        """(counts, stamp, round trip) of one position query."""
        request = self.codec.query(self.cal.address, axis)
        t0 = self.clock()
        value = self.bus.exchange(
            self.name,
            request,
            self.reply_len,
            lambda r: self.codec.decode_position_reply(r, self.cal.address, axis),
            self.counters,
            self.cal.timeout_s,
            self.cal.retries,
        )
        t1 = self.clock()
        return value, self._stamp(t0, t1, len(request)), t1 - t0

    def check_speed_cap(self, speed_rad_s: float) -> None:
        check_pelco_cap(self.name, self.cal, speed_rad_s)

    def command_position(self, pan_rad, tilt_rad, speed_rad_s=None) -> None:
        self._check_position(pan_rad, tilt_rad)
        if speed_rad_s is not None:
            self.check_speed_cap(speed_rad_s)  # honoured as it is, or refused
        a = self.cal.address
        self._command(self.codec.set_pan(a, self.cal.pan.to_counts(pan_rad)))
        self._command(self.codec.set_tilt(a, self.cal.tilt.to_counts(tilt_rad)))

    def _move(self) -> None:
        self._command(
            self.codec.move(self.cal.address, self._pan_code, self._tilt_code, self._zoom_dir)
        )

    def command_velocity(self, pan_rad_s: float, tilt_rad_s: float) -> None:
        if not (math.isfinite(pan_rad_s) and math.isfinite(tilt_rad_s)):
            raise ValueError(f"{self.name}: velocities must be finite")
        self._pan_code = (
            0
            if pan_rad_s == 0
            else int(math.copysign(self.cal.pan.speed_code(pan_rad_s), pan_rad_s))
        )
        self._tilt_code = (
            0
            if tilt_rad_s == 0
            else int(math.copysign(self.cal.tilt.speed_code(tilt_rad_s), tilt_rad_s))
        )
        self._move()

    def command_zoom_velocity(self, direction: int) -> None:
        self._zoom_dir = (direction > 0) - (direction < 0)
        if self.cal.protocol == "pelco-d" and self._zoom_dir:
            self._command(pd.zoom_speed(self.cal.address, self.cal.zoom.speed_code))
        self._move()

    def command_focal(self, focal_mm: float) -> None:
        self._check_focal(focal_mm)
        self._command(
            self.codec.set_zoom(self.cal.address, self.cal.zoom.counts_from_focal(focal_mm))
        )

    def go_preset(self, preset: int) -> None:
        self._command(self.codec.preset_go(self.cal.address, preset))

    def set_preset(self, preset: int) -> None:
        if self.codec is pd:
            self._command(pd.preset_set(self.cal.address, preset))
        else:
            self._command(pp.extended(self.cal.address, pd.SET_PRESET, preset))

    def read_position(self) -> HeadReading:
        samples = []
        for axis in ("pan", "tilt", "zoom"):
            counts, stamp, rt = self._query(axis)
            if axis == "zoom":
                value, name = self.cal.zoom.focal_from_counts(counts), "focal"
            else:
                value, name = getattr(self.cal, axis).from_counts(counts), axis
            samples.append(AxisReading(self.name, name, stamp, value, rt))
        return HeadReading(self.name, tuple(samples))


class ViscaSerialHead(_SerialHead):
    """A VISCA camera at `cal.address` (1-7) on `bus`."""

    def __init__(self, name: str, bus: SerialBus, cal: HeadCalibration, clock: Callable = None):
        if cal.protocol != "visca":
            raise ValueError(f"{name}: ViscaSerialHead needs a visca calibration")
        super().__init__(name, bus, cal, clock)
        self.completed: dict[int, float] = {}
        self.errors_seen: list[vc.Reply] = []

    def initialize(self) -> None:
        """Address set and IF_Clear broadcasts (the first camera on the chain is 1)."""
        with self.bus.lock:
            self.bus.flush_input()
            self.bus.write(vc.address_set())
            self.bus.read_until(vc.TERMINATOR, time.monotonic() + self.cal.timeout_s)
            self.bus.write(vc.if_clear_broadcast())
            self.bus.read_until(vc.TERMINATOR, time.monotonic() + self.cal.timeout_s)
        self._transact(vc.if_clear(self.cal.address), want="completion")

    def _transact(self, packet: bytes, want: str) -> vc.Reply:
        """Send `packet` and read replies until one of kind `want` ("ack", "answer" or
        "completion"); completions of earlier commands on the way are recorded."""
        last = ""
        got_garbled = False
        for attempt in range(self.cal.retries + 1):
            if attempt:
                self.counters.retries += 1
            with self.bus.lock:
                self.bus.write(packet)
                self.bus.exchanges += 1
                t0 = time.monotonic()
                deadline = t0 + self.cal.timeout_s
                while True:
                    raw = self.bus.read_until(vc.TERMINATOR, deadline)
                    if not raw:
                        self.counters.timeouts += 1
                        last = f"no reply within {self.cal.timeout_s * 1000:.0f} ms"
                        break
                    try:
                        reply = vc.decode_reply(raw)
                    except ProtocolError as exc:
                        self.counters.garbled += 1
                        got_garbled = True
                        last = str(exc)
                        break
                    if reply.camera != self.cal.address:  # another camera on the chain
                        self.counters.stale += 1
                        continue
                    if reply.kind == "error":
                        self.counters.rejected += 1
                        self.errors_seen.append(reply)
                        err = CommandRejected if reply.code == 0x41 else DeviceFault
                        raise err(self.name, f"VISCA {reply.message} for {packet.hex(' ')}")
                    if reply.kind == "completion" and want != "completion":
                        self.completed[reply.socket] = self.clock()
                        continue
                    if reply.kind == want or (want == "completion" and reply.kind == "completion"):
                        self.counters.last_ok_s = time.monotonic()
                        return reply
                    # e.g. an answer while waiting for an ACK: not ours, keep reading
                    self.counters.stale += 1
            time.sleep(0.01)
            with self.bus.lock:
                self.bus.flush_input()
        msg = f"no valid reply to {packet.hex(' ')} after {self.cal.retries + 1} tries ({last})"
        self.counters.last_error = msg
        raise (DeviceFault if got_garbled else DeviceTimeout)(self.name, msg)

    def _speed_codes(self, speed_rad_s: float | None) -> tuple[int, int]:
        return visca_speed_codes(self.name, self.cal, speed_rad_s)

    def check_speed_cap(self, speed_rad_s: float) -> None:
        self._speed_codes(speed_rad_s)

    def command_position(self, pan_rad, tilt_rad, speed_rad_s=None) -> None:
        self._check_position(pan_rad, tilt_rad)
        vv, ww = self._speed_codes(speed_rad_s)  # the fastest codes not above the cap
        pkt = vc.pan_tilt_absolute(
            self.cal.address,
            self.cal.pan.to_counts(pan_rad),
            self.cal.tilt.to_counts(tilt_rad),
            vv,
            ww,
        )
        self.completed.pop(1, None)
        self._transact(pkt, want="ack")

    def command_velocity(self, pan_rad_s: float, tilt_rad_s: float) -> None:
        vv = self.cal.pan.speed_code(pan_rad_s) if pan_rad_s else 1
        ww = self.cal.tilt.speed_code(tilt_rad_s) if tilt_rad_s else 1
        pan = (pan_rad_s > 0) - (pan_rad_s < 0)
        tilt = (tilt_rad_s > 0) - (tilt_rad_s < 0)
        self._transact(vc.pan_tilt_drive(self.cal.address, pan, tilt, vv, ww), want="ack")

    def command_zoom_velocity(self, direction: int) -> None:
        pkt = vc.zoom_variable(self.cal.address, direction, min(self.cal.zoom.speed_code, 7))
        self._transact(pkt, want="ack")

    def command_focal(self, focal_mm: float) -> None:
        self._check_focal(focal_mm)
        pkt = vc.zoom_direct(self.cal.address, self.cal.zoom.counts_from_focal(focal_mm))
        self.completed.pop(2, None)
        self._transact(pkt, want="ack")

    def home(self) -> None:
        self._transact(vc.pan_tilt_home(self.cal.address), want="ack")

    def read_position(self) -> HeadReading:
        t0 = self.clock()
        pan, tilt = vc.parse_pan_tilt_answer(
            self._transact(vc.pan_tilt_inquiry(self.cal.address), want="answer")
        )
        t1 = self.clock()
        zoom = vc.parse_zoom_answer(
            self._transact(vc.zoom_inquiry(self.cal.address), want="answer")
        )
        t2 = self.clock()
        pt_stamp, pt_rt = self._stamp(t0, t1, 5), t1 - t0
        return HeadReading(
            self.name,
            (
                AxisReading(self.name, "pan", pt_stamp, self.cal.pan.from_counts(pan), pt_rt),
                AxisReading(self.name, "tilt", pt_stamp, self.cal.tilt.from_counts(tilt), pt_rt),
                AxisReading(
                    self.name,
                    "focal",
                    0.5 * (t1 + t2),
                    self.cal.zoom.focal_from_counts(zoom),
                    t2 - t1,
                ),
            ),
        )


def open_serial_head(name: str, bus: SerialBus, cal: HeadCalibration, clock=None) -> PanTiltHead:
    """The driver for `cal.protocol` on `bus`."""
    if cal.protocol in ("pelco-d", "pelco-p"):
        return PelcoHead(name, bus, cal, clock)
    if cal.protocol == "visca":
        return ViscaSerialHead(name, bus, cal, clock)
    raise ValueError(f"{name}: {cal.protocol!r} is not a serial protocol (use hw.drivers.visca_ip)")
