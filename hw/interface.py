"""The one rig interface. The simulated rig, the hardware rig and the replay rig implement
it; perception and control see nothing else.

Joint angles keep the paper's signs: **pan right positive, tilt up positive**, neck pan
right positive; radians inside. Focal lengths are in millimetres. Images are 8-bit RGB,
HxWx3, row 0 at the top, in every frame, whatever the source (drivers convert at their
boundary).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from hw.optics import Intrinsics
from hw.spec import SIDES, RigSpec

#: Joint names, in a fixed order. Angles are radians, focal lengths millimetres.
JOINTS = (
    "neck_pan_rad",
    "left_pan_rad",
    "left_tilt_rad",
    "right_pan_rad",
    "right_tilt_rad",
    "left_focal_mm",
    "right_focal_mm",
)


class JointLimitError(ValueError):
    """A commanded joint value lies outside the joint's limits."""


@dataclass(frozen=True)
class JointState:
    """Positions of every joint (rad; focal lengths in mm). Pan right +, tilt up +."""

    neck_pan_rad: float = 0.0
    left_pan_rad: float = 0.0
    left_tilt_rad: float = 0.0
    right_pan_rad: float = 0.0
    right_tilt_rad: float = 0.0
    left_focal_mm: float = 6.0
    right_focal_mm: float = 6.0

    def pan_rad(self, side: str) -> float:
        return getattr(self, f"{_side(side)}_pan_rad")

    def tilt_rad(self, side: str) -> float:
        return getattr(self, f"{_side(side)}_tilt_rad")

    def focal_mm(self, side: str) -> float:
        return getattr(self, f"{_side(side)}_focal_mm")

    def as_dict(self) -> dict[str, float]:
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}

    def with_(self, **changes: float) -> JointState:
        return replace(self, **changes)

    def to_json(self) -> dict[str, Any]:
        """The capture.json form: degrees at the edge."""
        return {
            "neck_deg": math.degrees(self.neck_pan_rad),
            "pan_deg": {s: math.degrees(self.pan_rad(s)) for s in SIDES},
            "tilt_deg": {s: math.degrees(self.tilt_rad(s)) for s in SIDES},
            "focal_mm": {s: self.focal_mm(s) for s in SIDES},
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> JointState:
        return cls(
            neck_pan_rad=math.radians(d["neck_deg"]),
            left_pan_rad=math.radians(d["pan_deg"]["left"]),
            right_pan_rad=math.radians(d["pan_deg"]["right"]),
            left_tilt_rad=math.radians(d["tilt_deg"]["left"]),
            right_tilt_rad=math.radians(d["tilt_deg"]["right"]),
            left_focal_mm=float(d["focal_mm"]["left"]),
            right_focal_mm=float(d["focal_mm"]["right"]),
        )


def check_joint_limits(spec: RigSpec, targets: dict[str, float]) -> None:
    """Raise JointLimitError naming the joint, value and limits of the first bad target."""
    for name, value in targets.items():
        if name not in JOINTS:
            raise JointLimitError(f"unknown joint {name!r}; joints are {', '.join(JOINTS)}")
        lo, hi = spec.joint_limits_rad(name)
        if not (math.isfinite(value) and lo - 1e-9 <= value <= hi + 1e-9):
            if name.endswith("_mm"):
                raise JointLimitError(
                    f"{name} = {value:g} mm is outside its limits {lo:g}..{hi:g} mm"
                )
            raise JointLimitError(
                f"{name.removesuffix('_rad')} = {math.degrees(value):g} deg is outside its "
                f"limits {math.degrees(lo):g}..{math.degrees(hi):g} deg"
            )


@dataclass(frozen=True)
class RigState:
    """Joint positions and velocities (rad/s, mm/s) and which actuators have settled."""

    stamp_s: float
    positions: JointState
    velocities: dict[str, float]
    settled: dict[str, bool]

    @property
    def all_settled(self) -> bool:
        return all(self.settled.values())


@dataclass(frozen=True)
class TargetTruth:
    """What the simulator knows about the target in one camera's image (never for perception).

    `center_px` is the projection of the target's centre (OpenCV pixels; None when the
    centre is behind the camera), `bbox_px`
    (x0, y0, x1, y1) bounds its visible pixels (inclusive), `bearing_rad` (azimuth right +,
    elevation up +) is from the camera's optical centre in the robot's axes, `range_m` from
    the optical centre to the target centre.
    """

    visible: bool
    center_px: tuple[float, float] | None
    bbox_px: tuple[int, int, int, int] | None
    azimuth_rad: float
    elevation_rad: float
    range_m: float
    visible_fraction: float = 1.0


@dataclass(frozen=True)
class FrameTruth:
    """Ground truth attached to a simulated frame. `mask` and `depth_m` only when asked for."""

    T_world_robot: np.ndarray
    T_world_cam: np.ndarray
    target: TargetTruth
    target_position_world_m: tuple[float, float, float]
    mask: np.ndarray | None = None
    depth_m: np.ndarray | None = None


@dataclass(frozen=True)
class Frame:
    """One exposure of one camera.

    `stamp_s` is the start of exposure on the rig's clock; `joints` the joint state at
    exposure; `intrinsics` valid at the zoom the frame was exposed at; `T_robot_cam` maps
    the camera's optical frame into the robot frame at exposure (from the joint state
    through the rig's kinematics); `T_world_robot` is the rig's *estimate* of its pose.
    `truth` is only set by simulated or replayed rigs; perception must never read it.
    """

    image: np.ndarray
    camera: str
    stamp_s: float
    joints: JointState
    intrinsics: Intrinsics
    T_robot_cam: np.ndarray
    T_world_robot: np.ndarray
    truth: FrameTruth | None = field(default=None, compare=False)

    def without_truth(self) -> Frame:
        return replace(self, truth=None)


@dataclass(frozen=True)
class TruthRequest:
    """What ground truth a capture should compute. Closed loops ask for the cheap part only."""

    target: bool = True
    mask: bool = False
    depth: bool = False


class Rig(ABC):
    """A dual-PTZ stereo rig on a wheeled base. All times come from `now_s()`."""

    spec: RigSpec
    resolution: str

    @abstractmethod
    def now_s(self) -> float:
        """The rig's clock (s): simulated time, or the monotonic clock on hardware."""

    @abstractmethod
    def command(self, targets: dict[str, float], speeds: dict[str, float] | None = None) -> None:
        """Move joints to `targets` (names from JOINTS; rad or mm). Optional `speeds`
        (rad/s or mm/s) cap the actuator speed per joint. Raises JointLimitError for an
        out-of-limit target and moves nothing then."""

    @abstractmethod
    def state(self) -> RigState:
        """Joint positions, velocities and settled flags now."""

    @abstractmethod
    def drive(self, forward_m_s: float, yaw_rate_rad_s: float) -> None:
        """Body velocity command (forward speed m/s; yaw rate rad/s, left +, REP-103)."""

    @abstractmethod
    def pose(self) -> np.ndarray:
        """The body's pose estimate T_world_robot (4x4)."""

    @abstractmethod
    def capture(
        self, cameras: tuple[str, ...] = SIDES, truth: TruthRequest | None = None
    ) -> dict[str, Frame]:
        """Wait for the next exposure and return one frame per camera asked for."""

    @abstractmethod
    def wait(self, duration_s: float) -> None:
        """Let `duration_s` of rig time pass (simulated: advance the clock)."""

    def wait_settled(self, timeout_s: float = 10.0, poll_s: float = 1.0 / 30.0) -> bool:
        """Wait until every actuator has settled, or `timeout_s` passes. True if settled."""
        end = self.now_s() + timeout_s
        while not self.state().all_settled:
            if self.now_s() >= end:
                return False
            self.wait(poll_s)
        return True

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release devices or renderers."""


class RigWrapper(Rig):
    """A rig that forwards everything to `inner`; subclasses override what they change
    (a recorder its captures, a tap the truth it hands on)."""

    def __init__(self, inner: Rig):
        self.inner = inner
        self.spec = inner.spec
        self.resolution = inner.resolution

    def now_s(self) -> float:
        return self.inner.now_s()

    def command(self, targets: dict[str, float], speeds: dict[str, float] | None = None) -> None:
        self.inner.command(targets, speeds)

    def state(self) -> RigState:
        return self.inner.state()

    def drive(self, forward_m_s: float, yaw_rate_rad_s: float) -> None:
        self.inner.drive(forward_m_s, yaw_rate_rad_s)

    def pose(self) -> np.ndarray:
        return self.inner.pose()

    def capture(
        self, cameras: tuple[str, ...] = SIDES, truth: TruthRequest | None = None
    ) -> dict[str, Frame]:
        return self.inner.capture(cameras, truth)

    def wait(self, duration_s: float) -> None:
        self.inner.wait(duration_s)

    def close(self) -> None:
        self.inner.close()


def _side(side: str) -> str:
    if side not in SIDES:
        raise ValueError(f"camera must be one of {SIDES}, got {side!r}")
    return side
