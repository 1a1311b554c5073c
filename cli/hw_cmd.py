"""`chameleon hw check`: is every device of a rig config there and doing what it is told?

Each head moves each axis a little and back and reads it back; the neck its pan; each
camera gives a frame; the base answers (and, with --move-base, creeps forward and back).
The round trips are timed. One line per device says ok or what is wrong. Then, when every
device is ok and the config is a whole rig (both heads and cameras), the rig conformance
checks (hw.conformance.check_rig: the Rig interface's rules, docs/rig-conformance.md) run
on its HardwareRig, one line per check (--devices-only skips them). --json prints the
report as JSON. Exit 0: all ok; 1: a device or a rig check failed; 2: a bad config.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

from cli.main import CliError
from cli.sim_options import HelpFormatter


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "hw",
        help="hardware: check the devices of a rig config",
        description="Hardware tools for a rig described by a TOML rig config (see README).",
    )
    sp = p.add_subparsers(dest="hw_command", metavar="COMMAND")
    sp.required = True
    c = sp.add_parser(
        "check",
        help="move each axis a little, read it back, grab a frame per camera, time it all",
        formatter_class=HelpFormatter,
    )
    c.add_argument("--rig-config", required=True, help="the rig's TOML config")
    c.add_argument(
        "--move-deg", type=float, default=2.0, help="test move of each axis (0.1..20 deg)"
    )
    c.add_argument(
        "--timeout-s", type=float, default=5.0, help="per move and per frame (at most 600 s)"
    )
    c.add_argument("--no-cameras", action="store_true", help="check heads and base only")
    c.add_argument(
        "--devices-only",
        action="store_true",
        help="skip the rig conformance checks (docs/rig-conformance.md) after the devices",
    )
    c.add_argument("--move-base", action="store_true", help="creep the base 2 cm forward and back")
    c.add_argument("--json", action="store_true", help="print the report as JSON")
    c.set_defaults(func=run_check)


def _ms(s: float) -> float:
    return round(s * 1000.0, 3)


def _move_axis(head, home, axis: str, delta_rad: float, timeout_s: float, tol_rad: float):
    """Move `axis` by `delta_rad` from `home` (pan, tilt), read it back, return home."""
    pan, tilt = home
    lim = getattr(head.cal, axis)
    start = pan if axis == "pan" else tilt
    target = start + delta_rad if start + delta_rad <= lim.max_rad else start - delta_rad
    goal = (target, tilt) if axis == "pan" else (pan, target)
    t0 = time.monotonic()
    head.command_position(*goal)
    reached = None
    last = start
    while time.monotonic() - t0 < timeout_s:
        r = head.read_position()
        last = r.value(axis)
        if abs(last - target) <= tol_rad:
            reached = time.monotonic() - t0
            break
    head.command_position(pan, tilt)  # back, and wait for it before the next axis moves
    t1 = time.monotonic()
    while time.monotonic() - t1 < timeout_s:
        if abs(head.read_position().value(axis) - start) <= tol_rad:
            break
    out = {
        "moved_deg": round(math.degrees(last - start), 4),
        "error_deg": round(math.degrees(last - target), 4),
    }
    if reached is None:
        out["problem"] = (
            f"{axis} did not reach {math.degrees(target):.2f} deg within {timeout_s:g} s "
            f"(read {math.degrees(last):.2f} deg)"
        )
    else:
        out["move_s"] = round(reached, 3)
    return out


def _check_head(head, axes: tuple[str, ...], zoom: bool, args) -> dict:
    rep: dict = {"device": head.name, "ok": True, "message": "ok"}
    problems = []
    try:
        t0 = time.monotonic()
        r = head.read_position()
        rep["query_ms"] = _ms(time.monotonic() - t0)
        rep["pan_deg"] = round(math.degrees(r.pan_rad), 3)
        rep["tilt_deg"] = round(math.degrees(r.tilt_rad), 3)
        if r.focal_mm is not None:
            rep["focal_mm"] = round(r.focal_mm, 3)
        # tolerance: two counts of the head's finest axis, at least 0.05 deg
        cal = head.cal
        for axis in axes:
            a = getattr(cal, axis)
            tol = max(math.radians(0.05), 2 * math.radians(1.0 / a.counts_per_deg))
            home = (r.pan_rad, r.tilt_rad)
            res = _move_axis(head, home, axis, math.radians(args.move_deg), args.timeout_s, tol)
            rep[axis] = res
            if "problem" in res:
                problems.append(res["problem"])
        if zoom:  # the head's lens: one step along the zoom and back
            z = cal.zoom
            f0 = r.focal_mm
            step = 0.1 * (z.focal_max_mm - z.focal_min_mm)
            f1 = f0 + step if f0 + step <= z.focal_max_mm else f0 - step
            t0 = time.monotonic()
            head.command_focal(f1)
            got = None
            while time.monotonic() - t0 < args.timeout_s:
                f = head.read_position().focal_mm
                if abs(f - f1) <= max(0.02, step * 0.01):
                    got = time.monotonic() - t0
                    break
            head.command_focal(f0)
            rep["zoom"] = {"to_mm": round(f1, 3), "move_s": None if got is None else round(got, 3)}
            if got is None:
                problems.append(f"zoom did not reach {f1:.2f} mm within {args.timeout_s:g} s")
        rep["errors"] = head.counters.errors
    except Exception as exc:  # report it, go on with the other devices
        problems.append(f"{type(exc).__name__}: {exc}")
    if problems:
        rep["ok"], rep["message"] = False, "; ".join(problems)
    return rep


def _check_camera(side: str, cam, args) -> dict:
    rep: dict = {"device": cam.name, "ok": True, "message": "ok"}
    try:
        t0 = time.monotonic()
        f = cam.read(timeout_s=args.timeout_s)
        rep["first_frame_s"] = round(time.monotonic() - t0, 3)
        g = cam.read(timeout_s=args.timeout_s)
        rep["size"] = f"{g.image.shape[1]}x{g.image.shape[0]}"
        rep["frame_interval_ms"] = _ms(g.stamp_s - f.stamp_s)
        rep["stamp_age_ms"] = _ms(time.monotonic() - g.stamp_s)
        rep["stamp_source"] = g.stamp_source
    except Exception as exc:
        rep["ok"], rep["message"] = False, f"{type(exc).__name__}: {exc}"
    return rep


def _check_base(base, args) -> dict:
    rep: dict = {"device": base.name, "ok": True, "message": "ok"}
    try:
        t0 = time.monotonic()
        o = base.read_odometry()
        rep["odometry_ms"] = _ms(time.monotonic() - t0)
        base.stop()
        if args.move_base:
            x0 = o.x_m
            for v in (0.05, -0.05):
                t0 = time.monotonic()
                while time.monotonic() - t0 < 0.4:
                    base.drive(v, 0.0)
                    time.sleep(0.05)
                base.stop()
                if v > 0:
                    rep["forward_m"] = round(base.read_odometry().x_m - x0, 4)
            if not rep["forward_m"] > 0.005:
                rep["ok"], rep["message"] = False, "the encoders did not count a forward creep"
        rep["errors"] = base.counters.errors
    except Exception as exc:
        rep["ok"], rep["message"] = False, f"{type(exc).__name__}: {exc}"
    return rep


def run_check(args: argparse.Namespace) -> int:
    from hw.hardware_rig import RigConfigError, load_rig_config, open_devices

    # a move below the read-back tolerance (0.05 deg at least) would pass without moving
    if not (math.isfinite(args.move_deg) and 0.1 <= args.move_deg <= 20):
        raise CliError(f"--move-deg must be 0.1..20 degrees, got {args.move_deg}")
    if not (math.isfinite(args.timeout_s) and 0 < args.timeout_s <= 600):
        raise CliError(f"--timeout-s must be a number of seconds in (0, 600], got {args.timeout_s}")
    try:
        config = load_rig_config(args.rig_config)
    except (RigConfigError, ValueError) as exc:
        raise CliError(str(exc)) from exc
    reports = []
    try:
        devs = open_devices(config, cameras=not args.no_cameras)
    except Exception as exc:
        name = getattr(exc, "device", "rig")
        reports.append({"device": name, "ok": False, "message": f"cannot open: {exc}"})
        devs = None
    if devs is not None:
        try:
            for side, head in devs.heads.items():
                zoom = config.lenses.get(side, {}).get("driver") == "head"
                reports.append(_check_head(head, ("pan", "tilt"), zoom, args))
            if devs.neck is not None:
                reports.append(_check_head(devs.neck, ("pan",), False, args))
            for side, cam in devs.cameras.items():
                reports.append(_check_camera(side, cam, args))
            if devs.base is not None:
                reports.append(_check_base(devs.base, args))
        finally:
            devs.close()
    ok = all(r["ok"] for r in reports) and bool(reports)
    if not args.json:
        for r in reports:
            extra = {k: v for k, v in r.items() if k not in ("device", "ok", "message")}
            status = "ok" if r["ok"] else f"FAILED: {r['message']}"
            print(f"{r['device']:12s} {status}  {json.dumps(extra, allow_nan=False)}")
    checks, note = _rig_checks(config, args, ok)
    ok = ok and all(c["status"] != "fail" for c in checks)
    if args.json:
        doc = {"ok": ok, "devices": reports, "rig_checks": checks}
        if note:
            doc["rig_checks_skipped"] = note
        print(json.dumps(doc, indent=1, allow_nan=False))
    elif note:
        print(f"rig checks skipped: {note}")
    if not reports:
        print("chameleon hw check: the config lists no devices", file=sys.stderr)
    return 0 if ok else 1


def _rig_checks(config, args: argparse.Namespace, devices_ok: bool) -> tuple[list[dict], str]:
    """The rig conformance checks on the config's HardwareRig: (results, why skipped)."""
    if args.devices_only:
        return [], "--devices-only"
    if args.no_cameras:
        return [], "--no-cameras (the rig checks need frames)"
    if not devices_ok:
        return [], "a device failed: fix it first"
    from hw.conformance import CheckSkipped, check_rig_config

    def show(r) -> None:
        if not args.json:
            print(f"rig check {r.name:24s} {r.status.upper() if r.status == 'fail' else r.status}"
                  f"  {r.message}")  # fmt: skip

    try:
        results = check_rig_config(config, ready_timeout_s=args.timeout_s, on_result=show)
    except CheckSkipped as exc:
        return [], str(exc)
    except Exception as exc:  # the rig would not open: a failed check, named
        return [
            {"check": "open_rig", "status": "fail", "message": f"{type(exc).__name__}: {exc}"}
        ], ""
    return [r.as_dict() for r in results], ""
