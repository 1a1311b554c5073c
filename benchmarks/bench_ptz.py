"""PTZ drivers through the emulated heads: query round trips, command-to-motion latency,
joint-reading age and stamp error. Prints JSON.

Run: .venv/bin/python benchmarks/bench_ptz.py [--seconds S]

Per protocol (Pelco-D and VISCA on a pty with 9600-baud wire delays, VISCA over IP on
loopback UDP):
  query_ms            one position query's exchange (median, p95)
  command_to_motion_ms  from the driver's command call to the emulated head starting to
                      move (the head's own clock: same process, same monotonic clock)
  command_to_reading_ms from the command to the first polled reading that shows motion
                      (> 0.05 deg), polling at --rate-hz: what control code sees
  reading_age_ms      age of the newest polled reading at random instants (mean, max)
  stamp_error_ms      |reading - truth at its stamp| / speed during a 30 deg/s sweep: how
                      far off in time the mid-exchange stamp is (mean, max)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from hw.devices import HeadPoller  # noqa: E402
from hw.drivers.ptz_serial import open_serial_head  # noqa: E402
from hw.drivers.serial_bus import SerialBus  # noqa: E402
from hw.drivers.visca_ip import ViscaIpHead  # noqa: E402
from hw.protocols.calibration import HeadCalibration  # noqa: E402
from synth.emulators.ptz import SerialPtzEmulator, ViscaIpEmulator  # noqa: E402


def _q(xs: list[float], p: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(p * len(xs)))]


def bench(protocol: str, seconds: float, rate_hz: float, seed: int, moves: int = 6) -> dict:
    """The figures of one protocol (module docstring); `moves` command-to-motion trials."""
    rng = random.Random(seed)
    if protocol == "visca-ip":
        emu = ViscaIpEmulator(port=0)
        head = ViscaIpHead(
            "bench_head", emu.address, emu.port, HeadCalibration.from_table({"model": protocol})
        )
        ehead = emu.head
        bus = None
    else:
        emu = SerialPtzEmulator(protocol, wire_baud=9600)
        bus = SerialBus(emu.device, 9600)
        cal = HeadCalibration.from_table({"model": protocol})
        head = open_serial_head("bench_head", bus, cal)
        if protocol == "visca":
            head.initialize()
        ehead = emu.heads[cal.address]
    try:
        rts = []
        for _ in range(20):
            rts.extend(s.round_trip_s * 1000 for s in head.read_position().samples)
        # command to motion, 10 times
        c2m, c2r = [], []
        for i in range(moves):
            readings = []
            poller = HeadPoller([head], readings.append, rate_hz=rate_hz).start()
            time.sleep(0.3)
            p0 = readings[-1].pan_rad
            sign = 1 if i % 2 == 0 else -1
            t_cmd = time.monotonic()
            head.command_velocity(sign * math.radians(30.0), 0.0)
            c2m.append((ehead.last_command_s - t_cmd) * 1000)
            deadline = time.monotonic() + 2.0
            seen = None
            while seen is None and time.monotonic() < deadline:
                for r in list(readings):
                    if r.stamp_s > t_cmd and abs(r.pan_rad - p0) > math.radians(0.05):
                        seen = time.monotonic()
                        break
                time.sleep(0.001)
            poller.stop()
            head.stop()
            if seen is not None:
                c2r.append((seen - t_cmd) * 1000)
            time.sleep(0.2)
        # reading age and stamp error during a steady sweep
        head.command_position(math.radians(-60.0), 0.0)
        time.sleep(1.0)
        readings = []
        poller = HeadPoller([head], readings.append, rate_hz=rate_hz).start()
        head.command_velocity(math.radians(30.0), 0.0)
        time.sleep(0.5)  # past the ramp
        t_end = time.monotonic() + seconds
        ages = []
        while time.monotonic() < t_end:
            time.sleep(rng.uniform(0.0, 0.05))
            if readings:
                ages.append((time.monotonic() - readings[-1].stamp_s) * 1000)
        poller.stop()
        sweep = ehead.axes["pan"].profile  # the sweep's motion profile, before the stop
        head.stop()
        errs = []
        for r in readings:
            s = next(x for x in r.samples if x.axis == "pan")
            p_true, v_true = sweep.at(s.stamp_s - ehead.t0)
            if abs(v_true) > 0.9 * math.radians(30.0):  # cruising, not ramping
                errs.append(abs(s.value - p_true) / abs(v_true) * 1000)
        return {
            "query_ms": {"median": statistics.median(rts), "p95": _q(rts, 0.95)},
            "command_to_motion_ms": {"median": statistics.median(c2m), "max": max(c2m)},
            "command_to_reading_ms": {
                "median": statistics.median(c2r) if c2r else None,
                "max": max(c2r) if c2r else None,
            },
            "reading_age_ms": {"mean": statistics.fmean(ages), "max": max(ages)},
            "stamp_error_ms": {
                "mean": statistics.fmean(errs) if errs else None,
                "max": max(errs) if errs else None,
                "readings": len(errs),
            },
            "poll_rate_hz": rate_hz,
            "errors": head.counters.errors,
        }
    finally:
        head.close()
        if bus is not None:
            bus.close()
        emu.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="sweep length for ages")
    ap.add_argument("--rate-hz", type=float, default=5.0, help="position poll rate")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--protocols", default="pelco-d,visca,visca-ip")
    ap.add_argument(
        "--quick", action="store_true", help="seconds: Pelco-D and VISCA/IP, 2 moves, 0.3 s"
    )
    args = ap.parse_args()
    moves = 6
    if args.quick:
        args.seconds, args.protocols, moves = 0.3, "pelco-d,visca-ip", 2
    out = {
        p: bench(p, args.seconds, args.rate_hz, args.seed, moves) for p in args.protocols.split(",")
    }
    print(json.dumps(out, indent=1, allow_nan=False))


if __name__ == "__main__":
    main()
