"""Rigid transforms and frame conventions, written once.

Frames (see docs/architecture.md, "Conventions"):
- world and robot: x forward, y left, z up (ROS REP-103);
- camera body (the PTZ head's moving part): same axes as the robot at zero pan and tilt;
- camera optical: OpenCV (x right, y down, z forward).

`T_a_b` is a 4x4 homogeneous matrix mapping points expressed in frame b into frame a,
so chains cancel visibly: ``T_world_cam = T_world_robot @ T_robot_cam``.
"""

from __future__ import annotations

import math

import numpy as np

#: Rotation taking optical-frame vectors (x right, y down, z forward) into the camera
#: body frame (x forward, y left, z up). Columns are the optical axes in body axes.
R_BODY_OPTICAL = np.array(
    [
        [0.0, 0.0, 1.0],
        [-1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
    ]
)


def rot_x(angle_rad: float) -> np.ndarray:
    """3x3 rotation about +x by `angle_rad` (right-handed)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle_rad: float) -> np.ndarray:
    """3x3 rotation about +y by `angle_rad` (right-handed)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle_rad: float) -> np.ndarray:
    """3x3 rotation about +z by `angle_rad` (right-handed)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_T(R: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
    """4x4 transform from a 3x3 rotation and a translation (metres)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = np.asarray(t, dtype=float)
    return T


def translation(x: float, y: float, z: float) -> np.ndarray:
    """4x4 pure translation (metres)."""
    return make_T(t=np.array([x, y, z], dtype=float))


def invert_T(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform: ``invert_T(T_a_b) == T_b_a``."""
    R = T[:3, :3]
    t = T[:3, 3]
    Ti = np.eye(4)
    Ti[:3, :3] = R.T
    Ti[:3, 3] = -R.T @ t
    return Ti


def apply_T(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Map Nx3 (or 3,) points through a 4x4 transform."""
    p = np.asarray(points, dtype=float)
    return p @ T[:3, :3].T + T[:3, 3]


def pose_from_xyz_rpy(
    x: float, y: float, z: float, roll_rad: float, pitch_rad: float, yaw_rad: float
) -> np.ndarray:
    """`T_world_body` from position (m) and intrinsic ZYX Euler angles (rad).

    Roll about x, pitch about y (positive pitches the nose *down*, REP-103), yaw about z
    (positive turns left): R = Rz(yaw) @ Ry(pitch) @ Rx(roll).
    """
    R = rot_z(yaw_rad) @ rot_y(pitch_rad) @ rot_x(roll_rad)
    return make_T(R, np.array([x, y, z], dtype=float))


def pan_tilt_rotation(pan_rad: float, tilt_rad: float) -> np.ndarray:
    """Rotation of a PTZ head, in the paper's signs: pan right positive, tilt up positive.

    Pan turns about the head's vertical (z) axis, *then* tilt about the panned horizontal
    (y) axis. Right is -y in REP-103, so pan is rot_z(-pan); tilting up lifts +x towards
    +z, which is rot_y(-tilt).
    """
    return rot_z(-pan_rad) @ rot_y(-tilt_rad)


def frame_with_z(z_axis: np.ndarray) -> np.ndarray:
    """A right-handed 3x3 rotation whose third column (local +z) is `z_axis` (normalised);
    x is horizontal unless z is near vertical. For lights and cameras that look along an
    axis."""
    z = np.asarray(z_axis, float)
    z = z / np.linalg.norm(z)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def wrap_angle_rad(angle_rad: float) -> float:
    """`angle_rad` wrapped into [-pi, pi) (rad): the one angle wrap of the project."""
    return (angle_rad + math.pi) % (2 * math.pi) - math.pi
