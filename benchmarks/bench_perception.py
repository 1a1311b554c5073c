"""Perception speed by stage at 320x240 and 640x480 on one core. Prints JSON:
``{"perception": {"320x240": {"itti_ms": ., "hc_ms": ., "slic_roi_ms": ., "tracker_ms": .,
"total_ms": ., ...}, "640x480": {...}}}`` (see cli/bench_perception.py for every key).

Run: .venv/bin/python benchmarks/bench_perception.py [--frames N] [--seed S]
The same figures come from `chameleon bench --sections perception`.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from cli.bench_perception import RESOLUTIONS, measure  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=20, help="search frames per resolution")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--resolutions", default=",".join(RESOLUTIONS))
    ap.add_argument("--quick", action="store_true", help="seconds: 2 frames at 320x240")
    a = ap.parse_args()
    if a.quick:
        a.frames, a.resolutions = 2, "320x240"
    res = tuple(r for r in a.resolutions.split(",") if r)
    figures = measure(res, frames=a.frames, seed=a.seed)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    print(
        json.dumps(
            {"perception": figures, "machine": {"cpus": os.cpu_count(), "load_average_1min": load}},
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
