"""One mission runner for every rig: `run_mission(mission_rig, config, out)` runs the
search-align-zoom-track mission (control.mission) on a simulated, replayed or hardware
rig (evaluation.mission_rigs), scores it against whatever truth the rig has, writes
OUT/mission.json (docs/formats/mission.md, docs/schemas/mission.schema.json),
OUT/telemetry.csv and OUT/report.html, and returns the document.

The rig is wrapped, inside out: `FrameLog` (every frame the rig returned, on its own
clock), `MissionClock` (times from the mission's start), `BlackEye` (`fail_eye`), a
`Recorder` (`record`: OUT/frames, replayable), `FrameKeeper` (the report's key frames);
the mission gets a `rig_view` of that, through which neither the rig nor a truth can be
reached. Whatever rig it is:

- a device failure (`RigError`) stops the rig safely (`safe_stop`) and ends the mission
  as failed, naming the device (`error`);
- KeyboardInterrupt (Ctrl-C; SIGTERM where the caller turns it into one, as
  `chameleon` does) stops the rig safely and writes the partial log, marked interrupted;
- the rig is stopped safely and closed at the end.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path
from typing import Any

from control.mission import Mission, MissionConfig
from evaluation.errors import InputError
from evaluation.faults import BlackEye
from evaluation.figures import stats
from evaluation.mission_rigs import MissionRig
from evaluation.mission_scoring import FrameTruths, evaluate_mission, telemetry_csv
from evaluation.mission_wrappers import MissionClock
from evaluation.report_html import FrameKeeper, mission_report
from hw.atomic_io import write_json_atomic, write_text_atomic
from hw.errors import RigError
from hw.interface import rig_view

SCHEMA = "chameleon.mission/2"
#: the paper's timeline (Sec. 6): scans at 11 and 15 s, alignment ~23 s, long focus ~40 s
PAPER_TIMELINE_S = {"search_end": 15.0, "align_end": 23.0, "zoom_end": 40.0}
#: outcome of a mission stopped by Ctrl-C or a kill
INTERRUPTED = "interrupted"
#: the evaluation's message on a rig without truth
NO_TRUTH = (
    "no truth source: a real rig's mission is not scored (an emulated rig's truth: --truth DIR)"
)


def _no_truth(key):
    raise KeyError(key)


def config_json(cfg: MissionConfig, fail_eye: tuple[str, float] | None, record: bool) -> dict:
    """The mission's settings as the document records them (degrees at the edge)."""
    return {
        "search_mode": cfg.search_mode,
        "roi_deg": [math.degrees(cfg.roi_rad[0]), math.degrees(cfg.roi_rad[1])],
        "track_frames": cfg.track_frames,
        "follow": cfg.follow,
        "search_budget_s": cfg.search_budget_s,
        "shift_budget_m": cfg.shift_budget_m,
        "fail_eye": None if fail_eye is None else {"camera": fail_eye[0], "from_s": fail_eye[1]},
        "record": record,
    }


def plan_check(mrig: MissionRig, cfg: MissionConfig) -> None:
    """Plan the search on the rig (PlanError for a ROI it cannot scan), before anything
    is written or wrapped."""
    Mission(rig_view(mrig.rig), cfg)


def _wrap(mrig: MissionRig, fail_eye, record_dir: Path | None):
    """(mission-clock rig, Recorder or None, FrameKeeper): the wrappers, inside out."""
    base = mrig.rig
    origin_s = base.now_s()
    # a simulated clock starting at 0 needs no shift
    rig = base if origin_s == 0.0 else MissionClock(base, origin_s)
    wrapped = rig if fail_eye is None else BlackEye(rig, *fail_eye)
    recorder = None
    if record_dir is not None:
        from synth.replay import Recorder

        recorder = Recorder(wrapped, record_dir, header=mrig.record_header, truth=mrig.record_truth)
        wrapped = recorder
    return rig, recorder, FrameKeeper(wrapped)


def run_mission(
    mrig: MissionRig,
    cfg: MissionConfig,
    out: str | Path,
    *,
    fail_eye: tuple[str, float] | None = None,
    record: bool = False,
    around: Callable[[Callable[[], str]], AbstractContextManager] | None = None,
    live_port: int | None = None,
    on_live: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the mission on `mrig` with `cfg`, write OUT/mission.json, telemetry.csv and
    report.html, and return the mission document (module doc). `fail_eye` (camera, T s
    of mission time) blackens that eye from T on; `record` records every capture under
    OUT/frames; `around(status)` is entered around the mission (e.g. a progress line
    printing `status()`, SIGTERM handling); `live_port` (None: off) serves the run to
    Foxglove on 127.0.0.1 (hw.recording.live, the outermost wrapper) and tells
    `on_live(url)` where. Raises PlanError, having written nothing and closed the rig,
    when the search cannot be planned, and InputError when the live port cannot be served."""
    out = Path(out)
    t_wall = time.perf_counter()
    base = mrig.rig
    live = None
    try:
        plan_check(mrig, cfg)
        rig, recorder, keeper = _wrap(mrig, fail_eye, out / "frames" if record else None)
        driven = keeper
        if live_port is not None:
            from hw.recording.live import attach_live

            try:
                driven, live = attach_live(keeper, live_port)
            except OSError as exc:
                raise InputError(f"--live {live_port}: {exc}") from None
            if on_live is not None:
                on_live(live.url)
        mission = Mission(rig_view(driven), cfg)
    except BaseException:
        base.close()
        raise
    keeper.follow(mission.log)
    if live is not None:
        driven.follow(mission.log)

    def status() -> str:
        done = "/".join(p.phase for p in mission.log.phases) or "-"
        n = len(mission.log.track)
        return f"rig {rig.now_s():.1f} s, done: {done}, tracked {n}/{cfg.track_frames} frames"

    error: RigError | None = None
    stopped_by: str | None = None
    health: dict[str, bool] = {}
    from evaluation.scored_frames import scored_frames
    from synth.ground_truth import keep_truth

    try:  # a long run keeps the truth its scores need (the simulator's store is bounded)
        with (
            around(status) if around is not None else nullcontext(),
            keep_truth(scored_frames(mission.log)),
        ):
            log = mission.run()
    except RigError as exc:  # a device failed: stop everything, say which device
        error, log = exc, mission.log
        log.success, log.outcome = False, "failed"
        log.reason = f"device {exc.device} failed: {exc.message}"
    except KeyboardInterrupt as exc:  # Ctrl-C or a kill: the partial log, marked
        stopped_by, log = getattr(exc, "signal_name", "SIGINT"), mission.log
        log.success, log.reason = False, f"interrupted by {stopped_by}"
    finally:
        if live is not None:
            driven.close_live()  # the last phase sent, the server stopped
        rig_s = rig.now_s()
        try:
            health = {d: h.ok for d, h in base.health().items()}
        except RigError:
            health = {}
        try:
            base.safe_stop()
        except RigError:
            pass
        base.close()
        if recorder is not None:
            from synth.replay import drop_unindexed

            drop_unindexed(out / "frames")
    keeper.settle()
    wall_s = time.perf_counter() - t_wall
    truth, truths, evaluation = _evaluate(mrig, log)
    ages = [a for *_, a in base.frames]
    doc: dict[str, Any] = {
        "schema": SCHEMA,
        "outcome": INTERRUPTED if stopped_by is not None else log.outcome,
        "message": log.reason,
        "degraded_reasons": list(log.degraded_reasons),
        "error": None if error is None else {"device": error.device, "message": error.message},
        "interrupted": None if stopped_by is None else {"signal": stopped_by, "rig_s": rig_s},
        "rig": {
            "kind": mrig.kind,
            "realism": mrig.realism,
            "resolution": base.resolution,
            "spec": base.spec.name,
            **mrig.describe,
            "clock_origin_s": getattr(rig, "origin_s", 0.0),
            "frames": {s: base.counts().get(s, 0) for s in ("left", "right")},
            "joints_age_s": stats(ages),
            "health_ok": health,
        },
        "target": mrig.target,
        "config": config_json(cfg, fail_eye, record),
        "mission": log.to_json(),
        "truth": None if truth is None else truth.info,
        "evaluation": evaluation,
        "benchmark": {"rig_s": rig_s, "wall_s": wall_s, "rig_per_wall": rig_s / wall_s},
        "paper_timeline_s": PAPER_TIMELINE_S,
    }
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "mission.json", doc, nonfinite="null")
    write_text_atomic(out / "telemetry.csv", telemetry_csv(log, truths))
    write_text_atomic(
        out / "report.html", mission_report(doc, log, truths if truth else None, keeper)
    )
    return doc


def _evaluate(mrig: MissionRig, log):
    """(Truth or None, FrameTruths, the document's evaluation): scored against the rig's
    truth, or, without one, a record that says why nothing is scored."""
    truth, note = None, None
    try:
        truth = mrig.truth_after(mrig.rig)
    except KeyError as exc:
        note = f"the truth could not be matched: {exc.args[0] if exc.args else exc}"
    truths = FrameTruths(truth.by_seq if truth is not None else _no_truth, log)
    if truth is None:
        return None, truths, {"truth": None, "message": note or NO_TRUTH}
    evaluation = {"truth": truth.info["source"], **evaluate_mission(log, truths, mrig.has_target)}
    return truth, truths, evaluation


def exit_code(doc: dict[str, Any]) -> int:
    """The command's exit status for a mission document: 130 interrupted, 0 for a
    mission that did its job (success or degraded), 1 otherwise."""
    if doc["outcome"] == INTERRUPTED:
        return 130
    return 0 if doc["mission"]["success"] else 1
