"""From pixels to directions and distances in the robot frame.

- `pixel_bearing`: (u, v) in one frame plus that frame's `T_robot_cam` and intrinsics
  (both valid at exposure) -> azimuth (right +) and elevation (up +) of the target seen
  from that camera's optical centre, in the robot's axes: the paper's "PTZ rotation
  equation", `hw.kinematics.pixel_to_bearing`, after removing lens distortion.
- `stereo_point`: both eyes' (u, v) -> the 3-D point in the robot frame by linear
  triangulation (`cv2.triangulatePoints`, float64) with each camera's projection matrix
  ``K [R | t]`` of ``T_cam_robot``.
- `size_range`: one eye only, a target of known size: a ball of diameter D seen under the
  half-angle a has its centre D / (2 sin a) from the optical centre.
- `ground_point`: one eye only, size unknown: the target rests on the ground, taken as the
  *level* plane (normal along gravity, which the body's attitude gives in robot axes)
  through the wheels' contact, one wheel radius below the axle; its centre is one radius
  above that plane. The radius follows from the angle the target subtends, the centre
  from the ray through its image centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from hw.kinematics import pixel_ray_robot, pixel_to_bearing
from hw.optics import Intrinsics
from hw.transforms import invert_T


@dataclass(frozen=True)
class Bearing:
    azimuth_rad: float
    elevation_rad: float

    def to_json(self) -> dict[str, float]:
        return {
            "azimuth": math.degrees(self.azimuth_rad),
            "elevation": math.degrees(self.elevation_rad),
        }


def undistort_px(uv: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Nx2 distorted pixels -> Nx2 ideal pinhole pixels (identity without distortion)."""
    uv = np.atleast_2d(np.asarray(uv, np.float64))
    if not any(intr.dist):
        return uv
    pts = cv2.undistortPoints(uv.reshape(-1, 1, 2), intr.K, np.asarray(intr.dist), P=intr.K)
    return pts.reshape(-1, 2)


def pixel_bearing(uv: tuple[float, float], T_robot_cam: np.ndarray, intr: Intrinsics) -> Bearing:
    """Bearing (robot axes, from the optical centre) of pixel `uv` (OpenCV convention)."""
    az, el = pixel_to_bearing(undistort_px(uv, intr), T_robot_cam, intr)
    return Bearing(float(az[0]), float(el[0]))


def projection_matrix(T_robot_cam: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """3x4 float64 P = K [R | t] mapping robot-frame points to pixels."""
    T_cam_robot = invert_T(T_robot_cam)
    return intr.K @ T_cam_robot[:3, :]


def stereo_point(
    uv_left: tuple[float, float],
    uv_right: tuple[float, float],
    T_robot_left: np.ndarray,
    T_robot_right: np.ndarray,
    intr_left: Intrinsics,
    intr_right: Intrinsics,
) -> np.ndarray:
    """Triangulated robot-frame point (3,) of a pixel pair (metres)."""
    pl = undistort_px(uv_left, intr_left).T.astype(np.float64)
    pr = undistort_px(uv_right, intr_right).T.astype(np.float64)
    X = cv2.triangulatePoints(
        projection_matrix(T_robot_left, intr_left),
        projection_matrix(T_robot_right, intr_right),
        pl,
        pr,
    )
    return (X[:3, 0] / X[3, 0]).astype(np.float64)


def angular_radius(
    uv_center: tuple[float, float], width_px: float, T_robot_cam: np.ndarray, intr: Intrinsics
) -> float:
    """Half the angle (rad) subtended by `width_px` pixels centred on `uv_center` (row)."""
    u, v = uv_center
    pts = undistort_px(np.array([[u - width_px / 2, v], [u + width_px / 2, v]]), intr)
    r = intr.rays(pts)
    return 0.5 * float(np.arccos(np.clip(r[0] @ r[1], -1.0, 1.0)))


def size_range(radius_rad: float, diameter_m: float) -> float | None:
    """Distance (m) from the optical centre to the centre of a ball of `diameter_m` whose
    outline is seen under the half-angle `radius_rad` (its tangent rays: R = D sin a).
    None for a half-angle outside (0, pi/2)."""
    if not 0.0 < radius_rad < 0.5 * math.pi:
        return None
    return 0.5 * diameter_m / math.sin(radius_rad)


def up_in_robot(T_world_robot: np.ndarray) -> np.ndarray:
    """World up (gravity reversed) in robot axes: the robot's roll and pitch only (yaw and
    position of the pose play no part), as an inclinometer measures them."""
    return np.asarray(T_world_robot, float)[2, :3].copy()


def ground_point(
    uv_center: tuple[float, float],
    radius_rad: float,
    T_robot_cam: np.ndarray,
    intr: Intrinsics,
    ground_z_m: float = 0.0,
    up_robot: np.ndarray | None = None,
) -> np.ndarray | None:
    """Monocular target centre (robot frame, m) for a round target resting on the ground.

    The ground is the plane through the robot-frame point (0, 0, `ground_z_m`) (the wheels'
    contact under the axle) with unit normal `up_robot` (world up in robot axes, from the
    body's attitude; None: the robot's own z axis, i.e. the body stands level). The
    assumption: the ground under the target is level with the ground under the wheels.
    The centre lies on the ray o + D d through `uv_center`, its radius R is seen under
    `radius_rad` (R = D sin a), and it is R above the plane:
    ``n . (o - g) + D n . d = D sin a``, i.e. ``D = n . (o - g) / (sin a - n . d)``.
    None when the ray does not meet such a point ahead of the camera.
    """
    o, d = pixel_ray_robot(undistort_px(uv_center, intr), T_robot_cam, intr)
    d = d[0]
    n = np.array([0.0, 0.0, 1.0]) if up_robot is None else np.asarray(up_robot, float)
    n = n / np.linalg.norm(n)
    den = math.sin(radius_rad) - float(n @ d)
    height = float(n @ (o - np.array([0.0, 0.0, ground_z_m])))
    if den <= 1e-9 or height <= 0:
        return None
    return o + d * (height / den)
