"""Rendered test material for perception: frames of the simulated rig with known truth.

Nothing is cached on disk; suites are rendered in memory at 320x240 (pyrender unless a
test asks for Blender).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hw.interface import Frame, TruthRequest
from synth.sim_rig import SimRig


@dataclass
class View:
    scene: str
    frames: dict[str, Frame]


def aim_joints(target_robot: np.ndarray, neck_z: float = 0.5) -> tuple[float, float]:
    """(pan, tilt) rad that point a camera near the neck at a robot-frame point."""
    x, y, z = target_robot
    pan = math.atan2(-y, x)
    tilt = math.atan2(z - neck_z, math.hypot(x, y))
    return pan, tilt


def render_views(
    scene: str,
    seed: int,
    n: int,
    *,
    with_target: bool = True,
    focal_mm: float = 6.0,
    distance_m: tuple[float, float] = (2.5, 14.0),
    offset_deg: tuple[float, float] = (14.0, 9.0),
    mask: bool = True,
    resolution: str = "320x240",
    near_distractors: bool = False,
    backend: str = "pyrender",
) -> list[View]:
    """`n` synchronous stereo views of `scene`. With a target: the target stands on the
    ground at a random place ahead and the cameras look near it (random offsets, so it
    lands anywhere in the image). Without: the target is moved far behind the robot.
    `near_distractors`: the target stands 0.8-2.5 m from one of the scene's distractor
    objects and the cameras look between the two, so both are in view."""
    rng = np.random.default_rng([seed, 7])
    rig = SimRig(scene=scene, resolution=resolution, seed=seed, backend=backend)
    hf = rig.scene.terrain
    r_t = rig.scene.target.size_m / 2
    objects = [p.T_world_part[:3, 3] for p in rig.scene.parts if p.material == "distractor"]
    views = []
    try:
        for _ in range(n):
            d = rng.uniform(*distance_m)
            az = rng.uniform(-0.5, 0.5)
            x, y = d * math.cos(az), d * math.sin(az)
            look = np.array([x, y])
            if near_distractors and objects:
                o = objects[int(rng.integers(len(objects)))]
                a = rng.uniform(0, 2 * math.pi)
                x, y = (
                    o[0] + rng.uniform(0.8, 2.5) * math.cos(a),
                    o[1] + rng.uniform(0.8, 2.5) * math.sin(a),
                )
                look = 0.5 * (np.array([x, y]) + o[:2])
            if with_target:
                rig.set_target((x, y, float(hf.height_at(x, y)) + r_t))
            else:
                rig.set_target((-12.0, 0.0, float(hf.height_at(-12.0, 0.0)) + r_t))
            lx, ly = look
            pan, tilt = aim_joints(np.array([lx, ly, float(hf.height_at(lx, ly)) + r_t]))
            pan += math.radians(rng.uniform(-offset_deg[0], offset_deg[0]))
            tilt += math.radians(rng.uniform(-offset_deg[1], offset_deg[1]))
            tilt = min(max(tilt, -0.9), 0.3)
            rig.command(
                {
                    "left_pan_rad": pan,
                    "right_pan_rad": pan,
                    "left_tilt_rad": tilt,
                    "right_tilt_rad": tilt,
                    "left_focal_mm": focal_mm,
                    "right_focal_mm": focal_mm,
                }
            )
            rig.wait_settled(timeout_s=30.0)
            frames = rig.capture(truth=TruthRequest(target=True, mask=mask))
            views.append(View(scene=scene, frames=frames))
    finally:
        rig.close()
    return views


def big_enough(frame: Frame, min_px: int = 8, min_fraction: float = 0.5) -> bool:
    """Target visible, at least `min_px` across and mostly unoccluded (truth, tests only)."""
    t = frame.truth.target
    if not t.visible or t.bbox_px is None:
        return False
    x0, y0, x1, y1 = t.bbox_px
    return min(x1 - x0 + 1, y1 - y0 + 1) >= min_px and t.visible_fraction >= min_fraction
