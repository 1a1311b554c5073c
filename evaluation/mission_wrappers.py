"""Rig wrappers the mission runner puts around any rig: `FrameLog` logs every frame the
rig returned (camera, seq, stamp, joint-reading age), for a truth source that matches
frames by stamp (the emulated rig's) and for the document's frame counts; `MissionClock`
shifts the rig's clock so that the mission's times run from its start (a hardware rig's
clock is the machine's monotonic clock).

Each overrides `frame()` alone: `capture()` and `capture_pair()` are Rig's own helpers,
built on `frame()` for every wrapper (hw.interface.RigWrapper forwards only the
primitives), so a wrapper inside them sees every frame the mission takes.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hw.interface import (
    DeviceHealth,
    Frame,
    JointHistory,
    JointReading,
    PoseEstimate,
    Rig,
    RigState,
    RigWrapper,
)


class FrameLog(RigWrapper):
    """Forwards to `inner`, logging (camera, seq, stamp_s, joints_age_s) of every frame
    (stamps on the inner rig's clock); `first` is (camera, seq, T_world_robot estimate) of
    the first frame returned."""

    def __init__(self, inner: Rig):
        super().__init__(inner)
        self.frames: list[tuple[str, int, float, float]] = []
        self.first: tuple[str, int, np.ndarray] | None = None

    def frame(self, camera: str, timeout_s: float = 1.0) -> Frame:
        f = self.inner.frame(camera, timeout_s)
        self.frames.append((f.camera, f.seq, f.stamp_s, f.joints_age_s))
        if self.first is None:
            self.first = (f.camera, f.seq, np.array(f.T_world_robot))
        return f

    def counts(self) -> dict[str, int]:
        """Frames returned, by camera."""
        out: dict[str, int] = {}
        for c, *_ in self.frames:
            out[c] = out.get(c, 0) + 1
        return out


class MissionClock(RigWrapper):
    """The inner rig with its clock read from `origin_s` (inner rig time, s): `now_s()`,
    every frame's `stamp_s`, the joint readings' stamps, the pose estimate's and the
    devices' `last_ok_s` are all `origin_s` earlier; durations (waits, timeouts) are
    unchanged."""

    def __init__(self, inner: Rig, origin_s: float):
        super().__init__(inner)
        self.origin_s = float(origin_s)

    def now_s(self) -> float:
        return self.inner.now_s() - self.origin_s

    def frame(self, camera: str, timeout_s: float = 1.0) -> Frame:
        f = self.inner.frame(camera, timeout_s)
        return dataclasses.replace(f, stamp_s=f.stamp_s - self.origin_s)

    def readings(self) -> JointHistory:
        h = self.inner.readings()
        out = JointHistory(h.maxlen_s)
        for j in h.joints():
            ts, vs = h.series(j)
            for t, v in zip(ts, vs, strict=True):
                out.add(JointReading(j, float(t) - self.origin_s, float(v)))
        return out

    def state(self) -> RigState:
        s = self.inner.state()
        return RigState(s.stamp_s - self.origin_s, s.positions, s.ages_s)

    def pose_estimate(self) -> PoseEstimate:
        p = self.inner.pose_estimate()
        return dataclasses.replace(p, stamp_s=p.stamp_s - self.origin_s)

    def health(self) -> dict[str, DeviceHealth]:
        return {
            d: h
            if h.last_ok_s is None
            else dataclasses.replace(h, last_ok_s=h.last_ok_s - self.origin_s)
            for d, h in self.inner.health().items()
        }
