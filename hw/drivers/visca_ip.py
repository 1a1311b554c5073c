"""A VISCA-over-IP PTZ head (UDP, port 52381 by default).

Each message carries a sequence number; the driver waits for replies with that number,
discards (and counts) replies to earlier messages, and on a timeout sends the same
message again with the same number (the camera answers a repeat without executing it
twice). Opening the head sends the control RESET (sequence numbers back to 0) and
IF_Clear. A control ERROR for an abnormal sequence number makes the driver RESET and try
again. Completions of motion commands arrive later with the command's number and are
recorded in `completed` (socket -> stamp).
"""

from __future__ import annotations

import math
import select
import socket
import threading
import time
from collections.abc import Callable

from hw.devices import AxisReading, DeviceCounters, HeadReading, PanTiltHead
from hw.drivers.speed_cap import visca_speed_codes
from hw.errors import CommandRejected, DeviceFault, DeviceTimeout
from hw.protocols import ProtocolError
from hw.protocols import visca as vc
from hw.protocols import visca_ip as vip
from hw.protocols.calibration import HeadCalibration


class ViscaIpHead(PanTiltHead):
    """The camera at `host`:`port`, calibrated by `cal` (protocol "visca-ip")."""

    def __init__(
        self,
        name: str,
        host: str,
        port: int,
        cal: HeadCalibration,
        clock: Callable | None = None,
        reset: bool = True,
    ):
        if cal.protocol != "visca-ip":
            raise ValueError(f"{name}: ViscaIpHead needs a visca-ip calibration")
        self.name = name
        self.cal = cal
        self.host, self.port = host, port
        self.clock = clock or time.monotonic
        self.counters = DeviceCounters()
        self.completed: dict[int, float] = {}
        self.sequence = 0
        self.lock = threading.Lock()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.connect((host, port))
        except OSError as exc:
            raise DeviceFault(name, f"cannot reach {host}:{port} ({exc})") from exc
        if reset:
            self.reset()
            self._transact(vip.COMMAND, vc.if_clear(1), want="completion")

    # --- messages -----------------------------------------------------------------------------

    def _recv(self, deadline: float) -> bytes | None:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return None
        r, _, _ = select.select([self.sock], [], [], remaining)
        if not r:
            return None
        try:
            return self.sock.recv(2048)
        except OSError:  # e.g. ICMP port unreachable: nobody listens there
            return None

    def drain(self) -> dict[int, float]:
        """Read what has arrived without sending anything: completions are recorded in
        `completed` (returned), anything else is counted as stale."""
        with self.lock:
            while True:
                r, _, _ = select.select([self.sock], [], [], 0)
                if not r:
                    return self.completed
                try:
                    data = self.sock.recv(2048)
                    msg = vip.decode(data)
                    reply = vc.decode_reply(msg.payload) if msg.kind == vip.REPLY else None
                except OSError:
                    return self.completed
                except ProtocolError:
                    self.counters.garbled += 1
                    continue
                if reply is not None and reply.kind == "completion":
                    self.completed[reply.socket] = self.clock()
                else:
                    self.counters.stale += 1

    def reset(self) -> None:
        """Control RESET: the camera's sequence number goes back to 0."""
        for attempt in range(self.cal.retries + 1):
            if attempt:
                self.counters.retries += 1
            with self.lock:
                self.sock.send(vip.encode(vip.CONTROL, self.sequence, vip.RESET))
                deadline = time.monotonic() + self.cal.timeout_s
                while True:
                    data = self._recv(deadline)
                    if data is None:
                        self.counters.timeouts += 1
                        break
                    try:
                        msg = vip.decode(data)
                    except ProtocolError:
                        self.counters.garbled += 1
                        continue
                    if msg.kind == vip.CONTROL_REPLY and msg.payload == vip.RESET_ACK:
                        self.sequence = 0
                        self.counters.last_ok_s = time.monotonic()
                        return
                    self.counters.stale += 1
        raise DeviceTimeout(self.name, f"no reply to RESET from {self.host}:{self.port}")

    def _transact(self, kind: int, payload: bytes, want: str) -> vc.Reply:
        """Send `payload` and return the first reply of kind `want` with our sequence
        number; the same number on every retransmit."""
        with self.lock:
            self.sequence = vip.next_sequence(self.sequence)
            seq = self.sequence
        datagram = vip.encode(kind, seq, payload)
        last = "no reply"
        got_garbled = False
        resets = 0
        need_reset = False
        attempt = 0
        while attempt <= self.cal.retries:
            if attempt:
                self.counters.retries += 1
            attempt += 1
            with self.lock:
                self.sock.send(datagram)
                deadline = time.monotonic() + self.cal.timeout_s
                while True:
                    data = self._recv(deadline)
                    if data is None:
                        self.counters.timeouts += 1
                        last = f"no reply within {self.cal.timeout_s * 1000:.0f} ms"
                        break
                    try:
                        msg = vip.decode(data)
                        reply = vc.decode_reply(msg.payload) if msg.kind == vip.REPLY else None
                    except ProtocolError as exc:
                        self.counters.garbled += 1
                        got_garbled = True
                        last = str(exc)
                        continue
                    if msg.kind == vip.CONTROL and msg.payload == vip.ERROR_SEQUENCE:
                        need_reset = True
                        break
                    if reply is None:
                        self.counters.stale += 1
                        continue
                    if reply.kind == "completion" and want != "completion":
                        self.completed[reply.socket] = self.clock()
                        continue
                    if msg.sequence != seq:
                        self.counters.stale += 1
                        continue
                    if reply.kind == "error":
                        self.counters.rejected += 1
                        err = CommandRejected if reply.code == 0x41 else DeviceFault
                        raise err(self.name, f"VISCA {reply.message} for {payload.hex(' ')}")
                    if reply.kind == want:
                        self.counters.last_ok_s = time.monotonic()
                        return reply
                    self.counters.stale += 1
            if need_reset:
                # the camera refused our sequence number: RESET once, then send anew
                if resets:
                    raise DeviceFault(self.name, "sequence number refused again after RESET")
                resets += 1
                need_reset = False
                attempt -= 1
                self.reset()
                with self.lock:
                    self.sequence = vip.next_sequence(self.sequence)
                    seq = self.sequence
                datagram = vip.encode(kind, seq, payload)
        msg_ = f"no valid reply to {payload.hex(' ')} after {attempt} tries ({last})"
        self.counters.last_error = msg_
        raise (DeviceFault if got_garbled else DeviceTimeout)(self.name, msg_)

    # --- PanTiltHead ----------------------------------------------------------------------------

    def _check(self, axis: str, value: float, lo: float, hi: float, unit: str) -> None:
        if not (math.isfinite(value) and lo - 1e-9 <= value <= hi + 1e-9):
            conv = math.degrees if unit == "deg" else float
            raise ValueError(
                f"{self.name}: {axis} {conv(value):.3f} {unit} is outside its limits "
                f"[{conv(lo):.3f}, {conv(hi):.3f}] {unit}"
            )

    def _speed_codes(self, speed_rad_s: float | None) -> tuple[int, int]:
        return visca_speed_codes(self.name, self.cal, speed_rad_s)

    def check_speed_cap(self, speed_rad_s: float) -> None:
        self._speed_codes(speed_rad_s)

    def command_position(self, pan_rad, tilt_rad, speed_rad_s=None) -> None:
        c = self.cal
        self._check("pan", pan_rad, c.pan.min_rad, c.pan.max_rad, "deg")
        self._check("tilt", tilt_rad, c.tilt.min_rad, c.tilt.max_rad, "deg")
        vv, ww = self._speed_codes(speed_rad_s)  # the fastest codes not above the cap
        pkt = vc.pan_tilt_absolute(1, c.pan.to_counts(pan_rad), c.tilt.to_counts(tilt_rad), vv, ww)
        self.completed.pop(1, None)
        self._transact(vip.COMMAND, pkt, want="ack")

    def command_velocity(self, pan_rad_s: float, tilt_rad_s: float) -> None:
        vv = self.cal.pan.speed_code(pan_rad_s) if pan_rad_s else 1
        ww = self.cal.tilt.speed_code(tilt_rad_s) if tilt_rad_s else 1
        pan = (pan_rad_s > 0) - (pan_rad_s < 0)
        tilt = (tilt_rad_s > 0) - (tilt_rad_s < 0)
        self._transact(vip.COMMAND, vc.pan_tilt_drive(1, pan, tilt, vv, ww), want="ack")

    def command_zoom_velocity(self, direction: int) -> None:
        pkt = vc.zoom_variable(1, direction, min(self.cal.zoom.speed_code, 7))
        self._transact(vip.COMMAND, pkt, want="ack")

    def command_focal(self, focal_mm: float) -> None:
        z = self.cal.zoom
        self._check("focal length", focal_mm, z.focal_min_mm, z.focal_max_mm, "mm")
        self.completed.pop(2, None)
        self._transact(vip.COMMAND, vc.zoom_direct(1, z.counts_from_focal(focal_mm)), want="ack")

    def read_position(self) -> HeadReading:
        c = self.cal
        t0 = self.clock()
        pan, tilt = vc.parse_pan_tilt_answer(
            self._transact(vip.INQUIRY, vc.pan_tilt_inquiry(1), want="answer")
        )
        t1 = self.clock()
        zoom = vc.parse_zoom_answer(self._transact(vip.INQUIRY, vc.zoom_inquiry(1), want="answer"))
        t2 = self.clock()
        s, rt = 0.5 * (t0 + t1), t1 - t0
        return HeadReading(
            self.name,
            (
                AxisReading(self.name, "pan", s, c.pan.from_counts(pan), rt),
                AxisReading(self.name, "tilt", s, c.tilt.from_counts(tilt), rt),
                AxisReading(
                    self.name, "focal", 0.5 * (t1 + t2), c.zoom.focal_from_counts(zoom), t2 - t1
                ),
            ),
        )

    def close(self) -> None:
        self.sock.close()
