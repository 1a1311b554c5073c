"""`chameleon emulate ptz` as a separate process, driven by clients written here from the
manuals' byte layouts (docs/hardware.md; Sony's VISCA-over-IP header), not with hw.protocols:
set an absolute position, query it back, get what was set once the head has arrived."""

import json
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import time
import tty
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


def start(*args):
    proc = subprocess.Popen(
        [sys.executable, "-m", "cli.main", "emulate", "ptz", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    r, _, _ = select.select([proc.stdout], [], [], 20.0)
    if not r:
        proc.kill()
        pytest.fail("emulator printed no ready line within 20 s")
    line = proc.stdout.readline()
    ready = json.loads(line)
    assert ready["ready"] is True
    return proc, ready


def ended(proc, sig) -> None:
    """Send `sig` and check the emulator exits 0 within 5 s (its stderr in the message)."""
    proc.send_signal(sig)
    try:
        rc = proc.wait(timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = proc.stderr.read() if proc.stderr else ""
    assert rc == 0, f"exit status {rc} after {sig!r}; stderr: {err}"


def stop(proc):
    ended(proc, signal.SIGTERM)


# --- Pelco-D, by hand ------------------------------------------------------------------------


def pelco_d(addr, cmd1, cmd2, d1, d2):
    body = [addr, cmd1, cmd2, d1, d2]
    return bytes([0xFF, *body, sum(body) % 256])  # checksum: bytes 2..6 mod 256


def exchange(fd, request, n, timeout_s=1.0):
    os.write(fd, request)
    out = b""
    deadline = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        r, _, _ = select.select([fd], [], [], 0.05)
        if r:
            out += os.read(fd, 64)
    return out


def test_pelco_d_client_sets_and_reads_back_absolute_pan_tilt():
    proc, ready = start("--protocol", "pelco-d", "--address", "1,2")
    try:
        assert ready["protocol"] == "pelco-d" and ready["device"].startswith("/dev/")
        fd = os.open(ready["device"], os.O_RDWR | os.O_NOCTTY)
        tty.setraw(fd)
        try:
            # 4B: pan 40.00 deg = 4000 = 0x0FA0; 4D: tilt 35000 = 0x88B8 (10 deg up, 36000 - x)
            assert exchange(fd, pelco_d(1, 0, 0x4B, 0x0F, 0xA0), 4) == bytes([0xFF, 1, 0, 1])
            assert exchange(fd, pelco_d(1, 0, 0x4D, 0x88, 0xB8), 4) == bytes([0xFF, 1, 0, 1])
            # head 2 on the same line, left 5.00 deg = 35500 = 0x8AAC
            assert exchange(fd, pelco_d(2, 0, 0x4B, 0x8A, 0xAC), 4) == bytes([0xFF, 2, 0, 2])
            deadline = time.monotonic() + 3.0
            seen = []
            while time.monotonic() < deadline:
                pan = exchange(fd, pelco_d(1, 0, 0x51, 0, 0), 7)
                tilt = exchange(fd, pelco_d(1, 0, 0x53, 0, 0), 7)
                pan2 = exchange(fd, pelco_d(2, 0, 0x51, 0, 0), 7)
                for reply, op in ((pan, 0x59), (tilt, 0x5B), (pan2, 0x59)):
                    assert len(reply) == 7 and reply[0] == 0xFF and reply[3] == op
                    assert reply[6] == sum(reply[1:6]) % 256
                seen.append((pan[4] << 8 | pan[5], tilt[4] << 8 | tilt[5], pan2[4] << 8 | pan2[5]))
                if seen[-1] == (4000, 35000, 35500):
                    break
                time.sleep(0.05)
            assert seen[-1] == (4000, 35000, 35500), seen[-3:]
            assert len(seen) > 2  # it moved there; it was not there at once
            # a move right at speed 0x20 for 0.3 s, then stop: pan grows
            exchange(fd, pelco_d(1, 0, 0x02, 0x20, 0x00), 4)
            time.sleep(0.3)
            exchange(fd, pelco_d(1, 0, 0x00, 0x00, 0x00), 4)
            time.sleep(0.2)
            pan = exchange(fd, pelco_d(1, 0, 0x51, 0, 0), 7)
            assert (pan[4] << 8 | pan[5]) > 4000 + 500
            # a frame with a bad checksum gets no answer
            bad = bytearray(pelco_d(1, 0, 0x51, 0, 0))
            bad[6] ^= 1
            assert exchange(fd, bytes(bad), 7, timeout_s=0.3) == b""
        finally:
            os.close(fd)
    finally:
        stop(proc)


# --- VISCA over IP, by hand --------------------------------------------------------------------


def nib(v):
    v &= 0xFFFF
    return bytes([(v >> 12) & 15, (v >> 8) & 15, (v >> 4) & 15, v & 15])


class Client:
    def __init__(self, port):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(("127.0.0.1", port))
        self.seq = 0

    def send(self, kind, payload):
        self.seq += 1
        # header: payload type (2), payload length (2), sequence number (4), big-endian
        self.sock.send(struct.pack(">HHI", kind, len(payload), self.seq) + payload)
        return self.seq

    def recv(self, timeout_s=1.0):
        r, _, _ = select.select([self.sock], [], [], timeout_s)
        if not r:
            return None
        data = self.sock.recv(256)
        kind, length, seq = struct.unpack(">HHI", data[:8])
        assert length == len(data) - 8
        return kind, seq, data[8:]


def test_visca_ip_client_absolute_pan_tilt_zoom_and_inquiries():
    proc, ready = start("--protocol", "visca-ip", "--port", "0")
    try:
        assert ready["protocol"] == "visca-ip" and ready["address"] == "127.0.0.1"
        c = Client(ready["port"])
        c.sock.send(struct.pack(">HHI", 0x0200, 1, 0) + b"\x01")  # control RESET
        assert c.recv() == (0x0201, 0, b"\x01")
        c.seq = 0
        # absolute: 81 01 06 02 VV WW 0Y0Y0Y0Y 0Z0Z0Z0Z FF, pan 0x0200, tilt -256 (0xFF00)
        seq = c.send(0x0100, bytes([0x81, 1, 6, 2, 0x18, 0x14]) + nib(0x200) + nib(-256) + b"\xff")
        assert c.recv() == (0x0111, seq, bytes([0x90, 0x41, 0xFF]))  # ACK, socket 1
        t0 = time.monotonic()
        done = c.recv(timeout_s=3.0)
        assert done == (0x0111, seq, bytes([0x90, 0x51, 0xFF]))  # completion on arrival
        assert time.monotonic() - t0 > 0.05  # 512 counts = 35.6 deg: not instantaneous
        seq = c.send(0x0110, bytes([0x81, 0x09, 0x06, 0x12, 0xFF]))
        assert c.recv() == (0x0111, seq, bytes([0x90, 0x50]) + nib(0x200) + nib(-256) + b"\xff")
        # zoom direct 81 01 04 47 0p 0q 0r 0s FF, then the zoom inquiry 81 09 04 47 FF
        seq = c.send(0x0100, bytes([0x81, 1, 4, 0x47]) + nib(0x1234) + b"\xff")
        assert c.recv() == (0x0111, seq, bytes([0x90, 0x42, 0xFF]))  # ACK, socket 2
        assert c.recv(timeout_s=4.0) == (0x0111, seq, bytes([0x90, 0x52, 0xFF]))
        seq = c.send(0x0110, bytes([0x81, 0x09, 0x04, 0x47, 0xFF]))
        assert c.recv() == (0x0111, seq, bytes([0x90, 0x50]) + nib(0x1234) + b"\xff")
        # a retransmit with the same sequence number is answered again, not re-executed
        c.sock.send(struct.pack(">HHI", 0x0110, 5, seq) + bytes([0x81, 0x09, 0x04, 0x47, 0xFF]))
        assert c.recv() == (0x0111, seq, bytes([0x90, 0x50]) + nib(0x1234) + b"\xff")
        # a syntax error
        seq = c.send(0x0100, bytes([0x81, 0x01, 0x7E, 0x7E, 0xFF]))
        assert c.recv() == (0x0111, seq, bytes([0x90, 0x60, 0x02, 0xFF]))
    finally:
        stop(proc)


def test_emulate_refuses_bad_flags():
    for args in (
        ["--protocol", "pelco-d", "--port", "5000"],
        ["--protocol", "visca-ip", "--bind", "nope"],
    ):
        out = subprocess.run(
            [sys.executable, "-m", "cli.main", "emulate", "ptz", *args],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=20,
        )
        assert out.returncode == 2, out.stderr
        assert "error" in out.stderr


def test_sigint_also_ends_it_cleanly():
    proc, ready = start("--protocol", "visca", "--wire-baud", "0")
    assert os.path.exists(ready["device"])
    ended(proc, signal.SIGINT)


def test_visca_serial_client_absolute_and_inquiry():
    proc, ready = start("--protocol", "visca")
    try:
        fd = os.open(ready["device"], os.O_RDWR | os.O_NOCTTY)
        tty.setraw(fd)
        try:
            # address set (broadcast 88 30 01 FF) -> 88 30 02 FF: one camera on the chain
            assert exchange(fd, bytes([0x88, 0x30, 0x01, 0xFF]), 4) == bytes([0x88, 0x30, 2, 0xFF])
            # IF_Clear 81 01 00 01 FF -> completion 90 50 FF
            assert exchange(fd, bytes([0x81, 0x01, 0x00, 0x01, 0xFF]), 3) == bytes(
                [0x90, 0x50, 0xFF]
            )
            # absolute pan -300, tilt +100 at speeds 0x10 / 0x10 -> ACK now, completion later
            pkt = bytes([0x81, 1, 6, 2, 0x10, 0x10]) + nib(-300) + nib(100) + b"\xff"
            assert exchange(fd, pkt, 3) == bytes([0x90, 0x41, 0xFF])
            done = exchange(fd, b"", 3, timeout_s=3.0)
            assert done == bytes([0x90, 0x51, 0xFF])
            reply = exchange(fd, bytes([0x81, 0x09, 0x06, 0x12, 0xFF]), 11)
            assert reply == bytes([0x90, 0x50]) + nib(-300) + nib(100) + b"\xff"
        finally:
            os.close(fd)
    finally:
        stop(proc)


def test_the_head_moves_with_the_rig_specs_trapezoidal_profile(tmp_path):
    slow = tmp_path / "slow.toml"
    slow.write_text("[actuators.pan]\nmax_speed_deg_s = 10.0\nmax_accel_deg_s2 = 50.0\n")
    proc, ready = start("--protocol", "visca-ip", "--port", "0", "--rig", str(slow))
    try:
        c = Client(ready["port"])
        # pan 144 counts = 10 deg at 14.4 counts/deg, full speed code (capped by the spec)
        seq = c.send(0x0100, bytes([0x81, 1, 6, 2, 0x18, 0x14]) + nib(144) + nib(0) + b"\xff")
        t0 = time.monotonic()
        assert c.recv() == (0x0111, seq, bytes([0x90, 0x41, 0xFF]))
        assert c.recv(timeout_s=3.0) == (0x0111, seq, bytes([0x90, 0x51, 0xFF]))
        took = time.monotonic() - t0
        # trapezoid by hand: d/v + v/a = 10/10 + 10/50 = 1.2 s; the emulator checks for
        # arrival every 5 ms and a loaded 2-core machine adds scheduling delay: +0.15 s
        assert 1.2 - 0.01 <= took <= 1.2 + 0.15, took
    finally:
        stop(proc)
