"""`chameleon calibrate`: a checkerboard calibration of one camera per zoom step, written as
the camera's zoom table (`[[cameras.<side>.zoom_table]]`, hw.zoom_table) into a rig config.

Two rigs:
- ``--rig-config FILE``: the hardware rig of FILE (hw.hardware_rig). A person moves the
  board in front of the camera at each zoom step; frames where the board is found and
  held still (two frames agreeing within 1 px) at a pose unlike the ones kept so far
  become views. Then, for each pair of neighbouring steps, the board is fixed filling
  the longer step's view (the zoom link). The table goes into FILE (or --out).
- ``--scene NAME``: the simulator, on the realism profile of --realism (default
  realistic: the rig the renderer draws differs from the nominal one). The simulator
  moves the board; the report compares what was calibrated, and what the rig nominally
  believed, with the intrinsics the renderer drew. The table goes into --out.

Prints one JSON object (the table and its figures) on stdout; progress goes to stderr.
Exit 2 for bad input (nothing written), 1 when the calibration fails (too few views).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from cli.main import CliError
from cli.sim_options import add_realism_option, parse_numbers, seed_type

DEFAULT_STEPS_MM = "6,12,24,36"
#: pyrender options for the board: 4x MSAA and the widest pixel filter stand in for a
#: lens's blur, so corners are not aliased (without them corner errors double, README)
SIM_BACKEND_OPTIONS = {"msaa_samples": 4, "pixel_filter_px": 0.7}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="checkerboard calibration per zoom step -> the rig config's zoom table",
        description=(
            "Calibrate one camera's intrinsics and distortion at each zoom step with a "
            "checkerboard (OpenCV) and write them as [[cameras.<side>.zoom_table]] into a "
            "rig config. On a hardware rig (--rig-config) a person moves the board; on the "
            "simulator (--scene) the board is moved for you and the result is compared with "
            "the intrinsics the renderer drew."
        ),
    )
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--rig-config", help="hardware rig config (TOML) to calibrate and update")
    where.add_argument("--scene", help="simulate instead: built-in scene (flat, sand) or a .toml")
    p.add_argument("--camera", required=True, choices=["left", "right"], help="which camera")
    p.add_argument(
        "--zoom-steps-mm",
        default=DEFAULT_STEPS_MM,
        help=f"focal lengths to calibrate at, mm (default {DEFAULT_STEPS_MM})",
    )
    p.add_argument(
        "--views", type=int, default=16, help="board views per zoom step, 3..500 (default 16)"
    )
    p.add_argument("--board", default="9x6", help="inner corners COLSxROWS (default 9x6)")
    p.add_argument("--square-mm", type=float, default=30.0, help="square size, mm (default 30)")
    p.add_argument(
        "--out",
        help="TOML file the zoom table goes into (created or updated; required with "
        "--scene; default with --rig-config: that file)",
    )
    p.add_argument("--report", help="also write the JSON report to this file")
    p.add_argument(
        "--tangential", action="store_true", help="fit tangential distortion p1, p2 as well"
    )
    p.add_argument(
        "--timeout-s",
        type=float,
        default=300.0,
        help="hardware: seconds per zoom step to collect the views (default 300)",
    )
    g = p.add_argument_group("simulator (--scene)")
    g.add_argument("--resolution", default="640x480", help="sensor readout mode (default 640x480)")
    g.add_argument("--seed", type=seed_type, default=0, help="scene, noise and rig unit seed")
    g.add_argument("--rig", default=None, help="TOML file overriding the rig spec")
    add_realism_option(g, "realistic")
    p.set_defaults(func=run)


def _parse_board(args: argparse.Namespace):
    from perception.calibration import Board

    try:
        cols, rows = (int(v) for v in args.board.lower().split("x"))
        if not (math.isfinite(args.square_mm) and 0 < args.square_mm <= 1000):
            raise ValueError
        return Board(cols, rows, args.square_mm * 1e-3)
    except ValueError:
        raise CliError(
            f"--board takes inner corners COLSxROWS (each >= 3, e.g. 9x6) and --square-mm a "
            f"size in (0, 1000] mm; got --board {args.board!r} --square-mm {args.square_mm!r}"
        ) from None


def _check_args(args: argparse.Namespace) -> tuple[list[float], Path]:
    steps = parse_numbers(args.zoom_steps_mm, "--zoom-steps-mm", tuple(range(1, 17)), "mm")
    if any(f <= 0 for f in steps) or len(set(steps)) != len(steps):
        raise CliError(
            f"--zoom-steps-mm takes distinct focal lengths > 0, got {args.zoom_steps_mm!r}"
        )
    if not 3 <= args.views <= 500:
        raise CliError(f"--views must be in 3..500 (a calibration needs 3 views), got {args.views}")
    if not (math.isfinite(args.timeout_s) and 0 < args.timeout_s <= 3600):
        raise CliError(f"--timeout-s must be in (0, 3600] s, got {args.timeout_s}")
    if args.scene is not None and not args.out:
        raise CliError("--scene needs --out FILE (the TOML file the zoom table goes into)")
    out = Path(args.out or args.rig_config)
    if args.rig_config is not None and not Path(args.rig_config).is_file():
        raise CliError(f"--rig-config {args.rig_config}: no such file")
    if args.report and Path(args.report).is_dir():
        raise CliError(f"--report {args.report} is a folder; give a file name")
    return steps, out


def _table(run, camera: str):
    from hw.zoom_table import ZoomEntry, ZoomTable

    return ZoomTable(
        [
            ZoomEntry(
                focal_mm=s.focal_mm,
                width=s.width,
                height=s.height,
                fx=s.fx,
                fy=s.fy,
                cx=s.cx,
                cy=s.cy,
                dist=tuple(s.dist),
                rms_px=round(s.rms_px, 4),
                views=s.views,
                dist_fixed=s.dist_fixed,
                principal_fixed=s.principal_fixed,
            )
            for s in run.steps
        ]
    )


def _check_writable(out: Path, camera: str, steps: list[float], size: tuple[int, int]) -> None:
    """Refuse now, not after the calibration, a file the table could not be written into."""
    from hw.zoom_table import ZoomEntry, ZoomTable, ZoomTableError, write_zoom_table

    w, h = size
    dummy = ZoomTable(
        [ZoomEntry(f, w, h, 1000.0, 1000.0, (w - 1) / 2, (h - 1) / 2, (0.0,) * 5) for f in steps]
    )
    try:
        write_zoom_table(out, camera, dummy, dry_run=True)
    except ZoomTableError as exc:
        raise CliError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    steps, out = _check_args(args)
    board = _parse_board(args)
    if args.scene is not None:
        return _run_sim(args, steps, out, board)
    return _run_hardware(args, steps, out, board)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _finish(args, run, out: Path, report: dict) -> int:
    from hw.atomic_io import write_text_atomic
    from hw.zoom_table import write_zoom_table

    table = _table(run, args.camera)
    rms = [s.rms_px for s in run.steps]
    comment = (
        f"camera {args.camera}, {board_text(args)} board, {len(run.steps)} steps, "
        f"RMS reprojection {min(rms):.3f}-{max(rms):.3f} px"
    )
    report["zoom_table"] = {"file": str(out), "table": f"cameras.{args.camera}.zoom_table"}
    report = _finite(report)
    text = json.dumps(report, allow_nan=False, indent=1)  # made before anything is written
    write_zoom_table(out, args.camera, table, comment)
    if args.report:
        write_text_atomic(args.report, text + "\n")
    print(json.dumps(report, allow_nan=False))
    return 0


def _finite(obj):
    """The report with non-finite numbers (a degenerate fit's standard deviation) as null."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def board_text(args) -> str:
    return f"{args.board} ({args.square_mm:g} mm squares)"


def _step_report(run) -> list[dict]:
    links = {lk.focal_b_mm: lk for lk in run.links}
    direct = {s.focal_mm: s for s in run.direct}
    out = []
    for s in run.steps:
        d = s.to_json()
        d["direct_fit"] = {k: getattr(direct[s.focal_mm], k) for k in ("fx", "fy", "cx", "cy")}
        d["direct_fit"]["rms_px"] = direct[s.focal_mm].rms_px
        lk = links.get(s.focal_mm)
        if lk is not None:
            d["zoom_link"] = {
                "from_mm": lk.focal_a_mm,
                "scale": lk.scale,
                "rms_px": lk.rms_px,
                "corners": lk.corners,
            }
        out.append(d)
    return out


def _run_sim(args, steps: list[float], out: Path, board) -> int:
    from evaluation.calibration import score_steps
    from hw.spec import SpecError
    from perception.calibration import calibrate_camera
    from synth.calibration_board import BoardMover, BoardRig, CheckerboardSpec, board_scene
    from synth.ground_truth import TruthRequest
    from synth.sim_rig import SimRig

    spec, compiled, profile = _sim_inputs(args)
    lens = spec.lens
    bad = [f for f in steps if not lens.focal_min_mm <= f <= lens.focal_max_mm]
    if bad:
        raise CliError(
            f"--zoom-steps-mm {bad} lie outside the lens's {lens.focal_min_mm:g}.."
            f"{lens.focal_max_mm:g} mm"
        )
    mode = spec.sensor.mode(args.resolution)
    _check_writable(out, args.camera, steps, (mode.width, mode.height))
    spec_b = CheckerboardSpec(board.cols, board.rows, board.square_m)
    try:
        sim = SimRig(
            resolution=args.resolution,
            seed=args.seed,
            spec=spec,
            compiled=board_scene(compiled, spec_b),
            backend_options=SIM_BACKEND_OPTIONS,
            realism=profile,
        )
    except (SpecError, ValueError) as exc:
        raise CliError(str(exc)) from None
    sim.truth_request = TruthRequest(target=True)
    try:
        holder = BoardRig(sim, spec_b)
        mover = BoardMover(holder, args.views, seed=args.seed)
        try:
            run = calibrate_camera(
                sim.rig_view(),
                args.camera,
                board,
                steps,
                args.views,
                before_grab=mover,
                still_frames=1,
                max_frames_per_step=3 * args.views,
                tangential=args.tangential,
                log=_log,
            )
        except RuntimeError as exc:
            print(f"chameleon calibrate: failed: {exc}", file=sys.stderr)
            return 1
        rows = _step_report(run)
        score_steps(run, rows, args.camera, sim.truth)
    finally:
        sim.close()
    report = {
        "rig": "simulator",
        "scene": args.scene,
        "realism": profile.name,
        "seed": args.seed,
        "resolution": args.resolution,
        "camera": args.camera,
        "board": {"cols": board.cols, "rows": board.rows, "square_m": board.square_m},
        "steps": rows,
    }
    return _finish(args, run, out, report)


def _sim_inputs(args):
    from cli.sim_options import load_sim_inputs

    ns = argparse.Namespace(**vars(args))
    ns.out = None  # --out is a file here, not the folder load_sim_inputs checks
    spec, compiled = load_sim_inputs(ns)
    return spec, compiled, ns.realism_profile


def _run_hardware(args, steps: list[float], out: Path, board) -> int:
    try:
        from hw.hardware_rig import RigConfigError, open_hardware_rig
    except ImportError:
        raise CliError(
            "this build has no hardware rig (hw.hardware_rig); calibrate on the simulator "
            "with --scene, or install a build with the drivers"
        ) from None
    from hw.errors import RigError
    from perception.calibration import calibrate_camera

    try:
        rig = open_hardware_rig(args.rig_config)
    except RigConfigError as exc:
        raise CliError(str(exc)) from None
    try:
        mode = rig.spec.sensor.mode(rig.resolution)
        _check_writable(out, args.camera, steps, (mode.width, mode.height))
        _log(
            f"calibrating the {args.camera} camera with a {board_text(args)} board: at each "
            "zoom step hold the board still in varied poses (tilted up to ~40 deg, near each "
            "corner of the image); a view is taken when it is found and still"
        )
        try:
            run = calibrate_camera(
                rig,
                args.camera,
                board,
                steps,
                args.views,
                still_frames=2,
                view_timeout_s=args.timeout_s,
                tangential=args.tangential,
                log=_log,
            )
        except (RuntimeError, RigError) as exc:
            print(f"chameleon calibrate: failed: {exc}", file=sys.stderr)
            return 1
    finally:
        rig.safe_stop()
        rig.close()
    report = {
        "rig": str(args.rig_config),
        "camera": args.camera,
        "resolution": rig.resolution,
        "board": {"cols": board.cols, "rows": board.rows, "square_m": board.square_m},
        "steps": _step_report(run),
    }
    return _finish(args, run, out, report)
