"""Placing the target and pointing the eyes: the building blocks of rendered view sets
(datasets, the target model's training views, perception tests and benchmarks)."""

from __future__ import annotations

import math

import numpy as np

from hw.interface import check_joint_limits
from hw.spec import SIDES
from hw.transforms import apply_T, invert_T
from synth.compiled import CompiledScene
from synth.scene import target_rest_position


def ground_point_ahead(
    scene: CompiledScene,
    rng: np.random.Generator,
    distance_m: tuple[float, float],
    azimuth_rad: tuple[float, float] = (-0.5, 0.5),
) -> tuple[float, float, float]:
    """Centre of the scene's target resting on the terrain at a random distance (m) and
    angle (rad, counter-clockwise from +x) from the world origin."""
    d = rng.uniform(*distance_m)
    a = rng.uniform(*azimuth_rad)
    return target_rest_position(scene, d * math.cos(a), d * math.sin(a))


def aim_eyes(
    rig,
    point_world: np.ndarray,
    sides: tuple[str, ...] = SIDES,
    offset_rad: tuple[float, float] = (0.0, 0.0),
    focal_mm: float | None = None,
    settle: bool = True,
) -> dict[str, float]:
    """Point each eye in `sides` at a world point (m), plus a (pan, tilt) offset (rad),
    through the rig's kinematics and its pose estimate; the joints are clamped to their
    limits. Optionally set both zooms; wait until settled. Returns the commanded targets."""
    p_robot = apply_T(invert_T(rig.pose()), np.asarray(point_world, float))
    neck = rig.state().positions.neck_pan_rad
    targets = rig.kinematics.aim_targets(p_robot, neck, sides, offset_rad)
    for side in sides if focal_mm is not None else ():
        targets[f"{side}_focal_mm"] = focal_mm
    check_joint_limits(rig.spec, targets)
    rig.command(targets)
    if settle:
        rig.wait_settled(timeout_s=30.0)
    return targets
