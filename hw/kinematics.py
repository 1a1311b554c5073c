"""The kinematic chain: world -> robot -> neck -> PTZ head -> camera optical -> image.

Paper signs at every joint: pan right positive, tilt up positive, neck pan right positive
(all radians). Frames: world/robot/neck/head REP-103 (x forward, y left, z up); camera
optical frame OpenCV (x right, y down, z forward). The left head sits at +baseline/2 on
the neck's y axis (left is +y), the right head at -baseline/2.
"""

from __future__ import annotations

import math

import numpy as np

from hw.interface import JointState
from hw.optics import Intrinsics
from hw.spec import SIDES, RigSpec
from hw.transforms import (
    R_BODY_OPTICAL,
    apply_T,
    invert_T,
    make_T,
    pan_tilt_rotation,
    rot_z,
    translation,
)


def side_sign(side: str) -> float:
    """+1 for the left eye (at +y), -1 for the right eye."""
    if side not in SIDES:
        raise ValueError(f"camera must be one of {SIDES}, got {side!r}")
    return 1.0 if side == "left" else -1.0


class RigKinematics:
    """Forward and inverse kinematics of one rig spec."""

    def __init__(self, spec: RigSpec):
        self.spec = spec
        g = spec.geometry
        self._T_robot_neckbase = translation(*g.neck_xyz_m)
        self._T_tilt_optical = make_T(R_BODY_OPTICAL, np.asarray(g.optical_offset_m, float))

    def T_robot_neck(self, neck_pan_rad: float) -> np.ndarray:
        """Neck beam frame in the robot frame (neck pan right positive)."""
        return self._T_robot_neckbase @ make_T(rot_z(-neck_pan_rad))

    def T_neck_head(self, side: str) -> np.ndarray:
        """Fixed mount of a PTZ head's pan axis on the neck beam."""
        return translation(0.0, side_sign(side) * self.spec.geometry.baseline_m / 2.0, 0.0)

    def T_head_cam(self, pan_rad: float, tilt_rad: float) -> np.ndarray:
        """Camera optical frame in the head's mount frame, at pan/tilt (right +, up +)."""
        R = pan_tilt_rotation(pan_rad, tilt_rad)
        # pan about the mount's z axis, then tilt about an axis tilt_axis_height_m above it
        T_head_tilt = make_T(R, np.array([0.0, 0.0, self.spec.geometry.tilt_axis_height_m]))
        return T_head_tilt @ self._T_tilt_optical

    def T_robot_cam(self, joints: JointState, side: str) -> np.ndarray:
        """Camera optical frame of `side` in the robot frame at `joints`."""
        return (
            self.T_robot_neck(joints.neck_pan_rad)
            @ self.T_neck_head(side)
            @ self.T_head_cam(joints.pan_rad(side), joints.tilt_rad(side))
        )

    def T_world_cam(self, T_world_robot: np.ndarray, joints: JointState, side: str) -> np.ndarray:
        return T_world_robot @ self.T_robot_cam(joints, side)

    def aim_targets(
        self,
        point_robot: np.ndarray,
        neck_pan_rad: float = 0.0,
        sides: tuple[str, ...] = SIDES,
        offset_rad: tuple[float, float] = (0.0, 0.0),
    ) -> dict[str, float]:
        """Pan and tilt joint targets (rad, clamped to the limits) that put a robot-frame
        point (m) on the optical axes of `sides` with the neck at `neck_pan_rad`, plus a
        (pan, tilt) offset (rad)."""
        out: dict[str, float] = {}
        for side in sides:
            pan, tilt = self.look_at(point_robot, side, neck_pan_rad)
            out[f"{side}_pan_rad"] = self.spec.clamp_joint(f"{side}_pan_rad", pan + offset_rad[0])
            out[f"{side}_tilt_rad"] = self.spec.clamp_joint(
                f"{side}_tilt_rad", tilt + offset_rad[1]
            )
        return out

    def look_at(
        self, point_robot: np.ndarray, side: str, neck_pan_rad: float = 0.0
    ) -> tuple[float, float]:
        """(pan, tilt) rad (pan right +, tilt up +) that put a robot-frame point (m) on the
        optical axis of `side`, with the neck at `neck_pan_rad`. Limits are not applied.

        When the optical centre sits on the optical axis through the tilt axis (an offset
        straight ahead, as in the default spec) this is closed form; otherwise a few Newton
        steps on the point's normalised image coordinates refine it.
        """
        p = np.asarray(point_robot, float)
        T_robot_mount = self.T_robot_neck(neck_pan_rad) @ self.T_neck_head(side)
        q = apply_T(invert_T(T_robot_mount), p) - [0.0, 0.0, self.spec.geometry.tilt_axis_height_m]
        pan = math.atan2(-q[1], q[0])
        tilt = math.atan2(q[2], math.hypot(q[0], q[1]))

        def residual(pan_tilt: np.ndarray) -> np.ndarray:
            T = T_robot_mount @ self.T_head_cam(pan_tilt[0], pan_tilt[1])
            c = apply_T(invert_T(T), p)
            return c[:2] / c[2]

        x = np.array([pan, tilt])
        for _ in range(8):
            r = residual(x)
            if np.max(np.abs(r)) < 1e-13:
                break
            h = 1e-7
            J = np.column_stack(
                [(residual(x + [h, 0.0]) - r) / h, (residual(x + [0.0, h]) - r) / h]
            )
            x = x - np.linalg.solve(J, r)
        return float(x[0]), float(x[1])


def project_world(
    points_world: np.ndarray, T_world_cam: np.ndarray, intr: Intrinsics
) -> np.ndarray:
    """Nx3 world points (m) -> Nx2 OpenCV pixels through camera pose and intrinsics."""
    return intr.project(apply_T(invert_T(T_world_cam), points_world))


def bearing_of_direction(d_robot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Directions in robot axes (Nx3) -> (azimuth, elevation) in rad.

    Azimuth is positive to the right of the robot's forward axis, elevation positive up.
    """
    d = np.atleast_2d(d_robot)
    az = np.arctan2(-d[:, 1], d[:, 0])
    el = np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))
    return az, el


def direction_of_bearing(azimuth_rad: float, elevation_rad: float) -> np.ndarray:
    """Unit direction in robot axes for a bearing (azimuth right +, elevation up +)."""
    ce = math.cos(elevation_rad)
    return np.array(
        [ce * math.cos(azimuth_rad), -ce * math.sin(azimuth_rad), math.sin(elevation_rad)]
    )


def pixel_ray_robot(
    uv: np.ndarray, T_robot_cam: np.ndarray, intr: Intrinsics
) -> tuple[np.ndarray, np.ndarray]:
    """The paper's "PTZ rotation equation": pixels -> rays in the robot frame.

    Returns (origin (3,), Nx3 unit directions) with the origin at the optical centre.
    """
    d_cam = intr.rays(uv)
    return T_robot_cam[:3, 3].copy(), d_cam @ T_robot_cam[:3, :3].T


def pixel_to_bearing(
    uv: np.ndarray, T_robot_cam: np.ndarray, intr: Intrinsics
) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (Nx2) -> (azimuth, elevation) rad from that camera's optical centre, robot axes."""
    _, d = pixel_ray_robot(uv, T_robot_cam, intr)
    return bearing_of_direction(d)


def bearing_to_point(point_robot: np.ndarray, origin_robot: np.ndarray) -> tuple[float, float]:
    """(azimuth, elevation) rad of a robot-frame point seen from `origin_robot`."""
    az, el = bearing_of_direction(np.asarray(point_robot, float) - np.asarray(origin_robot, float))
    return float(az[0]), float(el[0])
