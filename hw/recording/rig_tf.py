"""The rig's TF tree for recordings, from its kinematic chain (hw.kinematics).

Frames: ``world`` -> ``base_link`` (the rig's pose estimate) -> ``neck`` (neck pan) ->
``<side>_head`` (fixed mount, on /tf_static) -> ``<side>_camera_optical`` (pan and tilt;
OpenCV optical axes, the frame_id of that camera's images). Composing the chain gives
``T_robot_cam`` exactly as `RigKinematics.T_robot_cam` does. Angles: pan right +, tilt up +
(the paper's signs), radians.
"""

from __future__ import annotations

import numpy as np

from hw.interface import JointState
from hw.kinematics import RigKinematics
from hw.recording.topics import BASE, NECK, WORLD, head_frame_id, optical_frame_id
from hw.spec import SIDES

__all__ = [
    "BASE",
    "NECK",
    "WORLD",
    "head_frame_id",
    "joint_transforms",
    "pose_transform",
    "static_transforms",
]


def static_transforms(kin: RigKinematics, sides=SIDES) -> list[tuple[str, str, np.ndarray]]:
    """The fixed mounts (for /tf_static): neck -> each head."""
    return [(NECK, head_frame_id(s), kin.T_neck_head(s)) for s in sides]


def joint_transforms(
    kin: RigKinematics, joints: JointState, sides=SIDES
) -> list[tuple[str, str, np.ndarray]]:
    """The moving joints at `joints` (for /tf): base_link -> neck, each head -> camera."""
    out = [(BASE, NECK, kin.T_robot_neck(joints.neck_pan_rad))]
    for s in sides:
        T = kin.T_head_cam(joints.pan_rad(s), joints.tilt_rad(s))
        out.append((head_frame_id(s), optical_frame_id(s), T))
    return out


def pose_transform(T_world_robot: np.ndarray) -> tuple[str, str, np.ndarray]:
    """The robot's pose estimate (for /tf): world -> base_link."""
    return (WORLD, BASE, np.asarray(T_world_robot, dtype=float))
