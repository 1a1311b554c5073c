"""The scan decision: which image of a search scan holds the target, where, how sure.

A search scan is several exposures (both cameras, several neck and pan positions). Each
frame is searched on its own (`Perception.detect`); the decision takes the detection with
the highest confidence, preferring one that the image border does not cut. The target may
show in two frames (neighbouring slots overlap by delta, and both eyes may see it): those
agree on the bearing, which is reported from the chosen one. The decision's confidence is
that detection's, lowered when another frame names a different direction with similar
confidence (an ambiguous scan). No detection anywhere: the target is not in the scanned
region.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from hw.interface import Frame
from perception.bearing import Bearing
from perception.pipeline import Detection, Perception

#: two detections name the same target when their bearings differ by less than this (rad)
SAME_TARGET_RAD = math.radians(2.0)


@dataclass(frozen=True)
class ScanDecision:
    """The frame (index into the scan) and pixel that hold the target, with a confidence."""

    found: bool
    confidence: float
    frame_index: int | None = None
    camera: str | None = None
    center_px: tuple[float, float] | None = None
    bearing: Bearing | None = None
    detections: tuple[Detection, ...] = ()


def decide_scan(frames: Sequence[Frame], perception: Perception) -> ScanDecision:
    """Search every frame of a scan and decide where the target is."""
    if not frames:
        raise ValueError("a scan needs at least one frame")
    dets = tuple(perception.detect(f) for f in frames)
    hits = [i for i, d in enumerate(dets) if d.detected]
    if not hits:
        return ScanDecision(found=False, confidence=0.0, detections=dets)
    # a target cut by the image border has a biased centre: prefer a frame that holds it whole
    best = max(hits, key=lambda i: (not dets[i].truncated, dets[i].confidence))
    b = dets[best].bearing
    rival = 0.0
    for i in hits:
        bi = dets[i].bearing
        sep = math.hypot(bi.azimuth_rad - b.azimuth_rad, bi.elevation_rad - b.elevation_rad)
        if i != best and sep > SAME_TARGET_RAD:
            rival = max(rival, dets[i].confidence)
    conf = dets[best].confidence * (1.0 - rival / max(dets[best].confidence, 1e-12) / 2.0)
    return ScanDecision(
        found=True,
        confidence=float(conf),
        frame_index=best,
        camera=frames[best].camera,
        center_px=dets[best].center_px,
        bearing=b,
        detections=dets,
    )
