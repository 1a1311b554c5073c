"""One eye's range to the target: from its known size, else from the ground plane.

- known size (``"known size"``): a ball of diameter D whose corrected apparent width
  subtends the half-angle a is D / (2 sin a) away (`perception.bearing.size_range`); the
  terrain plays no part;
- ground plane (``"ground plane"``, the fallback when the model has no size): the ball
  rests on the level plane through the wheels' contact (`perception.bearing.ground_point`);
  a ground under the target higher by dz than the wheels' moves the range by r dz / h
  (h: the camera's height above the plane, about 0.6 m), so on dunes it is far off.

A ball partly hidden (behind a box's edge, in a trough) looks narrower than it is, so its
size range is too far, never too near. Where the level ground plane gives a range and the
size range exceeds it more than SIZE_OVER_GROUND_MAX times, the ball is taken as cut and
the ground plane's range is used: on the dunes the truth exceeded the ground plane's range
by at most 1.66 times (213 detections, tests/perception/test_perception_mono_range.py);
a sliver of a ball behind a box, 9 px of its 50, gave 51 m for 8.6 m.

Combining the two (inverse-variance mean where they agree within 2 sigma) was measured and
not adopted: see tests/perception/test_perception_mono_range.py and the README.
"""

from __future__ import annotations

import numpy as np

from hw.optics import Intrinsics
from perception.bearing import angular_radius, ground_point, size_range

#: a size range beyond this many times the ground plane's is a partly hidden ball
SIZE_OVER_GROUND_MAX = 2.0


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
    r_size = None if diameter_m is None else size_range(alpha, diameter_m)
    gp = ground_point(uv_center, alpha, T_robot_cam, intr, ground_z_m, up_robot)
    r_ground = None if gp is None else float(np.linalg.norm(gp - T_robot_cam[:3, 3]))
    if r_size is not None and (r_ground is None or r_size <= SIZE_OVER_GROUND_MAX * r_ground):
        return r_size, "known size"
    if r_ground is None:
        return None, None
    return r_ground, "ground plane"
