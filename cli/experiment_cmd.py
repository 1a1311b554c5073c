"""`chameleon experiment search`: the three search modes over the same seeded target
placements on both scenes, the paper's comparison (Sec. 5: negatively correlated eyes
need about half the rotations and images of synchronous search).

Each trial is one search-only mission (`MissionConfig(search_only=True)`) on a fresh
simulated rig: the target is placed, the robot searches (scans all round, shifting its
vantage point when nothing is found) until it detects the target or the budget runs out.
Trials are independent, so they run serially, in local processes (`--workers K`) or on a
Ray cluster (`--executor ray`), and give the same numbers whichever way.

Placements (seeded): inside the search ROI ahead (azimuth -80..80 deg), alternately near
(3-6 m) and far (6-11 m), and every fourth one hidden behind an object of the scene (1.2-2.5
m beyond it on the line from the robot, off the line by up to 0.3 m).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from cli.main import CliError
from cli.sim_options import HelpFormatter
from hw.atomic_io import write_text_atomic

MODES = ("negative", "synchronous", "fixed")
SCENES = ("flat", "sand")
METRICS = (
    "time_to_detect_s",
    "body_rotations",
    "neck_rotations",
    "eye_rotations",
    "images",
    "rotations",
    "servo_travel_deg",
    "body_travel_deg",
    "bearing_error_deg",
)


def placements(compiled, n: int, seed: int) -> list[dict]:
    """`n` seeded target placements (world x, y m) for a compiled scene."""
    rng = np.random.default_rng([seed, 11])
    hide = [(np.asarray(p, float)[:2], r) for p, r in compiled.occluder_spheres if r >= 0.15]
    hide = [(p, r) for p, r in hide if 2.5 < np.linalg.norm(p) < 9.0]
    out = []
    for i in range(n):
        for _ in range(100):
            if i % 4 == 3 and hide:
                p, r = hide[int(rng.integers(len(hide)))]
                u = p / np.linalg.norm(p)
                side = np.array([-u[1], u[0]]) * rng.uniform(-0.3, 0.3)
                xy = p + u * rng.uniform(1.2, 2.5) + side
                kind = "hidden"
            else:
                az = math.radians(rng.uniform(-80.0, 80.0))
                rr = rng.uniform(3.0, 6.0) if i % 2 == 0 else rng.uniform(6.0, 11.0)
                xy = np.array([rr * math.cos(az), -rr * math.sin(az)])
                kind = "near" if i % 2 == 0 else "far"
            if all(
                np.linalg.norm(xy - np.asarray(q, float)[:2]) > r + 0.35
                for q, r in compiled.occluder_spheres
            ):
                break
        out.append({"index": i, "kind": kind, "xy_m": [float(xy[0]), float(xy[1])]})
    return out


def run_trial(task: dict) -> dict:
    """One search-only mission; `task`: scene, mode, placement, seed, budget_s."""
    from control.mission import Mission, MissionConfig
    from evaluation.mission_scoring import FrameTruths
    from synth.scene import target_rest_position
    from synth.sim_rig import SimRig

    rig = SimRig(scene=task["scene"], resolution="320x240", seed=task["seed"])
    try:
        rig.set_target(target_rest_position(rig.scene, *task["placement"]["xy_m"]))
        cfg = MissionConfig(
            search_mode=task["mode"], search_only=True, search_budget_s=task["budget_s"]
        )
        log = Mission(rig.rig_view(), cfg).run()
        truths = FrameTruths.from_sim(rig, log)
        tot = log.search_totals()
        row = {
            "scene": task["scene"],
            "mode": task["mode"],
            "placement": task["placement"],
            "detected": bool(tot["detected"]),
            "time_to_detect_s": tot["time_to_detect_s"],
            "body_rotations": tot["body_rotations"],
            "neck_rotations": tot["neck_rotations"],
            "eye_rotations": tot["eye_rotations"],
            "images": tot["images"],
            "rotations": tot["body_rotations"] + tot["neck_rotations"] + tot["eye_rotations"],
            "servo_travel_deg": tot["neck_travel_deg"] + tot["eye_travel_deg"],
            "body_travel_deg": tot["body_travel_deg"],
            "vantage_shifts": tot["vantage_shifts"],
            "bearing_error_deg": None,
        }
        det = log.detection
        if det is not None:
            t = truths.get(det.camera, det.stamp_s, det.seq)
            if t is not None and t.target.visible:
                daz = (det.azimuth_rad - t.target.azimuth_rad + math.pi) % (2 * math.pi) - math.pi
                dl = det.elevation_rad - t.target.elevation_rad
                row["bearing_error_deg"] = math.degrees(math.hypot(daz, dl))
        return row
    finally:
        rig.close()


def _execute(tasks: list[dict], executor: str, workers: int, address: str | None) -> list[dict]:
    if executor == "serial":
        return [run_trial(t) for t in tasks]
    if executor == "processes":
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # spawn, not fork: a forked child inherits the parent's renderer and threads
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            return list(pool.map(run_trial, tasks))
    import ray

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    started = not ray.is_initialized()
    if started:
        ray.init(
            address=address or "local",
            num_cpus=None if address else workers,
            include_dashboard=False,
            log_to_driver=False,
        )
    try:
        remote = ray.remote(num_cpus=1)(run_trial)
        return ray.get([remote.remote(t) for t in tasks])
    finally:
        if started:
            ray.shutdown()


def _stat(values: list[float]) -> dict:
    a = np.asarray([v for v in values if v is not None], float)
    if a.size == 0:
        return {"mean": None, "std": None, "n": 0}
    return {"mean": float(a.mean()), "std": float(a.std()), "n": int(a.size)}


def summarise(rows: list[dict]) -> dict:
    """{"modes": {mode: {"trials", "detected", "detection_rate", metric: {mean, std, n}}},
    "by_scene": {scene: {mode: ...}}}; metrics over the detected trials."""

    def block(rs: list[dict]) -> dict:
        det = [r for r in rs if r["detected"]]
        b = {
            "trials": len(rs),
            "detected": len(det),
            "detection_rate": len(det) / len(rs) if rs else None,
        }
        for m in METRICS:
            b[m] = _stat([r[m] for r in det])
        return b

    modes = sorted({r["mode"] for r in rows}, key=MODES.index)
    scenes = sorted({r["scene"] for r in rows})
    out = {"modes": {m: block([r for r in rows if r["mode"] == m]) for m in modes}}
    out["by_scene"] = {
        s: {m: block([r for r in rows if r["mode"] == m and r["scene"] == s]) for m in modes}
        for s in scenes
    }
    neg, syn = out["modes"].get("negative"), out["modes"].get("synchronous")
    if neg and syn:
        ratio = {}
        for m in (
            "images",
            "rotations",
            "neck_rotations",
            "eye_rotations",
            "servo_travel_deg",
            "time_to_detect_s",
        ):
            a, b = neg[m]["mean"], syn[m]["mean"]
            ratio[m] = a / b if a is not None and b else None
        out["negative_over_synchronous"] = ratio
    return out


def _plot(summary: dict, path: Path) -> bytes:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = (
        "time_to_detect_s",
        "images",
        "body_rotations",
        "neck_rotations",
        "eye_rotations",
        "servo_travel_deg",
        "bearing_error_deg",
    )
    modes = list(summary["modes"])
    fig, axes = plt.subplots(1, len(shown) + 1, figsize=(2.1 * (len(shown) + 1), 2.8))
    cols = {"negative": "#4c72b0", "synchronous": "#dd8452", "fixed": "#55a868"}
    for ax, m in zip(axes, shown, strict=False):
        means = [summary["modes"][k][m]["mean"] or 0.0 for k in modes]
        stds = [summary["modes"][k][m]["std"] or 0.0 for k in modes]
        ax.bar(range(len(modes)), means, yerr=stds, color=[cols[k] for k in modes], capsize=3)
        ax.set_xticks(range(len(modes)), [k[:4] for k in modes], fontsize=7)
        ax.set_title(m.replace("_", " "), fontsize=7)
        ax.tick_params(labelsize=7)
    ax = axes[-1]
    rates = [summary["modes"][k]["detection_rate"] or 0.0 for k in modes]
    ax.bar(range(len(modes)), rates, color=[cols[k] for k in modes])
    ax.set_xticks(range(len(modes)), [k[:4] for k in modes], fontsize=7)
    ax.set_ylim(0, 1.05)
    ax.set_title("detection rate", fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    path.write_bytes(buf.getvalue())
    return buf.getvalue()


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "experiment",
        help="experiments over many seeded missions (search: the three search modes)",
        description=(
            "`experiment search`: run the negative, synchronous and fixed search modes "
            "over the same seeded target placements on both scenes and write "
            "DIR/experiment.json (per-mode means and spreads, per trial rows), "
            "DIR/experiment.png and DIR/report.html."
        ),
        formatter_class=HelpFormatter,
    )
    p.add_argument("study", choices=["search"], help="which experiment")
    p.add_argument("--trials", type=int, default=20, help="placements per scene")
    p.add_argument("--seed", type=int, default=0, help="placement and rig seed")
    p.add_argument("--scenes", default="flat,sand", help="comma-separated built-in scenes")
    p.add_argument("--modes", default=",".join(MODES), help="comma-separated search modes")
    p.add_argument("--budget-s", type=float, default=60.0, help="search budget per trial (s)")
    p.add_argument("--workers", type=int, default=1, help="local worker processes (or actors)")
    p.add_argument(
        "--executor",
        default=None,
        choices=["serial", "processes", "ray"],
        help="where trials run (default: processes when --workers > 1, else serial)",
    )
    p.add_argument("--address", default=None, help="Ray cluster address (with --executor ray)")
    p.add_argument("--out", default="renders/experiment", help="output directory")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cli.sim_options import check_out_dir
    from evaluation.report_html import experiment_report

    if not 1 <= args.trials <= 10000:
        raise CliError(f"--trials must be in 1..10000, got {args.trials}")
    if args.seed < 0:
        raise CliError(f"--seed must be >= 0, got {args.seed}")
    if not 1 <= args.workers <= 256:
        raise CliError(f"--workers must be at least 1 and at most 256, got {args.workers}")
    if args.address and args.executor != "ray":
        raise CliError("--address needs --executor ray")
    if not (math.isfinite(args.budget_s) and 0 < args.budget_s <= 3600):
        raise CliError(f"--budget-s must be in (0, 3600] s, got {args.budget_s}")
    scenes = [s.strip() for s in args.scenes.split(",") if s.strip()]
    bad = [s for s in scenes if s not in SCENES]
    if not scenes or bad:
        raise CliError(f"--scenes takes {', '.join(SCENES)}, got {args.scenes!r}")
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    if not modes or any(m not in MODES for m in modes):
        raise CliError(f"--modes takes {', '.join(MODES)}, got {args.modes!r}")
    check_out_dir(args.out)
    from synth.scene import compile_scene, load_scene

    tasks = []
    for s in scenes:
        for pl in placements(compile_scene(load_scene(s), args.seed), args.trials, args.seed):
            for m in modes:
                tasks.append(
                    {
                        "scene": s,
                        "mode": m,
                        "placement": pl,
                        "seed": args.seed,
                        "budget_s": args.budget_s,
                    }
                )
    executor = args.executor or ("processes" if args.workers > 1 else "serial")
    t0 = time.perf_counter()
    rows = _execute(tasks, executor, args.workers, args.address)
    wall = time.perf_counter() - t0
    summary = summarise(rows)
    doc = {
        "schema": "chameleon.experiment.search/1",
        "trials_per_scene": args.trials,
        "seed": args.seed,
        "scenes": scenes,
        "budget_s": args.budget_s,
        **summary,
        "rows": rows,
        "benchmark": {"wall_s": wall, "executor": executor, "workers": args.workers},
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "experiment.json", json.dumps(doc, indent=1, allow_nan=False) + "\n")
    png = _plot(summary, out / "experiment.png")
    write_text_atomic(out / "report.html", experiment_report(doc, png))
    _print(summary)
    print(f"wrote {out / 'experiment.json'}, {out / 'experiment.png'}, {out / 'report.html'}")
    return 0


def _print(summary: dict) -> None:
    print(
        "mode         trials detected  t_detect_s  images  body_rot  neck_rot  eye_rot  servo_deg"
    )
    for m, b in summary["modes"].items():

        def f(k, nd=1, b=b):
            v = b[k]["mean"]
            return "-" if v is None else f"{v:.{nd}f}"

        print(
            f"{m:<12} {b['trials']:>6} {b['detected']:>8} {f('time_to_detect_s', 2):>11} "
            f"{f('images'):>7} {f('body_rotations'):>9} {f('neck_rotations'):>9} "
            f"{f('eye_rotations'):>8} {f('servo_travel_deg', 0):>10}"
        )
    r = summary.get("negative_over_synchronous")
    if r:
        print(
            "negative / synchronous: "
            + ", ".join(f"{k} {v:.2f}" for k, v in r.items() if v is not None)
        )
