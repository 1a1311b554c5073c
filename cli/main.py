"""The `chameleon` command: one entry point, a subcommand per job.

Each subcommand lives in its own module ``cli/<name>_cmd.py`` exposing
``register(subparsers)``, which adds a parser whose ``func(args) -> int`` runs it.
This is the only place (with the tests) that composes `synth` or `hw` drivers with
`control`.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys

#: subcommand modules, in the order --help lists them
COMMANDS = (
    "render",
    "dataset",
    "validate",
    "perceive",
    "learn_target",
    "plan",
    "analyze",
    "bench",
    "mission",
    "record",
    "emulate",
    "hw",
    "experiment",
    "budget",
    "calibrate",
    "figures",
)

_NEGATIVE_VALUE = re.compile(r"^-\d|^-\.\d|^-(inf|infinity|nan)(,|$)", re.IGNORECASE)


class CliError(Exception):
    """A user error: printed as one line to stderr, exit status 2, nothing written."""


def join_negative_values(argv: list[str]) -> list[str]:
    """Let ``--pan-deg -20,20`` mean ``--pan-deg=-20,20``: argparse would read the value
    as a flag. An option token without '=' followed by a token that starts like a negative
    number is joined with it."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if (
            tok.startswith("--")
            and "=" not in tok
            and i + 1 < len(argv)
            and _NEGATIVE_VALUE.match(argv[i + 1])
        ):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="chameleon",
        description=(
            "Synthetic camera simulator and active-vision stack for a chameleon-inspired "
            "dual-PTZ stereo robot. Run `chameleon COMMAND --help` for each command."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"cli.{name}_cmd").register(sub)
    #: subcommand name -> its parser, for errors found after parsing (unknown arguments)
    parser.commands = dict(sub.choices)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = join_negative_values(list(sys.argv[1:] if argv is None else argv))
    parser = build_parser()
    try:
        args, extra = parser.parse_known_args(argv)
        if extra:  # named by the subcommand's parser, with its usage, not the top level's
            parser.commands.get(args.command, parser).error(
                f"unrecognized arguments: {' '.join(extra)}"
            )
    except SystemExit as exc:  # --help, or a usage error argparse has already printed
        return int(exc.code or 0)
    from evaluation.errors import InputError

    try:
        return int(args.func(args) or 0)
    except (CliError, InputError) as exc:
        print(f"chameleon {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"chameleon {args.command}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a failed job (disk full, a device gone): a message, exit 1
        print(f"chameleon {args.command}: failed: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    # run through the importable module, so `python -m cli.main` raises and catches the
    # same CliError class the subcommands import
    from cli.main import main as _main

    sys.exit(_main())
