"""Record a run of any rig to disk and play it back through the same interface.

A recording is a directory of captures (``000000/``, ``000001/``, ... each a capture
directory as `chameleon render` writes, with ``capture.json``) plus ``recording.json``
listing them. The `Recorder` writes one capture per `capture()` / `capture_pair()` call
(frames fetched one by one with `frame()` are not recorded), with the simulator's truth
where it is given a `truth` source. `ReplayRig` returns the recorded frames, bit for bit,
as the rig reported them (seq, stamps, exposure, joint state, intrinsics, pose estimate);
its joint readings are the recorded frames' joints at mid-exposure, and the recorded truth
is only reachable through `ReplayRig.truth(frame)`, as with the simulator. Commands are
checked against the joint limits and logged, but cannot change what was recorded. Limits
of the format: angles are stored in degrees (they round-trip to ~1e-15 rad), depth as
16-bit millimetres (saturating at 65.535 m), and the rig spec by name only (pass `spec=`
to replay a run of another spec).
"""

from __future__ import annotations

import json
import math
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hw.atomic_io import write_json_atomic
from hw.errors import FrameTimeout
from hw.interface import (
    JOINTS,
    DeviceHealth,
    Frame,
    JointHistory,
    JointReading,
    PoseEstimate,
    Rig,
    RigWrapper,
    StereoPair,
    check_joint,
    check_joint_limits,
)
from hw.spec import SIDES, RigSpec, check_side
from synth.capture_io import Capture, read_capture, write_capture
from synth.ground_truth import FrameTruth, TruthStore

RECORDING_SCHEMA = "chameleon.recording/1"


class ReplayFinished(FrameTimeout, EOFError):
    """The recording has no more frames of a camera (a FrameTimeout: no frame will come)."""


class Recorder(RigWrapper):
    """Wraps a rig and records every `capture()` and `capture_pair()` under `out_dir`;
    `truth(frame)` (e.g. `SimRig.truth`) gives the truth to record with each frame."""

    def __init__(
        self,
        rig: Rig,
        out_dir: str | Path,
        header: dict[str, Any] | None = None,
        truth: Callable[[Frame], FrameTruth | None] | None = None,
    ):
        super().__init__(rig)
        self.out = Path(out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        if (self.out / "recording.json").exists():
            raise FileExistsError(
                f"{self.out} already holds a recording; choose an empty directory"
            )
        self.header = {"resolution": rig.resolution, "spec": rig.spec.name, **(header or {})}
        self.captures: list[str] = []
        self._truth = truth

    def capture(self, cameras=SIDES, timeout_s: float = 1.0) -> dict[str, Frame]:
        frames = self.inner.capture(cameras, timeout_s)
        self._record(frames)
        return frames

    def capture_pair(
        self, timeout_s: float = 1.0, max_skew_s: float = 0.02, max_grabs: int = 8
    ) -> StereoPair:
        pair = self.inner.capture_pair(timeout_s, max_skew_s, max_grabs)
        self._record(pair.as_dict())
        return pair

    def _record(self, frames: dict[str, Frame]) -> None:
        truths = {}
        if self._truth is not None:
            truths = {c: t for c, f in frames.items() if (t := self._truth(f)) is not None}
        name = f"{len(self.captures):06d}"
        write_capture(self.out / name, frames, self.header, truths)
        self.captures.append(name)
        self._write_index()

    def _write_index(self) -> None:
        doc = {"schema": RECORDING_SCHEMA, **self.header, "captures": self.captures}
        write_json_atomic(self.out / "recording.json", doc)


class ReplayRig(Rig):
    """Plays a recording back. `frame(camera)` returns that camera's next recorded frame;
    `capture()` therefore the next recorded capture."""

    def __init__(self, rec_dir: str | Path, spec: RigSpec | None = None):
        self.dir = Path(rec_dir)
        index = self.dir / "recording.json"
        if not index.is_file():
            raise FileNotFoundError(f"{self.dir} is not a recording: it has no recording.json")
        doc = json.loads(index.read_text())
        if doc.get("schema") != RECORDING_SCHEMA:
            raise ValueError(f"{index}: schema {doc.get('schema')!r}, expected {RECORDING_SCHEMA}")
        self.header = doc
        self.spec = spec or RigSpec()
        self.resolution = doc["resolution"]
        self._names: list[str] = list(doc["captures"])
        self._next = {s: 0 for s in SIDES}
        self._clock_s = 0.0
        self._cache: dict[int, Capture] = {}
        self._history = JointHistory(maxlen_s=60.0)
        self._pose = PoseEstimate(0.0, np.eye(4), "replay")
        self._truths = TruthStore()
        self.commands: list[tuple[float, dict[str, float]]] = []
        self.drives: list[tuple[float, float, float]] = []

    def __len__(self) -> int:
        return len(self._names)

    def now_s(self) -> float:
        return self._clock_s

    def command(self, targets, speeds=None) -> None:
        check_joint_limits(self.spec, targets)
        for name, v in (speeds or {}).items():
            if name not in targets:
                raise ValueError(f"speed given for {name!r}, which has no target")
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"speed for {name} must be > 0, got {v}")
        self.commands.append((self._clock_s, dict(targets)))

    def command_velocity(self, velocities) -> None:
        for name, v in velocities.items():
            check_joint(name)
            if not math.isfinite(v):
                raise ValueError(f"velocity for {name} must be finite, got {v}")
        self.commands.append((self._clock_s, {f"{k}/s": v for k, v in velocities.items()}))

    def readings(self) -> JointHistory:
        return self._history.copy()  # a snapshot: frames replayed later add to the rig's

    def drive(self, forward_m_s: float, yaw_rate_rad_s: float) -> None:
        self.drives.append((self._clock_s, forward_m_s, yaw_rate_rad_s))

    def pose_estimate(self) -> PoseEstimate:
        return self._pose

    def wait(self, duration_s: float) -> None:
        if not duration_s >= 0:
            raise ValueError(f"wait duration must be >= 0 s, got {duration_s}")
        self._clock_s += duration_s

    def health(self) -> dict[str, DeviceHealth]:
        return {"replay": DeviceHealth("replay", True, "ok", 0, self._clock_s)}

    def safe_stop(self) -> None:
        self.drives.append((self._clock_s, 0.0, 0.0))

    def _capture(self, i: int) -> Capture:
        if i not in self._cache:
            self._cache = {i: read_capture(self.dir / self._names[i])}
        return self._cache[i]

    def frame(self, camera: str, timeout_s: float = 1.0) -> Frame:
        check_side(camera)
        while self._next[camera] < len(self._names):
            i = self._next[camera]
            self._next[camera] += 1
            cap = self._capture(i)
            if camera not in cap.frames:
                continue
            f = cap.frames[camera]
            if camera in cap.truths:
                self._truths.put(f.key, cap.truths[camera])
            self._clock_s = max(self._clock_s, f.stamp_s + f.exposure_s)
            t = f.mid_exposure_s
            newest = self._history.latest()
            if not newest or t > max(r.stamp_s for r in newest.values()):
                js = f.joints.as_dict()
                for j in JOINTS:
                    self._history.add(JointReading(j, t, js[j]))
            self._pose = PoseEstimate(t, f.T_world_robot, "replay")
            return f
        raise ReplayFinished(
            f"{camera}_camera", f"{self.dir}: all {len(self._names)} captures replayed"
        )

    def truth(self, frame_or_key) -> FrameTruth:
        """The recorded truth of a frame this replay returned (KeyError if none)."""
        return self._truths.get(frame_or_key)


_CAPTURE_NAME = re.compile(r"^\d{6}$")


def drop_unindexed(rec_dir: str | Path) -> list[str]:
    """Remove capture directories of a recording that its recording.json does not list
    (a capture cut short by Ctrl-C or a kill, before the index named it), so the recording
    on disk is exactly its index. Returns the names removed."""
    rec = Path(rec_dir)
    if not rec.is_dir():
        return []
    index = rec / "recording.json"
    listed = set(json.loads(index.read_text())["captures"]) if index.is_file() else set()
    dropped = []
    for d in sorted(rec.iterdir()):
        if d.is_dir() and _CAPTURE_NAME.match(d.name) and d.name not in listed:
            shutil.rmtree(d)
            dropped.append(d.name)
    return dropped
