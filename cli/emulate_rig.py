"""`chameleon emulate rig`: the whole robot as devices on loopback (synth.emulators.rig).

Heads (Pelco-D on one pty, or VISCA over IP), a RoboClaw base on a pty and two MJPEG
cameras rendered by the simulator. When ready it writes DIR/rig.toml (the hardware rig
config pointing at them) and prints one JSON line
``{"ready": true, "rig_config": "DIR/rig.toml", "cameras": {"left": URL, "right": URL}}``
(with ``"live": "ws://127.0.0.1:PORT"`` under ``--live``: every served frame, the true
joints, body pose and target shown in Foxglove, docs/live.md); it records each served
frame's truth under DIR/truth/ and runs until SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import math

from cli.main import CliError


def register_rig(dev: argparse._SubParsersAction) -> None:
    from cli.sim_options import TARGET_XYZ_HELP, HelpFormatter, seed_type

    p = dev.add_parser(
        "rig",
        help="the whole robot: heads, base and two MJPEG cameras rendered by the simulator",
        description=(
            "Emulated PTZ heads and lenses (the neck is a third head), a RoboClaw base and "
            "two MJPEG-over-HTTP cameras on 127.0.0.1 whose frames the simulator renders "
            "from the heads' current angles and zoom on the wall clock. Writes DIR/rig.toml "
            "for `chameleon mission --rig-config`, records the truth of every served frame "
            "under DIR/truth/ (score with `chameleon mission --truth DIR`), and runs until "
            "interrupted."
        ),
        formatter_class=HelpFormatter,
    )
    p.add_argument("--scene", default="sand", help="built-in scene (flat, sand) or a .toml file")
    p.add_argument("--seed", type=seed_type, default=0, help="scene layout and sensor noise seed")
    p.add_argument("--dir", required=True, help="directory for rig.toml and the truth")
    p.add_argument(
        "--ptz",
        default="pelco-d",
        choices=["pelco-d", "visca-ip"],
        help="heads: Pelco-D on one pty (the neck is address 3), or VISCA over IP on UDP",
    )
    p.add_argument("--resolution", default="320x240", help="sensor readout mode")
    p.add_argument(
        "--fps",
        type=float,
        default=15.0,
        help="camera frame rate; the sensor's 30 fps costs a 2-core machine the CPU the "
        "mission needs (README: Hardware: the emulated robot)",
    )
    p.add_argument("--jpeg-quality", type=int, default=90, help="JPEG quality 1..100")
    p.add_argument(
        "--target-xyz",
        default=None,
        help=TARGET_XYZ_HELP + " (default: the scene's); a Z is replaced by the height at "
        "which it rests there; it then moves at --target-speed-m-s and stops at an object",
    )
    p.add_argument("--target-speed-m-s", type=float, default=0.15, help="target speed (m/s)")
    p.add_argument(
        "--target-heading-deg",
        type=float,
        default=90.0,
        help="target heading (deg, counter-clockwise from +x); it moves from the first frame",
    )
    p.add_argument("--wire-baud", type=int, default=9600, help="head serial line baud rate")
    p.add_argument("--poll-hz", type=float, default=10.0, help="head poll rate for rig.toml")
    from cli.live_option import add_live_option

    add_live_option(p)
    p.set_defaults(func=run_rig)


def run_rig(args: argparse.Namespace) -> int:
    from cli.emulate_cmd import _ready, _Signals
    from cli.sim_options import target_on_ground
    from synth.emulators.rig import EmulatedRig
    from synth.scene import SceneError

    if args.wire_baud not in (2400, 4800, 9600, 19200, 38400, 57600, 115200):
        raise CliError(f"--wire-baud must be a standard rate such as 9600, got {args.wire_baud}")
    if not (math.isfinite(args.poll_hz) and 0 < args.poll_hz <= 200):
        raise CliError(f"--poll-hz must be in (0, 200], got {args.poll_hz}")
    if not (math.isfinite(args.fps) and 0.5 <= args.fps <= 120):
        raise CliError(f"--fps must be 0.5..120 frames per second, got {args.fps}")
    if not (math.isfinite(args.target_speed_m_s) and 0 <= args.target_speed_m_s <= 2):
        raise CliError(f"--target-speed-m-s must be in 0..2 m/s, got {args.target_speed_m_s}")
    if not (math.isfinite(args.target_heading_deg) and abs(args.target_heading_deg) <= 360):
        raise CliError(
            f"--target-heading-deg must be one finite number in -360..360, "
            f"got {args.target_heading_deg}"
        )
    if not 1 <= args.jpeg_quality <= 100:
        raise CliError(f"--jpeg-quality must be 1..100, got {args.jpeg_quality}")
    xyz = None
    if args.target_xyz is not None:  # on the ground at X,Y, clear of every object
        from synth.scene import compile_scene, load_scene

        try:
            compiled = compile_scene(load_scene(args.scene), args.seed)
        except SceneError as exc:
            raise CliError(str(exc)) from None
        xyz = target_on_ground(compiled, args.target_xyz)
    from cli.out_dir import check_out_dir

    directory = check_out_dir(args.dir, flag="--dir", example="renders/emulated_rig")
    held = [p for p in (directory / "truth").glob("*.jsonl") if p.stat().st_size > 0]
    if held:
        raise CliError(
            f"--dir {directory} already holds an emulated rig's truth ({held[0].name}); "
            "choose another --dir or remove it"
        )
    live = None
    if args.live is not None:
        from cli.live_option import start_live_server

        # published from the camera threads: on a publisher thread, not theirs
        live = start_live_server(args.live, background=True)
    try:
        emu = EmulatedRig(
            directory,
            scene=args.scene,
            seed=args.seed,
            ptz=args.ptz,
            resolution=args.resolution,
            fps=args.fps,
            quality=args.jpeg_quality,
            target_xyz=xyz,
            target_speed_m_s=args.target_speed_m_s,
            target_heading_deg=args.target_heading_deg,
            wire_baud=args.wire_baud,
            poll_hz=args.poll_hz,
            live=live,
        )
    except (ValueError, SceneError, FileNotFoundError) as exc:
        if live is not None:
            live.close()
        raise CliError(str(exc)) from None
    try:
        with _Signals() as sig:
            emu.start()
            try:
                ready = {
                    "rig_config": str(directory / "rig.toml"),
                    "cameras": emu.camera_urls(),
                    "truth": str(directory / "truth"),
                }
                if live is not None:
                    ready["live"] = live.url
                _ready(ready)
                sig.wait()
            finally:
                emu.close()
    finally:
        if live is not None:
            live.close()
    return 0
