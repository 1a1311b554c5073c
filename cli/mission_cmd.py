"""`chameleon mission`: the whole search-align-zoom-track mission on the simulator or,
with --rig-config, on a hardware rig, with its evaluation against the rig's truth.

This command parses the flags, builds the rig (cli.mission_rig for hardware) and the
`control.mission.MissionConfig`, and calls `evaluation.mission_run.run_mission`, the one
runner for every rig (wrappers, device failures, Ctrl-C and SIGTERM, scoring,
mission.json); then prints `evaluation.mission_summary`'s summary. Flags that only the
simulator can act on (the scene, the renderer, the target's motion) are refused on a
hardware rig.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys

import numpy as np

from cli.long_run import progress, stop_signals_raise
from cli.main import CliError
from cli.mission_inputs import load_mission_inputs
from cli.out_dir import check_out_dir, is_empty_dir
from cli.sim_options import (
    TARGET_XYZ_HELP,
    HelpFormatter,
    add_sim_options,
    make_sim_rig,
    number_type,
    parse_size_deg,
    target_on_ground,
)

#: the target's default motion on the simulator (m/s, deg counter-clockwise from +x)
TARGET_SPEED_M_S = 0.15
TARGET_HEADING_DEG = 90.0
#: options only the simulator acts on: refused with --rig-config when not at their default
SIM_ONLY = (
    "scene",
    "backend",
    "preset",
    "resolution",
    "rig",
    "seed",
    "realism",
    "target_xyz",
    "target_speed_m_s",
    "target_heading_deg",
    "target_path",
)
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
        help="run the search-align-zoom-track mission on the simulator or a hardware rig",
        description=(
            f"The simulated target moves at {TARGET_SPEED_M_S:g} m/s unless "
            "--target-speed-m-s 0 keeps it still. "
            "Run the whole mission (search with negatively correlated eyes at short focus, "
            "turn the body to the target, look with both eyes, zoom in, track with the "
            "colour particle filter) on the simulated rig (or the hardware rig of "
            "--rig-config), print the phase timeline and a summary, and write "
            "DIR/mission.json (docs/formats/mission.md): the mission log (times from the "
            "mission's start) plus its evaluation against the rig's truth (none on a real "
            "rig), DIR/telemetry.csv and DIR/report.html. On the simulator the target "
            "moves at --target-speed-m-s along --target-heading-deg on the terrain."
        ),
        formatter_class=HelpFormatter,
    )
    add_sim_options(p, resolution="320x240", preset="draft")
    p.add_argument(
        "--target-xyz",
        default=None,
        help=TARGET_XYZ_HELP + " (default: the scene's target); a Z is replaced by the "
        "height at which it rests there; the target then moves at --target-speed-m-s "
        "(0 keeps it still) and stops where it meets an object",
    )
    p.add_argument(
        "--target-speed-m-s",
        type=float,
        default=None,
        help=f"target speed (m/s) along --target-heading-deg (default {TARGET_SPEED_M_S:g}: "
        "the target moves unless this is 0)",
    )
    p.add_argument(
        "--target-heading-deg",
        type=number_type(-360.0, 360.0, "deg"),
        default=None,
        help="direction of the target's motion in the world (deg, counter-clockwise from +x; "
        f"default {TARGET_HEADING_DEG:g})",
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
        help="fault injection: camera SIDE (left/right) delivers black frames from T s "
        "after the mission's start on (any rig); the mission goes on with the other eye",
    )
    p.add_argument(
        "--no-progress", action="store_true", help="no progress line on stderr while running"
    )
    p.add_argument("--no-follow", action="store_true", help="keep the body still while tracking")
    p.add_argument(
        "--record",
        action="store_true",
        help="also record every capture in DIR/frames (replayable; with the truth on the "
        "simulator)",
    )
    p.add_argument("--out", default="renders/mission", help="output directory")
    from cli.mission_rig import add_rig_options  # --rig-config, --truth (hardware rig)

    add_rig_options(p)
    from cli.live_option import add_live_option  # --live [PORT]: Foxglove

    add_live_option(p)
    from cli.mission_rig import remember_sim_defaults

    p.set_defaults(func=run)
    remember_sim_defaults(p, SIM_ONLY)


def run(args: argparse.Namespace) -> int:
    from control.mission import MissionConfig
    from control.search_planner import PlanError
    from evaluation.faults import parse_fail_eye
    from evaluation.mission_run import INTERRUPTED, exit_code, run_mission
    from evaluation.mission_summary import summary_lines

    if not (math.isfinite(args.search_budget_s) and 0 < args.search_budget_s <= 3600):
        raise CliError(f"--search-budget-s must be in (0, 3600] s, got {args.search_budget_s}")
    if not (math.isfinite(args.shift_budget_m) and 0 <= args.shift_budget_m <= 200):
        raise CliError(f"--shift-budget-m must be in 0..200 m, got {args.shift_budget_m}")
    fail_eye = parse_fail_eye(args.fail_eye)
    if not 1 <= args.frames <= MAX_TRACK_FRAMES:
        raise CliError(
            f"--frames must be >= 1 and <= {MAX_TRACK_FRAMES} (about an hour), got "
            f"{args.frames}; run longer missions in parts"
        )
    roi = _roi(args.roi_deg)
    hardware = args.rig_config is not None
    if args.truth is not None and not hardware:
        raise CliError("--truth scores a mission on a hardware rig: give --rig-config too")
    if hardware:
        from cli.mission_rig import refuse_sim_options

        refuse_sim_options(
            args, "a hardware rig (--rig-config) has its own world, target, camera mode and spec"
        )
    cfg = MissionConfig(
        search_mode=args.search,
        roi_rad=(math.radians(roi[0]), math.radians(roi[1])),
        track_frames=args.frames,
        follow=not args.no_follow,
        search_budget_s=args.search_budget_s,
        shift_budget_m=args.shift_budget_m,
        progress=not args.no_progress,
    )
    if hardware:
        out = check_out_dir(args.out, example="renders/mission")
        _check_frames_dir(args, out)
        mrig = _open_hardware(args)
        if mrig is None:
            return 1
    else:
        mrig, out = _sim_rig(args)
    try:
        doc = run_mission(
            mrig,
            cfg,
            out,
            fail_eye=fail_eye,
            record=args.record,
            around=_around(args),
            live_port=args.live,
            on_live=lambda url: print(f"live: {url} (Foxglove: open a WebSocket connection)"),
        )
    except PlanError as exc:
        raise CliError(f"--roi-deg {args.roi_deg}: {exc}") from None
    files = tuple(str(out / f) for f in ("mission.json", "telemetry.csv", "report.html"))
    print("\n".join(summary_lines(doc, files)))
    if doc["outcome"] == INTERRUPTED:
        sig = doc["interrupted"]["signal"]
        print(f"chameleon mission: interrupted by {sig}; the log is partial", file=sys.stderr)
    return exit_code(doc)


def _check_frames_dir(args: argparse.Namespace, out) -> None:
    if args.record and not is_empty_dir(out / "frames"):
        raise CliError(f"{out / 'frames'} is not empty; choose another --out or remove it")


def _around(args: argparse.Namespace):
    """What wraps the mission: SIGTERM as Ctrl-C, and (unless --no-progress) a status
    line on stderr every few seconds."""

    @contextlib.contextmanager
    def around(status):
        with contextlib.ExitStack() as stack:
            stack.enter_context(stop_signals_raise())
            if not args.no_progress:
                stack.enter_context(progress(status, prefix="  mission: "))
            yield

    return around


def _open_hardware(args: argparse.Namespace):
    """The hardware rig of --rig-config for the runner; None (after saying why) when a
    device does not answer."""
    from cli.mission_rig import open_mission_rig
    from hw.errors import RigError

    try:
        return open_mission_rig(args)
    except RigError as exc:  # a device that does not answer: the job failed
        print(f"the rig is not ready: device {exc.device}: {exc.message}", file=sys.stderr)
        return None
    except OSError as exc:  # a port or address that cannot be opened: fix the config
        raise CliError(f"--rig-config {args.rig_config}: cannot open a device: {exc}") from None


def _sim_rig(args: argparse.Namespace):
    """(MissionRig, out) of the simulator the flags describe, the target's motion set."""
    from evaluation.mission_rigs import sim_mission_rig
    from evaluation.target_path import load_target_path
    from synth.placement import stop_at_objects
    from synth.scene import target_rest_position

    path_xy = None if args.target_path is None else load_target_path(args.target_path)
    speed = TARGET_SPEED_M_S if args.target_speed_m_s is None else args.target_speed_m_s
    heading = TARGET_HEADING_DEG if args.target_heading_deg is None else args.target_heading_deg
    if not (math.isfinite(speed) and 0 <= speed <= 2.0):
        raise CliError(f"--target-speed-m-s must be in 0..2 m/s, got {speed}")
    out = check_out_dir(args.out, example="renders/mission")
    _check_frames_dir(args, out)
    spec, compiled, has_target = load_mission_inputs(args)
    if args.target_xyz is not None and not has_target:
        raise CliError(f"--target-xyz: scene {args.scene} has no [target] to place")
    start = None
    if has_target:  # on the ground at X,Y, clear of every object (synth.placement)
        start = (
            compiled.target.position_world_m
            if args.target_xyz is None
            else target_on_ground(compiled, args.target_xyz)
        )
    sim = make_sim_rig(args, spec, compiled)
    target = None
    if has_target:  # a scene without a target has none to move
        h = math.radians(heading)
        vel = speed * np.array([math.cos(h), math.sin(h)])

        def path(t_s: float) -> tuple[float, float]:
            if path_xy is not None:
                return path_xy(t_s)
            return tuple(np.asarray(start[:2], float) + vel * t_s)

        ground_xy = stop_at_objects(sim.scene, path)  # it stops where it meets an object

        def trajectory(t_s: float) -> tuple[float, float, float]:
            x, y = ground_xy(t_s)
            return target_rest_position(sim.scene, float(x), float(y))

        sim.set_target_trajectory(trajectory)
        target = {
            "start_world_m": [float(v) for v in trajectory(0.0)],
            "speed_m_s": speed,
            "heading_deg": heading,
            "path_file": args.target_path,
        }
    mrig = sim_mission_rig(sim, args.scene, args.seed, has_target=has_target, target=target)
    return mrig, out
