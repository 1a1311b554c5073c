"""The closed loop through emulated devices: figures, printed as one JSON document.

Each trial starts `chameleon emulate rig` as a process, runs `chameleon mission
--rig-config --truth` against it as another process (the mission's errors against the
emulator's truth, the driver's frame-stamp error, the joint-reading age at exposure), then
opens the same rig config here through the real drivers and measures:

- command-to-motion: `rig.command()` called -> the emulated head executes the move (the
  emulator's command log, truth/commands.jsonl, same monotonic clock), and -> the first
  joint reading that shows the move;
- frames per second through the HTTP cameras (`rig.frame()` in a loop, per camera), the
  frames dropped, and the joint-reading age at mid-exposure of those frames (heads still).

    python benchmarks/bench_emulated_rig.py [--trials 1] [--fps 15] [--frames 10]
        [--ptz pelco-d|visca-ip] [--wire-baud 9600] [--poll-hz 10]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def start_emulator(
    directory: Path, fps: float, ptz: str, extra: tuple = (), timeout_s: float = 120.0
):
    """(process, ready dict) of `chameleon emulate rig` writing to `directory`."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "cli.main", "emulate", "rig", "--dir", str(directory)]
    cmd += ["--fps", str(fps), "--ptz", ptz, *extra]
    directory.mkdir(parents=True, exist_ok=True)
    with open(directory.parent / "emulator.stderr", "w") as err:  # a file: a pipe could fill
        proc = subprocess.Popen(
            cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=err, text=True
        )
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        r, _, _ = select.select([proc.stdout], [], [], 0.5)
        if r:
            line = proc.stdout.readline()
            if line.startswith("{"):
                return proc, json.loads(line)
        if proc.poll() is not None:
            tail = (directory.parent / "emulator.stderr").read_text()[-2000:]
            raise RuntimeError(f"emulate rig exited {proc.returncode}: {tail}")
    proc.kill()
    raise RuntimeError(f"emulate rig not ready within {timeout_s:g} s")


def stop_emulator(proc) -> int:
    proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def run_mission(
    rig_toml: str, truth_dir: Path, out: Path, frames: int, extra=(), timeout_s=300
) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "cli.main", "mission", "--rig-config", rig_toml]
    cmd += ["--truth", str(truth_dir), "--frames", str(frames), "--out", str(out), *extra]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout_s)
    wall = time.perf_counter() - t0
    doc = json.loads((out / "mission.json").read_text()) if (out / "mission.json").exists() else {}
    return {"rc": p.returncode, "wall_s": wall, "doc": doc, "stderr": p.stderr[-2000:]}


def _stats(v) -> dict | None:
    if len(v) == 0:
        return None
    a = np.asarray(v, float)
    return {
        "n": int(a.size),
        "mean": round(float(a.mean()), 6),
        "median": round(float(np.median(a)), 6),
        "p95": round(float(np.percentile(a, 95)), 6),
        "max": round(float(a.max()), 6),
    }


def device_figures(rig_toml: str, truth_dir: Path, seconds: float = 3.0) -> dict:
    from cli.mission_rig import open_hardware, wait_ready

    rig = open_hardware(rig_toml)
    try:
        wait_ready(rig, 20.0)
        # frames per second through the HTTP cameras, heads still
        got = {"left": [], "right": []}
        dropped = {"left": 0, "right": 0}
        ages = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for c in got:
                f = rig.frame(c, timeout_s=2.0)
                got[c].append(f.stamp_s)
                dropped[c] += f.dropped
                ages.append(f.joints_age_s)
        fps = {
            c: (len(s) - 1) / (s[-1] - s[0]) if len(s) > 1 and s[-1] > s[0] else 0.0
            for c, s in got.items()
        }
        # command to motion: the left pan and the neck, alternately +-3 deg
        sent = []
        for k in range(8):
            role = "left" if k % 2 == 0 else "neck"
            joint = "left_pan_rad" if role == "left" else "neck_pan_rad"
            goal = math.radians(3.0 if (k // 2) % 2 == 0 else -3.0)
            before = rig.readings().latest()[joint].value
            t0 = time.monotonic()
            rig.command({joint: goal})
            t1 = time.monotonic()
            seen = None
            while time.monotonic() - t0 < 3.0:
                r = rig.readings().latest()[joint]
                if abs(r.value - before) > math.radians(0.5) and r.stamp_s > t0:
                    seen = time.monotonic() - t0
                    break
                time.sleep(0.002)
            sent.append((role, t0, t1 - t0, seen))
            rig.wait_settled(timeout_s=5.0)
        rig.command({"left_pan_rad": 0.0, "neck_pan_rad": 0.0})
        rig.wait_settled(timeout_s=5.0)
    finally:
        rig.safe_stop()
        rig.close()
    log = [json.loads(x) for x in (truth_dir / "truth" / "commands.jsonl").read_text().splitlines()]
    to_motion, to_reading, call = [], [], []
    for role, t0, dt_call, seen in sent:
        ex = [e["t_s"] for e in log if e["head"] == role and e["axis"] == "pan" and e["t_s"] >= t0]
        if ex:
            to_motion.append(min(ex) - t0)
        call.append(dt_call)
        if seen is not None:
            to_reading.append(seen)
    return {
        "camera_fps": {c: round(v, 3) for c, v in fps.items()},
        "frames": {c: len(s) for c, s in got.items()},
        "dropped": dropped,
        "joints_age_at_exposure_still_s": _stats(ages),
        "command_to_motion_s": _stats(to_motion),
        "command_call_s": _stats(call),
        "command_to_reading_s": _stats(to_reading),
    }


def _per_frame_medians(rows: list[dict]) -> dict:
    """Median over the tracked frames (and eyes) of each per-frame error: robust to the
    few frames a busy machine stalls."""
    out = {}
    for key in ("refined_px", "filter_px", "gaze_deg", "centring_px"):
        v = [r[f"{s}_{key}"] for r in rows for s in ("left", "right") if f"{s}_{key}" in r]
        out[key] = round(float(np.median(v)), 6) if v else None
    w = [r["world_m"] for r in rows if "world_m" in r]
    out["world_m"] = round(float(np.median(w)), 6) if w else None
    return out


def trial(
    base: Path,
    fps: float,
    frames: int,
    ptz: str,
    extra: tuple = (),
    mission_args: tuple = (),
    device_s: float = 3.0,
) -> dict:
    emu_dir = base / "emu"
    t0 = time.perf_counter()
    proc, ready = start_emulator(emu_dir, fps, ptz, extra)
    startup = time.perf_counter() - t0
    try:
        m = run_mission(ready["rig_config"], emu_dir, base / "mission", frames, mission_args)
        dev = device_figures(ready["rig_config"], emu_dir, device_s)
    finally:
        rc = stop_emulator(proc)
    doc = m["doc"]
    ev = doc.get("evaluation") or {}
    tr = ev.get("tracking") or {}
    phases = (doc.get("mission") or {}).get("phases") or []
    track_s = [p["end_s"] - p["start_s"] for p in phases if p["phase"] == "TRACK"]
    return {
        "emulator_startup_s": round(startup, 3),
        "emulator_rc": rc,
        "mission_rc": m["rc"],
        "mission_wall_s": round(m["wall_s"], 3),
        "outcome": doc.get("outcome"),
        "message": doc.get("message"),
        "tracking_fps": round(tr.get("frames", 0) / sum(track_s), 3) if track_s else None,
        "detection": ev.get("detection"),
        "alignment_body_error_deg": (ev.get("alignment") or {}).get("body_error_deg"),
        "tracking": {k: v for k, v in tr.items() if k != "per_frame"},
        "tracking_median": _per_frame_medians(tr.get("per_frame") or []),
        "stamp_match": (doc.get("truth") or {}).get("match"),
        "mission_joints_age_s": (doc.get("rig") or {}).get("joints_age_s"),
        "devices": dev,
        "stderr_tail": m["stderr"][-400:] if m["rc"] not in (0, 1) else "",
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=1)
    ap.add_argument("--fps", type=float, default=15.0)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--ptz", default="pelco-d", choices=["pelco-d", "visca-ip"])
    ap.add_argument("--wire-baud", type=int, default=9600, help="the heads' serial line")
    ap.add_argument("--poll-hz", type=float, default=10.0, help="head polls per second")
    ap.add_argument(
        "--quick",
        action="store_true",
        help="seconds: 1 trial, a 40 deg scan, 3 tracked frames, 0.5 s of device figures",
    )
    args = ap.parse_args(argv)
    mission_args, device_s = (), 3.0
    if args.quick:
        args.trials, args.frames = 1, 3
        mission_args, device_s = ("--roi-deg", "40x24"), 0.5
    extra = ("--wire-baud", str(args.wire_baud), "--poll-hz", str(args.poll_hz))
    out = []
    with tempfile.TemporaryDirectory(prefix="bench_emulated_rig_") as tmp:
        for k in range(args.trials):
            d = Path(tmp) / f"t{k}"
            d.mkdir()
            out.append(trial(d, args.fps, args.frames, args.ptz, extra, mission_args, device_s))
            print(json.dumps({"trial": k, **out[-1]}), file=sys.stderr, flush=True)
    doc = {
        "benchmark": "emulated_rig",
        "fps": args.fps,
        "ptz": args.ptz,
        "wire_baud": args.wire_baud,
        "poll_hz": args.poll_hz,
        "frames": args.frames,
        "cpu_count": os.cpu_count(),
        "load_avg_1m": round(os.getloadavg()[0], 2),
        "trials": out,
    }
    print(json.dumps(doc, indent=1, allow_nan=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
