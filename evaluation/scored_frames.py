"""Which frames' truth a mission's scores need beyond the newest ones: the frames its log
names for the detection, each scan detection and the alignment check. A predicate for
`synth.ground_truth.keep_truth`, so that a long mission keeps them while the simulator's
bounded truth store drops older frames."""

from __future__ import annotations

from collections.abc import Callable


def scored_frames(log) -> Callable[[tuple[str, int]], bool]:
    """`needed((camera, seq))`: whether the mission log `log` (as it stands when asked;
    control.mission_log.MissionLog) names that frame in a detection, a scan detection or
    an alignment check."""

    def needed(key: tuple[str, int]) -> bool:
        camera, seq = key
        if any(a.check_seq.get(camera) == seq for a in log.alignments):
            return True
        return any(
            d.camera == camera and d.seq == seq for d in (*log.detections, *log.scan_detections)
        )

    return needed
