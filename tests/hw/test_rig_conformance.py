"""Every rig keeps the one Rig contract: hw.conformance.check_rig passes on the simulated
rig (ideal and realistic), a replay of a recording, the view the mission gets, and the
hardware rig over emulated devices (Pelco-D heads and a neck on a pty, a VISCA-over-IP
head on UDP, a RoboClaw base, image-sequence cameras). And each check fails, with its
message, on a rig that breaks its rule (so the suite fails when one rig breaks one rule).
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time

import cv2
import numpy as np
import pytest

from hw.conformance import CHECK_NAMES, RigConformanceError, check_rig, run_check
from hw.conformance import CheckOptions as Options
from hw.errors import CommandRejected
from hw.hardware_rig import HardwareRig, load_rig_config
from hw.interface import JOINTS, DeviceHealth, JointState, RigWrapper, rig_view
from synth.emulators.base import RoboClawEmulator
from synth.emulators.ptz import SerialPtzEmulator, ViscaIpEmulator
from synth.replay import Recorder, ReplayRig
from synth.sim_rig import SimRig

pytestmark = pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")


def _sim(profile: str = "ideal") -> SimRig:
    return SimRig("flat", "320x240", seed=0, realism=profile)


def _sim_fault(rig) -> str:
    rig.inject_fault("left_head", "emulated: no reply from the left head")
    return "left_head"


# --- the rigs --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A small recording of a moving SimRig (synth.replay.Recorder): 14 captured pairs."""
    out = tmp_path_factory.mktemp("rec") / "rec"
    sim = _sim()
    rec = Recorder(sim, out, truth=sim.truth)
    sim.command_velocity({"left_pan_rad": math.radians(10.0), "right_tilt_rad": -0.1})
    for _ in range(14):
        rec.capture_pair()
    sim.close()
    return out


HARDWARE = """
[rig]
poll_hz = 20
[buses.ptz]
port = "{ptz}"
[heads.left]
bus = "ptz"
model = "pelco-d"
address = 1
timeout_s = 0.1
retries = 1
[heads.right]
model = "visca-ip"
host = "127.0.0.1"
port = {visca}
timeout_s = 0.15
[neck]
driver = "head"
bus = "ptz"
model = "pelco-d"
address = 3
timeout_s = 0.1
retries = 1
[cameras.left]
source = "{frames}"
fps = 20
loop = true
[cameras.right]
source = "{frames}"
fps = 20
loop = true
[base]
port = "{base}"
watchdog_s = 0.3
"""


@pytest.fixture(scope="module")
def hardware(tmp_path_factory):
    """One HardwareRig over emulated devices for the module (start-up costs), and the
    Pelco emulator (to mute a head: the injected fault)."""
    d = tmp_path_factory.mktemp("hw")
    frames = d / "frames"
    frames.mkdir()
    rng = np.random.default_rng(0)
    for i in range(3):
        cv2.imwrite(str(frames / f"f{i}.png"), rng.integers(0, 256, (480, 640, 3), np.uint8))
    with (
        SerialPtzEmulator("pelco-d", [1, 3], wire_baud=0) as ptz,
        ViscaIpEmulator(port=0) as visca,
        RoboClawEmulator() as base,
    ):
        f = d / "rig.toml"
        f.write_text(
            HARDWARE.format(ptz=ptz.device, visca=visca.port, frames=frames, base=base.device)
        )
        rig = HardwareRig(load_rig_config(f))
        try:
            deadline = time.monotonic() + 10.0
            while not set(JOINTS) <= set(rig.readings().latest()):
                assert time.monotonic() < deadline, "no joint readings in 10 s"
                time.sleep(0.02)
            yield rig, ptz
        finally:
            rig.close()


def _mute_left_head(ptz):
    def inject(rig):
        ptz.faults.muted.add(1)
        return "left_head", lambda: ptz.faults.muted.discard(1)

    return inject


RIGS = ("sim-ideal", "sim-realistic", "replay", "rig_view", "hardware")


@pytest.fixture(params=RIGS)
def any_rig(request, recording):
    """(rig, fault injector or None, options) of each kind of rig."""
    kind = request.param
    if kind == "hardware":
        rig, ptz = request.getfixturevalue("hardware")
        # its clock is the wall clock: on a loaded machine a call may come back late, so
        # a FrameTimeout (or a buffered frame) may take longer than 0.25 s past its 1 ms
        yield rig, _mute_left_head(ptz), {"slack_s": 1.0}
        return
    if kind == "replay":
        yield ReplayRig(recording), None, {}
        return
    sim = _sim("realistic" if kind == "sim-realistic" else "ideal")
    try:
        if kind == "rig_view":
            # the mission's view: faults go in through the simulator it hides
            yield rig_view(sim), (lambda _view: _sim_fault(sim)), {}
        else:
            yield sim, _sim_fault, {}
    finally:
        sim.close()


def test_every_rig_passes_the_conformance_checks(any_rig):
    rig, inject, options = any_rig
    results = check_rig(rig, inject_fault=inject, **options)
    assert [r.name for r in results] == list(CHECK_NAMES)
    failed = [f"{r.name}: {r.message}" for r in results if r.status == "fail"]
    assert not failed, "\n".join(failed)
    skipped = {r.name for r in results if r.status == "skip"}
    # only the replay has no fault to inject (its one device is the recording)
    assert skipped == ({"health_reports_fault"} if isinstance(rig, ReplayRig) else set())


def test_the_hardware_rig_refuses_the_caps_pelco_cannot_keep_and_visca_keeps_them(hardware):
    rig, _ = hardware
    res = run_check(rig, "speed_caps")
    assert res.status == "pass", res.message
    notes = dict(n.split(": ", 1) for n in res.message.split(" | "))
    # Pelco-D heads (left, neck): absolute moves carry no speed, so a low cap is refused
    for j in ("left_pan_rad", "left_tilt_rad", "neck_pan_rad"):
        assert notes[j].startswith("refused (") and "carry no speed" in notes[j], notes[j]
    # VISCA (right): honoured, with the fastest speed code not above the cap
    for j in ("right_pan_rad", "right_tilt_rad"):
        assert notes[j].startswith("honoured"), notes[j]
    # the zooms' position commands carry no speed either
    assert "carry no speed" in notes["left_focal_mm"], notes["left_focal_mm"]
    # and a refused cap moves nothing: no device is told
    before = rig.commanded()
    with pytest.raises(CommandRejected, match="left_head: pelco-d absolute moves carry no speed"):
        rig.command(
            {"right_pan_rad": 0.05, "left_pan_rad": 0.05},
            speeds={"right_pan_rad": 0.2, "left_pan_rad": 0.2},
        )
    assert rig.commanded() == before


# --- broken rigs: each check fails, saying what broke ------------------------------------------


class _AnyCamera(RigWrapper):
    """Takes any camera name for the left one."""

    def frame(self, camera, timeout_s=1.0):
        return self.inner.frame(camera if camera == "right" else "left", timeout_s)


class _SeqBack(RigWrapper):
    """Every third frame repeats an old seq."""

    def __init__(self, inner):
        super().__init__(inner)
        self.n = 0

    def frame(self, camera, timeout_s=1.0):
        f = self.inner.frame(camera, timeout_s)
        self.n += 1
        return dataclasses.replace(f, seq=0) if self.n % 3 == 0 else f


class _StampBack(RigWrapper):
    def frame(self, camera, timeout_s=1.0):
        f = self.inner.frame(camera, timeout_s)
        return dataclasses.replace(f, stamp_s=-f.stamp_s)


class _BadImage(RigWrapper):
    def frame(self, camera, timeout_s=1.0):
        f = self.inner.frame(camera, timeout_s)
        return dataclasses.replace(f, image=f.image[:, :, 0].astype(np.float32))


class _WrongIntrinsics(RigWrapper):
    def frame(self, camera, timeout_s=1.0):
        f = self.inner.frame(camera, timeout_s)
        return dataclasses.replace(f, intrinsics=dataclasses.replace(f.intrinsics, focal_mm=99.0))


class _JointsAtCall(RigWrapper):
    """The joints as read when frame() returns, not at mid-exposure."""

    def frame(self, camera, timeout_s=1.0):
        f = self.inner.frame(camera, timeout_s)
        js, age = self.inner.readings().at(self.inner.now_s())
        return dataclasses.replace(f, joints=js, joints_age_s=age)


class _AgeFromNow(RigWrapper):
    def frame(self, camera, timeout_s=1.0):
        f = self.inner.frame(camera, timeout_s)
        return dataclasses.replace(f, joints_age_s=f.joints_age_s + 0.5)


class _LiveReadings(SimRig):
    """SimRig as it was: readings() handed out its live history."""

    def readings(self):
        return self._history


class _NoLimits(RigWrapper):
    """Clamps out-of-limit targets instead of refusing them."""

    def command(self, targets, speeds=None):
        clean = {j: self.spec.clamp_joint(j, v) for j, v in targets.items() if v == v}
        self.inner.command(clean, speeds)


class _LimitWithoutName(RigWrapper):
    def command(self, targets, speeds=None):
        try:
            self.inner.command(targets, speeds)
        except ValueError:
            raise ValueError("bad target") from None


class _DropsCaps(RigWrapper):
    """The old Pelco driver: the cap is dropped."""

    def command(self, targets, speeds=None):
        self.inner.command(targets)


class _UnclearCapRefusal(RigWrapper):
    def command(self, targets, speeds=None):
        if speeds:
            raise CommandRejected("left_head", "not supported")
        self.inner.command(targets)


class _StopsAllButLeftPan(RigWrapper):
    def safe_stop(self):
        moving = self.inner.readings().latest()
        self.inner.safe_stop()
        v = math.radians(5.0) if moving["left_pan_rad"].value < 1.0 else -math.radians(5.0)
        self.inner.command_velocity({"left_pan_rad": v})


class _TimeoutIsTimeoutError(RigWrapper):
    def frame(self, camera, timeout_s=1.0):
        if timeout_s < 0.01:
            raise TimeoutError("queue empty")
        return self.inner.frame(camera, timeout_s)


class _IgnoresTimeout(RigWrapper):
    """Waits half a second for a frame, whatever the timeout (in rig time)."""

    def frame(self, camera, timeout_s=1.0):
        self.inner.wait(0.5)
        return self.inner.frame(camera, 10.0)


class _Hangs(RigWrapper):
    """Blocks forever when no frame is ready (a driver with no timeout)."""

    def __init__(self, inner):
        super().__init__(inner)
        self.release = threading.Event()

    def frame(self, camera, timeout_s=1.0):
        if timeout_s < 0.01:
            self.release.wait()
        return self.inner.frame(camera, timeout_s)


class _AlwaysHealthy(RigWrapper):
    def health(self):
        return {d: DeviceHealth(d, True, "ok", 0, 0.0) for d in self.inner.health()}


BROKEN = [
    (_AnyCamera, "unknown_names", "frame('middle') returned a frame"),
    (_SeqBack, "frame_sequence", "seq went"),
    (_StampBack, "frame_sequence", "stamp_s went"),
    (_BadImage, "frame_sequence", "8-bit RGB"),
    (_WrongIntrinsics, "frame_intrinsics", "intrinsics at 99 mm"),
    (_JointsAtCall, "joints_at_mid_exposure", "not interpolated from readings()"),
    (_AgeFromNow, "joints_at_mid_exposure", "joints_age_s ="),
    (_LiveReadings, "readings_snapshot", "live history"),
    (_NoLimits, "limits_refused", "was accepted, outside"),
    (_LimitWithoutName, "limits_refused", "instead of JointLimitError"),
    (_DropsCaps, "speed_caps", "drops the speed cap"),
    (_UnclearCapRefusal, "speed_caps", "does not say the speed is the reason"),
    (_StopsAllButLeftPan, "safe_stop", "still move: left_pan_rad"),
    (_TimeoutIsTimeoutError, "frame_timeout", "TimeoutError(queue empty) instead of FrameTimeout"),
    (_IgnoresTimeout, "frame_timeout", "most likely it ignores timeout_s"),
    (_Hangs, "frame_timeout", "s of wall time; most likely it waits on the device"),
    (_AlwaysHealthy, "health_reports_fault", "still ok"),
]


@pytest.mark.parametrize(("broken", "check", "says"), BROKEN, ids=[b[0].__name__ for b in BROKEN])
def test_a_rig_that_breaks_a_rule_fails_that_check(broken, check, says):
    sim = _LiveReadings("flat", "320x240", seed=0) if broken is _LiveReadings else _sim()
    rig = sim if broken is _LiveReadings else broken(sim)
    try:
        # (the same check passes on the SimRig these wrap: test_every_rig_passes...)
        res = run_check(rig, check, Options(inject_fault=lambda _r: _sim_fault(sim), hang_s=1.0))
        assert res.status == "fail" and says in res.message, res
    finally:
        if isinstance(rig, _Hangs):
            rig.release.set()
        sim.close()


def test_check_rig_strict_raises_with_every_failure_and_the_results():
    sim = _sim()
    try:
        with pytest.raises(RigConformanceError, match="seq went") as exc:
            check_rig(_SeqBack(sim), checks=["frame_sequence", "limits_refused"], strict=True)
        assert [r.status for r in exc.value.results] == ["fail", "pass"]
        with pytest.raises(ValueError, match="unknown check 'nope'; checks are unknown_names"):
            check_rig(sim, checks=["nope"])
    finally:
        sim.close()


def test_a_wrapper_that_changes_frame_changes_the_helpers_too():
    """The helpers are Rig's own over the primitives: a wrapper overriding frame() sees
    capture() and capture_pair() go through it, with nothing re-pointed by hand."""
    sim = _sim()
    seen = []

    class Tap(RigWrapper):
        def frame(self, camera, timeout_s=1.0):
            seen.append(camera)
            return self.inner.frame(camera, timeout_s)

    try:
        tap = Tap(sim)
        tap.capture()
        tap.capture_pair()
        rig_view(tap).capture_pair()
        assert seen == ["left", "right"] * 3
        assert tap.state().positions == JointState()
        assert tap.settled() and tap.wait_settled(timeout_s=0.1)
    finally:
        sim.close()
