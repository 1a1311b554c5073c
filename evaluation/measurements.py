"""The measuring runs behind the results file (`evaluation.results`), one per group.

Each group runs the product's own commands in a subprocess, exactly as a user would
(`python -m cli.main ...`; the command is recorded with every figure), and reads the
figures from the files they write. `--quick` runs shorter versions (fewer frames) for CI,
so a run that breaks is seen; the published file is made without it.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from evaluation.results import ROOT, Figure

#: the default mission's scenes and profiles whose figures the docs state
MISSION_SCENES = ("flat", "sand")
MISSION_PROFILES = ("ideal", "realistic", "pessimistic")


def run_command(args: list[str], cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """`chameleon ARGS` in a fresh interpreter (its output captured)."""
    return subprocess.run(
        [sys.executable, "-m", "cli.main", *args], cwd=cwd, capture_output=True, text=True
    )


def _get(d: dict, *keys):
    for k in keys:
        if not isinstance(d, dict) or d.get(k) is None:
            return None
        d = d[k]
    return d


def mission_figures(doc: dict, prefix: str, profile: str, command: str) -> list[Figure]:
    """The figures of one mission.json (see docs/formats/mission.md), named `prefix.*`."""
    ev = doc.get("evaluation") or {}
    picks = [
        ("detection.bearing_deg", ("detection", "bearing_error_deg", "angle"), "deg", 3),
        ("detection.pixel_px", ("detection", "pixel_error_px"), "px", 2),
        ("alignment.heading_deg", ("alignment", "body_error_deg"), "deg", 3),
        ("tracking.filter_px_rms", ("tracking", "filter_px", "rms"), "px", 2),
        ("tracking.refined_px_rms", ("tracking", "refined_px", "rms"), "px", 2),
        ("tracking.gaze_deg_rms", ("tracking", "gaze_deg", "rms"), "deg", 3),
        ("tracking.world_m_rms", ("tracking", "world_m", "rms"), "m", 3),
    ]
    out = []
    for name, keys, unit, digits in picks:
        v = _get(ev, *keys)
        if isinstance(v, (int, float)):
            value = abs(float(v)) if name == "alignment.heading_deg" else float(v)
            out.append(Figure(f"{prefix}.{name}", value, unit, profile, command, digits))
    speed = _get(doc, "benchmark", "rig_per_wall")
    if isinstance(speed, (int, float)):
        out.append(Figure(f"{prefix}.speed_rig_per_wall", float(speed), "x", profile, command, 2))
    return out


def measure_mission(quick: bool = False, progress: Callable[[str], None] = print) -> list[Figure]:
    """The default mission on each scene and profile: its accuracy figures and speed."""
    figures = []
    with tempfile.TemporaryDirectory(prefix="chameleon-figures-") as tmp:
        # quick: the flat scene under two profiles, enough to see the run and its file work
        scenes = MISSION_SCENES[:1] if quick else MISSION_SCENES
        for scene in scenes:
            for profile in MISSION_PROFILES[:2] if quick else MISSION_PROFILES:
                args = ["mission", "--scene", scene, "--realism", profile]
                if quick:
                    args += ["--frames", "20"]
                command = "chameleon " + " ".join(args)
                progress(f"figures: {command}")
                out = Path(tmp) / f"{scene}-{profile}"
                proc = run_command([*args, "--no-progress", "--out", str(out)])
                if proc.returncode not in (0, 1):  # 1: the mission failed, still measured
                    raise RuntimeError(f"{command} exited {proc.returncode}: {proc.stderr}")
                doc = json.loads((out / "mission.json").read_text())
                figures += mission_figures(doc, f"mission.{scene}.{profile}", profile, command)
    return figures


#: the budget's figures and their units (budget.json `sources.CASE.FIGURE`)
BUDGET_FIGURES = {
    "bearing_deg": ("deg", 3),
    "range_pct": ("%", 2),
    "world_m": ("m", 3),
    "filter_px": ("px", 2),
    "refined_px": ("px", 2),
    "world_after_drive_m": ("m", 3),
}


def measure_budget(quick: bool = False, progress: Callable[[str], None] = print) -> list[Figure]:
    """The error budget of the realistic profile on sand (`chameleon budget`): each
    source alone, none, all; rms and max of each figure over the trials."""
    args = ["budget", "--scene", "sand", "--trials", "2" if quick else "10"]
    command = "chameleon " + " ".join(args)
    progress(f"figures: {command}")
    with tempfile.TemporaryDirectory(prefix="chameleon-figures-") as tmp:
        proc = run_command([*args, "--out", tmp])
        if proc.returncode != 0:
            raise RuntimeError(f"{command} exited {proc.returncode}: {proc.stderr}")
        doc = json.loads((Path(tmp) / "budget.json").read_text())
    out = []
    for case, figs in doc["sources"].items():
        for key, (unit, digits) in BUDGET_FIGURES.items():
            rec = figs.get(key) or {}
            for stat in ("rms", "max"):
                v = rec.get(stat)
                if isinstance(v, (int, float)):
                    name = f"budget.sand.{doc['profile']}.{case}.{key}_{stat}"
                    out.append(Figure(name, float(v), unit, doc["profile"], command, digits))
    return out


def run_benchmark(script: str, quick: bool) -> tuple[dict, str]:
    """(the JSON document a benchmarks/ script prints, the command that ran it)."""
    args = [f"benchmarks/{script}", *(["--quick"] if quick else [])]
    proc = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True)
    command = "python " + " ".join(args)
    if proc.returncode != 0:
        raise RuntimeError(f"{command} exited {proc.returncode}: {proc.stderr[-2000:]}")
    return json.loads(proc.stdout), command


def measure_live(quick: bool = False, progress: Callable[[str], None] = print) -> list[Figure]:
    """What `--live` costs the simulated mission (benchmarks/bench_live.py)."""
    progress("figures: python benchmarks/bench_live.py")
    doc, command = run_benchmark("bench_live.py", quick)
    fps = doc["frames_per_s"]
    return [
        Figure("live.mission_fps_without", fps["without_live"], "frames/s", "ideal", command, 1),
        Figure("live.mission_fps_with", fps["with_live"], "frames/s", "ideal", command, 1),
        Figure("live.cost_pct", doc["cost_percent"], "%", "ideal", command, 1),
        Figure(
            "live.own_cpu_ms_per_frame", doc["live_cpu_ms_per_frame"], "ms", "ideal", command, 2
        ),
        Figure(
            "live.own_cpu_pct_of_mission",
            doc["live_cpu_percent_of_mission_cpu"],
            "%",
            "ideal",
            command,
            1,
        ),
    ]


def measure_memory(quick: bool = False, progress: Callable[[str], None] = print) -> list[Figure]:
    """A mission's peak resident memory at two lengths (benchmarks/bench_mission_memory.py:
    1,000 and 20,000 tracked frames; quick: 10 and 50), and its growth per frame beside
    that of its log (mission.json)."""
    progress("figures: python benchmarks/bench_mission_memory.py (minutes)")
    doc, command = run_benchmark("bench_mission_memory.py", quick)
    m = doc["mission_memory"]
    out = [
        Figure(f"memory.peak_rss_mib_{r['frames']}_frames", r["peak_rss_mib"], "MiB", "ideal",
               command, 0)
        for r in m["runs"]
    ]  # fmt: skip
    out.append(Figure("memory.growth_kib_per_frame", m["growth_kib_per_frame"], "KiB", "ideal",
                      command, 1))  # fmt: skip
    out.append(Figure("memory.log_kib_per_frame", m["log_kib_per_frame"], "KiB", "ideal",
                      command, 2))  # fmt: skip
    return out


#: group name -> its measuring run
GROUPS: dict[str, Callable[..., list[Figure]]] = {
    "mission": measure_mission,
    "budget": measure_budget,
    "live": measure_live,
    "memory": measure_memory,
}
