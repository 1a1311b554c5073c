"""Each eye's colour tracker (the particle filter `perception` runs per camera) and what
the eyes saw in one tracking frame (`Sighting`): a tracker's refined centre where it
follows the target, a fresh detection where it does not.

Pixels OpenCV; bearings as `perception` gives them; ranges in metres; rig clock seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hw.interface import Frame
from hw.spec import SIDES
from perception.pipeline import Detection, Perception


@dataclass
class Sighting:
    """What the eyes saw in one frame: each eye's frame; the centres the mission uses (px:
    a tracker's refined centre, or a fresh detection's) and their bearings; the eyes whose
    centre is a fresh detection; the particle filters' own estimates (px) and match
    scores; and one eye's monocular range (m) when only that eye sees the target and the
    estimate has no stereo fix."""

    frames: dict[str, Frame]
    centres: dict[str, tuple[float, float]] = field(default_factory=dict)
    bearings: dict = field(default_factory=dict)
    fresh: set[str] = field(default_factory=set)
    filter_px: dict[str, tuple[float, float]] = field(default_factory=dict)
    rho: dict[str, float] = field(default_factory=dict)
    mono_range_m: float | None = None

    @property
    def first(self) -> Frame:
        """The first eye's frame (its pose and stamp stand for the frame's)."""
        return self.frames[next(iter(self.frames))]

    @property
    def stamp_s(self) -> float:
        """The exposure stamp (rig s) of the first eye's frame."""
        return self.first.stamp_s

    @property
    def only_fresh(self) -> bool:
        """Every centre this frame is a fresh detection (and there is one)."""
        return bool(self.fresh) and self.fresh == set(self.centres)


class Trackers:
    """The colour particle filter of each eye, and which eyes' are live (following the
    target); an eye without a live one looks for the target afresh."""

    def __init__(self, perception: Perception):
        self.perception = perception
        self.live: set[str] = set()

    def start(self, frames: dict[str, Frame], dets: dict[str, Detection]) -> None:
        """Start a tracker in each eye whose detection in `frames` found the target."""
        for s, d in dets.items():
            if d.detected:
                self.perception.start_tracking(frames[s], d.center_px, d.bbox_px)
                self.live.add(s)

    def restart(self) -> None:
        """Every eye looks afresh at its next frame."""
        self.live.clear()

    def look(self, frames: dict[str, Frame]) -> Sighting:
        """Track in each eye's frame; an eye with no live tracker (or whose tracker lost
        the target) detects afresh, and a detection starts its tracker."""
        seen = Sighting(frames)
        for s in SIDES:
            if s not in frames:
                self.live.discard(s)
                continue
            if s in self.live:
                r = self.perception.track(frames[s])
                seen.rho[s] = r.state.rho
                if not r.lost:
                    seen.centres[s], seen.bearings[s] = r.center_px, r.bearing
                    seen.filter_px[s] = r.state.center_px
                    continue
                self.live.discard(s)
            d = self.perception.detect(frames[s])
            if d.detected:
                self.perception.start_tracking(frames[s], d.center_px, d.bbox_px)
                self.live.add(s)
                seen.centres[s], seen.bearings[s] = d.center_px, d.bearing
                seen.fresh.add(s)
        return seen
