"""`chameleon validate DIR`: score a perception stack on a validation set against its truth.

The stack sees each sample with the truth withheld (the rig's reported calibration and
joints) and is scored against the truth by `evaluation.validation` (the definitions:
`evaluation.validation_scoring`; the file: docs/formats/validation.md). Writes
DIR/validation-STACK.json (or --out FILE) and the plot beside it (.png).

The project's stack finds the target its model was learned for: the packaged model is
the scenes' 0.30 m red ball. On a set of other targets (`dataset`'s default draws boxes,
cylinders and balls of several sizes and shades), `--model FILE` runs it with a model
learned for them (`chameleon learn-target` on the samples of another set, so that it is
not scored on its own examples).

A stack is any callable `MODULE:CALLABLE` taking ``frames: dict[str, hw.interface.Frame]``
(cameras "left" and "right", no truth) and returning a dict in the perception.json layout
of `chameleon perceive`: ``{"cameras": {side: {"detected": bool, "center_px": [u, v],
"bearing_deg": {"azimuth": ., "elevation": .}}}, "stereo": {"range_m": .}}`` (stereo
optional; bearings from each camera's optical centre in the robot's axes, azimuth right +,
elevation up +). A class is instantiated once, with no arguments, and its instance called.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from cli.main import CliError
from cli.out_dir import check_out_file
from cli.sim_options import HelpFormatter
from evaluation.validation import DEFAULT_PERCEPTION


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "validate",
        help="score a perception stack on a validation set (DIR/validation-STACK.json)",
        description=(
            "Run a perception stack on every sample of DIR (a `chameleon dataset` set or "
            "any recording) with the truth withheld, compare with the truth and write "
            "DIR/validation-STACK.json (STACK: 'project' for the project's stack, with "
            "'-MODEL' for --model, else MODULE.CALLABLE) and the plot beside it (.png). "
            "Exits 1 when the 95th percentile bearing error exceeds --max-bearing-error-deg."
        ),
        formatter_class=HelpFormatter,
    )
    p.add_argument("dir", help="dataset or recording directory (with recording.json)")
    p.add_argument(
        "--perception",
        default=DEFAULT_PERCEPTION,
        help="MODULE:CALLABLE of the stack (its signature: the README's `chameleon validate` "
        "section, or cli/validate_cmd.py's docstring)",
    )
    p.add_argument(
        "--model",
        default=None,
        help="the project's stack with this target model (a `chameleon learn-target` file) "
        "instead of the packaged one (the scenes' red ball)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes that run the stack side by side, each instantiating it once "
        "(the result is the same whatever their number)",
    )
    p.add_argument(
        "--max-bearing-error-deg",
        type=float,
        default=None,
        help="fail (exit 1) when the 95th percentile bearing error is larger (none: never)",
    )
    p.add_argument(
        "--out",
        default=None,
        help="the validation file (default DIR/validation-STACK.json); the plot goes beside "
        "it with the suffix .png",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from evaluation.validation import validate_set

    d = Path(args.dir)
    if not d.is_dir():
        what = "is not a directory" if d.exists() else "does not exist"
        raise CliError(f"{str(d)!r} {what}; give a dataset or recording directory")
    x = args.max_bearing_error_deg
    if x is not None and not (math.isfinite(x) and x > 0):
        raise CliError(f"--max-bearing-error-deg must be a positive number, got {x}")
    if not 1 <= args.workers <= 256:
        raise CliError(f"--workers must be at least 1 and at most 256, got {args.workers}")
    out = None
    if args.out is not None:
        out = check_out_file(args.out, example="renders/validation.json")
        if out.suffix != ".json":
            raise CliError(f"--out {args.out}: give a .json file (the plot goes beside it)")
    v = validate_set(d, args.perception, args.model, args.workers, x, out)
    summary, o = v.doc, v.doc["overall"]
    b = o["bearing_error_deg"]
    rate = "n/a" if o["detection_rate"] is None else f"{100 * o['detection_rate']:.0f} %"
    bear = (
        "no true detections"
        if b["n"] == 0
        else f"bearing error median {b['median']:.3f}, p95 {b['p95']:.3f}, max {b['max']:.3f} deg"
    )
    print(
        f"{v.doc['samples']} samples, {o['images']} images ({o['visible']} with the target "
        f"visible): detection rate {rate}, {o['false_detections']} false detections, {bear}"
    )
    for key in ("shape", "occlusion"):
        print(f"  by {key}: " + "; ".join(_brief(g, s) for g, s in summary["by"][key].items()))
    print(f"wrote {v.out} and {v.png}")
    others = sorted(set(summary["by"]["shape"]) - {"sphere", "unknown"})
    if args.perception == DEFAULT_PERCEPTION and args.model is None and others:
        print(
            f"note: the packaged target model is the scenes' 0.30 m ball, and this set's "
            f"targets include {'/'.join(others)}: learn a model for them from another set "
            f"(`chameleon learn-target SET --views 0 --out FILE`) and pass --model FILE",
            file=sys.stderr,
        )
    if v.passed is False:
        p95 = b["p95"]
        why = "no true detections" if p95 is None else f"p95 bearing error {p95:.3f} deg"
        print(f"FAILED: {why} > --max-bearing-error-deg {x:g}", file=sys.stderr)
        return 1
    return 0


def _brief(group: str, g: dict) -> str:
    """One group's figures in a few words: true detections of visible images, bearing
    error p95."""
    b = g["bearing_error_deg"]["p95"]
    return f"{group} {g['true_detections']}/{g['visible']} detected" + (
        "" if b is None else f", bearing p95 {b:.2f} deg"
    )
