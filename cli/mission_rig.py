"""`chameleon mission --rig-config FILE [--truth DIR]`: the mission on a hardware rig.

`open_rig(args)` returns (rig, truth_source): the hardware rig the config describes
(hw.hardware_rig), wrapped so every frame it returns is logged (camera, seq, stamp, joint
age), and with ``--truth DIR`` (the ``--dir`` of `chameleon emulate rig`) the emulator's
truth of those frames (synth.emulators.rig.EmulatorTruth, by (camera, seq), in the
mission's world frame: the odometry frame of the rig's pose estimate, anchored at the
first frame the rig returned, taken before anything moved). The mission
(control.mission) runs unchanged; the evaluation is evaluation.mission_scoring.evaluate's.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from cli.main import CliError
from hw.atomic_io import write_text_atomic
from hw.errors import RigError
from hw.interface import Frame, Rig, RigWrapper, StereoPair
from hw.spec import SIDES

#: seconds the mission waits, after the rig opens, for a reading of every joint and a frame
#: of every camera before it starts
READY_TIMEOUT_S = 20.0
#: HardwareRig's bracket wait for the mission (s; see _open_hardware)
BRACKET_WAIT_S = 0.0


def add_rig_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--rig-config",
        default=None,
        help="run on the hardware rig this TOML config describes (see README: Hardware) "
        "instead of the simulator; the simulator's options are then ignored",
    )
    p.add_argument(
        "--truth",
        default=None,
        help="with --rig-config: score the mission against the truth `chameleon emulate rig "
        "--dir DIR` records (give that DIR)",
    )


class FrameLog(RigWrapper):
    """Forwards to `inner`, logging (camera, seq, stamp_s, joints_age_s) of every frame."""

    def __init__(self, inner: Rig):
        super().__init__(inner)
        self.frames: list[tuple[str, int, float, float]] = []
        #: (camera, seq, T_world_robot estimate) of the first frame returned
        self.first: tuple[str, int, np.ndarray] | None = None

    def frame(self, camera: str, timeout_s: float = 1.0) -> Frame:
        f = self.inner.frame(camera, timeout_s)
        self.frames.append((f.camera, f.seq, f.stamp_s, f.joints_age_s))
        if self.first is None:
            self.first = (f.camera, f.seq, np.array(f.T_world_robot))
        return f

    def capture(self, cameras: tuple[str, ...] = SIDES, timeout_s: float = 1.0) -> dict:
        return Rig.capture(self, cameras, timeout_s)

    def capture_pair(
        self, timeout_s: float = 1.0, max_skew_s: float = 0.02, max_grabs: int = 8
    ) -> StereoPair:
        return Rig.capture_pair(self, timeout_s, max_skew_s, max_grabs)


def open_hardware(path: str) -> Rig:
    from hw.hardware_rig import RigConfigError, load_rig_config

    try:
        config = load_rig_config(path)
    except RigConfigError as exc:
        raise CliError(str(exc)) from None
    from hw.hardware_rig import HardwareRig

    # no bracket wait: a frame's joints are held at the newest reading rather than waiting
    # up to 1.5 poll periods for one after its mid-exposure. Measured through the emulated
    # rig (README "Hardware: the emulated robot"): the wait cut tracking from ~8 to ~2.5
    # frames/s and the tracked world position got worse (2.3 m rms instead of ~0.6 m).
    return HardwareRig(config, bracket_wait_s=BRACKET_WAIT_S)


def wait_ready(rig: Rig, timeout_s: float) -> None:
    """Until every joint has a reading and every camera a frame (DeviceTimeout after)."""
    from hw.errors import DeviceTimeout
    from hw.interface import JOINTS

    end = time.monotonic() + timeout_s
    while True:
        missing = [j for j in JOINTS if j not in rig.readings().latest()]
        if not missing:
            break
        if time.monotonic() > end:
            raise DeviceTimeout("joints", f"no reading of {', '.join(missing)} in {timeout_s:g} s")
        time.sleep(0.05)
    for c in SIDES:
        rig.frame(c, timeout_s=max(0.5, end - time.monotonic()))


def open_rig(args: argparse.Namespace):
    """(rig, truth_source) for --rig-config: the logged hardware rig, and a callable
    (camera, seq) -> FrameTruth built after the mission (None without --truth): call
    `truth_source()` with no argument to get it."""
    if args.truth is not None and not (Path(args.truth) / "emulator.json").is_file():
        raise CliError(
            f"--truth {args.truth}: no emulator.json there; give the --dir of "
            "`chameleon emulate rig`"
        )
    rig = FrameLog(open_hardware(args.rig_config))
    try:
        wait_ready(rig, READY_TIMEOUT_S)
    except BaseException:
        rig.safe_stop()
        rig.close()
        raise

    def truth_source():
        if args.truth is None:
            return None
        from synth.emulators.rig import EmulatorTruth

        return EmulatorTruth(
            args.truth, [(c, s, st) for c, s, st, _ in rig.frames], rig.first, rig.spec
        )

    return rig, truth_source


def _stats(v) -> dict | None:
    if len(v) == 0:
        return None
    a = np.asarray(v, float)
    return {
        "mean": float(a.mean()),
        "median": float(np.median(a)),
        "p95": float(np.percentile(a, 95)),
        "max": float(a.max()),
    }


def run_on_rig(args: argparse.Namespace, roi_deg: tuple[float, float]) -> int:
    """The mission on the hardware rig of --rig-config; writes OUT/mission.json."""
    from cli.mission_cmd import _print_summary
    from cli.out_dir import check_out_dir
    from control.mission import Mission, MissionConfig
    from control.search_planner import PlanError
    from evaluation.mission_scoring import evaluate

    if args.rig_config is None:
        raise CliError("--truth scores a mission on a hardware rig: give --rig-config too")
    if args.record:
        raise CliError("--record is for the simulator; record a hardware rig with chameleon record")
    out = check_out_dir(args.out, example="renders/mission")
    t_wall = time.perf_counter()
    try:
        rig, truth_source = open_rig(args)
    except RigError as exc:  # a device that does not answer: the job failed
        print(f"the rig is not ready: device {exc.device}: {exc.message}", file=sys.stderr)
        return 1
    except OSError as exc:  # a port or address that cannot be opened: fix the config
        raise CliError(f"--rig-config {args.rig_config}: cannot open a device: {exc}") from None
    cfg = MissionConfig(
        roi_rad=(math.radians(roi_deg[0]), math.radians(roi_deg[1])),
        track_frames=args.frames,
        follow=not args.no_follow,
    )
    t_start = rig.now_s()
    error: RigError | None = None
    try:
        try:
            mission = Mission(rig, cfg)
        except PlanError as exc:
            raise CliError(f"--roi-deg {args.roi_deg}: {exc}") from None
        try:
            log = mission.run()
        except RigError as exc:  # a device failed: stop everything, say which device
            rig.safe_stop()
            error, log = exc, mission.log
            log.success = False
            log.reason = f"device {exc.device} failed: {exc.message}"
        rig_s = rig.now_s() - t_start
        health = {d: h.ok for d, h in rig.health().items()}
    finally:
        rig.safe_stop()
        rig.close()
    wall = time.perf_counter() - t_wall
    truth = truth_source()
    ev: dict = {"realism": "emulated devices" if truth is not None else "hardware"}
    if truth is not None:
        ev.update(evaluate(log, truth))
    ages = [a for *_, a in rig.frames]
    doc = {
        "schema": "chameleon.mission/1",
        "rig_config": str(args.rig_config),
        "resolution": rig.resolution,
        "outcome": "success" if log.success else "failed",
        "message": log.reason,
        "error": None if error is None else {"device": error.device, "message": error.message},
        "mission": log.to_json(),
        "evaluation": ev if truth is not None else None,
        "truth": None if truth is None else {"dir": str(args.truth), "match": truth.match},
        "rig": {
            "frames": {c: sum(1 for f in rig.frames if f[0] == c) for c in SIDES},
            "joints_age_s": _stats(ages),
            "health_ok": health,
        },
        "benchmark": {"rig_s": rig_s, "wall_s": wall, "rig_per_wall": rig_s / wall},
    }
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "mission.json", json.dumps(doc, indent=1, allow_nan=False) + "\n")
    _print_summary(log, ev, rig_s, wall, out)
    return 0 if log.success else 1
