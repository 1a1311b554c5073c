"""`chameleon experiment search`: the three search modes over the same seeded target
placements (evaluation.experiment: the placements, trials, executors and figures;
docs/formats/experiment.md: the file). Writes DIR/experiment.json, DIR/experiment.png and
DIR/report.html; prints the per-mode table.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from cli.main import CliError
from cli.sim_options import HelpFormatter, add_realism_option, load_realism_arg
from evaluation.experiment import MODES, SCENES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "experiment",
        help="experiments over many seeded missions (search: the three search modes)",
        description=(
            "`experiment search`: run the negative, synchronous and fixed search modes "
            "over the same seeded target placements on both scenes and write "
            "DIR/experiment.json (per-mode statistics, per trial rows, the realism "
            "profile), DIR/experiment.png and DIR/report.html."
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
    add_realism_option(p, "ideal")  # recorded in experiment.json
    from cli.mission_rig import add_rig_options  # --rig-config, --truth: a hardware rig

    add_rig_options(p)
    p.add_argument("--out", default="renders/experiment", help="output directory")
    p.set_defaults(func=run)
    from cli.mission_rig import remember_sim_defaults

    remember_sim_defaults(p, SIM_ONLY)


def run(args: argparse.Namespace) -> int:
    from cli.sim_options import check_out_dir
    from evaluation.experiment import search_experiment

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
    if args.truth is not None and args.rig_config is None:
        raise CliError("--truth scores trials on a hardware rig: give --rig-config too")
    if args.rig_config is not None:
        return _run_on_rig(args, modes)
    load_realism_arg(args.realism)  # a bad profile is named before any trial runs
    check_out_dir(args.out)
    doc = search_experiment(
        args.out,
        scenes,
        modes,
        trials=args.trials,
        seed=args.seed,
        budget_s=args.budget_s,
        realism=args.realism,
        executor=args.executor or ("processes" if args.workers > 1 else "serial"),
        workers=args.workers,
        address=args.address,
    )
    _print(doc)
    out = Path(args.out)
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


#: the simulator's options, refused on a hardware rig where they cannot act
SIM_ONLY = ("scenes", "seed", "realism", "workers", "executor", "address")


def _run_on_rig(args: argparse.Namespace, modes: list[str]) -> int:
    """The experiment on the hardware rig of --rig-config (evaluation.experiment)."""
    import sys

    from cli.mission_rig import open_mission_rig, refuse_sim_options
    from cli.sim_options import check_out_dir
    from evaluation.experiment import rig_experiment
    from hw.errors import RigError

    refuse_sim_options(args, "on a hardware rig (--rig-config) the target stands where it stands")
    check_out_dir(args.out)
    try:
        mrig = open_mission_rig(args)
    except RigError as exc:
        print(f"the rig is not ready: device {exc.device}: {exc.message}", file=sys.stderr)
        return 1
    except OSError as exc:
        raise CliError(f"--rig-config {args.rig_config}: cannot open a device: {exc}") from None
    doc = rig_experiment(
        args.out,
        mrig,
        modes,
        trials=args.trials,
        budget_s=args.budget_s,
        progress=lambda m: print(f"  {m}", file=sys.stderr, flush=True),
    )
    _print(doc)
    print(f"wrote {args.out}/experiment.json, experiment.png, report.html")
    return 0
