"""The one rig interface. The simulated rig, the hardware rig and the replay rig implement
it; perception and control see nothing else. It follows what real devices do:

- Cameras are independent streams: `Rig.frame(camera)` returns that camera's next frame,
  with a per-camera sequence number, the start and duration of its exposure on the rig
  clock and the frames dropped before it; it raises `FrameTimeout` rather than block.
  `capture_pair` pairs left and right frames by stamp and says how far apart they were.
- Joint states are stamped readings, as a head reports them when polled: the rig keeps a
  short `JointHistory`, each frame's joints are interpolated at its mid-exposure from it,
  and settledness is judged from the readings.
- Commands: absolute positions with optional speed caps, or velocities, per joint.
- Faults are `hw.errors.RigError`s naming the device; `health()` reports per device;
  `safe_stop()` stops everything; the base stops by itself when drive commands stop
  coming (its watchdog, `spec.body.watchdog_s`).
- The body's pose estimate is stamped and comes from odometry (and an inclinometer).

Joint angles keep the paper's signs: **pan right positive, tilt up positive**, neck pan
right positive; radians inside. Focal lengths are in millimetres. Images are 8-bit RGB,
HxWx3, row 0 at the top, in every frame, whatever the source (drivers convert at their
boundary).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, fields, replace
from typing import Any, Literal, get_args

import numpy as np

from hw.errors import FrameTimeout, JointLimitError
from hw.optics import Intrinsics
from hw.spec import SIDES, RigSpec, Side, check_side

#: A joint by name: angles in radians, focal lengths in millimetres. Plain strings with
#: these values are JointNames (callers keep passing "left_pan_rad").
JointName = Literal[
    "neck_pan_rad",
    "left_pan_rad",
    "left_tilt_rad",
    "right_pan_rad",
    "right_tilt_rad",
    "left_focal_mm",
    "right_focal_mm",
]
#: Joint names, in a fixed order.
JOINTS: tuple[JointName, ...] = get_args(JointName)


def check_joint(name: object) -> JointName:
    """`name` as a JointName; JointLimitError (a ValueError) naming the joints otherwise."""
    if isinstance(name, str) and name in JOINTS:
        return name  # type: ignore[return-value]
    raise JointLimitError(f"unknown joint {name!r}; joints are {', '.join(JOINTS)}")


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
        check_joint(name)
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
class JointReading:
    """One stamped reading of one joint as its device reports it: `value` in rad (mm for a
    zoom) at `stamp_s` on the rig clock (when the position was sampled, not received)."""

    joint: str
    stamp_s: float
    value: float


class JointHistory:
    """The rig's recent joint readings, per joint, in stamp order (`maxlen_s` of them).

    `at(t_s)` interpolates linearly between the readings around `t_s` and holds the newest
    reading after it (no extrapolation) or the oldest before it.
    """

    def __init__(self, maxlen_s: float = 2.0):
        if not (math.isfinite(maxlen_s) and maxlen_s > 0):
            raise ValueError(f"maxlen_s must be a finite number > 0, got {maxlen_s}")
        self.maxlen_s = float(maxlen_s)
        self._t: dict[str, deque[float]] = {}
        self._v: dict[str, deque[float]] = {}

    def add(self, reading: JointReading) -> None:
        """Append a reading; stamps of one joint must not go back in time (an equal stamp
        replaces the reading). Readings older than `maxlen_s` before the newest go,
        except the last one before that horizon (it still brackets the horizon)."""
        j, t, v = reading.joint, float(reading.stamp_s), float(reading.value)
        check_joint(j)
        if not (math.isfinite(t) and math.isfinite(v)):
            raise ValueError(f"a reading needs a finite stamp and value, got {reading}")
        ts = self._t.setdefault(j, deque())
        vs = self._v.setdefault(j, deque())
        if ts and t < ts[-1]:
            raise ValueError(
                f"reading of {j} at {t:.6f} s is older than the newest one ({ts[-1]:.6f} s)"
            )
        if ts and t == ts[-1]:
            vs[-1] = v
        else:
            ts.append(t)
            vs.append(v)
        horizon = t - self.maxlen_s
        while len(ts) > 1 and ts[1] <= horizon:
            ts.popleft()
            vs.popleft()

    def extend(self, readings: Iterable[JointReading]) -> None:
        for r in readings:
            self.add(r)

    def copy(self) -> JointHistory:
        """An independent copy: adding to either leaves the other alone."""
        out = JointHistory(self.maxlen_s)
        out._t = {j: deque(ts) for j, ts in self._t.items()}
        out._v = {j: deque(vs) for j, vs in self._v.items()}
        return out

    def joints(self) -> tuple[str, ...]:
        """The joints that have readings."""
        return tuple(j for j in JOINTS if self._t.get(j))

    def series(self, joint: str) -> tuple[np.ndarray, np.ndarray]:
        """(stamps s, values) of one joint's readings, oldest first."""
        return np.array(self._t.get(joint, ())), np.array(self._v.get(joint, ()))

    def latest(self) -> dict[str, JointReading]:
        """The newest reading of every joint that has one."""
        return {j: JointReading(j, self._t[j][-1], self._v[j][-1]) for j in self.joints()}

    def value_at(self, joint: str, t_s: float) -> tuple[float, float]:
        """(value, age s) of one joint at `t_s`: interpolated between the readings around
        it; before the first reading, the first; after the newest, the newest held. The
        age is `t_s` minus the stamp of the newest reading used (negative when `t_s` lies
        between two readings: the later one was taken after `t_s`)."""
        ts, vs = self._t.get(joint), self._v.get(joint)
        if not ts:
            raise LookupError(f"no readings of {joint} yet")
        i = _bisect_right(ts, t_s)
        if i == 0:
            return vs[0], t_s - ts[0]
        if i == len(ts) or ts[i - 1] == t_s:
            return vs[i - 1], t_s - ts[i - 1]
        t0, t1 = ts[i - 1], ts[i]
        w = (t_s - t0) / (t1 - t0)
        return vs[i - 1] + w * (vs[i] - vs[i - 1]), t_s - t1

    def at(self, t_s: float) -> tuple[JointState, float]:
        """(JointState at `t_s`, age s): every joint by `value_at`; the age is the largest
        over the joints. Every joint needs readings (LookupError names the first without)."""
        values, age = {}, -math.inf
        for j in JOINTS:
            values[j], a = self.value_at(j, t_s)
            age = max(age, a)
        return JointState(**values), float(age)

    def settled(self, joint: str, window_s: float, tol: float) -> bool:
        """Whether `joint` stayed within `tol` (rad or mm) over the last `window_s` of its
        readings: every reading in [newest - window_s, newest], and the one before that
        window (the value held at its start), lie within `tol` of each other. False when
        the readings do not reach back `window_s`."""
        ts, vs = self._t.get(joint), self._v.get(joint)
        if not ts:
            return False
        start = ts[-1] - window_s
        j = _bisect_right(ts, start) - 1
        if j < 0:
            return False
        window = [vs[k] for k in range(j, len(vs))]
        return max(window) - min(window) <= tol


def _bisect_right(seq: deque[float], x: float) -> int:
    lo, hi = 0, len(seq)
    while lo < hi:
        mid = (lo + hi) // 2
        if x < seq[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@dataclass(frozen=True)
class Frame:
    """One exposure of one camera, with what the rig knew about it (never ground truth).

    `seq` counts this camera's frames from 0; `stamp_s` is the start of exposure on the
    rig clock and `exposure_s` its duration; `dropped` is how many frames the camera lost
    before this one since the previous frame returned. `joints` is the joint state at
    mid-exposure, interpolated from the rig's JointHistory, `joints_age_s` the age of the
    newest reading used (hw.interface.JointHistory.value_at). `intrinsics` is what the rig
    believes (nominal or calibrated) at that zoom; `T_robot_cam` maps the optical frame into
    the robot frame through the rig's kinematics from `joints`; `T_world_robot` is the pose
    estimate at mid-exposure.
    """

    image: np.ndarray
    camera: str
    seq: int
    stamp_s: float
    exposure_s: float
    dropped: int
    joints: JointState
    joints_age_s: float
    intrinsics: Intrinsics
    T_robot_cam: np.ndarray
    T_world_robot: np.ndarray

    @property
    def mid_exposure_s(self) -> float:
        return self.stamp_s + 0.5 * self.exposure_s

    @property
    def key(self) -> tuple[str, int]:
        """(camera, seq): names this frame, e.g. to look up a simulator's truth for it."""
        return self.camera, self.seq


@dataclass(frozen=True)
class PoseEstimate:
    """The body's pose estimate T_world_robot (4x4) at `stamp_s` and where it comes from
    ("odometry", "odometry+inclinometer")."""

    stamp_s: float
    T_world_robot: np.ndarray
    source: str


@dataclass(frozen=True)
class StereoPair:
    """A left and a right frame paired by stamp; `skew_s` = right minus left mid-exposure."""

    left: Frame
    right: Frame

    @property
    def skew_s(self) -> float:
        return self.right.mid_exposure_s - self.left.mid_exposure_s

    def as_dict(self) -> dict[str, Frame]:
        return {"left": self.left, "right": self.right}


@dataclass(frozen=True)
class DeviceHealth:
    """One device's health: `ok`, what is wrong (`message`), how many errors it has had and
    when (rig clock, s) it last answered correctly (None: never)."""

    device: str
    ok: bool
    message: str
    errors: int
    last_ok_s: float | None


@dataclass(frozen=True)
class RigState:
    """The newest joint readings: positions (rad, mm) and each joint's reading age (s) at
    `stamp_s` (the rig clock when asked)."""

    stamp_s: float
    positions: JointState
    ages_s: dict[str, float]


#: settledness defaults: a joint is settled when its readings stayed within the tolerance
#: over the window (and, where a target is known, lie within the tolerance of it). 0.2 deg
#: is twice the 0.1 deg steps a coarse head reports (Pelco-D gives 0.01 deg); 0.05 s spans
#: two successive readings of a head polled at 20 Hz (the held one at the window's start
#: and the next).
SETTLE_TOL_RAD = math.radians(0.2)
SETTLE_TOL_MM = 0.1
SETTLE_WINDOW_S = 0.05


class Rig(ABC):
    """A dual-PTZ stereo rig on a wheeled base. All times come from `now_s()` (s).

    A rig implements the primitives (the abstract methods, plus `commanded` and `close`
    where it has them); the helpers (`capture`, `capture_pair`, `state`, `pose`,
    `settled`, `wait_settled`) are written once, here, in terms of the primitives, so a
    wrapper that changes `frame()` changes `capture_pair()` too. `hw.conformance.check_rig`
    checks a rig against these rules.
    """

    spec: RigSpec
    resolution: str

    @abstractmethod
    def now_s(self) -> float:
        """The rig's clock (s): simulated time, or the monotonic clock on hardware."""

    @abstractmethod
    def frame(self, camera: Side, timeout_s: float = 1.0) -> Frame:
        """The camera's next frame, newer than the last one returned for it: `seq` grows
        and `stamp_s` grows with every frame of a camera. Raises FrameTimeout when none
        comes within `timeout_s` (rig clock), ValueError for an unknown camera."""

    @abstractmethod
    def command(
        self, targets: dict[JointName, float], speeds: dict[JointName, float] | None = None
    ) -> None:
        """Move joints to absolute `targets` (names from JOINTS; rad or mm); optional
        `speeds` (rad/s or mm/s) cap the speed per joint: honoured, or refused with an
        error that says so (a device that cannot cap its speed). Raises JointLimitError
        naming the joint for an unknown joint or an out-of-limit target and moves nothing
        then; DeviceFault / DeviceTimeout when a device refuses or does not answer."""

    @abstractmethod
    def command_velocity(self, velocities: dict[JointName, float]) -> None:
        """Move joints at `velocities` (rad/s or mm/s; 0 stops), as PTZ heads do natively;
        the joint limits still stop them."""

    @abstractmethod
    def readings(self) -> JointHistory:
        """A snapshot of the rig's stamped joint history: it does not change as the rig
        reads on, and what the caller adds to it never reaches the rig."""

    @abstractmethod
    def drive(self, forward_m_s: float, yaw_rate_rad_s: float) -> None:
        """Body velocity command (forward m/s; yaw rate rad/s, left +, REP-103). The base's
        watchdog stops it when drive() is not called again within spec.body.watchdog_s."""

    @abstractmethod
    def pose_estimate(self) -> PoseEstimate:
        """The body's stamped pose estimate (odometry, inclinometer), never the map's."""

    @abstractmethod
    def wait(self, duration_s: float) -> None:
        """Let `duration_s` of rig time pass (simulated: advance the clock)."""

    @abstractmethod
    def health(self) -> dict[str, DeviceHealth]:
        """Health of every device, by device name; a failed device reports ok False with
        what is wrong."""

    @abstractmethod
    def safe_stop(self) -> None:
        """Stop every joint and the base. Never raises."""

    def commanded(self) -> dict[str, float]:
        """The last absolute target of each joint that this rig accepted (what
        `wait_settled` checks the readings against); a rig that does not know says {}."""
        return {}

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release devices or renderers."""

    # -- helpers every rig gets, in terms of the primitives above -------------------------

    def capture(
        self, cameras: tuple[Side, ...] = SIDES, timeout_s: float = 1.0
    ) -> dict[str, Frame]:
        """The next frame of each camera in `cameras`, by camera (not paired: see
        `capture_pair`)."""
        for c in cameras:
            _side(c)
        return {c: self.frame(c, timeout_s) for c in cameras}

    def capture_pair(
        self, timeout_s: float = 1.0, max_skew_s: float = 0.02, max_grabs: int = 8
    ) -> StereoPair:
        """A left and a right frame whose mid-exposures lie within `max_skew_s`: grabs both,
        then grabs the older side again until they pair (at most `max_grabs` grabs more;
        FrameTimeout on the "stereo" device otherwise)."""
        left, right = self.frame("left", timeout_s), self.frame("right", timeout_s)
        for _ in range(max_grabs):
            pair = StereoPair(left, right)
            if abs(pair.skew_s) <= max_skew_s:
                return pair
            if pair.skew_s > 0:
                left = self.frame("left", timeout_s)
            else:
                right = self.frame("right", timeout_s)
        pair = StereoPair(left, right)
        if abs(pair.skew_s) <= max_skew_s:
            return pair
        raise FrameTimeout(
            "stereo",
            f"no left/right pair within {max_skew_s * 1e3:g} ms after {max_grabs} more grabs "
            f"(last skew {pair.skew_s * 1e3:.1f} ms)",
        )

    def state(self) -> RigState:
        """The newest reading of each joint and its age now (joints without readings keep
        JointState's defaults and are absent from `ages_s`)."""
        now = self.now_s()
        latest = self.readings().latest()
        positions = JointState(**{j: r.value for j, r in latest.items()})
        return RigState(now, positions, {j: now - r.stamp_s for j, r in latest.items()})

    def pose(self) -> np.ndarray:
        """The pose estimate's T_world_robot (4x4)."""
        return self.pose_estimate().T_world_robot

    def settled(
        self,
        targets: dict[str, float] | None = None,
        tol_rad: float = SETTLE_TOL_RAD,
        tol_mm: float = SETTLE_TOL_MM,
        window_s: float = SETTLE_WINDOW_S,
    ) -> bool:
        """Whether every joint's readings stayed within tolerance over `window_s` and the
        joints with a target (`targets`, else `commanded()`) read within it of the target.
        The tolerances are what "arrived" means: a zoom read 0.05 mm short of its goal is
        settled at the default 0.1 mm; ask for a tighter `tol_mm` to wait for closer."""
        hist = self.readings()
        targets = self.commanded() if targets is None else targets
        latest = hist.latest()
        for j in hist.joints():
            tol = tol_mm if j.endswith("_mm") else tol_rad
            if not hist.settled(j, window_s, tol):
                return False
            if j in targets and abs(latest[j].value - targets[j]) > tol:
                return False
        return True

    def wait_settled(
        self,
        targets: dict[str, float] | None = None,
        timeout_s: float = 10.0,
        tol_rad: float = SETTLE_TOL_RAD,
        window_s: float = SETTLE_WINDOW_S,
        tol_mm: float = SETTLE_TOL_MM,
        poll_s: float = 1.0 / 30.0,
    ) -> bool:
        """Wait until the joints have settled (`settled`), or `timeout_s` of rig time
        passes. True if settled."""
        end = self.now_s() + timeout_s
        while not self.settled(targets, tol_rad, tol_mm, window_s):
            if self.now_s() >= end:
                return False
            self.wait(poll_s)
        return True


#: the primitives of the Rig interface: what a wrapper forwards and a rig implements
RIG_PRIMITIVES = (
    "now_s",
    "frame",
    "command",
    "command_velocity",
    "readings",
    "drive",
    "pose_estimate",
    "wait",
    "health",
    "safe_stop",
    "commanded",
    "close",
)
#: the helpers every rig gets from Rig, in terms of the primitives
RIG_HELPERS = ("capture", "capture_pair", "state", "pose", "settled", "wait_settled")


class RigWrapper(Rig):
    """A rig that forwards the primitives to `inner`; subclasses override what they change
    (a fault injector its frames). The helpers are Rig's own, in terms of this wrapper's
    primitives: a wrapper that overrides `frame()` sees `capture()` and `capture_pair()`
    go through it, with nothing to re-point."""

    def __init__(self, inner: Rig):
        self.inner = inner
        self.spec = inner.spec
        self.resolution = inner.resolution

    def now_s(self) -> float:
        return self.inner.now_s()

    def frame(self, camera: Side, timeout_s: float = 1.0) -> Frame:
        return self.inner.frame(camera, timeout_s)

    def command(
        self, targets: dict[JointName, float], speeds: dict[JointName, float] | None = None
    ) -> None:
        self.inner.command(targets, speeds)

    def command_velocity(self, velocities: dict[JointName, float]) -> None:
        self.inner.command_velocity(velocities)

    def readings(self) -> JointHistory:
        return self.inner.readings()

    def drive(self, forward_m_s: float, yaw_rate_rad_s: float) -> None:
        self.inner.drive(forward_m_s, yaw_rate_rad_s)

    def pose_estimate(self) -> PoseEstimate:
        return self.inner.pose_estimate()

    def wait(self, duration_s: float) -> None:
        self.inner.wait(duration_s)

    def health(self) -> dict[str, DeviceHealth]:
        return self.inner.health()

    def safe_stop(self) -> None:
        self.inner.safe_stop()

    def commanded(self) -> dict[str, float]:
        return self.inner.commanded()

    def close(self) -> None:
        self.inner.close()


#: the Rig methods a view forwards (everything code under test may call): the helpers
#: too, so a rig that records its captures (synth.replay.Recorder) still sees them
RIG_API = RIG_PRIMITIVES + RIG_HELPERS


def rig_view(rig: Rig) -> Rig:
    """A Rig that forwards the Rig API to `rig` and exposes nothing else: the rig it wraps
    sits in closures, not attributes, so code handed the view cannot reach it (or a
    simulator's truth) through public attributes. `readings()` hands out a copy."""

    def make(name: str):
        target = getattr(rig, name)
        if name == "readings":

            def readings() -> JointHistory:
                return target().copy()

            return readings

        def forward(*args, **kwargs):
            return target(*args, **kwargs)

        forward.__name__ = name
        forward.__doc__ = getattr(Rig, name).__doc__
        return forward

    namespace = {name: staticmethod(make(name)) for name in RIG_API}
    namespace["__doc__"] = "A view of a rig that exposes the Rig API only."
    view_cls = type("RigView", (Rig,), namespace)
    view = view_cls()
    view.spec = rig.spec
    view.resolution = rig.resolution
    return view


def _side(side: str) -> Side:
    return check_side(side)
