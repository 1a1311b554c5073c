"""Mission speed: rig seconds per wall second of a mission at 320x240 with both eyes at
30 fps (sand scene, the default target moving at 0.15 m/s, --frames tracked frames,
pyrender), and where the wall time goes: render (the backend), sensor (noise and
quantisation), truth (the simulator's ground truth of each frame, for the evaluation),
perception (detect, track, stereo), control (everything else: planning, the state
machine, the range filter, the rig's bookkeeping). Prints JSON.

Run: .venv/bin/python benchmarks/bench_mission.py [--repeats N] [--scene flat|sand]
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from control.mission import Mission, MissionConfig  # noqa: E402
from perception.pipeline import Perception  # noqa: E402
from synth.scene import target_rest_position  # noqa: E402
from synth.sim_rig import SimRig  # noqa: E402


class _Clock:
    """Wall seconds spent inside wrapped callables, by bucket."""

    def __init__(self):
        self.s: dict[str, float] = {}

    def wrap(self, bucket: str, fn):
        @functools.wraps(fn)
        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self.s[bucket] = self.s.get(bucket, 0.0) + time.perf_counter() - t0

        return timed


def one_run(scene: str, frames: int, profile: bool) -> dict:
    t0 = time.perf_counter()
    rig = SimRig(scene=scene, resolution="320x240", seed=0)
    p0 = np.asarray(rig.scene.target.position_world_m[:2], float)
    v = np.array([0.0, 0.15])
    rig.set_target_trajectory(lambda t: target_rest_position(rig.scene, *(p0 + v * t)))
    clock = _Clock()
    perception = Perception(spec=rig.spec)
    if profile:
        backend = rig.backend
        backend.render = clock.wrap("render", backend.render)
        rig.sensor.apply = clock.wrap("sensor", rig.sensor.apply)
        import synth.sim_rig as sr

        sr.target_truth = clock.wrap("truth", sr.target_truth)
        for name in ("detect", "track", "stereo_from_px", "start_tracking"):
            setattr(perception, name, clock.wrap("perception", getattr(perception, name)))
    t1 = time.perf_counter()
    log = Mission(rig.rig_view(), MissionConfig(track_frames=frames), perception).run()
    t2 = time.perf_counter()
    rig.close()
    if profile:
        import synth.sim_rig as sr

        sr.target_truth = sr.target_truth.__wrapped__
    images = sum(rig.frames_returned().values())
    wall = t2 - t1
    where = {k: round(v, 4) for k, v in sorted(clock.s.items())}
    if profile:
        where["control"] = round(wall - sum(clock.s.values()), 4)
    return {
        "success": log.success,
        "rig_s": rig.now_s(),
        "wall_s": t2 - t0,
        "wall_mission_s": wall,
        "images": images,
        "wall_ms_per_image": 1e3 * wall / max(images, 1),
        "rig_phase_s": {k: round(s, 4) for k, s in log.phase_times().items()},
        "wall_s_by_part": where,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scene", default="sand")
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--quick", action="store_true", help="seconds: flat, 5 frames, 1 repeat")
    a = ap.parse_args()
    if a.quick:
        a.scene, a.frames, a.repeats = "flat", 5, 1
    runs = [one_run(a.scene, a.frames, profile=False) for _ in range(a.repeats)]
    prof = one_run(a.scene, a.frames, profile=True)
    best = min(runs, key=lambda r: r["wall_s"])
    share = {k: round(v / prof["wall_mission_s"], 3) for k, v in prof["wall_s_by_part"].items()}
    print(
        json.dumps(
            {
                "mission": {
                    "scene": a.scene,
                    "frames": a.frames,
                    "resolution": "320x240",
                    "fps": 30,
                    "rig_s": round(best["rig_s"], 4),
                    "wall_s_best": round(best["wall_s"], 3),
                    "wall_s_mean": round(float(np.mean([r["wall_s"] for r in runs])), 3),
                    "rig_per_wall": round(best["rig_s"] / best["wall_s"], 3),
                    "rig_per_wall_mission_only": round(best["rig_s"] / best["wall_mission_s"], 3),
                    "images": best["images"],
                    "wall_ms_per_image": round(best["wall_ms_per_image"], 2),
                    "rig_phase_s": best["rig_phase_s"],
                    "success": all(r["success"] for r in runs),
                },
                "where_the_time_goes": {
                    "wall_s": prof["wall_s_by_part"],
                    "share": share,
                },
                "machine": {
                    "cpus": os.cpu_count(),
                    "load_1min": round(os.getloadavg()[0], 2),
                    "python": platform.python_version(),
                },
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
