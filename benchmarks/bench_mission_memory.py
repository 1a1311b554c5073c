"""Peak resident memory of a mission against its frame count: it should not grow with
the frames beyond the mission's log itself.

    python benchmarks/bench_mission_memory.py [--frames 1000,20000] [--quick]

Each run is `chameleon mission --scene flat --realism ideal --frames N` (320x240) in a
fresh process, whose peak resident set size the kernel reports when it ends (`ru_maxrss`
from `os.wait4`, KiB on Linux). Beside it: the size of the mission.json it wrote (the log
as JSON, a proxy for the log in memory), rig and wall seconds. Prints one JSON document:

    {"mission_memory": {"runs": [{"frames", "peak_rss_mib", "mission_json_mib", ...}],
                        "growth_kib_per_frame": ., "log_kib_per_frame": .}}

`growth_kib_per_frame` is (peak RSS of the longest run - of the shortest) / (frames
between them); `log_kib_per_frame` the same for mission.json's size. 20,000 frames at
320x240 take many minutes on a loaded 2-core machine; --quick (10 and 50 frames) takes
seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def one_run(frames: int, out: Path) -> dict:
    """One mission of `frames` tracked frames in its own process: its peak RSS and log."""
    cmd = [sys.executable, "-m", "cli.main", "mission", "--scene", "flat", "--realism", "ideal",
           "--frames", str(frames), "--no-progress", "--out", str(out)]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    err = proc.stderr.read().decode(errors="replace")
    _, status, usage = os.wait4(proc.pid, 0)  # this child's own peak, not all children's
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    doc = json.loads((out / "mission.json").read_text()) if (out / "mission.json").is_file() else {}
    return {
        "frames": frames,
        "rc": proc.returncode,
        "outcome": doc.get("outcome"),
        "tracked": len((doc.get("mission") or {}).get("track") or []),
        "peak_rss_mib": round(usage.ru_maxrss / 1024, 1),
        "mission_json_mib": round((out / "mission.json").stat().st_size / 2**20, 3)
        if doc
        else None,
        "rig_s": (doc.get("benchmark") or {}).get("rig_s"),
        "wall_s": round(wall, 2),
        "stderr_tail": err[-300:] if proc.returncode not in (0, 1) else "",
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", default="1000,20000", help="tracked frames of each run")
    ap.add_argument("--quick", action="store_true", help="seconds: 10 and 50 frames")
    a = ap.parse_args()
    counts = [10, 50] if a.quick else [int(n) for n in a.frames.split(",") if n]
    runs = []
    with tempfile.TemporaryDirectory(prefix="bench_mission_memory_") as tmp:
        for n in counts:
            runs.append(one_run(n, Path(tmp) / f"m{n}"))
            print(json.dumps(runs[-1]), file=sys.stderr, flush=True)
    lo, hi = min(runs, key=lambda r: r["frames"]), max(runs, key=lambda r: r["frames"])
    span = hi["frames"] - lo["frames"]
    growth = log = None
    if span > 0:
        growth = round((hi["peak_rss_mib"] - lo["peak_rss_mib"]) * 1024 / span, 3)
        if hi["mission_json_mib"] is not None and lo["mission_json_mib"] is not None:
            log = round((hi["mission_json_mib"] - lo["mission_json_mib"]) * 1024 / span, 3)
    print(
        json.dumps(
            {
                "mission_memory": {
                    "scene": "flat",
                    "resolution": "320x240",
                    "runs": runs,
                    "growth_kib_per_frame": growth,
                    "log_kib_per_frame": log,
                    "machine": {
                        "cpus": os.cpu_count(),
                        "load_1min": round(os.getloadavg()[0], 2),
                        "python": platform.python_version(),
                    },
                }
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
