"""`chameleon dataset`: a randomised, crash-safe synthetic validation set with exact truth.

Sample i of a set draws everything from (seed, i) alone (synth.dataset.randomise, ranges
in synth/dataset/default_config.toml or --config FILE): the scene variant (terrain
roughness, sun and sky, distractors including reddish ones, the target's shape, size and
shade), the robot's pose on the terrain, the target's place (near, far, in or out of view,
partly occluded) and the rig's joints and zooms (tracking-like or search-like). The set:
DIR/manifest.json, DIR/samples/<id>/ (the capture layout of `chameleon render` plus
instance and semantic masks, ROS camera_info and sample.json), DIR/coco.json and
DIR/recording.json (so `synth.replay.ReplayRig` and `chameleon perceive DIR` read it), and
with --mcap an MCAP file per sequence (synth.dataset.sequence_mcap) in DIR/mcap/; with
--normals, --flow and --bop surface normals, optical flow and the BOP layout
(docs/formats/dataset-outputs.md).
Samples appear whole or not at all; the same command finishes a killed run.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from cli.main import CliError
from cli.out_dir import check_out_dir
from cli.sim_options import (
    HelpFormatter,
    add_realism_option,
    add_render_options,
    number_type,
    seed_type,
)

REALISM_PRESETS = ("ideal", "realistic", "pessimistic")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "dataset",
        help="render a randomised validation set with ground truth (or --verify one)",
        description=(
            "Render COUNT random stereo samples with exact ground truth into OUT (see the "
            "README's dataset section for the layout). Every sample depends on (seed, i) "
            "alone, whatever --workers or --executor. Running the same command again "
            "finishes an interrupted set; into a set made with another config it refuses "
            "unless --force. `--verify DIR` checks every checksum of a set."
        ),
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "--scene",
        action="append",
        default=None,
        help="built-in scene (flat, sand) or a .toml file; repeat for several, or 'all' "
        "(default: all); variants take the scenes in turn",
    )
    p.add_argument(
        "--count",
        "--views",
        type=number_type(lo=1, integer=True),
        default=20,
        help="number of samples",
    )
    p.add_argument("--seed", type=seed_type, default=0, help="the set's seed")
    add_render_options(p, resolution="640x480", preset="validation")
    p.add_argument("--config", default=None, help="TOML file of randomisation ranges")
    add_realism_option(p)  # recorded in the manifest
    p.add_argument(
        "--workers",
        type=number_type(lo=1, integer=True),
        default=1,
        help="local worker processes (or actors)",
    )
    p.add_argument(
        "--executor",
        default=None,
        choices=["serial", "processes", "ray"],
        help="where samples render (default: processes when --workers > 1, else serial)",
    )
    p.add_argument("--address", default=None, help="Ray cluster address (with --executor ray)")
    p.add_argument(
        "--mcap",
        action="store_true",
        help="also write an MCAP file (ROS 2 messages, Foxglove opens it) per sequence of "
        "samples sharing a scene variant, into DIR/mcap/",
    )
    p.add_argument(
        "--normals",
        action="store_true",
        help="also write each camera's surface normals (<camera>_normals.png: 16-bit, "
        "camera optical frame; docs/formats/dataset-outputs.md)",
    )
    p.add_argument(
        "--flow",
        action="store_true",
        help="also write forward and backward optical flow between consecutive samples "
        "of a sequence (<camera>_flow_forward.flo, _backward.flo, Middlebury format)",
    )
    p.add_argument(
        "--bop",
        action="store_true",
        help="also write the BOP layout (scene_gt.json, scene_camera.json, rgb, depth, "
        "models) per sequence, into DIR/bop/",
    )
    p.add_argument("--force", action="store_true", help="replace a set made with another config")
    p.add_argument("--verify", metavar="DIR", default=None, help="check a set's checksums")
    p.add_argument("--out", default="renders/dataset", help="output directory")
    p.set_defaults(func=run)


def resolve_realism(text: str) -> str:
    """The realism profile's name as the set records it (a preset, or a file's absolute
    path), after synth.realism has checked it. The one place the flag is read:
    synth.dataset.rig_access hands the profile to each sample's rig."""
    from synth.realism.profile import load_realism

    try:
        load_realism(text)
    except (ValueError, OSError) as exc:
        raise CliError(f"--realism {text}: {exc}") from None
    return text if text in REALISM_PRESETS else str(Path(text).resolve())


def _scenes(values: list[str] | None) -> tuple[str, ...]:
    from synth.scene import SceneError, builtin_scenes, load_scene

    names: list[str] = []
    for v in values or ["all"]:
        names += builtin_scenes() if v == "all" else [v]
    for n in names:
        try:
            load_scene(n)
        except SceneError as exc:
            raise CliError(str(exc)) from None
    return tuple(str(Path(n).resolve()) if n.endswith(".toml") else n for n in names)


def build_job(args: argparse.Namespace):
    """The synth.dataset Job the arguments describe; CliError names what is wrong."""
    from hw.spec import RigSpec, SpecError
    from synth.dataset.config import ConfigError, load_config
    from synth.dataset.worker import Job

    if not 1 <= args.count <= 1_000_000:  # a bound only against a typo's endless run
        raise CliError(f"--count must be at least 1 and at most 1000000, got {args.count}")
    if not 1 <= args.workers <= 256:
        raise CliError(f"--workers must be at least 1 and at most 256, got {args.workers}")
    # a set is resumed in place, so OUT may hold files; it must be a writable directory
    check_out_dir(args.out, example="renders/dataset")
    if args.address and args.executor != "ray":
        raise CliError("--address needs --executor ray")
    try:
        spec = RigSpec.load(args.rig)
        spec.sensor.mode(args.resolution)
        if any(spec.sensor.distortion):
            raise SpecError(
                "the simulator renders no lens distortion; set [sensor] distortion to "
                "[0, 0, 0, 0, 0] in the rig file for simulation"
            )
        config = load_config(args.config)
    except (SpecError, ConfigError) as exc:
        raise CliError(str(exc)) from None
    scenes = _scenes(args.scene)
    realism = resolve_realism(args.realism)
    executor = args.executor or ("processes" if args.workers > 1 else "serial")
    threads = max(1, (os.cpu_count() or 1) // args.workers) if args.workers > 1 else 0
    job = Job(
        out=str(Path(args.out)),
        scenes=scenes,
        seed=args.seed,
        backend=args.backend,
        preset=args.preset,
        resolution=args.resolution,
        realism=realism,
        rig=str(Path(args.rig).resolve()) if args.rig else None,
        config=config,
        count=args.count,
        threads=threads,
        mcap=bool(args.mcap),
        normals=bool(args.normals),
        flow=bool(args.flow),
        bop=bool(args.bop),
    )
    return job, executor


def run(args: argparse.Namespace) -> int:
    if args.verify is not None:
        return _verify(Path(args.verify))
    from synth.dataset.run import DatasetError, generate

    job, executor = build_job(args)
    try:
        s = generate(job, executor, args.workers, args.address, args.force)
    except DatasetError as exc:
        raise CliError(str(exc)) from None
    c = s["counts"]
    rate = s["made"] / s["wall_s"] * 3600 if s["made"] and s["wall_s"] > 0 else 0.0
    sec = s["seconds"]
    split = ", ".join(f"{k} {v:.1f} s" for k, v in sec.items())
    print(
        f"wrote {c['samples']} samples to {job.out} ({s['made']} made now, {s['already']} "
        f"already there) in {s['wall_s']:.1f} s ({rate:.0f} samples/h on {executor}"
        f"{'' if executor == 'serial' else f' x{args.workers}'}; {split})"
    )
    print(
        f"  target visible in {c['target_visible_images']} of {c['images']} images; "
        f"{c['annotations']} COCO annotations; scenes {c['by_scene']}; views {c['by_mode']}"
    )
    return 0


#: problems `--verify` prints before it counts the rest
PROBLEMS_SHOWN = 20


def _verify(out: Path) -> int:
    from synth.dataset.manifest import verify

    if not out.is_dir():
        raise CliError(f"--verify {out}: no such directory")
    problems = verify(out)
    for p in problems[:PROBLEMS_SHOWN]:
        print(f"  {p}", file=sys.stderr)
    if len(problems) > PROBLEMS_SHOWN:
        print(f"  ... and {len(problems) - PROBLEMS_SHOWN} more", file=sys.stderr)
    if problems:
        print(f"{out}: {len(problems)} problem(s)", file=sys.stderr)
        return 1
    print(f"{out}: every file matches its checksum")
    return 0
