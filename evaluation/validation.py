"""Validating a perception stack on a set: run it on every sample with the truth withheld,
score it against the truth (`evaluation.validation_scoring`) and write the result.

The stack sees each sample as the rig reported it: frames are built from capture.json's
images, joints, intrinsics and camera mounting, taking the camera's ``reported`` object
(what the rig told perception: K, dist, joints, T_robot_cam, stamp_s, exposure_s) where
the capture has one, never the truth the renderer drew.

A stack is any callable ``MODULE:CALLABLE`` taking ``frames: dict[str, hw.interface.Frame]``
(cameras "left" and "right", no truth) and returning a dict in the perception.json layout
(`perception.perception_doc`): ``{"cameras": {side: {"detected": bool, "center_px": [u, v],
"bearing_deg": {"azimuth": ., "elevation": .}}}, "stereo": {"range_m": .}}`` (stereo
optional; bearings from each camera's optical centre in the robot's axes, azimuth right +,
elevation up +). A class is instantiated once, with no arguments, and its instance called.

The document (schema chameleon.validation/1, docs/formats/validation.md) goes to
DIR/validation-STACK.json by default (`default_out`), its plot beside it (.png), so that
the runs of several stacks on one set sit side by side.
"""

from __future__ import annotations

import importlib
import inspect
import json
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evaluation.errors import InputError
from evaluation.validation_scoring import (
    mask_centroid,
    result_problem,
    score_sample,
    summarise,
)
from hw.atomic_io import write_bytes_atomic, write_text_atomic

SCHEMA = "chameleon.validation/1"
DEFAULT_PERCEPTION = "perception.perception_doc:ProjectPerception"


def load_stack(text: str) -> Callable[[dict], Any]:
    """The callable MODULE:CALLABLE names (a class is instantiated once)."""
    mod_name, _, attr = text.partition(":")
    if not mod_name or not attr:
        raise InputError(f"--perception takes MODULE:CALLABLE, got {text!r}")
    try:
        obj = getattr(importlib.import_module(mod_name), attr)
    except (ImportError, AttributeError) as exc:
        raise InputError(f"--perception {text}: cannot load it ({exc})") from None
    if inspect.isclass(obj):
        obj = obj()
    if not callable(obj):
        raise InputError(f"--perception {text} is not callable")
    return obj


def stack_of(perception: str, model: str | None) -> Callable[[dict], Any]:
    """The stack to score: --perception's callable, or the project's with --model."""
    if model is None:
        return load_stack(perception)
    if perception != DEFAULT_PERCEPTION:
        raise InputError(
            f"--model sets the project's stack's target model; --perception {perception} "
            f"loads its own: give one of them"
        )
    from perception.perception_doc import ProjectPerception
    from perception.target_model import TargetModel

    try:
        return ProjectPerception(TargetModel.load(model))
    except ValueError as exc:
        raise InputError(f"--model: {exc}") from None


def stack_name(perception: str, model: str | None) -> str:
    """A file-name-safe name of the stack: ``project`` for the project's stack (with
    ``-MODEL`` the stem of a --model file), else MODULE.CALLABLE."""
    if perception == DEFAULT_PERCEPTION:
        name = "project" if model is None else f"project-{Path(model).stem}"
    else:
        name = perception.replace(":", ".")
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "stack"


def default_out(d: Path, perception: str, model: str | None) -> Path:
    """DIR/validation-STACK.json (`stack_name`): each stack's run has its own file."""
    return Path(d) / f"validation-{stack_name(perception, model)}.json"


def reported_frames(cap_dir: Path) -> tuple[dict, dict]:
    """(frames without truth, capture.json) of one capture: each frame's joints,
    intrinsics, mounting and stamps are what the rig reported (the camera's ``reported``
    object, synth.capture_io.read_capture), never the truth the renderer drew."""
    from synth.capture_io import read_capture

    cap = read_capture(cap_dir, with_truth=False)
    return cap.frames, json.loads((cap_dir / "capture.json").read_text())


def visible_centre(cap_dir: Path, cam: dict) -> tuple[float, float] | None:
    """Centre (px) of the target's visible pixels in a camera's truth mask (None: no mask
    file, or the target unseen)."""
    from synth.capture_io import CaptureError, read_mask

    name = cam.get("mask")
    if not isinstance(name, str) or not (cap_dir / name).is_file():
        return None
    try:
        return mask_centroid(read_mask(cap_dir, cam))
    except CaptureError:  # there but unreadable: not scored
        return None


def groups_of(d: Path, name: str, cap: dict, default_realism: str) -> dict[str, str]:
    """A sample's groups: its name, scene, realism source (sample.json's, else the set's)
    and its target's shape."""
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


class Scorer:
    """Runs the stack on one sample and scores it against the truth (one per process)."""

    def __init__(self, d: str, perception: str, model: str | None, realism: str):
        self.d, self.perception, self.realism = Path(d), perception, realism
        self.stack = stack_of(perception, model)

    def __call__(self, name: str) -> tuple[list | None, str | None]:
        """(the sample's records, None), or (None, what is wrong)."""
        from synth.capture_io import CaptureError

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
        centres = {side: visible_centre(self.d / name, c) for side, c in cap["cameras"].items()}
        return score_sample(cap, result, groups_of(self.d, name, cap, self.realism), centres), None


_WORKER_SCORER: Scorer | None = None


def _init_worker(*scorer_args) -> None:
    """A pool worker: bound to its parent's life (synth.worker_lifetime), one scorer."""
    from synth.worker_lifetime import bind_to_parent

    global _WORKER_SCORER
    bind_to_parent()
    _WORKER_SCORER = Scorer(*scorer_args)


def _score_in_worker(name: str) -> tuple[list | None, str | None]:
    assert _WORKER_SCORER is not None
    return _WORKER_SCORER(name)


def captures_of(d: Path) -> list[str]:
    """The capture folders a set's recording.json lists."""
    rec = d / "recording.json"
    if not rec.is_file():
        raise InputError(f"{d} is not a dataset or recording: it has no recording.json")
    from synth.replay import read_recording_index

    try:  # the append-only index (captures.jsonl) or an older recording's list
        names = list(read_recording_index(d).captures)
    except (OSError, ValueError) as exc:
        raise InputError(f"{rec}: cannot read its list of captures ({exc})") from None
    if not names:
        raise InputError(f"{d}/recording.json lists no captures")
    return names


@dataclass
class Validation:
    """A finished validation: the document written, where, and the gate's verdict."""

    doc: dict[str, Any]
    out: Path
    png: Path
    passed: bool | None


def validate_set(
    d: str | Path,
    perception: str = DEFAULT_PERCEPTION,
    model: str | None = None,
    workers: int = 1,
    max_bearing_error_deg: float | None = None,
    out: str | Path | None = None,
    progress: bool = True,
) -> Validation:
    """Run the stack on every sample of set `d`, score it, write the document to `out`
    (default `default_out`) and its plot beside it. `max_bearing_error_deg`: the gate on
    the overall 95th percentile bearing error (deg; None: no gate). Nothing is written
    when the stack cannot load or returns a malformed output (InputError)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    d = Path(d)
    names = captures_of(d)
    man = d / "manifest.json"
    realism = (
        json.loads(man.read_text())["job"].get("realism", "unknown") if man.is_file() else "unknown"
    )
    out = Path(out) if out is not None else default_out(d, perception, model)
    scorer_args = (str(d), perception, model, realism)
    scorer = Scorer(*scorer_args)  # here too, so that a stack that cannot load says so
    pool = None
    if workers == 1:
        results = map(scorer, names)
    else:  # spawn: a forked child would share the parent's OpenCV and BLAS threads
        pool = ProcessPoolExecutor(
            workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_worker,
            initargs=scorer_args,
        )
        chunk = max(1, min(4, len(names) // (4 * workers)))
        results = pool.map(_score_in_worker, names, chunksize=chunk)
    records: list[dict] = []
    try:
        for k, (recs, problem) in enumerate(results):
            if problem is not None:
                raise InputError(problem)
            records += recs
            if progress and (k + 1) % max(1, len(names) // 10) == 0:
                # sys.stderr as it is now (a default bound at import goes stale)
                print(f"  {k + 1}/{len(names)} samples", file=sys.stderr)
    except KeyboardInterrupt:  # Ctrl-C or a stop signal: the workers go now
        if pool is not None:
            from synth.worker_lifetime import stop_pool

            stop_pool(pool)
            pool = None
        raise
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    summary = summarise(records)
    p95 = summary["overall"]["bearing_error_deg"]["p95"]
    x = max_bearing_error_deg
    passed = None if x is None else (p95 is not None and p95 <= x)
    doc = {
        "schema": SCHEMA,
        "perception": perception,
        "model": model,
        "samples": len(names),
        "max_bearing_error_deg": x,
        "passed": passed,
        **summary,
        "images": records,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    png = out.with_suffix(".png")
    write_bytes_atomic(png, plot_png(summary, records))
    return Validation(doc=doc, out=out, png=png, passed=passed)


def plot_png(summary: dict, records: list[dict]) -> bytes:
    """The validation plot (PNG bytes): the bearing errors' histogram, the detection rate
    by distance and by zoom, and the pixel error against range."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    return buf.getvalue()
