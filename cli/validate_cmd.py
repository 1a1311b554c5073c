"""`chameleon validate DIR`: score a perception stack on a validation set against its truth.

The stack sees each sample with the truth withheld: frames are built from capture.json's
images, joints, intrinsics and camera mounting, taking the camera's ``reported`` object
(what the rig told perception: K, dist, joints, T_robot_cam, stamp_s, exposure_s) where
the capture has one. Writes DIR/validation.json (schema chameleon.validation/1: overall
figures, the same by scene, zoom, distance, occlusion, realism source and the target's
shape, and one record per image; see synth.dataset.scoring for the definitions) and
DIR/validation.png.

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
import importlib
import inspect
import json
import math
import sys
from pathlib import Path

from cli.main import CliError
from cli.sim_options import HelpFormatter
from hw.atomic_io import write_text_atomic

SCHEMA = "chameleon.validation/1"
DEFAULT_PERCEPTION = "cli.validate_cmd:ProjectPerception"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "validate",
        help="score a perception stack on a validation set (DIR/validation.json)",
        description=(
            "Run a perception stack on every sample of DIR (a `chameleon dataset` set or "
            "any recording) with the truth withheld, compare with the truth and write "
            "DIR/validation.json and DIR/validation.png. Exits 1 when the 95th percentile "
            "bearing error exceeds --max-bearing-error-deg."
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
        "(validation.json is the same whatever their number)",
    )
    p.add_argument(
        "--max-bearing-error-deg",
        type=float,
        default=None,
        help="fail (exit 1) when the 95th percentile bearing error is larger (none: never)",
    )
    p.set_defaults(func=run)


class ProjectPerception:
    """The project's stack (perception.pipeline with `model`, by default the packaged
    target model), the signature `chameleon validate` calls."""

    def __init__(self, model=None):
        from perception.pipeline import Perception

        self.perception = Perception(model=model)

    def __call__(self, frames: dict) -> dict:
        dets = {side: self.perception.detect(f) for side, f in frames.items()}
        doc: dict = {"cameras": {side: d.to_json() for side, d in dets.items()}}
        if "left" in dets and "right" in dets:
            st = self.perception.stereo(
                frames["left"], dets["left"], frames["right"], dets["right"]
            )
            if st is not None:
                doc["stereo"] = st.to_json()
        return doc


def load_stack(text: str):
    """The callable MODULE:CALLABLE names (a class is instantiated once)."""
    mod_name, _, attr = text.partition(":")
    if not mod_name or not attr:
        raise CliError(f"--perception takes MODULE:CALLABLE, got {text!r}")
    try:
        obj = getattr(importlib.import_module(mod_name), attr)
    except (ImportError, AttributeError) as exc:
        raise CliError(f"--perception {text}: cannot load it ({exc})") from None
    if inspect.isclass(obj):
        obj = obj()
    if not callable(obj):
        raise CliError(f"--perception {text} is not callable")
    return obj


def _stack(perception: str, model: str | None):
    """The stack to score: --perception's callable, or the project's with --model."""
    if model is None:
        return load_stack(perception)
    if perception != DEFAULT_PERCEPTION:
        raise CliError(
            f"--model sets the project's stack's target model; --perception {perception} "
            f"loads its own: give one of them"
        )
    from perception.target_model import TargetModel

    try:
        return ProjectPerception(TargetModel.load(model))
    except ValueError as exc:
        raise CliError(f"--model: {exc}") from None


class _Scorer:
    """Runs the stack on one sample and scores it against the truth (one per process)."""

    def __init__(self, d: str, perception: str, model: str | None, realism: str):
        self.d, self.perception, self.realism = Path(d), perception, realism
        self.stack = _stack(perception, model)

    def __call__(self, name: str) -> tuple[list | None, str | None]:
        """(the sample's records, None), or (None, what is wrong)."""
        from synth.capture_io import CaptureError
        from synth.dataset.scoring import result_problem, score_sample

        try:
            frames, cap = reported_frames(self.d / name)
        except CaptureError as exc:
            return None, str(exc)
        result = self.stack(frames)
        problem = result_problem(result)
        if problem is not None:
            return None, (
                f"--perception {self.perception} on {name}: {problem}. A stack returns "
                f'{{"cameras": {{side: {{"detected", "center_px": [u, v], "bearing_deg": '
                f'{{"azimuth", "elevation"}}}}}}, "stereo": {{"range_m"}}}} (the README\'s '
                f"`chameleon validate` section); nothing was written"
            )
        centres = {side: _visible_centre(self.d / name, c) for side, c in cap["cameras"].items()}
        groups = _groups(self.d, name, cap, self.realism)
        return score_sample(cap, result, groups, centres), None


def _visible_centre(cap_dir: Path, cam: dict) -> tuple[float, float] | None:
    """Centre (px) of the target's visible pixels in a camera's truth mask (None: no mask
    file, or the target unseen)."""
    from synth.capture_io import CaptureError, read_mask
    from synth.dataset.scoring import mask_centroid

    name = cam.get("mask")
    if not isinstance(name, str) or not (cap_dir / name).is_file():
        return None
    try:
        return mask_centroid(read_mask(cap_dir, cam))
    except CaptureError:  # there but unreadable: not scored, as before
        return None


_WORKER_SCORER: _Scorer | None = None


def _init_worker(*scorer_args) -> None:
    global _WORKER_SCORER
    _WORKER_SCORER = _Scorer(*scorer_args)


def _score_in_worker(name: str) -> tuple[list | None, str | None]:
    return _WORKER_SCORER(name)


def reported_frames(cap_dir: Path) -> tuple[dict, dict]:
    """(frames without truth, capture.json) of one capture: each frame's joints,
    intrinsics, mounting and stamps are what the rig reported (the camera's ``reported``
    object, synth.capture_io.read_capture), never the truth the renderer drew."""
    from synth.capture_io import read_capture

    cap = read_capture(cap_dir, with_truth=False)
    return cap.frames, json.loads((cap_dir / "capture.json").read_text())


def _captures(d: Path) -> list[str]:
    from synth.replay import read_recording_index

    rec = d / "recording.json"
    if not rec.is_file():
        raise CliError(f"{d} is not a dataset or recording: it has no recording.json")
    try:
        return read_recording_index(d).captures
    except (OSError, ValueError) as exc:
        raise CliError(f"{rec}: cannot read its list of captures ({exc})") from None


def _groups(d: Path, name: str, cap: dict, default_realism: str) -> dict[str, str]:
    realism = default_realism
    s = d / name / "sample.json"
    if s.is_file():
        realism = json.loads(s.read_text()).get("realism", realism)
    target = cap.get("target")
    shape = target.get("shape") if isinstance(target, dict) else None
    return {
        "sample": name,
        "scene": str(cap.get("scene", "unknown")),
        "realism": realism,
        "shape": shape if isinstance(shape, str) else "unknown",
    }


def run(args: argparse.Namespace) -> int:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from synth.dataset.scoring import summarise

    d = Path(args.dir)
    if not d.is_dir():
        what = "is not a directory" if d.exists() else "does not exist"
        raise CliError(f"{str(d)!r} {what}; give a dataset or recording directory")
    x = args.max_bearing_error_deg
    if x is not None and not (math.isfinite(x) and x > 0):
        raise CliError(f"--max-bearing-error-deg must be a positive number, got {x}")
    if not 1 <= args.workers <= 256:
        raise CliError(f"--workers must be at least 1 and at most 256, got {args.workers}")
    names = _captures(d)
    if not names:
        raise CliError(f"{d}/recording.json lists no captures")
    man = d / "manifest.json"
    realism = (
        json.loads(man.read_text())["job"].get("realism", "unknown") if man.is_file() else "unknown"
    )
    scorer_args = (str(d), args.perception, args.model, realism)
    scorer = _Scorer(*scorer_args)  # here too, so that a stack that cannot load says so
    pool = None
    if args.workers == 1:
        results = map(scorer, names)
    else:  # spawn: a forked child would share the parent's OpenCV and BLAS threads
        pool = ProcessPoolExecutor(
            args.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_worker,
            initargs=scorer_args,
        )
        chunk = max(1, min(4, len(names) // (4 * args.workers)))
        results = pool.map(_score_in_worker, names, chunksize=chunk)
    records = []
    try:
        for k, (recs, problem) in enumerate(results):
            if problem is not None:
                raise CliError(problem)
            records += recs
            if (k + 1) % max(1, len(names) // 10) == 0:
                print(f"  {k + 1}/{len(names)} samples", file=sys.stderr)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    summary = summarise(records)
    o = summary["overall"]
    p95 = o["bearing_error_deg"]["p95"]
    passed = None if x is None else (p95 is not None and p95 <= x)
    doc = {
        "schema": SCHEMA,
        "perception": args.perception,
        "model": args.model,
        "samples": len(names),
        "max_bearing_error_deg": x,
        "passed": passed,
        **summary,
        "images": records,
    }
    write_text_atomic(d / "validation.json", json.dumps(doc, indent=1, allow_nan=False) + "\n")
    _plot(d / "validation.png", summary, records)
    b = o["bearing_error_deg"]
    rate = "n/a" if o["detection_rate"] is None else f"{100 * o['detection_rate']:.0f} %"
    bear = (
        "no true detections"
        if b["n"] == 0
        else f"bearing error median {b['median']:.3f}, p95 {b['p95']:.3f}, max {b['max']:.3f} deg"
    )
    print(
        f"{len(names)} samples, {o['images']} images ({o['visible']} with the target visible): "
        f"detection rate {rate}, {o['false_detections']} false detections, {bear}"
    )
    for key in ("shape", "occlusion"):
        print(f"  by {key}: " + "; ".join(_brief(g, v) for g, v in summary["by"][key].items()))
    print(f"wrote {d / 'validation.json'} and {d / 'validation.png'}")
    others = sorted(set(summary["by"]["shape"]) - {"sphere", "unknown"})
    if args.perception == DEFAULT_PERCEPTION and args.model is None and others:
        print(
            f"note: the packaged target model is the scenes' 0.30 m ball, and this set's "
            f"targets include {'/'.join(others)}: learn a model for them from another set "
            f"(`chameleon learn-target SET --views 0 --out FILE`) and pass --model FILE",
            file=sys.stderr,
        )
    if passed is False:
        why = "no true detections" if p95 is None else f"p95 bearing error {p95:.3f} deg"
        print(f"FAILED: {why} > --max-bearing-error-deg {x:g}", file=sys.stderr)
        return 1
    return 0


def _brief(group: str, g: dict) -> str:
    """One group's figures in a few words: true detections of visible images, bearing
    error p95."""
    true = round(g["detection_rate"] * g["visible"]) if g["detection_rate"] is not None else 0
    b = g["bearing_error_deg"]["p95"]
    return f"{group} {true}/{g['visible']} detected" + (
        "" if b is None else f", bearing p95 {b:.2f} deg"
    )


def _plot(path: Path, summary: dict, records: list[dict]) -> None:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hw.atomic_io import write_bytes_atomic

    fig, ax = plt.subplots(2, 2, figsize=(10, 7))
    errs = [r["bearing_error_deg"] for r in records if r["bearing_error_deg"] is not None]
    ax[0, 0].hist(errs or [0.0], bins=20, color="tab:blue")
    ax[0, 0].set(title="bearing error", xlabel="deg", ylabel="images")
    for a, key, what in (
        (ax[0, 1], "distance", "detection rate by distance"),
        (ax[1, 0], "zoom", "detection rate by zoom"),
    ):
        g = summary["by"][key]
        names = list(g)
        a.bar(names, [g[n]["detection_rate"] or 0.0 for n in names], color="tab:green")
        a.set(title=what, ylim=(0, 1.05), ylabel="true detections / visible")
    px = [(r["range_m"], r["pixel_error_px"]) for r in records if r["pixel_error_px"] is not None]
    if px:
        ax[1, 1].scatter(*zip(*px, strict=True), s=10)
    ax[1, 1].set(title="pixel error", xlabel="range (m)", ylabel="px")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    write_bytes_atomic(path, buf.getvalue())
