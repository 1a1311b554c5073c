"""`chameleon learn-target`: learn the perception's target model from rendered examples.

Renders views of the built-in scenes with the target at random places ahead of the robot
(pyrender, masks from the simulator), or reads capture directories that have masks (a
dataset or recording directory stands for every capture it lists), and
writes the colour model (schema chameleon.target_model/1) to --out (default
renders/target_model.json), which `chameleon perceive --model FILE` and
`perception.pipeline.Perception(model=TargetModel.load(FILE))` load. The packaged model
(perception/models/red_target.json, made with the defaults) is never overwritten.

The model also records the target's diameter, the known size of the target the robot is
built to find: --diameter-m, or else the examples' own target when every one of them is a
ball of one size (the scenes' `[target]` tables, a capture's `target`); and how much
narrower than its true angular diameter the detections come out on the examples whose
range is known (`perception.target_size`). With examples of several sizes, or not balls,
and no --diameter-m, it records none: one eye then ranges from the ground plane.

Whether the target is round (a ball, whose hidden part the visible arc of its outline
completes) comes from the examples' recorded shapes where every example records one (a
set of boxes, cylinders and balls is not round), else from their silhouettes.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from cli.main import CliError
from cli.out_dir import check_out_file
from cli.sim_options import number_type, seed_type


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "learn-target",
        help="learn the target model from rendered frames (or capture directories with masks)",
        description=(
            "Learn the colour model of the target from example images and their target "
            "masks: rendered views of --scenes, plus any capture directories given."
        ),
    )
    p.add_argument(
        "captures",
        nargs="*",
        help="capture directories with *_mask.png, or a dataset or recording directory "
        "(every capture its recording.json lists)",
    )
    p.add_argument(
        "--scenes", default="flat,sand", help="scenes to render examples of (default flat,sand)"
    )
    p.add_argument(
        "--views",
        type=number_type(0, 1000, integer=True),
        default=12,
        help="rendered stereo views per scene (default 12)",
    )
    p.add_argument(
        "--seed", type=seed_type, default=1000, help="seed of the rendered examples (default 1000)"
    )
    p.add_argument(
        "--resolution", default="320x240", help="sensor mode of the renders (default 320x240)"
    )
    p.add_argument(
        "--diameter-m",
        type=number_type(0.001, 100.0, unit="m"),
        default=None,
        help="diameter of the target the robot is built to find (default: the examples' "
        "target, when all are balls of one size; else none)",
    )
    p.add_argument(
        "--out",
        default="renders/target_model.json",
        help="model file to write (default renders/target_model.json; load it with "
        "`chameleon perceive --model FILE`); the packaged model is never overwritten",
    )
    p.set_defaults(func=run)


#: a size sample's target must be this much in view (a hidden part narrows it)
SIZE_VISIBLE_MIN = 0.95


@dataclass
class Examples:
    """(image, mask) pairs for the colour model; size samples (frame, true range, true
    diameter) for the width bias; the shape and size of each example's target (None:
    unknown)."""

    pairs: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    sizes: list = field(default_factory=list)
    targets: list[tuple[str, float] | None] = field(default_factory=list)

    def add(self, frame, truth, target: tuple[str, float] | None) -> None:
        from perception.target_size import SizeSample

        self.pairs.append((frame.image, truth.mask))
        self.targets.append(target)
        t = truth.target
        if target is not None and t is not None and t.visible_fraction >= SIZE_VISIBLE_MIN:
            self.sizes.append(SizeSample(frame, float(t.range_m), float(target[1])))


def rendered_examples(
    scene: str, seed: int, n_views: int, resolution: str = "320x240", into: Examples | None = None
) -> Examples:
    """Both cameras' frames of `n_views` random views with the target, as `Examples`."""
    from synth.ground_truth import TruthRequest
    from synth.sim_rig import SimRig
    from synth.views import aim_eyes, ground_point_ahead

    out = Examples() if into is None else into
    rng = np.random.default_rng([seed, 3])
    rig = SimRig(scene=scene, resolution=resolution, seed=seed, backend="pyrender")
    target = (rig.scene.target.shape, float(rig.scene.target.size_m))
    try:
        for _ in range(n_views):
            p = ground_point_ahead(rig.scene, rng, (2.0, 12.0))
            rig.set_target(p)
            offset = np.radians(rng.uniform([-12.0, -8.0], [12.0, 8.0]))
            aim_eyes(rig, p, offset_rad=tuple(offset))
            frames, truths = rig.capture_truth(request=TruthRequest(mask=True))
            for side, f in frames.items():
                out.add(f, truths[side], target)
    finally:
        rig.close()
    return out


def _capture_target(cap_dir: str) -> tuple[str, float] | None:
    """(shape, size_m) of a capture's target from its capture.json, None when unknown."""
    t = json.loads((Path(cap_dir) / "capture.json").read_text()).get("target")
    if isinstance(t, dict) and isinstance(t.get("shape"), str):
        size = t.get("size_m")
        if isinstance(size, int | float) and math.isfinite(size) and size > 0:
            return t["shape"], float(size)
    return None


def _diameter(args: argparse.Namespace, ex: Examples) -> tuple[float | None, str]:
    """(the target's diameter to record, where it comes from)."""
    if args.diameter_m is not None:
        return float(args.diameter_m), "--diameter-m"
    kinds = set(ex.targets)
    if None in kinds:
        return None, "some examples do not say their target's size; give --diameter-m"
    shapes = {k[0] for k in kinds}
    sizes = sorted({k[1] for k in kinds})
    if shapes != {"sphere"}:
        return None, f"the examples' targets are {'/'.join(sorted(shapes))}, not all balls"
    if sizes[-1] - sizes[0] > 1e-3:
        return None, (
            f"the examples' balls are {sizes[0]:g}-{sizes[-1]:g} m across, not one size; "
            f"give --diameter-m"
        )
    return sizes[0], "the examples' target"


def _round(ex: Examples, from_silhouettes: bool) -> tuple[bool, str]:
    """(is the target round, why): the examples' recorded shapes when every example has
    one, else what the silhouettes said (`learn_target_model`)."""
    if ex.targets and None not in ex.targets:
        shapes = sorted({t[0] for t in ex.targets})
        if shapes == ["sphere"]:
            return True, "round (the examples' targets are balls)"
        return False, f"not round (the examples' targets are {'/'.join(shapes)})"
    return from_silhouettes, f"{'' if from_silhouettes else 'not '}round (from the silhouettes)"


def _capture_dirs(given: list[str]) -> list[str]:
    """The capture directories to learn from: each given one, or for a dataset or
    recording directory (one with recording.json) every capture it lists."""
    out = []
    for d in given:
        rec = Path(d) / "recording.json"
        if not rec.is_file():
            out.append(d)
            continue
        from synth.replay import read_recording_index

        try:
            names = read_recording_index(d).captures
        except (OSError, ValueError) as exc:
            raise CliError(f"{rec}: cannot read its list of captures ({exc})") from None
        out += [str(Path(d) / n) for n in names]
    return out


def _check_inputs(args: argparse.Namespace) -> list[str]:
    """The scenes to render, after checking them and --resolution (before any render)."""
    from hw.spec import RigSpec, SpecError
    from synth.scene import SceneError, load_scene

    scenes = [s for s in args.scenes.split(",") if s.strip()]
    try:
        RigSpec().sensor.mode(args.resolution)
        for s in scenes:
            load_scene(s)
    except (SpecError, SceneError) as exc:
        raise CliError(str(exc)) from None
    return scenes


def run(args: argparse.Namespace) -> int:
    from perception.target_model import DEFAULT_MODEL_PATH, learn_target_model
    from perception.target_size import with_size
    from synth.capture_io import CaptureError, read_capture

    out = check_out_file(args.out, example="renders/target_model.json")
    if out.resolve() == DEFAULT_MODEL_PATH.resolve():
        raise CliError(
            f"--out {args.out} is the packaged model, which stays as shipped; write "
            f"another file and load it with `chameleon perceive --model FILE`"
        )
    scenes = _check_inputs(args)
    ex = Examples()
    for i, scene in enumerate(scenes):
        rendered_examples(scene, args.seed + i, args.views, args.resolution, into=ex)
    for d in _capture_dirs(args.captures):
        try:
            cap = read_capture(d, with_truth=True)
        except CaptureError as exc:
            raise CliError(str(exc)) from None
        target = _capture_target(d)
        for side, f in cap.frames.items():
            t = cap.truths.get(side)
            if t is None or t.mask is None:
                raise CliError(f"{d}: camera {side} has no target mask; render it with masks")
            ex.add(f, t, target)
    if not ex.pairs:
        raise CliError("no examples: give --scenes to render or capture directories")
    try:
        model = learn_target_model(ex.pairs)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    round_target, shape = _round(ex, model.round_target)
    model = replace(model, round_target=round_target)
    diameter, why = _diameter(args, ex)
    if diameter is None:
        size = f"no target size ({why}): one eye ranges from the ground plane"
    else:
        model, n = with_size(model, diameter, ex.sizes)
        bias = (
            f"width bias {model.width_bias_px:+.2f} px from {n} detections"
            if n
            else "no width bias (too few examples of known range)"
        )
        size = f"target diameter {diameter:g} m ({why}), {bias}"
    model.save(out)
    print(
        f"learned from {len(ex.pairs)} images ({model.n_target_px} target px, "
        f"{model.n_background_px} background px), {shape}, {size}; wrote {out}"
    )
    return 0
