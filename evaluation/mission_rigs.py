"""The rigs a mission runs on, as the runner (evaluation.mission_run) sees them: the rig
itself, logged (`FrameLog`), and what the evaluation knows about it: its kind, its realism,
the document's description of it, and its truth source, if any.

- `sim_mission_rig`: the simulator; truth by (camera, seq) from `SimRig.truth`.
- `replay_mission_rig`: a recording played back (synth.replay.ReplayRig); truth the
  recording's, where it holds one.
- `hardware_mission_rig`: a hardware rig (hw.hardware_rig); truth only with the `--dir` of
  `chameleon emulate rig` (synth.emulators.rig.EmulatorTruth, matched after the mission
  from the frames logged); a real rig has none, and its mission is not scored.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from evaluation.mission_scoring import realism_name
from evaluation.mission_wrappers import FrameLog
from hw.interface import Rig

#: what a truth source looks like: (camera, seq) -> FrameTruth, KeyError when unknown
TruthSource = Callable[[tuple[str, int]], Any]


@dataclass
class Truth:
    """A truth source and the document's record of it (`info`: "source" and what else)."""

    by_seq: TruthSource
    info: dict[str, Any]


@dataclass
class MissionRig:
    """A rig for the mission runner. `rig` is the logged rig (the runner wraps it further
    and hands the mission a `rig_view`); `kind` "simulator", "replay" or "hardware";
    `describe` the document's rig keys (scene, seed, rig_config, recording; None where
    they do not apply); `truth_after(frames)` the truth source once the mission is over
    (None: none), raising KeyError with a reason when it cannot match the frames;
    `has_target` False for a scene without a target; `target` the document's target
    record (None: unknown or none); `record_header` and `record_truth` for a recording of
    the mission (`--record`)."""

    rig: FrameLog
    kind: str
    realism: str
    describe: dict[str, Any]
    truth_after: Callable[[FrameLog], Truth | None]
    has_target: bool = True
    target: dict[str, Any] | None = None
    record_header: dict[str, Any] = field(default_factory=dict)
    record_truth: Callable | None = None


def _describe(**kw) -> dict[str, Any]:
    base = {"scene": None, "seed": None, "rig_config": None, "recording": None}
    base.update(kw)
    return base


def _logged(rig: Rig) -> FrameLog:
    return rig if isinstance(rig, FrameLog) else FrameLog(rig)


def sim_mission_rig(
    sim, scene: str, seed: int, has_target: bool = True, target: dict | None = None
) -> MissionRig:
    """The simulated rig `sim` (a SimRig) for the runner, scored against its truth."""
    return MissionRig(
        rig=FrameLog(sim),
        kind="simulator",
        realism=realism_name(sim),
        describe=_describe(scene=str(scene), seed=int(seed)),
        truth_after=lambda frames: Truth(sim.truth, {"source": "simulator"}),
        has_target=has_target,
        target=target,
        record_header={"scene": str(scene), "seed": int(seed)},
        record_truth=sim.truth,
    )


def replay_mission_rig(replay, recording: str | Path) -> MissionRig:
    """A ReplayRig for the runner, scored against the truth its recording holds (frames
    recorded without truth are counted as such)."""
    return MissionRig(
        rig=FrameLog(replay),
        kind="replay",
        realism="replay",
        describe=_describe(
            recording=str(recording),
            scene=replay.header.get("scene"),
            seed=replay.header.get("seed"),
        ),
        truth_after=lambda frames: Truth(
            replay.truth, {"source": "recording", "dir": str(recording)}
        ),
        record_header={"replayed": str(recording)},
    )


def hardware_mission_rig(
    rig: Rig, rig_config: str | Path, truth_dir: str | Path | None = None
) -> MissionRig:
    """A hardware rig for the runner (logged: pass the FrameLog that saw its first frames
    if there is one, so the emulator's truth anchors on the earliest frame). With
    `truth_dir` (the `--dir` of `chameleon emulate rig`) scored against the emulator's
    truth; without, not scored."""
    logged = _logged(rig)

    def truth_after(frames: FrameLog) -> Truth | None:
        if truth_dir is None:
            return None
        from synth.emulators.rig import EmulatorTruth

        if frames.first is None:
            raise KeyError("the rig returned no frame to anchor the emulator's truth on")
        t = EmulatorTruth(
            truth_dir, [(c, s, st) for c, s, st, _ in frames.frames], frames.first, frames.spec
        )
        return Truth(t, {"source": "emulator", "dir": str(truth_dir), "match": t.match})

    return MissionRig(
        rig=logged,
        kind="hardware",
        realism="emulated devices" if truth_dir is not None else "hardware",
        describe=_describe(rig_config=str(rig_config)),
        truth_after=truth_after,
        record_header={"rig_config": str(Path(rig_config).resolve())},
    )
