"""One eye's range to the target: from its known size, else from the ground plane.

- known size (``"known size"``): a ball of diameter D whose corrected apparent width
  subtends the half-angle a is D / (2 sin a) away (`perception.bearing.size_range`); the
  terrain plays no part;
- ground plane (``"ground plane"``, the fallback when the model has no size): the ball
  rests on the level plane through the wheels' contact (`perception.bearing.ground_point`);
  a ground under the target higher by dz than the wheels' moves the range by r dz / h
  (h: the camera's height above the plane, about 0.6 m), so on dunes it is far off.

Combining the two (inverse-variance mean where they agree within 2 sigma) was measured and
not adopted: see tests/perception/test_perception_mono_range.py and the README.
"""

from __future__ import annotations

import numpy as np

from hw.optics import Intrinsics
from perception.bearing import angular_radius, ground_point, size_range


def mono_range(
    uv_center: tuple[float, float],
    width_px: float,
    T_robot_cam: np.ndarray,
    intr: Intrinsics,
    ground_z_m: float,
    up_robot: np.ndarray,
    diameter_m: float | None,
) -> tuple[float | None, str | None]:
    """(range (m) from the optical centre to the target's centre, its source) from one
    eye's detection centred at `uv_center`, `width_px` wide (bias corrected); the ground
    is the level plane through robot-frame (0, 0, `ground_z_m`) with normal `up_robot`.
    (None, None) when neither the size nor the ground gives one."""
    alpha = angular_radius(uv_center, max(float(width_px), 1.0), T_robot_cam, intr)
    if diameter_m is not None:
        r = size_range(alpha, diameter_m)
        if r is not None:
            return r, "known size"
    gp = ground_point(uv_center, alpha, T_robot_cam, intr, ground_z_m, up_robot)
    if gp is None:
        return None, None
    return float(np.linalg.norm(gp - T_robot_cam[:3, 3])), "ground plane"
