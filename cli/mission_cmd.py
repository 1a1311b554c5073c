"""`chameleon mission`: the whole search-align-zoom-track mission against the simulator,
with its ground-truth evaluation.

The mission (control.mission) gets `sim.rig_view()`: the Rig API and nothing else, so it
cannot reach the simulator or its truth. The evaluation here asks the simulator for the
truth of each frame the mission logged, by (camera, seq). A device failure (a `RigError`)
stops the rig safely (`safe_stop`) and ends the mission as failed, naming the device.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from cli.long_run import progress, signal_name, stop_signals_raise
from cli.main import CliError
from cli.mission_inputs import load_mission_inputs
from cli.out_dir import check_out_dir, is_empty_dir
from cli.sim_options import (
    HelpFormatter,
    add_sim_options,
    check_above_ground,
    check_in_world,
    make_sim_rig,
    number_type,
    parse_numbers,
    parse_size_deg,
)
from evaluation.mission_scoring import (
    FrameTruths,
    evaluate,
    realism_name,
    score_mission,
    telemetry_csv,
)
from evaluation.report_html import FrameKeeper, mission_report
from hw.atomic_io import write_json_atomic, write_text_atomic
from hw.errors import RigError

#: the paper's timeline (Sec. 6): scans at 11 and 15 s, alignment ~23 s, long focus ~40 s
PAPER_TIMELINE_S = {"search_end": 15.0, "align_end": 23.0, "zoom_end": 40.0}
#: most frames --frames may ask for: about an hour of wall time at the ~30 tracked frames
#: per second of a 320x240 mission (longer runs: split them; Ctrl-C stops one cleanly)
MAX_TRACK_FRAMES = 100_000


def _roi(text: str) -> tuple[float, float]:
    """'WIDTH' or 'WIDTHxHEIGHT' degrees (height default 24), within what a scan can do."""
    w, h = parse_size_deg(text, "--roi-deg", default_height=24.0)
    if not (10.0 <= w <= 300.0 and 1.0 <= h <= 100.0):
        raise CliError(
            f"--roi-deg must be WIDTHxHEIGHT with the width in 10..300 and the height in "
            f"1..100 deg, got {text!r}"
        )
    return w, h


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "mission",
        help="run the search-align-zoom-track mission against the simulator",
        description=(
            "Run the whole mission (search with negatively correlated eyes at short focus, "
            "turn the body to the target, look with both eyes, zoom in, track with the "
            "colour particle filter) on the simulated rig, print the phase timeline and a "
            "summary, and write DIR/mission.json: the mission log (rig time) plus its "
            "ground-truth evaluation. The target moves at --target-speed-m-s along "
            "--target-heading-deg on the terrain."
        ),
        formatter_class=HelpFormatter,
    )
    add_sim_options(p, resolution="320x240", preset="draft")
    p.add_argument(
        "--target-xyz",
        default=None,
        help="target start X,Y,Z world metres (default: the scene's target; Z is replaced "
        "by the height at which it rests on the terrain; a Z under the ground is refused)",
    )
    p.add_argument(
        "--target-speed-m-s",
        type=float,
        default=0.15,
        help="target speed (m/s) along --target-heading-deg",
    )
    p.add_argument(
        "--target-heading-deg",
        type=number_type(-360.0, 360.0, "deg"),
        default=90.0,
        help="direction of the target's motion in the world (deg, counter-clockwise from +x)",
    )
    p.add_argument(
        "--frames",
        type=int,
        default=90,
        help="frames to track, at most 100000 (progress goes to stderr; Ctrl-C or a kill "
        "stops the mission and writes the partial mission.json, marked interrupted)",
    )
    p.add_argument(
        "--roi-deg",
        default="160x24",
        help="search ROI WIDTHxHEIGHT (deg) ahead of the body, centred 8 deg below level",
    )
    p.add_argument(
        "--target-path",
        default=None,
        metavar="FILE",
        help="JSON file of the target's motion (waypoints with times, or a speed profile; "
        "up to 0.5 m/s; see README); replaces --target-xyz/--target-speed-m-s/heading",
    )
    p.add_argument(
        "--search",
        default="negative",
        choices=["negative", "synchronous", "fixed"],
        help="search mode: negatively correlated eyes (the paper's), synchronous eyes "
        "(human-like), or eyes fixed forward with the body turning",
    )
    p.add_argument(
        "--search-budget-s",
        type=float,
        default=60.0,
        help="rig seconds of searching and shifting vantage point before giving up",
    )
    p.add_argument(
        "--shift-budget-m",
        type=float,
        default=8.0,
        help="metres the body may drive to new vantage points while searching",
    )
    p.add_argument(
        "--fail-eye",
        default=None,
        metavar="SIDE@T",
        help="fault injection: camera SIDE (left/right) delivers black frames from rig "
        "time T s on; the mission goes on with the other eye",
    )
    p.add_argument(
        "--no-progress", action="store_true", help="no progress line on stderr while running"
    )
    p.add_argument("--no-follow", action="store_true", help="keep the body still while tracking")
    p.add_argument("--record", action="store_true", help="also record every capture in DIR/frames")
    p.add_argument("--out", default="renders/mission", help="output directory")
    from cli.mission_rig import add_rig_options  # --rig-config, --truth (hardware rig)

    add_rig_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from control.mission import Mission, MissionConfig
    from control.search_planner import PlanError
    from evaluation.faults import BlackEye, parse_fail_eye
    from evaluation.scored_frames import scored_frames
    from evaluation.target_path import load_target_path
    from synth.ground_truth import keep_truth
    from synth.replay import drop_unindexed
    from synth.scene import target_rest_position

    if not (math.isfinite(args.search_budget_s) and 0 < args.search_budget_s <= 3600):
        raise CliError(f"--search-budget-s must be in (0, 3600] s, got {args.search_budget_s}")
    if not (math.isfinite(args.shift_budget_m) and 0 <= args.shift_budget_m <= 200):
        raise CliError(f"--shift-budget-m must be in 0..200 m, got {args.shift_budget_m}")
    fail_eye = parse_fail_eye(args.fail_eye)
    path_xy = None if args.target_path is None else load_target_path(args.target_path)
    if not (math.isfinite(args.target_speed_m_s) and 0 <= args.target_speed_m_s <= 2.0):
        raise CliError(f"--target-speed-m-s must be in 0..2 m/s, got {args.target_speed_m_s}")
    if not 1 <= args.frames <= MAX_TRACK_FRAMES:
        raise CliError(
            f"--frames must be >= 1 and <= {MAX_TRACK_FRAMES} (about an hour), got "
            f"{args.frames}; run longer missions in parts"
        )
    roi = _roi(args.roi_deg)
    if (args.rig_config, args.truth) != (None, None):  # a hardware rig: cli.mission_rig
        from cli.mission_rig import run_on_rig

        return run_on_rig(args, roi)
    out = check_out_dir(args.out, example="renders/mission")
    if args.record and not is_empty_dir(out / "frames"):
        raise CliError(f"{out / 'frames'} is not empty; choose another --out or remove it")
    xyz = (
        None
        if args.target_xyz is None
        else tuple(parse_numbers(args.target_xyz, "--target-xyz", (3,), "X,Y,Z (metres)"))
    )
    if xyz is not None:
        check_in_world(xyz[:2], "--target-xyz")
    t_wall = time.perf_counter()
    spec, compiled, has_target = load_mission_inputs(args)
    if xyz is not None and not has_target:
        raise CliError(f"--target-xyz: scene {args.scene} has no [target] to place")
    if xyz is not None:
        check_above_ground(compiled, xyz, "--target-xyz")
    sim = make_sim_rig(args, spec, compiled)
    h = math.radians(args.target_heading_deg)
    vel = args.target_speed_m_s * np.array([math.cos(h), math.sin(h)])

    def trajectory(t_s: float) -> tuple[float, float, float]:
        if path_xy is not None:
            x, y = path_xy(t_s)
        else:
            x, y = start[:2] + vel * t_s
        return target_rest_position(sim.scene, float(x), float(y))

    if has_target:  # a scene without a target has none to move
        start = np.asarray(sim.scene.target.position_world_m if xyz is None else xyz, float)
        sim.set_target_trajectory(trajectory)
    cfg = MissionConfig(
        search_mode=args.search,
        roi_rad=(math.radians(roi[0]), math.radians(roi[1])),
        track_frames=args.frames,
        follow=not args.no_follow,
        search_budget_s=args.search_budget_s,
        shift_budget_m=args.shift_budget_m,
        progress=not args.no_progress,
    )
    try:
        Mission(sim.rig_view(), cfg)  # plans the search: bad input fails here
    except PlanError as exc:
        sim.close()
        raise CliError(f"--roi-deg {args.roi_deg}: {exc}") from None
    base = sim if fail_eye is None else BlackEye(sim, *fail_eye)
    from hw.interface import rig_view

    if args.record:
        from synth.replay import Recorder

        base = Recorder(
            base, out / "frames", header={"scene": args.scene, "seed": args.seed}, truth=sim.truth
        )
    keeper = FrameKeeper(base)
    rig = rig_view(keeper)
    mission = Mission(rig, cfg)
    error: RigError | None = None
    stopped_by = None  # Ctrl-C or a kill: the partial log is written, marked interrupted
    try:
        with (
            stop_signals_raise(),
            progress(lambda: _status(mission, sim), prefix="  mission: "),
            keep_truth(scored_frames(mission.log)),  # a long run keeps what scoring needs
        ):
            log = mission.run()
    except RigError as exc:  # a device failed: stop everything, say which device
        rig.safe_stop()
        error, log = exc, mission.log
        log.success = False
        log.outcome = "failed"
        log.reason = f"device {exc.device} failed: {exc.message}"
    except KeyboardInterrupt as exc:
        rig.safe_stop()
        stopped_by, log = signal_name(exc), mission.log
        log.success, log.reason = False, f"interrupted by {stopped_by}"
    finally:
        sim.close()
        if args.record:
            drop_unindexed(out / "frames")
    wall = time.perf_counter() - t_wall
    ev = {"realism": realism_name(sim), **evaluate(log, sim.truth)}
    rig_s = sim.now_s()
    doc = {
        "schema": "chameleon.mission/1",
        "scene": args.scene,
        "seed": args.seed,
        "resolution": args.resolution,
        "outcome": "interrupted" if stopped_by is not None else log.outcome,
        "message": log.reason,
        "error": None if error is None else {"device": error.device, "message": error.message},
        "target": None
        if not has_target
        else {
            "start_world_m": [float(v) for v in trajectory(0.0)],
            "speed_m_s": args.target_speed_m_s,
            "heading_deg": args.target_heading_deg,
            "path_file": args.target_path,
        },
        "search_mode": args.search,
        "fail_eye": args.fail_eye,
        "mission": log.to_json(),
        "evaluation": ev,
        "benchmark": {"rig_s": rig_s, "wall_s": wall, "rig_per_wall": rig_s / wall},
        "paper_timeline_s": PAPER_TIMELINE_S,
        "interrupted": None if stopped_by is None else {"signal": stopped_by, "rig_s": rig_s},
    }
    truths = FrameTruths.from_sim(sim, log)
    doc["evaluation"].update(score_mission(log, truths, has_target))
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "mission.json", doc, nonfinite="null")
    write_text_atomic(out / "telemetry.csv", telemetry_csv(log, truths))
    write_text_atomic(out / "report.html", mission_report(doc, log, truths, keeper))
    _print_summary(log, ev, rig_s, wall, out)
    if stopped_by is not None:
        print(
            f"chameleon mission: interrupted by {stopped_by}; the log is partial", file=sys.stderr
        )
        return 130
    return 0 if log.success else 1


def _status(mission, sim) -> str:
    """One progress line: rig time, the phases finished, the frames tracked."""
    done = "/".join(p.phase for p in mission.log.phases) or "-"
    n = len(mission.log.track)
    return f"rig {sim.now_s():.1f} s, done: {done}, tracked {n}/{mission.cfg.track_frames} frames"


def _print_summary(log, ev: dict, rig_s: float, wall_s: float, out: Path) -> None:
    print("phase    start_s   end_s  note")
    for ph in log.phases:
        print(f"{ph.phase:<7} {ph.start_s:8.2f} {ph.end_s:7.2f}  {ph.note}")
    print(
        f"paper (Sec. 6): search ends ~{PAPER_TIMELINE_S['search_end']:g} s, alignment "
        f"~{PAPER_TIMELINE_S['align_end']:g} s, long focus ~{PAPER_TIMELINE_S['zoom_end']:g} s"
    )
    print(f"result: {'success' if log.success else 'FAILURE'} ({log.reason})")
    print(f"outcome: {log.outcome}" + "".join(f"; {r}" for r in log.degraded_reasons))
    why = ev.get("why")
    if why:
        print(f"  why (from truth): {why}")
    if not log.success and log.reason.startswith("device "):
        print(f"safe stop: {log.reason}")
    det = log.detection
    if det is not None:
        print(
            f"detection: {det.camera} eye at ({det.center_px[0]:.1f}, {det.center_px[1]:.1f}) px, "
            f"azimuth {math.degrees(det.azimuth_rad):+.2f} deg, "
            f"elevation {math.degrees(det.elevation_rad):+.2f} deg, range {det.range_m:.2f} m "
            f"({det.range_source})"
        )
    if "detection" in ev:
        e = ev["detection"]["bearing_error_deg"]
        print(
            f"  bearing error vs truth: azimuth {e['azimuth']:+.3f}, "
            f"elevation {e['elevation']:+.3f} deg"
        )
    al = log.alignment
    if al is not None:
        print(
            f"alignment: body turned {math.degrees(al.gamma_rad):+.2f} deg in {al.turn_s:.2f} s; "
            + (
                "no stereo check"
                if al.stereo_range_m is None
                else f"stereo range {al.stereo_range_m:.3f} m"
            )
        )
    if "alignment" in ev:
        print(f"  body heading error vs truth: {ev['alignment']['body_error_deg']:+.3f} deg")
    if log.zoom:
        print(f"zoom: {' -> '.join(f'{z.focal_mm:.1f}' for z in log.zoom)} mm")
    if "tracking" in ev:
        t = ev["tracking"]
        print(f"tracking: {t['frames']} frames (realism {ev['realism']}); rms / max vs truth:")
        for key, label, unit, nd in (
            ("filter_px", "particle filter", "px", 2),
            ("refined_px", "refined centre", "px", 2),
            ("gaze_deg", "gaze direction", "deg", 3),
            ("world_m", "world position", "m", 4),
            ("centring_px", "off image centre", "px", 2),
        ):
            if t.get(key):
                print(f"  {label:<17} {t[key]['rms']:.{nd}f} / {t[key]['max']:.{nd}f} {unit}")
    print(
        json.dumps(
            {
                "benchmark": {
                    "rig_s": round(rig_s, 3),
                    "wall_s": round(wall_s, 3),
                    "rig_per_wall": round(rig_s / wall_s, 3),
                }
            },
            allow_nan=False,
        )
    )
    print(f"wrote {out / 'mission.json'}, {out / 'telemetry.csv'}, {out / 'report.html'}")
