"""`chameleon perceive DIR`: the perception pipeline on a capture directory.

Reads DIR/capture.json (schema chameleon.capture/1, as `chameleon render`, a dataset or a
hardware recording writes it) and the images it names, ignores any ground truth in it,
and writes DIR/perception.json (schema chameleon.perception/1)::

    {"schema": "chameleon.perception/1", "model": ..., "cameras": {
        "left": {"detected": ., "center_px": [u, v], "bearing_deg": {"azimuth": .,
                 "elevation": .}, "confidence": ., "bbox_px": [x0, y0, x1, y1], "truncated": .,
                 "range_mono_m": ., "range_source": "known size" | "ground plane",
                 "focus_rank": ., "foci_px": [[u, v, saliency], ...]},
        "right": {...}},
     "stereo": {"range_m": ., "position_robot_m": [x, y, z], "bearing_deg": {...}}}

Bearings are from each camera's optical centre in the robot's axes (azimuth right +,
elevation up +); the stereo range is from the midpoint of the two optical centres and
`stereo` is present only when both eyes see the target. `range_mono_m` is one eye's range
to the target's centre, from the model's known target size or else the ground plane
(`range_source`). Fields of an undetected camera are null.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cli.main import CliError
from cli.out_dir import check_out_file
from hw.atomic_io import write_json_atomic
from perception.perception_doc import SCHEMA


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "perceive",
        help="find the target in a capture directory and write DIR/perception.json",
        description=(
            "Run saliency, recognition, bearing and stereo on DIR/left.png and right.png "
            "with the joint state and intrinsics of DIR/capture.json (any ground truth in "
            "it is ignored) and write DIR/perception.json."
        ),
    )
    p.add_argument(
        "dir",
        help="capture directory (with capture.json), or a recording or dataset "
        "(with recording.json: every capture in it)",
    )
    p.add_argument(
        "--model", default=None, help="target model JSON (default: the packaged red target)"
    )
    p.add_argument("--out", default=None, help="output file (default DIR/perception.json)")
    p.set_defaults(func=run)


def perceive_capture(cap_dir: str | Path, model_path: str | Path | None = None) -> dict:
    """The perception.json document of one capture directory (truth never read): the
    project's stack (perception.perception_doc, the builder `validate` scores too) on
    the capture's frames, with the schema and the model file."""
    from perception.perception_doc import ProjectPerception
    from perception.target_model import DEFAULT_MODEL_PATH, TargetModel
    from synth.capture_io import CaptureError, read_capture

    try:
        cap = read_capture(cap_dir, with_truth=False)
    except CaptureError as exc:
        raise CliError(str(exc)) from None
    mp = Path(model_path) if model_path is not None else DEFAULT_MODEL_PATH
    try:
        model = TargetModel.load(mp)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    return {"schema": SCHEMA, "model": str(mp), **ProjectPerception(model)(dict(cap.frames))}


def run(args: argparse.Namespace) -> int:
    rec = Path(args.dir) / "recording.json"
    if rec.is_file():
        return _run_recording(args, Path(args.dir), _read_index(rec))
    out = Path(args.dir) / "perception.json"
    if args.out is not None:
        out = check_out_file(args.out, example="renders/perception.json")
    doc = perceive_capture(args.dir, args.model)
    write_json_atomic(out, doc, nonfinite="null")  # null: not measured
    for side, c in doc["cameras"].items():
        if c["detected"]:
            b = c["bearing_deg"]
            print(
                f"{side}: target at ({c['center_px'][0]:.1f}, {c['center_px'][1]:.1f}) px, "
                f"azimuth {b['azimuth']:.2f} deg, elevation {b['elevation']:.2f} deg, "
                f"confidence {c['confidence']:.2f}"
            )
        else:
            print(f"{side}: no target")
    if "stereo" in doc:
        print(f"stereo: range {doc['stereo']['range_m']:.3f} m")
    print(f"wrote {out}")
    return 0


def _read_index(path: Path) -> dict:
    """recording.json with its captures listed (synth.replay.read_recording_index), or a
    CliError naming the file."""
    from synth.replay import read_recording_index

    try:
        index = read_recording_index(path.parent)
    except (OSError, ValueError) as exc:
        raise CliError(f"{path}: not a recording index ({type(exc).__name__}: {exc})") from None
    return {**index.header, "captures": index.captures}


def _run_recording(args: argparse.Namespace, rec_dir: Path, index: dict) -> int:
    """Every capture of a recording or dataset: perception.json in each capture directory."""
    if args.out is not None:
        raise CliError(
            "--out applies to one capture; a recording gets DIR/NNNNNN/perception.json per "
            "capture: drop --out"
        )
    names = index.get("captures", [])
    detected = 0
    for i, name in enumerate(names):
        doc = perceive_capture(rec_dir / name, args.model)
        write_json_atomic(rec_dir / name / "perception.json", doc, nonfinite="null")
        detected += sum(bool(c["detected"]) for c in doc["cameras"].values())
        if (i + 1) % max(1, len(names) // 10) == 0:
            print(f"  {i + 1}/{len(names)} captures", file=sys.stderr)
    print(
        f"wrote perception.json in {len(names)} captures of {rec_dir} "
        f"(target detected in {detected} images)"
    )
    return 0
