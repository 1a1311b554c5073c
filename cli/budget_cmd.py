"""`chameleon budget`: the error budget of the realism profile - which error source costs
how much accuracy (evaluation.budget: the trials and the figures; docs/formats/budget.md:
the file). Writes DIR/budget.json and DIR/budget.png; prints the table (rms/max of each
figure per case).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from cli.main import CliError
from cli.sim_options import (
    HelpFormatter,
    add_realism_option,
    check_out_dir,
    load_realism_arg,
    number_type,
    seed_type,
)
from evaluation.budget import FIGURES, FOCAL_MM
from hw.atomic_io import write_bytes_atomic, write_text_atomic


def run(args: argparse.Namespace) -> int:
    from evaluation.budget import error_budget, plot_png
    from synth.scene import SceneError, compile_scene, load_scene

    if not 1 <= args.trials <= 1000:  # a bound against a typo's endless run
        raise CliError(f"--trials must be in 1..1000, got {args.trials}")
    check_out_dir(args.out)
    from hw.spec import RigSpec, SpecError

    try:
        RigSpec().sensor.mode(args.resolution)
    except SpecError as exc:
        raise CliError(f"--resolution: {exc}") from None
    profile = load_realism_arg(args.realism)
    try:
        compiled = compile_scene(load_scene(args.scene), args.seed)
    except SceneError as exc:
        raise CliError(f"--scene: {exc}") from None
    from perception.target_model import TargetModel

    sources = None
    if args.sources is not None:
        enabled = profile.enabled_sources()
        wanted = [x.strip() for x in args.sources.split(",") if x.strip()]
        unknown = [x for x in wanted if x not in enabled]
        if unknown or not wanted:
            raise CliError(
                f"--sources {args.sources!r}: choose from the profile's enabled sources "
                f"{', '.join(enabled) or '(none)'}"
            )
        sources = tuple(wanted)
    doc = error_budget(
        profile,
        compiled,
        args.scene,
        args.trials,
        args.resolution,
        TargetModel.load(),
        args.focal_mm,
        sources,
        on_case=lambda name, figs: print(_row(name, figs), flush=True),
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "budget.json", json.dumps(doc, indent=2, allow_nan=False) + "\n")
    write_bytes_atomic(out / "budget.png", plot_png(doc["sources"]))
    return 0


def _row(name: str, figs: dict) -> str:
    cells = []
    for k in FIGURES:
        s = figs[k]
        cells.append("-" if s["rms"] is None else f"{s['rms']:.3g}/{s['max']:.3g}")
    return f"{name:12s} " + " ".join(f"{c:>16s}" for c in cells)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "budget",
        help="error budget: accuracy lost to each realism error source",
        description=(
            "Run detection, stereo ranging and tracking against truth with each error "
            "source of the realism profile alone, none, and all together; write "
            "DIR/budget.json and DIR/budget.png and print the table (rms/max per figure)."
        ),
        formatter_class=HelpFormatter,
    )
    p.add_argument("--scene", default="sand", help="built-in scene or a .toml file")
    p.add_argument("--trials", type=int, default=5, help="seeded trials per source (1..1000)")
    p.add_argument("--seed", type=seed_type, default=0, help="scene seed")
    p.add_argument("--resolution", default="320x240", help="sensor readout mode")
    p.add_argument("--out", default="renders/budget", help="output folder")
    p.add_argument(
        "--focal-mm",
        type=number_type(6.0, 36.0, "mm"),
        default=FOCAL_MM,
        help="both lenses' focal length in every trial (the search detects at 6 mm)",
    )
    p.add_argument(
        "--sources",
        default=None,
        help="comma-separated error sources to run alone (default: every enabled one)",
    )
    add_realism_option(p, "realistic")
    p.set_defaults(func=run)
