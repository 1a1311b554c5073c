"""The scan decision: which image of a search scan holds the target, where, how sure.

A search scan is several exposures (both cameras, several neck and pan positions). Each
frame is searched on its own (`Perception.detect`); the decision takes the detection with
the highest confidence, preferring one that the image border does not cut. The target may
show in two frames (neighbouring slots overlap by delta, and both eyes may see it). Their
bearings differ by the parallax between the two optical centres (several degrees at a few
metres), so two detections name the same target when their rays meet: they pass within
`SAME_TARGET_M` (plus `SAME_TARGET_FRACTION` of the distance) of each other in front of
both cameras. The bearing is reported from the chosen one. The decision's confidence is
that detection's, lowered when another frame names a different direction with similar
confidence (an ambiguous scan). No detection anywhere: the target is not in the scanned
region.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hw.interface import Frame
from hw.kinematics import direction_of_bearing
from perception.bearing import Bearing
from perception.pipeline import Detection, Perception

#: two detections name the same target when their rays pass this close (m) ...
SAME_TARGET_M = 0.15
#: ... plus this fraction of the distance along the rays (bearing noise grows with it)
SAME_TARGET_FRACTION = 0.03


def rays_meet(o1: np.ndarray, d1: np.ndarray, o2: np.ndarray, d2: np.ndarray) -> bool:
    """True when two rays (origins, unit directions; one frame, m) pass within the
    same-target tolerance of each other at a point in front of both."""
    w = o1 - o2
    b = float(d1 @ d2)
    den = 1.0 - b * b
    if den < 1e-12:  # parallel: the distance between the lines
        return float(np.linalg.norm(np.cross(w, d1))) < SAME_TARGET_M
    t1 = (b * float(d2 @ w) - float(d1 @ w)) / den
    t2 = (float(d2 @ w) - b * float(d1 @ w)) / den
    if t1 <= 0 or t2 <= 0:
        return False
    gap = float(np.linalg.norm((o1 + t1 * d1) - (o2 + t2 * d2)))
    return gap < SAME_TARGET_M + SAME_TARGET_FRACTION * max(t1, t2)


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

    def ray(i: int) -> tuple[np.ndarray, np.ndarray]:
        bi = dets[i].bearing
        return frames[i].T_robot_cam[:3, 3], direction_of_bearing(bi.azimuth_rad, bi.elevation_rad)

    rival = 0.0
    for i in hits:
        if i != best and not rays_meet(*ray(best), *ray(i)):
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
