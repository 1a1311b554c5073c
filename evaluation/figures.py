"""Every figure the project states, defined once, with its unit and formula.

Degrees, pixels and metres here (the edge: reports, JSON, the docs); radians come in.
Frames: bearings are (azimuth right +, elevation up +) in the robot's axes, as
`hw.kinematics.direction_of_bearing` defines them; positions are world metres.

- **bearing error** (`bearing_error`): the angle between the estimated and the true line of
  sight (deg, great circle, >= 0), with its signed components beside it: azimuth
  (estimate - truth, wrapped to [-180, 180)) and elevation (estimate - truth).
- **pixel error** (`pixel_error_px`): Euclidean distance between two image points (px).
- **gaze error** (`gaze_error_deg`): angle between a camera's optical axis (+z of its
  OpenCV frame) and the direction from its optical centre to the target (deg).
- **position error** (`position_error_m`): Euclidean distance of two 3-D points (m).
- **range error** (`range_error_pct`): |estimate - truth| / truth x 100 (%).
- **centring** (`centring_px`): distance of an image point from the image centre
  ((w - 1) / 2, (h - 1) / 2) in OpenCV pixel coordinates (px).
- **statistics** (`stats`): the one record `{n, rms, mean, median, p95, max}` of a list
  of values. For signed values (a component) `mean` and `median` keep the sign; `rms`,
  `p95` and `max` are of the magnitudes. An empty list gives n = 0 and nulls.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from hw.kinematics import direction_of_bearing
from hw.transforms import wrap_angle_rad

#: the keys of a statistics record, in order
STATS_KEYS = ("n", "rms", "mean", "median", "p95", "max")


@dataclass(frozen=True)
class BearingError:
    """A bearing error (deg): `angle_deg` the great-circle angle between the two lines of
    sight; `azimuth_deg` and `elevation_deg` the signed components (estimate - truth)."""

    angle_deg: float
    azimuth_deg: float
    elevation_deg: float

    def to_json(self) -> dict[str, float]:
        return {
            "angle": self.angle_deg,
            "azimuth": self.azimuth_deg,
            "elevation": self.elevation_deg,
        }


def angle_between_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (deg, 0..180) between two 3-vectors; atan2 of |a x b| and a . b, which keeps
    its precision at small angles where acos of the dot product does not."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return math.degrees(math.atan2(float(np.linalg.norm(np.cross(a, b))), float(a @ b)))


def bearing_error(
    est_azimuth_rad: float,
    est_elevation_rad: float,
    true_azimuth_rad: float,
    true_elevation_rad: float,
) -> BearingError:
    """The bearing error of an estimate against the truth (radians in, degrees out)."""
    angle = angle_between_deg(
        direction_of_bearing(est_azimuth_rad, est_elevation_rad),
        direction_of_bearing(true_azimuth_rad, true_elevation_rad),
    )
    return BearingError(
        angle_deg=angle,
        azimuth_deg=math.degrees(wrap_angle_rad(est_azimuth_rad - true_azimuth_rad)),
        elevation_deg=math.degrees(est_elevation_rad - true_elevation_rad),
    )


def pixel_error_px(est_px, true_px) -> float:
    """Distance between two image points (px)."""
    return float(math.hypot(est_px[0] - true_px[0], est_px[1] - true_px[1]))


def gaze_error_deg(T_world_cam: np.ndarray, target_world_m) -> float:
    """Angle (deg) between the camera's optical axis and the direction to the target."""
    T = np.asarray(T_world_cam, float)
    return angle_between_deg(T[:3, 2], np.asarray(target_world_m, float) - T[:3, 3])


def position_error_m(est_m, true_m) -> float:
    """Distance between an estimated and a true point (m)."""
    return float(np.linalg.norm(np.subtract(est_m, true_m)))


def range_error_pct(est_m: float, true_m: float) -> float:
    """|estimate - truth| / truth, in percent."""
    return abs(est_m - true_m) / true_m * 100.0


def centring_px(point_px, width: int, height: int) -> float:
    """Distance (px) of an image point from the image centre, OpenCV pixel coordinates."""
    return pixel_error_px(point_px, ((width - 1) / 2.0, (height - 1) / 2.0))


def stats(values: Iterable[float]) -> dict[str, float | int | None]:
    """The one statistics record `{n, rms, mean, median, p95, max}` (see the module doc)."""
    a = np.asarray([float(v) for v in values], float)
    if a.size == 0:
        return {"n": 0, "rms": None, "mean": None, "median": None, "p95": None, "max": None}
    m = np.abs(a)
    return {
        "n": int(a.size),
        "rms": float(np.sqrt(np.mean(a**2))),
        "mean": float(a.mean()),
        "median": float(np.median(a)),
        "p95": float(np.percentile(m, 95)),
        "max": float(m.max()),
    }
