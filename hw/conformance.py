"""Rig conformance: does a rig keep the rules of the Rig interface (hw.interface)?

`check_rig(rig)` runs one small named check per rule and returns a `CheckResult` for each
(passed, failed with what broke and the likely cause, or skipped with the reason), in the
manner of Gymnasium's `check_env`. A driver author runs it against their own rig (or
`chameleon hw check --rig-config FILE`, which opens the HardwareRig of a config and runs
it); the project's tests run it against every rig it has. `check_rig(..., strict=True)`
raises `RigConformanceError` listing every failure.

The rules (one check each, in the order they run):

- ``unknown_names``: an unknown camera or joint name is refused with a ValueError that
  lists the valid names, and nothing moves.
- ``frame_sequence``: each camera's frames have a `seq` that grows and a start of exposure
  `stamp_s` that grows, a positive exposure, `dropped` >= 0 and an 8-bit RGB image of the
  rig's readout size.
- ``frame_intrinsics``: each frame's intrinsics are for its image size and for the focal
  length its joints say.
- ``joints_at_mid_exposure``: while the joints move, each frame's joints are the rig's
  readings interpolated at its mid-exposure (or the newest reading before it, held), and
  `joints_age_s` lies within what those readings allow.
- ``readings_snapshot``: `readings()` is a snapshot: it does not change as the rig reads
  on, and what the caller adds to it never reaches the rig.
- ``limits_refused``: a target outside a joint's limits (or not finite) is refused with
  JointLimitError naming the joint, and nothing of that command moves.
- ``speed_caps``: a capped absolute move of each joint never moves faster than its cap,
  or is refused with an error that says the speed cannot be honoured.
- ``safe_stop``: after `safe_stop()`, every axis that was moving stands still.
- ``frame_timeout``: `frame(camera, timeout_s)` returns a frame or raises FrameTimeout
  (never another error, never a hang), within `timeout_s` of rig time plus `slack_s`.
  (A replay returns its recorded frames at once, its clock jumping to them: it passes on
  a recording whose frames lie less than `slack_s` apart.)
- ``health_reports_fault``: `health()` names every device ok before a fault, and reports
  the device a given `inject_fault(rig)` breaks as failed with a message. How a fault is
  injected differs per rig, so the caller gives the injector; without one it is skipped.

The checks move the joints (small moves within the limits, velocities away from the
nearest end stop) and grab frames, so run it on a rig that is free to move. Times are rig
time (`now_s`, `wait`), so a simulated rig checks in simulated time; only the hang guard
(`hang_s`, a SIGALRM timer where the caller is the main thread) uses the wall clock. A
call the guard interrupts may leave the rig in any state: close it after such a failure.
"""

from __future__ import annotations

import math
import signal
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from hw.errors import FrameTimeout, JointLimitError, RigError
from hw.interface import (
    JOINTS,
    SETTLE_TOL_MM,
    SETTLE_TOL_RAD,
    DeviceHealth,
    Frame,
    JointHistory,
    JointReading,
    Rig,
)
from hw.spec import SIDES

Status = Literal["pass", "fail", "skip"]
#: what `inject_fault(rig)` returns: the device it broke, or (device, undo)
FaultInjector = Callable[[Rig], "str | tuple[str, Callable[[], None]]"]


class CheckFailed(AssertionError):
    """A rule is broken; the message says what broke and the likely cause."""


class CheckSkipped(Exception):
    """A check cannot run on this rig; the message says why."""


class RigConformanceError(AssertionError):
    """`check_rig(strict=True)` found broken rules; `results` holds every check's result."""

    def __init__(self, results: list[CheckResult]):
        self.results = results
        failed = [r for r in results if r.status == "fail"]
        super().__init__(
            f"{len(failed)} of {len(results)} rig checks failed:\n"
            + "\n".join(f"  {r.name}: {r.message}" for r in failed)
        )


@dataclass(frozen=True)
class CheckResult:
    """One check's outcome: `status` "pass", "fail" or "skip"; `message` says what broke
    and the likely cause (fail), why it could not run (skip) or what it saw (pass)."""

    name: str
    status: Status
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status != "fail"

    def as_dict(self) -> dict[str, str]:
        return {"check": self.name, "status": self.status, "message": self.message}


@dataclass(frozen=True)
class CheckOptions:
    """How hard the checks push (rig time in s unless said otherwise).

    inject_fault: breaks one device of the rig and returns its name (or (name, undo));
    frames: frames per camera each frame check grabs; frame_timeout_s: the timeout those
    grabs pass; hang_s: wall-clock seconds a call may take beyond its own timeout before
    it counts as a hang; slack_s: rig time a FrameTimeout may come after its timeout;
    settle_timeout_s: how long a capped move may take beyond its nominal time; brake_s:
    how long the axes get to stop after safe_stop; still_s: over how long they must then
    stand still; fault_timeout_s: how long health() may take to report an injected fault;
    speed_margin: a capped move may exceed its cap by this factor (stamps jitter)."""

    inject_fault: FaultInjector | None = None
    frames: int = 3
    frame_timeout_s: float = 2.0
    hang_s: float = 10.0
    slack_s: float = 0.25
    settle_timeout_s: float = 3.0
    brake_s: float = 1.0
    still_s: float = 0.3
    fault_timeout_s: float = 3.0
    speed_margin: float = 1.5


# --- helpers --------------------------------------------------------------------------------


class _Hang(BaseException):
    """Raised into a call that overran the hang guard (a BaseException: rigs that catch
    Exception do not swallow it)."""


def _guarded(fn: Callable, guard_s: float, what: str):
    """fn() under a wall-clock guard: CheckFailed if it has not returned in `guard_s`.
    The guard is a SIGALRM timer, so it only works in the main thread (elsewhere fn runs
    unguarded)."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(
        signal, "setitimer"
    ):
        return fn()

    def on_alarm(signum, frame):
        raise _Hang()

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, guard_s)
    try:
        return fn()
    except _Hang:
        raise CheckFailed(
            f"{what} did not return within {guard_s:g} s of wall time; most likely it "
            "waits on the device without a timeout"
        ) from None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _frame(rig: Rig, camera: str, opts: CheckOptions, timeout_s: float | None = None) -> Frame:
    t = opts.frame_timeout_s if timeout_s is None else timeout_s
    call = f"frame({camera!r}, timeout_s={t:g})"
    try:
        f = _guarded(lambda: rig.frame(camera, t), t + opts.hang_s, call)
    except FrameTimeout as exc:
        raise CheckFailed(
            f"{call} raised FrameTimeout ({exc}); the camera gave no frame to check (is it "
            "connected, or the recording at its end?)"
        ) from exc
    if not isinstance(f, Frame):
        raise CheckFailed(f"{call} returned {type(f).__name__}, not a hw.interface.Frame")
    return f


def _unit(joint: str) -> tuple[float, str, Callable[[float], float]]:
    """(settle tolerance, unit, to-unit conversion) of a joint."""
    if joint.endswith("_mm"):
        return SETTLE_TOL_MM, "mm", float
    return SETTLE_TOL_RAD, "deg", math.degrees


def _fmt(joint: str, v: float) -> str:
    _, unit, conv = _unit(joint)
    return f"{conv(v):.4g} {unit}"


def _latest(rig: Rig) -> dict[str, float]:
    return {j: r.value for j, r in rig.readings().latest().items()}


def _away_from_end_stop(rig: Rig, joint: str, value: float) -> float:
    """+1 or -1: towards the farther of the joint's two limits from `value`."""
    lo, hi = rig.spec.joint_limits_rad(joint)
    return 1.0 if hi - value >= value - lo else -1.0


def _stop_all(rig: Rig) -> None:
    try:
        rig.command_velocity({j: 0.0 for j in JOINTS})
    except Exception:  # noqa: BLE001 - best effort between checks; safe_stop follows
        pass
    rig.safe_stop()


def _quiet(rig: Rig, opts: CheckOptions) -> None:
    """Until the joints stand still (readings steady over the settle window)."""
    rig.wait_settled(targets={}, timeout_s=opts.settle_timeout_s)


def _velocities(rig: Rig, fraction: float) -> dict[str, float]:
    """A velocity for every joint with readings: `fraction` of its top speed, away from
    its nearer end stop."""
    now = _latest(rig)
    out = {}
    for j in JOINTS:
        if j in now:
            out[j] = fraction * rig.spec.joint_speed_accel(j)[0]
            out[j] *= _away_from_end_stop(rig, j, now[j])
    return out


# --- the checks -------------------------------------------------------------------------------


def check_unknown_names(rig: Rig, opts: CheckOptions) -> str:
    """An unknown camera or joint is refused with a ValueError listing the valid names."""
    try:
        _guarded(lambda: rig.frame("middle", 0.1), 0.1 + opts.hang_s, "frame('middle')")
    except ValueError as exc:
        if not all(s in str(exc) for s in SIDES):
            raise CheckFailed(
                f"frame('middle') raised ValueError({str(exc)!r}), which does not list the "
                f"cameras {SIDES}; most likely the camera check words its own message "
                "instead of hw.spec.check_side's"
            ) from exc
    except Exception as exc:  # noqa: BLE001 - any other type is the failure
        raise CheckFailed(
            f"frame('middle') raised {type(exc).__name__}({exc}), not a ValueError naming "
            "the cameras; most likely the camera name is not checked (hw.spec.check_side)"
        ) from exc
    else:
        raise CheckFailed(
            "frame('middle') returned a frame; an unknown camera must be refused "
            "(hw.spec.check_side)"
        )
    before = rig.commanded()
    for call, fn in (
        ("command({'left_pan': 0.0})", lambda: rig.command({"left_pan": 0.0})),
        ("command_velocity({'left_pan': 0.1})", lambda: rig.command_velocity({"left_pan": 0.1})),
    ):
        try:
            fn()
        except ValueError as exc:
            if "left_pan_rad" not in str(exc):
                raise CheckFailed(
                    f"{call} raised ValueError({str(exc)!r}), which does not list the "
                    "joints; most likely the joint check words its own message instead of "
                    "hw.interface.check_joint's"
                ) from exc
        except Exception as exc:  # noqa: BLE001
            raise CheckFailed(
                f"{call} raised {type(exc).__name__}({exc}), not a ValueError naming the "
                "joints; most likely the joint name is not checked before the devices are "
                "told (hw.interface.check_joint)"
            ) from exc
        else:
            _stop_all(rig)
            raise CheckFailed(
                f"{call} was accepted; an unknown joint must be refused (hw.interface.check_joint)"
            )
    if rig.commanded() != before:
        raise CheckFailed(
            f"a refused command changed commanded() from {before} to {rig.commanded()}; "
            "most likely the rig records targets before checking them"
        )
    return "unknown camera and joint names refused, naming the valid ones"


def _grab(rig: Rig, opts: CheckOptions) -> list[Frame]:
    """`opts.frames` frames of each camera, the cameras taking turns."""
    out = []
    for _ in range(opts.frames):
        for c in SIDES:
            out.append(_frame(rig, c, opts))
    return out


def check_frame_sequence(rig: Rig, opts: CheckOptions) -> str:
    """Per camera: seq grows, stamp_s grows, exposure > 0, dropped >= 0, RGB8 of the
    rig's readout size."""
    mode = rig.spec.sensor.mode(rig.resolution)
    last: dict[str, Frame] = {}
    for c in SIDES:
        for k in range(opts.frames + 1):
            f = _frame(rig, c, opts)
            where = f"frame({c!r}) #{k + 1}"
            if f.camera != c:
                raise CheckFailed(f"{where} says camera {f.camera!r}; it must be {c!r}")
            if isinstance(f.seq, bool) or not isinstance(f.seq, int | np.integer):
                raise CheckFailed(f"{where}: seq {f.seq!r} is not an integer")
            if not (math.isfinite(f.stamp_s) and math.isfinite(f.exposure_s)):
                raise CheckFailed(f"{where}: stamp_s {f.stamp_s} / exposure_s {f.exposure_s}")
            if not f.exposure_s > 0:
                raise CheckFailed(
                    f"{where}: exposure_s = {f.exposure_s:g} s; an exposure lasts > 0 s "
                    "(most likely the camera's exposure time is not read or not set)"
                )
            if not (isinstance(f.dropped, int | np.integer) and f.dropped >= 0):
                raise CheckFailed(f"{where}: dropped = {f.dropped!r}; it counts frames, >= 0")
            img = np.asarray(f.image)
            if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
                raise CheckFailed(
                    f"{where}: image {img.dtype} {img.shape}; frames carry 8-bit RGB HxWx3 "
                    "(convert at the driver boundary)"
                )
            if img.shape[:2] != (mode.height, mode.width):
                raise CheckFailed(
                    f"{where}: image {img.shape[1]}x{img.shape[0]}, but the rig's resolution "
                    f"is {rig.resolution}; most likely the camera runs in another mode"
                )
            prev = last.get(c)
            if prev is not None:
                if not f.seq > prev.seq:
                    raise CheckFailed(
                        f"camera {c}: seq went {prev.seq} -> {f.seq}; it must grow with every "
                        "frame; most likely a frame is returned twice or the counter is not "
                        "advanced per frame"
                    )
                if not f.stamp_s > prev.stamp_s:
                    raise CheckFailed(
                        f"camera {c}: stamp_s went {prev.stamp_s:.6f} -> {f.stamp_s:.6f} s "
                        f"(seq {prev.seq} -> {f.seq}); stamps must grow; most likely the "
                        "stamps come from another clock than now_s() or a buffered frame is "
                        "returned again"
                    )
            last[c] = f
    return f"{opts.frames + 1} frames per camera: seq and stamps grow"


def check_frame_intrinsics(rig: Rig, opts: CheckOptions) -> str:
    """Each frame's intrinsics: its image's size, its joints' focal length."""
    for f in _grab(rig, opts):
        intr = f.intrinsics
        h, w = np.asarray(f.image).shape[:2]
        if (intr.width, intr.height) != (w, h):
            raise CheckFailed(
                f"{f.camera} frame {f.seq}: intrinsics for {intr.width}x{intr.height} on a "
                f"{w}x{h} image; most likely they are for another readout mode"
            )
        # at the focal length the joints say, within the lens's range (a reading a hair
        # outside it, from noise, gets the end's intrinsics)
        lens = rig.spec.lens
        want = min(max(f.joints.focal_mm(f.camera), lens.focal_min_mm), lens.focal_max_mm)
        if abs(intr.focal_mm - want) > 1e-6 * max(1.0, want):
            raise CheckFailed(
                f"{f.camera} frame {f.seq}: intrinsics at {intr.focal_mm:g} mm but the "
                f"frame's joints say {want:g} mm; most likely the intrinsics are not taken at "
                "the frame's own focal length"
            )
    return f"{len(SIDES) * opts.frames} frames' intrinsics match their images and zoom"


def _joint_candidates(
    before: JointHistory, after: JointHistory, joint: str, mid: float
) -> tuple[list[tuple[float, float]], float, float] | None:
    """What a frame at `mid` may say about `joint`, given the readings just before the
    frame was asked for and just after it came (histories only grow in between): a list
    of (value, age) the rig could have used, and bounds (lo, hi) on that joint's age."""
    ts, vs = after.series(joint)
    if len(ts) == 0:
        return None
    bts, _ = before.series(joint)
    newest_before = bts[-1] if len(bts) else -math.inf
    value, age_now = after.value_at(joint, mid)
    # with everything known now (JointHistory.value_at): the freshest the frame could be
    cands = [(value, age_now)]
    lo_age = hi_age = age_now
    if newest_before < mid:
        # the rig may have had no reading at or after mid yet: then it held the newest one
        # it had, which is at least as new as the newest before the call
        for t, v in zip(ts, vs, strict=True):
            if newest_before - 1e-12 <= t <= mid:
                cands.append((float(v), mid - float(t)))
        hi_age = max(a for _, a in cands)
    return cands, float(lo_age), float(hi_age)


def check_joints_at_mid_exposure(rig: Rig, opts: CheckOptions) -> str:
    """While the joints move: each frame's joints are the readings at its mid-exposure
    (interpolated, or the newest one before it held) and its age is theirs."""
    start = _latest(rig)
    try:
        rig.command_velocity(_velocities(rig, 0.15))
        rig.wait(0.1)
        checked = 0
        for _ in range(opts.frames):
            for c in SIDES:
                before = rig.readings()
                f = _frame(rig, c, opts)
                after = rig.readings()
                mid = f.mid_exposure_s
                lo_ages, hi_ages = [], []
                for j in JOINTS:
                    got = _joint_candidates(before, after, j, mid)
                    if got is None:
                        continue
                    cands, lo_a, hi_a = got
                    lo_ages.append(lo_a)
                    hi_ages.append(hi_a)
                    v = getattr(f.joints, j)
                    tol = 1e-9 * max(1.0, abs(v))
                    if not any(abs(v - cv) <= tol for cv, _ in cands):
                        want = cands[0][0]
                        raise CheckFailed(
                            f"{c} frame {f.seq}: {j} = {_fmt(j, v)}, but the rig's readings "
                            f"give {_fmt(j, want)} at its mid-exposure {mid:.4f} s (moving "
                            "joints); most likely the frame's joints are taken when frame() "
                            "is called or at the start of exposure, not interpolated from "
                            "readings() at stamp_s + exposure_s / 2 (JointHistory.at)"
                        )
                if lo_ages:
                    lo, hi = max(lo_ages), max(hi_ages)
                    a = f.joints_age_s
                    if not (math.isfinite(a) and lo - 1e-9 <= a <= hi + 1e-9):
                        raise CheckFailed(
                            f"{c} frame {f.seq}: joints_age_s = {a:.4f} s, but the readings "
                            f"it could have used make it {lo:.4f}..{hi:.4f} s; most likely "
                            "the age is measured from now rather than from mid-exposure, or "
                            "not the newest reading's (JointHistory.at gives both)"
                        )
                checked += 1
    finally:
        _stop_all(rig)
    moved = {
        j: abs(v - start.get(j, v)) for j, v in _latest(rig).items() if j in start
    }  # how far the joints went (0 on a replay)
    top = max(moved, key=moved.get) if moved else None
    note = f", {top} moved {_fmt(top, moved[top])}" if top else ""
    return f"{checked} frames while moving{note}"


def check_readings_snapshot(rig: Rig, opts: CheckOptions) -> str:
    """readings() does not change under the caller, and the caller's changes do not reach
    the rig."""
    h1 = rig.readings()
    if not isinstance(h1, JointHistory):
        raise CheckFailed(f"readings() returned {type(h1).__name__}, not a JointHistory")
    frozen = {j: tuple(map(tuple, h1.series(j))) for j in h1.joints()}
    rig.wait(0.2)
    h2 = rig.readings()
    if h2 is h1:
        raise CheckFailed(
            "readings() returned the same JointHistory object twice; it must be a snapshot "
            "(most likely it returns the rig's live history: return history.copy())"
        )
    now = {j: tuple(map(tuple, h1.series(j))) for j in h1.joints()}
    if now != frozen:
        changed = sorted(j for j in set(now) | set(frozen) if now.get(j) != frozen.get(j))
        raise CheckFailed(
            f"the JointHistory readings() returned changed while the caller held it "
            f"({', '.join(changed)}); most likely it is the rig's live history: return a "
            "copy (JointHistory.copy())"
        )
    joints = h2.joints()
    if not joints:
        raise CheckSkipped("the rig has no joint readings")
    j = joints[0]
    newest = h2.latest()[j]
    marker = JointReading(j, newest.stamp_s + 1e3, newest.value + 1.0)
    h2.add(marker)
    h3 = rig.readings()
    if h3.joints() and j in h3.latest() and h3.latest()[j].stamp_s == marker.stamp_s:
        raise CheckFailed(
            f"a reading the caller added to readings()'s result showed up in the rig's "
            f"history ({j} at {marker.stamp_s:.3f} s); most likely readings() hands out its "
            "live history (the rig is now corrupt: later checks may fail on its account)"
        )
    return "readings() is a snapshot"


def check_limits_refused(rig: Rig, opts: CheckOptions) -> str:
    """Out-of-limit (or not finite) targets raise JointLimitError naming the joint, and
    nothing of that command moves."""
    now = _latest(rig)
    n = 0
    for j in JOINTS:
        lo, hi = rig.spec.joint_limits_rad(j)
        step = 1.0 if j.endswith("_mm") else math.radians(2.0)
        name = j.removesuffix("_rad").removesuffix("_mm")
        other = next(k for k in JOINTS if k != j and k in now) if now else None
        for bad in (hi + step, lo - step, math.nan):
            targets = {j: bad}
            if other is not None:
                targets = {other: now[other], j: bad}  # a good target beside: must not move
            before = rig.commanded()
            try:
                rig.command(targets)
            except JointLimitError as exc:
                if name not in str(exc):
                    raise CheckFailed(
                        f"command({{{j!r}: {bad:g}}}) raised JointLimitError({str(exc)!r}), "
                        f"which does not name the joint ({name}); say the joint, value and "
                        "limits (hw.interface.check_joint_limits)"
                    ) from exc
            except Exception as exc:  # noqa: BLE001
                _stop_all(rig)
                raise CheckFailed(
                    f"command({{{j!r}: {bad:g}}}) raised {type(exc).__name__}({exc}) instead "
                    "of JointLimitError; most likely the limits are left to the device "
                    "(check them first: hw.interface.check_joint_limits)"
                ) from exc
            else:
                _stop_all(rig)
                raise CheckFailed(
                    f"command({{{j!r}: {bad:g}}}) was accepted, outside {j}'s limits "
                    f"{_fmt(j, lo)}..{_fmt(j, hi)}; most likely the rig does not call "
                    "hw.interface.check_joint_limits before moving"
                )
            if rig.commanded() != before:
                raise CheckFailed(
                    f"the refused command {targets} changed commanded() from {before} to "
                    f"{rig.commanded()}; most likely the good targets were sent before the "
                    "bad one was checked (check all targets first, then move)"
                )
            n += 1
    return f"{n} out-of-limit commands refused, naming their joint"


def _capped_move(rig: Rig, j: str, opts: CheckOptions) -> str:
    """One capped move of joint `j`; returns what happened."""
    start = _latest(rig).get(j)
    if start is None:
        return f"{j}: no readings, skipped"
    lo, hi = rig.spec.joint_limits_rad(j)
    d = 2.0 if j.endswith("_mm") else math.radians(5.0)
    target = start + _away_from_end_stop(rig, j, start) * d
    target = min(max(target, lo), hi)
    d = abs(target - start)
    vmax = rig.spec.joint_speed_accel(j)[0]
    cap = min(0.25 * vmax, d / 0.4)
    tol, _, _ = _unit(j)
    before = rig.commanded()
    t0 = rig.now_s()
    try:
        rig.command({j: target}, speeds={j: cap})
    except (RigError, ValueError) as exc:
        if "speed" in str(exc).lower():
            if rig.commanded().get(j) == target and before.get(j) != target:
                raise CheckFailed(
                    f"{j}: the capped move was refused ({exc}) but commanded() took its "
                    "target; refuse before moving"
                ) from exc
            return f"{j}: refused ({exc})"
        try:  # a joint that cannot move at all (a fixed neck or lens)
            rig.command({j: target})
        except (RigError, ValueError):
            return f"{j}: cannot move ({exc})"
        raise CheckFailed(
            f"{j}: a move capped at {_fmt(j, cap)}/s was refused with {type(exc).__name__}"
            f"({exc}), which does not say the speed is the reason, while the same move "
            "without a cap is accepted; refuse a cap the device cannot honour with a "
            "message that says so"
        ) from exc
    deadline = t0 + d / cap + opts.settle_timeout_s
    while rig.now_s() < deadline:
        rig.wait(0.02)
        v = _latest(rig).get(j)
        if v is not None and abs(v - target) <= tol and rig.settled({j: target}):
            break
    ts, vs = rig.readings().series(j)
    worst = 0.0
    for t, v in zip(ts, vs, strict=True):
        if t <= t0:
            continue
        allowed = opts.speed_margin * cap * (t - t0) + 2 * tol
        moved = abs(v - start)
        if moved > allowed:
            raise CheckFailed(
                f"{j}: capped at {_fmt(j, cap)}/s, it had moved {_fmt(j, moved)} "
                f"{t - t0:.3f} s after the command (at most {_fmt(j, allowed)} at the cap "
                f"x {opts.speed_margin:g}); most likely the driver drops the speed cap "
                "(honour it, or refuse it with an error that says so)"
            )
        if t - t0 > 0.05:
            worst = max(worst, moved / (t - t0))
    reached = abs(_latest(rig).get(j, start) - target) <= tol
    return f"{j}: honoured ({_fmt(j, worst)}/s mean at most, cap {_fmt(j, cap)}/s" + (
        ")" if reached else ", not yet arrived)"
    )


def check_speed_caps(rig: Rig, opts: CheckOptions) -> str:
    """A capped move never goes faster than its cap (x speed_margin), or is refused with
    an error that says the speed cannot be honoured."""
    _stop_all(rig)
    notes = []
    try:
        for j in JOINTS:
            _quiet(rig, opts)
            notes.append(_capped_move(rig, j, opts))
    finally:
        _stop_all(rig)
    return " | ".join(notes)


def check_safe_stop(rig: Rig, opts: CheckOptions) -> str:
    """After safe_stop(), every axis that was moving stands still."""
    rig.command_velocity(_velocities(rig, 0.1))
    rig.wait(0.2)
    rig.safe_stop()
    rig.wait(opts.brake_s)
    h1 = rig.readings().latest()
    rig.wait(opts.still_s)
    h2 = rig.readings().latest()
    moving, unread = [], []
    for j in JOINTS:
        if j not in h1 or j not in h2:
            continue
        if h2[j].stamp_s <= h1[j].stamp_s:
            unread.append(j)
            continue
        tol, _, _ = _unit(j)
        dv = abs(h2[j].value - h1[j].value)
        if dv > 2 * tol:
            dt = h2[j].stamp_s - h1[j].stamp_s
            moving.append(f"{j} ({_fmt(j, dv / dt)}/s)")
    if moving:
        _stop_all(rig)
        raise CheckFailed(
            f"{opts.brake_s:g} s after safe_stop() these axes still move: "
            f"{', '.join(moving)}; most likely safe_stop does not stop their device (stop "
            "every head, the neck, the lenses and the base, and never raise)"
        )
    if len(unread) == len([j for j in JOINTS if j in h1]):
        return "no new readings after safe_stop (a replay): nothing to judge"
    return "every axis stands still after safe_stop()"


def check_frame_timeout(rig: Rig, opts: CheckOptions) -> str:
    """frame() with a tiny timeout returns a frame or raises FrameTimeout, promptly."""
    tiny = 1e-3
    timeouts = 0
    for c in SIDES:
        for _ in range(3):
            t0 = rig.now_s()
            call = f"frame({c!r}, timeout_s={tiny:g})"
            try:
                f = _guarded(lambda c=c: rig.frame(c, tiny), tiny + opts.hang_s, call)
            except FrameTimeout:
                timeouts += 1
                took = rig.now_s() - t0
                if took > tiny + opts.slack_s:
                    raise CheckFailed(
                        f"{call} raised FrameTimeout after {took:.3f} s of rig time, more "
                        f"than its timeout + {opts.slack_s:g} s; most likely it waits for "
                        "a frame longer than asked (pass timeout_s down to the camera)"
                    ) from None
                continue
            except CheckFailed:
                raise
            except Exception as exc:  # noqa: BLE001
                raise CheckFailed(
                    f"{call} raised {type(exc).__name__}({exc}) instead of FrameTimeout; "
                    "most likely the camera's own timeout error is not translated "
                    "(raise hw.errors.FrameTimeout naming the camera)"
                ) from exc
            if not isinstance(f, Frame):
                raise CheckFailed(
                    f"{call} returned {f!r}; with no frame in time it must raise FrameTimeout"
                )
            took = rig.now_s() - t0
            if took > tiny + opts.slack_s:
                raise CheckFailed(
                    f"{call} returned a frame after {took:.3f} s of rig time, more than its "
                    f"timeout + {opts.slack_s:g} s; most likely it ignores timeout_s (pass it "
                    "down to the camera, and raise FrameTimeout when it runs out)"
                )
    if timeouts == 0:
        return "every call had a frame ready (no FrameTimeout provoked)"
    return f"{timeouts} FrameTimeouts, each within its timeout"


def check_health_reports_fault(rig: Rig, opts: CheckOptions) -> str:
    """health() lists every device ok; an injected fault shows as that device failed."""
    health = rig.health()
    if not isinstance(health, dict) or not health:
        raise CheckFailed(f"health() returned {health!r}; a dict of DeviceHealth by device")
    for name, h in health.items():
        if not isinstance(h, DeviceHealth) or h.device != name:
            raise CheckFailed(f"health()[{name!r}] = {h!r}; a DeviceHealth whose device is it")
        if not h.ok:
            raise CheckFailed(
                f"{name} reports a fault before any was injected ({h.message}); fix the "
                "device (or its config) and check again"
            )
    if opts.inject_fault is None:
        raise CheckSkipped(
            "no fault injector given (pass inject_fault=: a callable that breaks one "
            "device of this rig and returns its name; SimRig has inject_fault())"
        )
    got = opts.inject_fault(rig)
    device, undo = (got, None) if isinstance(got, str) else got
    try:
        end = rig.now_s() + opts.fault_timeout_s
        while True:
            h = rig.health().get(device)
            if h is None:
                raise CheckFailed(
                    f"after a fault was injected into {device!r}, health() has no entry for "
                    f"it (devices: {', '.join(rig.health())}); report every device"
                )
            if not h.ok:
                if not h.message or h.message == "ok":
                    raise CheckFailed(
                        f"health()[{device!r}] is not ok but says {h.message!r}; say what is wrong"
                    )
                break
            if rig.now_s() >= end:
                raise CheckFailed(
                    f"health()[{device!r}] still ok {opts.fault_timeout_s:g} s after a fault "
                    "was injected; most likely health() is hard-wired to ok or does not "
                    "look at the device's errors"
                )
            rig.wait(0.05)
    finally:
        if undo is not None:
            undo()
    return f"{device} reported: {h.message}"


@dataclass(frozen=True)
class _Check:
    name: str
    fn: Callable[[Rig, CheckOptions], str]


#: every check, by name, in the order check_rig runs them
CHECKS: tuple[_Check, ...] = (
    _Check("unknown_names", check_unknown_names),
    _Check("frame_sequence", check_frame_sequence),
    _Check("frame_intrinsics", check_frame_intrinsics),
    _Check("joints_at_mid_exposure", check_joints_at_mid_exposure),
    _Check("readings_snapshot", check_readings_snapshot),
    _Check("limits_refused", check_limits_refused),
    _Check("speed_caps", check_speed_caps),
    _Check("safe_stop", check_safe_stop),
    _Check("frame_timeout", check_frame_timeout),
    _Check("health_reports_fault", check_health_reports_fault),
)
CHECK_NAMES = tuple(c.name for c in CHECKS)


def run_check(rig: Rig, name: str, opts: CheckOptions | None = None) -> CheckResult:
    """One check by name (CHECK_NAMES)."""
    opts = opts or CheckOptions()
    by_name = {c.name: c for c in CHECKS}
    if name not in by_name:
        raise ValueError(f"unknown check {name!r}; checks are {', '.join(CHECK_NAMES)}")
    try:
        note = by_name[name].fn(rig, opts)
    except CheckFailed as exc:
        return CheckResult(name, "fail", str(exc))
    except CheckSkipped as exc:
        return CheckResult(name, "skip", str(exc))
    except Exception as exc:  # noqa: BLE001 - a rig error mid-check is a failed check
        return CheckResult(
            name, "fail", f"the check stopped on {type(exc).__name__}: {exc} (rig error)"
        )
    return CheckResult(name, "pass", note or "")


def check_rig(
    rig: Rig,
    inject_fault: FaultInjector | None = None,
    checks: Iterable[str] | None = None,
    strict: bool = False,
    on_result: Callable[[CheckResult], None] | None = None,
    **options,
) -> list[CheckResult]:
    """Run the rig checks (`checks`: names from CHECK_NAMES, default all, in their order)
    against `rig`; `inject_fault(rig)` breaks one device and returns its name (or (name,
    undo)) for the health check; `options` are CheckOptions fields. Each result comes to
    `on_result` as it is known. Returns every result; with `strict`, raises
    RigConformanceError if any failed. The rig is safe-stopped at the end."""
    opts = CheckOptions(inject_fault=inject_fault, **options)
    names = CHECK_NAMES if checks is None else tuple(checks)
    for n in names:
        if n not in CHECK_NAMES:
            raise ValueError(f"unknown check {n!r}; checks are {', '.join(CHECK_NAMES)}")
    results = []
    try:
        for n in (c for c in CHECK_NAMES if c in names):
            r = run_check(rig, n, opts)
            results.append(r)
            if on_result is not None:
                on_result(r)
    finally:
        rig.safe_stop()
    if strict and any(r.status == "fail" for r in results):
        raise RigConformanceError(results)
    return results


def check_rig_config(
    config,
    ready_timeout_s: float = 5.0,
    on_result: Callable[[CheckResult], None] | None = None,
    **options,
) -> list[CheckResult]:
    """Open the HardwareRig of `config` (a hw.hardware_rig.RigConfig or a path to one),
    wait up to `ready_timeout_s` (s) for a reading of every joint, run `check_rig` on it
    and close it. CheckSkipped when the config is not a whole rig (both heads, both
    cameras); the rig's own errors (RigError, RigConfigError) propagate."""
    import time

    from hw.hardware_rig import HardwareRig, load_rig_config

    if not hasattr(config, "heads"):
        config = load_rig_config(config)
    missing = [f"[heads.{s}]" for s in SIDES if s not in config.heads]
    missing += [f"[cameras.{s}]" for s in SIDES if s not in config.cameras]
    if missing:
        raise CheckSkipped(
            f"{config.path} has no {', '.join(missing)}: the rig checks need both heads and "
            "both cameras"
        )
    rig = HardwareRig(config)
    try:
        end = time.monotonic() + ready_timeout_s
        while not set(JOINTS) <= set(rig.readings().latest()):
            if time.monotonic() > end:
                absent = [j for j in JOINTS if j not in rig.readings().latest()]
                raise CheckSkipped(
                    f"no readings of {', '.join(absent)} within {ready_timeout_s:g} s of "
                    "opening the rig"
                )
            time.sleep(0.02)
        return check_rig(rig, on_result=on_result, **options)
    finally:
        rig.close()


__all__ = [
    "CHECKS",
    "CHECK_NAMES",
    "CheckFailed",
    "CheckOptions",
    "CheckResult",
    "CheckSkipped",
    "RigConformanceError",
    "check_rig",
    "check_rig_config",
    "run_check",
]
