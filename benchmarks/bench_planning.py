"""Planning speed: the paper's example (ROI 160 x 36, FOV 48 x 36, overlap 8 deg) planned
in closed form (exact decomposition) and through the optimiser. Prints JSON.

Run: .venv/bin/python benchmarks/bench_planning.py [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from control.search_planner import plan_search  # noqa: E402
from hw.spec import Range, RigSpec  # noqa: E402

R = math.radians
PAPER = dict(roi_rad=(R(160), R(36)), overlap_rad=R(8), fov_rad=(R(48), R(36)))


def _time(fn, repeats: int) -> tuple[float, float]:
    """(mean, best) seconds per call over `repeats` calls after one warm-up."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return sum(times) / len(times), min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=2000, help="closed-form repeats")
    ap.add_argument("--opt-repeats", type=int, default=10, help="optimiser repeats")
    ap.add_argument("--quick", action="store_true", help="seconds: 20 and 1 repeats")
    args = ap.parse_args()
    if args.quick:
        args.repeats, args.opt_repeats = 20, 1
    spec = RigSpec()
    tight = RigSpec(
        limits={
            "neck_pan_deg": Range(-30.0, 30.0),
            "pan_deg": Range(-90.0, 90.0),
            "tilt_deg": Range(-60.0, 45.0),
        }
    )
    exact = plan_search(spec, **PAPER)
    opt = plan_search(spec, method="optimise", **PAPER)
    cases = {
        "closed_form_paper_example": (lambda: plan_search(spec, **PAPER), args.repeats),
        "optimiser_paper_example": (
            lambda: plan_search(spec, method="optimise", **PAPER),
            args.opt_repeats,
        ),
        "optimiser_280x80_neck30": (
            lambda: plan_search(tight, (R(280), R(80)), R(8), fov_rad=(R(48), R(36))),
            args.opt_repeats,
        ),
    }
    out = {
        "machine": f"{platform.machine()} {os.cpu_count()} cpu, python {platform.python_version()}",
        "scan_time_s": {"exact": exact.scan_time_s, "optimised": opt.scan_time_s},
    }
    for name, (fn, n) in cases.items():
        mean, best = _time(fn, n)
        out[name] = {"repeats": n, "mean_us": round(mean * 1e6, 1), "best_us": round(best * 1e6, 1)}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
