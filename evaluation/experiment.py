"""The search experiment (`chameleon experiment search`): the three search modes over the
same seeded target placements on both scenes, the paper's comparison (Sec. 5: negatively
correlated eyes need about half the rotations and images of synchronous search).

Each trial is one search-only mission (`MissionConfig(search_only=True)`) on a fresh
simulated rig: the target is placed, the robot searches (scans all round, shifting its
vantage point when nothing is found) until it detects the target or the budget runs out.
Trials are independent, so they run serially, in local processes (`--workers K`) or on Ray
(`--executor ray`: a local Ray on 127.0.0.1 through `synth.ray_local`, or the cluster at
`--address`), and give the same numbers whichever way.

Placements (seeded): inside the search ROI ahead (azimuth -80..80 deg), alternately near
(3-6 m) and far (6-11 m), and every fourth one hidden behind an object of the scene (1.2-2.5
m beyond it on the line from the robot, off the line by up to 0.3 m).

The rig is the simulated rig under a realism profile (`--realism`, default ideal: the
comparison is of the search plans' geometry); the profile is recorded in experiment.json.
Per trial the detection's bearing error is `evaluation.figures.bearing_error` (great circle,
deg); per mode each metric over the detected trials is the statistics record of
`evaluation.figures.stats` with the trials' spread `std` beside it (docs/formats/experiment.md).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from evaluation.figures import bearing_error, stats
from hw.atomic_io import write_bytes_atomic, write_text_atomic

SCHEMA = "chameleon.experiment.search/1"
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


def trial_row(scene: str, mode: str, placement: dict, log) -> dict:
    """One search-only mission's row (docs/formats/experiment.md) from its log, the
    bearing error left None (`detection_bearing_error_deg` fills it where there is truth)."""
    tot = log.search_totals()
    return {
        "scene": scene,
        "mode": mode,
        "placement": placement,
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


def detection_bearing_error_deg(log, truths) -> float | None:
    """The detection's bearing error (deg, `figures.bearing_error`'s angle) against the
    truth of its frame (`truths.get(camera, stamp_s, seq)`), None without one."""
    det = log.detection
    if det is None:
        return None
    t = truths.get(det.camera, det.stamp_s, det.seq)
    if t is None or not t.target.visible:
        return None
    return bearing_error(
        det.azimuth_rad, det.elevation_rad, t.target.azimuth_rad, t.target.elevation_rad
    ).angle_deg


def run_trial(task: dict) -> dict:
    """One search-only mission's row; `task`: scene, mode, placement, seed, budget_s and
    realism (a RealismProfile)."""
    from control.mission import Mission, MissionConfig
    from evaluation.mission_scoring import FrameTruths
    from synth.scene import target_rest_position
    from synth.sim_rig import SimRig

    rig = SimRig(
        scene=task["scene"], resolution="320x240", seed=task["seed"], realism=task["realism"]
    )
    try:
        rig.set_target(target_rest_position(rig.scene, *task["placement"]["xy_m"]))
        cfg = MissionConfig(
            search_mode=task["mode"], search_only=True, search_budget_s=task["budget_s"]
        )
        log = Mission(rig.rig_view(), cfg).run()
        row = trial_row(task["scene"], task["mode"], task["placement"], log)
        truths = FrameTruths.from_sim(rig, log)
        row["bearing_error_deg"] = detection_bearing_error_deg(log, truths)
        return row
    finally:
        rig.close()


def execute(tasks: list[dict], executor: str, workers: int, address: str | None) -> list[dict]:
    """Every task's row, in order, on `executor` (serial, processes: `workers` local
    processes, ray: a local Ray on loopback with `workers` CPUs, or the cluster at
    `address`); the same rows whichever."""
    if executor == "serial":
        return [run_trial(t) for t in tasks]
    if executor == "processes":
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # spawn, not fork: a forked child inherits the parent's renderer and threads
        from synth.worker_lifetime import bind_to_parent, stop_pool

        ctx = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=bind_to_parent)
        try:
            rows = list(pool.map(run_trial, tasks))
        except KeyboardInterrupt:  # Ctrl-C or a stop signal: the workers go now
            stop_pool(pool)
            raise
        pool.shutdown(wait=True)
        return rows
    from synth.ray_local import ray_session

    with ray_session(address, num_cpus=None if address else workers) as ray:
        remote = ray.remote(num_cpus=1)(run_trial)
        return ray.get([remote.remote(t) for t in tasks])


def metric_record(values: list[float | None]) -> dict:
    """The statistics record (`evaluation.figures.stats`: n, rms, mean, median, p95, max)
    of the values that are not None, with `std` beside it: their population standard
    deviation, the spread across trials the plot's error bars show (None when empty)."""
    a = [float(v) for v in values if v is not None]
    return {**stats(a), "std": float(np.std(a)) if a else None}


def summarise(rows: list[dict]) -> dict:
    """{"modes": {mode: {"trials", "detected", "detection_rate", metric: record}},
    "by_scene": {scene: {mode: ...}}, "negative_over_synchronous": {metric: ratio of the
    means}}; each record is `metric_record` over the detected trials."""

    def block(rs: list[dict]) -> dict:
        det = [r for r in rs if r["detected"]]
        b = {
            "trials": len(rs),
            "detected": len(det),
            "detection_rate": len(det) / len(rs) if rs else None,
        }
        for m in METRICS:
            b[m] = metric_record([r[m] for r in det])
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


def plot_png(summary: dict) -> bytes:
    """The experiment's plot (PNG bytes): each metric's mean and std per mode, and the
    detection rates."""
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
    return buf.getvalue()


def tasks_of(
    scenes: list[str],
    modes: list[str],
    trials: int,
    seed: int,
    budget_s: float,
    realism,
) -> list[dict]:
    """The trials: each scene's `placements`, each searched in every mode."""
    from synth.scene import compile_scene, load_scene

    tasks = []
    for s in scenes:
        for pl in placements(compile_scene(load_scene(s), seed), trials, seed):
            for m in modes:
                tasks.append(
                    {
                        "scene": s,
                        "mode": m,
                        "placement": pl,
                        "seed": seed,
                        "budget_s": budget_s,
                        "realism": realism,
                    }
                )
    return tasks


def search_experiment(
    out: str | Path,
    scenes: list[str],
    modes: list[str],
    trials: int = 20,
    seed: int = 0,
    budget_s: float = 60.0,
    realism: str = "ideal",
    executor: str = "serial",
    workers: int = 1,
    address: str | None = None,
) -> dict:
    """Run the experiment and write OUT/experiment.json (the returned document),
    OUT/experiment.png and OUT/report.html. `realism`: a preset's name or a profile file."""
    from synth.realism.profile import load_realism

    profile = load_realism(realism)
    tasks = tasks_of(scenes, modes, trials, seed, budget_s, profile)
    t0 = time.perf_counter()
    rows = execute(tasks, executor, workers, address)
    wall = time.perf_counter() - t0
    summary = summarise(rows)
    doc = {
        "schema": SCHEMA,
        "trials_per_scene": trials,
        "seed": seed,
        "scenes": scenes,
        "budget_s": budget_s,
        "realism": profile.name,
        "realism_profile": profile.to_json(),
        **summary,
        "rows": rows,
        "benchmark": {"wall_s": wall, "executor": executor, "workers": workers},
    }
    _write(Path(out), doc)
    return doc


def _write(out: Path, doc: dict) -> None:
    """OUT/experiment.json, experiment.png and report.html of a finished experiment."""
    from evaluation.report_html import experiment_report

    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "experiment.json", json.dumps(doc, indent=1, allow_nan=False) + "\n")
    png = plot_png({k: doc[k] for k in ("modes", "by_scene")})
    write_bytes_atomic(out / "experiment.png", png)
    write_text_atomic(out / "report.html", experiment_report(doc, png))


def _home(rig, start_yaw_rad: float, rate_rad_s: float) -> None:
    """Between two trials on a hardware rig: the neck and the eyes to 0, the lenses wide,
    the body turned back to the heading it started the experiment at (by its pose
    estimate), everything settled."""
    from control.aiming import turn_body
    from control.mission.context import yaw_of
    from hw.interface import JOINTS
    from hw.transforms import wrap_angle_rad

    lo = rig.spec.joint_limits_rad("left_focal_mm")[0]
    rig.command({j: (lo if j.endswith("_mm") else 0.0) for j in JOINTS})
    yaw = yaw_of(rig.pose_estimate().T_world_robot)
    turn_body(rig, wrap_angle_rad(yaw - start_yaw_rad), rate_rad_s)
    rig.wait_settled()


def rig_experiment(
    out: str | Path,
    mrig,
    modes: list[str],
    trials: int = 1,
    budget_s: float = 60.0,
    progress=None,
) -> dict:
    """The search experiment on a hardware rig (`mrig`: evaluation.mission_rigs'
    hardware_mission_rig): the target stands wherever it stands; each trial searches for
    it once in each mode from the heading the robot started at (`_home` between trials),
    with times from the trial's start (MissionClock). Scored against the emulator's truth
    where `mrig` has one (`--truth`), else the bearing errors are null. Writes and returns
    the document as `search_experiment` does; closes the rig."""
    from control.mission import Mission, MissionConfig
    from control.mission.context import yaw_of
    from evaluation.mission_scoring import FrameTruths
    from evaluation.mission_wrappers import MissionClock
    from hw.interface import rig_view

    rig = mrig.rig
    t0 = time.perf_counter()
    logs = []
    try:
        start_yaw = yaw_of(rig.pose_estimate().T_world_robot)
        for i in range(trials):
            for m in modes:
                if logs:
                    _home(rig, start_yaw, MissionConfig().turn_rate_rad_s)
                if progress is not None:
                    progress(f"trial {i + 1}/{trials}, {m} search")
                clock = MissionClock(rig, rig.now_s())
                cfg = MissionConfig(search_mode=m, search_only=True, search_budget_s=budget_s)
                logs.append((i, m, Mission(rig_view(clock), cfg).run()))
        _home(rig, start_yaw, MissionConfig().turn_rate_rad_s)
    finally:
        rig.safe_stop()
        rig.close()
    wall = time.perf_counter() - t0
    truth = mrig.truth_after(rig)
    rows = []
    for i, m, log in logs:
        placement = {"index": i, "kind": "as placed", "xy_m": None}
        row = trial_row("rig", m, placement, log)
        if truth is not None:
            # the log's stamps run from the trial's start; the truth's frames are by seq
            row["bearing_error_deg"] = detection_bearing_error_deg(log, FrameTruths(truth.by_seq))
        rows.append(row)
    doc = {
        "schema": SCHEMA,
        "trials_per_scene": trials,
        "seed": None,
        "scenes": ["rig"],
        "budget_s": budget_s,
        "realism": mrig.realism,
        "realism_profile": None,
        "rig": {**mrig.describe, "truth": None if truth is None else truth.info},
        **summarise(rows),
        "rows": rows,
        "benchmark": {"wall_s": wall, "executor": "serial", "workers": 1},
    }
    _write(Path(out), doc)
    return doc
