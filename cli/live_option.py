"""`--live [PORT]`: watch the run in Foxglove (hw.recording.live, docs/live.md). One
definition for every command that offers it (`mission`, `emulate rig`)."""

from __future__ import annotations

import argparse

from hw.recording.live import DEFAULT_PORT  # foxglove itself loads when a server starts


def live_port(text: str) -> int:
    """argparse type of a port: an integer 0..65535 (0: any free port)."""
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(
            f"--live takes a TCP port 0..65535 (0: any free port), got {text!r}"
        )
    return port


def add_live_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--live [PORT]`` to `parser`: `args.live` is None (off) or the port."""
    parser.add_argument(
        "--live",
        nargs="?",
        const=DEFAULT_PORT,
        default=None,
        type=live_port,
        metavar="PORT",
        help=f"serve the run live to Foxglove on ws://127.0.0.1:PORT (default {DEFAULT_PORT}; "
        "0: any free port, printed): both cameras, joint states, /tf, the pose estimate "
        "and the mission's phase, detections and target, as the MCAP recordings have them "
        "(docs/live.md)",
    )


def start_live_server(port: int, spec=None, **options):
    """The started hw.recording.live.LiveServer on 127.0.0.1:`port` (`options`: its
    keyword arguments); a port that cannot be served is a CliError naming it."""
    from cli.main import CliError
    from hw.recording.live import LiveServer

    try:
        return LiveServer(port, spec=spec, **options).start()
    except OSError as exc:
        raise CliError(f"--live {port}: {exc}") from None
