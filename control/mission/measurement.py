"""One measurement of the target's world position from the eyes' pixels: a stereo point
when both eyes see it (tight in range only as the baseline allows), else one eye's ray at
a range (tight across the ray, loose along it).

Frames: robot and world REP-103 (x forward, y left, z up), metres; pixels OpenCV; the
covariances are world-frame (m^2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from control.aiming import robot_to_world
from control.mission.range_filter import ray_covariance, stereo_sigmas
from hw.interface import Frame, Rig
from hw.kinematics import direction_of_bearing
from hw.spec import SIDES
from perception.pipeline import Perception

if TYPE_CHECKING:
    from control.mission.target_estimate import TargetEstimate


@dataclass(frozen=True)
class Measurement:
    """A measured world point of the target.

    `point_world_m` (m) with covariance `covariance_m2` (world frame, m^2), seen from
    `origin_world_m` (the eyes' midpoint for stereo, the eye's optical centre for one eye;
    world m); `kind` "stereo" or "mono-<eye>"; `gate_extra_m2`: an error the measurement
    may carry that the filter's gate allows for but its weighting does not (3x3 m^2, None
    for none; `RangeFilter.update`)."""

    point_world_m: np.ndarray
    covariance_m2: np.ndarray
    origin_world_m: np.ndarray
    kind: str
    gate_extra_m2: np.ndarray | None = None


def point_on_ray(frame: Frame, bearing, range_m: float) -> np.ndarray:
    """Robot-frame point `range_m` (m) from `frame`'s optical centre along a bearing."""
    return frame.T_robot_cam[:3, 3] + range_m * direction_of_bearing(
        bearing.azimuth_rad, bearing.elevation_rad
    )


def eyes_origin_world(frames: dict[str, Frame]) -> np.ndarray:
    """World point (m) midway between the optical centres of `frames`' eyes, in the first
    frame's pose."""
    f = next(iter(frames.values()))
    mid = np.mean([fr.T_robot_cam[:3, 3] for fr in frames.values()], axis=0)
    return robot_to_world(f.T_world_robot, mid)


def _eye_rates(rig: Rig, frame: Frame) -> dict[str, float]:
    """The frame's eye's pan and tilt rates (rad/s) from the rig's two newest readings
    before mid-exposure (0 with fewer than two)."""
    hist = rig.readings()
    t = frame.mid_exposure_s
    rates = {}
    for joint in (f"{frame.camera}_pan_rad", f"{frame.camera}_tilt_rad"):
        ts, vs = hist.series(joint)
        i = int(np.searchsorted(ts, t, side="right"))
        ok = i >= 2 and ts[i - 1] - ts[i - 2] > 0
        rates[joint] = float((vs[i - 1] - vs[i - 2]) / (ts[i - 1] - ts[i - 2])) if ok else 0.0
    return rates


def joint_lag_rad(rig: Rig, frame: Frame) -> float:
    """1-sigma (rad) of an eye's pointing from the age of the joint readings its frame
    carries: the eye's pan and tilt rates, from the rig's two newest readings before
    mid-exposure, times the readings' age (`frame.joints_age_s`; none when the readings
    bracket mid-exposure, age <= 0)."""
    age = float(frame.joints_age_s)
    if not age > 0:
        return 0.0
    return age * math.hypot(*_eye_rates(rig, frame).values())


def stereo_measurement(
    frames: dict[str, Frame],
    uv: dict[str, tuple[float, float]],
    perception: Perception,
    rig: Rig,
    sigma_px: float,
) -> Measurement | None:
    """The triangulated point of both eyes' pixels `uv` (px), or None when their rays do
    not meet in front. `sigma_px`: a centre's pixel noise."""
    fl, fr = frames["left"], frames["right"]
    st = perception.stereo_from_px(fl, uv["left"], fr, uv["right"])
    if st is None:
        return None
    b = float(np.linalg.norm(fl.T_robot_cam[:3, 3] - fr.T_robot_cam[:3, 3]))
    along, across = stereo_sigmas(st.range_m, fl.intrinsics.fx, b, sigma_px)
    # the joints a frame carries are readings `joints_age_s` old: a moving eye was that
    # much further on, which the pixel noise does not cover. That error is the filter's
    # gate's business (a measurement of a slewing eye is no outlier), not its weighting:
    # a sphere that wide would also throw away the ray's precision across the range, and
    # the eyes would lag the target
    lag = {s: joint_lag_rad(rig, frames[s]) for s in SIDES}
    lag_along = st.range_m**2 * math.hypot(*lag.values()) / b
    lag_across = st.range_m * max(lag.values())
    gate_extra = np.eye(3) * max(lag_along, lag_across) ** 2
    mid = 0.5 * (fl.T_robot_cam[:3, 3] + fr.T_robot_cam[:3, 3])
    p = np.asarray(st.position_robot_m)
    # a sphere of the along-range sigma: an anisotropic covariance makes the filter read
    # motion across the ray as motion along it (its cross terms)
    cov = np.eye(3) * max(along, across) ** 2
    return Measurement(
        robot_to_world(fl.T_world_robot, p),
        cov,
        robot_to_world(fl.T_world_robot, mid),
        "stereo",
        gate_extra,
    )


def ray_measurement(
    frame: Frame, bearing, range_m: float, along_sigma_m: float, sigma_px: float
) -> Measurement:
    """The point `range_m` (m) along one eye's ray through `bearing`, `along_sigma_m` (m)
    loose along the ray and as tight across it as the pixel noise `sigma_px` allows."""
    p = point_on_ray(frame, bearing, range_m)
    d = p - frame.T_robot_cam[:3, 3]
    across = range_m * sigma_px / frame.intrinsics.fx
    R = frame.T_world_robot[:3, :3]
    cov = R @ ray_covariance(d, along_sigma_m, across) @ R.T
    origin = robot_to_world(frame.T_world_robot, frame.T_robot_cam[:3, 3])
    return Measurement(robot_to_world(frame.T_world_robot, p), cov, origin, f"mono-{frame.camera}")


def measure(
    frames: dict[str, Frame],
    uv: dict[str, tuple[float, float]],
    bearings: dict,
    *,
    perception: Perception,
    rig: Rig,
    sigma_px: float,
    estimate: TargetEstimate,
    mono_range_m: float | None = None,
) -> Measurement | None:
    """The measurement the eyes' pixels `uv` (px) and `bearings` give: stereo when both
    see the target and their rays meet in front, else the first seeing eye's ray (left
    before right) at `mono_range_m` (m; default: the estimate's range from that eye). None
    when no eye sees it, or when the ray has neither a range nor an estimate to take one
    from. `sigma_px`: a centre's pixel noise."""
    seen = [s for s in SIDES if s in uv and s in frames]
    if not seen:
        return None
    if len(seen) == 2:
        st = stereo_measurement(frames, uv, perception, rig, sigma_px)
        if st is not None:
            return st
    s = seen[0]
    f = frames[s]
    if mono_range_m is None:
        if not estimate.known:
            return None
        o = robot_to_world(f.T_world_robot, f.T_robot_cam[:3, 3])
        mono_range_m = estimate.range_from(o, f.stamp_s)
        along = max(0.5 * mono_range_m, 1.0)  # one eye: the ray says nothing of range
    else:
        along = max(0.3 * mono_range_m, 0.5)
    return ray_measurement(f, bearings[s], mono_range_m, along, sigma_px)
