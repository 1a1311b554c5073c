"""`chameleon mission --rig-config FILE [--truth DIR]`: opening the hardware rig.

`open_mission_rig(args)` opens the hardware rig the config describes (hw.hardware_rig),
logged from its first frame (evaluation.mission_wrappers.FrameLog), waits until every
joint has a reading and every camera a frame, and returns it as the mission runner's
rig (evaluation.mission_rigs.hardware_mission_rig): with ``--truth DIR`` (the ``--dir``
of `chameleon emulate rig`) scored against the emulator's truth of those frames, in the
mission's world frame (the odometry frame of the rig's pose estimate, anchored at the
first frame the rig returned, taken before anything moved). The mission itself is
evaluation.mission_run's, the same as on the simulator.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from cli.main import CliError
from evaluation.mission_wrappers import FrameLog
from hw.interface import Rig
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
        help="run on the hardware rig this TOML config describes "
        "(docs/formats/rig-config.md) instead of the simulator; the options that act on "
        "the simulator only are then refused, naming the flag",
    )
    p.add_argument(
        "--truth",
        default=None,
        help="with --rig-config: score against the truth `chameleon emulate rig --dir DIR` "
        "records (give that DIR)",
    )


def remember_sim_defaults(p: argparse.ArgumentParser, dests: tuple[str, ...]) -> None:
    """Keep the defaults of the simulator-only options `dests` on the parsed arguments,
    for `refuse_sim_options` (after every option of `p` is added)."""
    p.set_defaults(_sim_defaults={d: p.get_default(d) for d in dests})


def refuse_sim_options(args: argparse.Namespace, why: str) -> None:
    """CliError naming the first simulator-only option given with --rig-config (one not
    at its default), and `why` it cannot act on a hardware rig."""
    for dest, default in args._sim_defaults.items():
        if getattr(args, dest) != default:
            flag = "--" + dest.replace("_", "-")
            raise CliError(f"{flag} acts on the simulator only; {why}: leave it out")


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


def open_mission_rig(args: argparse.Namespace):
    """The hardware rig of --rig-config, ready (every joint read, every camera framed),
    as evaluation.mission_run.run_mission's rig; with --truth DIR scored against the
    emulator's truth."""
    from evaluation.mission_rigs import hardware_mission_rig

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
    return hardware_mission_rig(rig, args.rig_config, args.truth)


def open_rig(args: argparse.Namespace):
    """(rig, truth_source) for --rig-config: the logged hardware rig of
    `open_mission_rig`, and `truth_source()`, after the mission, the (camera, seq) ->
    FrameTruth callable of the emulator's truth (None without --truth)."""
    mrig = open_mission_rig(args)

    def truth_source():
        t = mrig.truth_after(mrig.rig)
        return None if t is None else t.by_seq

    return mrig.rig, truth_source
