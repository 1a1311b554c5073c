"""What the rig is: physical spec, optics, kinematic chain and the rig interface.

This package is the leaf of the project: it imports none of the others, and importing it
loads neither pyserial, OpenCV capture nor bpy (drivers import those lazily).
"""

from hw.interface import (
    JOINTS,
    Frame,
    FrameTruth,
    JointLimitError,
    JointState,
    Rig,
    RigState,
    TargetTruth,
    TruthRequest,
    check_joint_limits,
)
from hw.kinematics import RigKinematics, pixel_to_bearing, project_world
from hw.optics import Intrinsics, intrinsics_for
from hw.spec import SIDES, RigSpec, SpecError

__all__ = [
    "JOINTS",
    "SIDES",
    "Frame",
    "FrameTruth",
    "Intrinsics",
    "JointLimitError",
    "JointState",
    "Rig",
    "RigKinematics",
    "RigSpec",
    "RigState",
    "SpecError",
    "TargetTruth",
    "TruthRequest",
    "check_joint_limits",
    "intrinsics_for",
    "pixel_to_bearing",
    "project_world",
]
