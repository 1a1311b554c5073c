"""A rig's frames and joint states into an MCAP recording (hw.recording.mcap_writer).

Per frame: its CompressedImage and CameraInfo, and on /tf the robot's pose estimate and the
joints the frame carries (`Frame.joints`), both stamped with the frame's start of exposure,
so a viewer that looks the camera's pose up at the image's stamp gets the pose the rig
attached to that frame. /tf_static (the heads' mounts) is written once, before the first
message. Joint telemetry goes to /joint_states at its own stamps.

Only the frame fields every rig gives are read: image, camera, stamp_s, joints, intrinsics,
T_world_robot.
"""

from __future__ import annotations

from collections.abc import Mapping

from hw.interface import Frame, JointState
from hw.kinematics import RigKinematics
from hw.recording.mcap_writer import McapWriter
from hw.recording.rig_tf import joint_transforms, pose_transform, static_transforms
from hw.spec import SIDES, RigSpec


class RigMcap:
    """Writes frames and joint states of a rig with `spec` to `writer` (module doc)."""

    def __init__(self, writer: McapWriter, spec: RigSpec, sides: tuple[str, ...] = SIDES):
        self.writer = writer
        self.kin = RigKinematics(spec)
        self.sides = sides
        self._static_written = False

    def _static(self, stamp_s: float) -> None:
        if not self._static_written:
            self.writer.write_transforms(stamp_s, static_transforms(self.kin, self.sides), True)
            self._static_written = True

    def write_frames(
        self, frames: Mapping[str, Frame], encoded: Mapping[str, bytes] | None = None
    ) -> None:
        """Each frame's image, camera info and transforms, at the frame's stamp;
        `encoded`: by camera, the image already in the writer's format (McapWriter)."""
        for camera, f in frames.items():
            self._static(f.stamp_s)
            data = None if encoded is None else encoded.get(camera)
            self.writer.write_image(camera, f.stamp_s, f.image, f.intrinsics, encoded=data)
            tfs = joint_transforms(self.kin, f.joints, self.sides)
            tfs.insert(0, pose_transform(f.T_world_robot))
            self.writer.write_transforms(f.stamp_s, tfs)

    def write_joints(self, stamp_s: float, joints: JointState) -> None:
        """A joint state (rad; focal lengths mm) on /joint_states."""
        self._static(stamp_s)
        self.writer.write_joint_state(stamp_s, joints.as_dict())
