"""Seeded random malformed values for every flag of every command never give a traceback.

The flags are read from the parser itself, so a flag added later is fuzzed too. Each case
runs one command in-process with tiny settings and one flag (or positional argument) set
to a value drawn from a pool of malformed ones: empty, blank, nan, inf, -inf, huge,
negative, zero, wrong arity, garbage text, and paths to files, folders and unwritable
places. It must end with exit status 0, 1 or 2, print no traceback, write nothing outside
its folder, and every JSON file it wrote must parse with a strict parser (no NaN or
Infinity). Most values fail validation at once; the few that are valid run the command at
its tiny settings (about a second; a mission of one tracked frame a few). The emulators
run until SIGINT: a valid case is stopped by a SIGINT sent right after its ready line, as
a user presses Ctrl-C (and by one after 30 s should it never get there, which fails the
case with exit 130). More rounds: CHAMELEON_FUZZ_ROUNDS=N.
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import signal
import threading
import traceback
from pathlib import Path

import pytest

from cli.main import build_parser, main
from tests.cli.errors_support import snapshot, strict_json

SEED = 20261215
ROUNDS = int(os.environ.get("CHAMELEON_FUZZ_ROUNDS", "1"))

#: malformed values; {file}, {dir} and {cap} become real paths of the case's folder
POOL = [
    "",
    " ",
    "nan",
    "inf",
    "-inf",
    "NaN,1",
    "1e308",
    "-1e308",
    "1e999",
    "-5",
    "1e-300",
    "0.9999999",
    "0",
    "-0",
    "99999999999999999999",
    "1,2,3,4,5",
    ",",
    "1,,2",
    "1,nan",
    "abc",
    "x" * 300,
    "0x10",
    "1;2",
    "%s%d",
    "\u00e9\u00e8",
    "{file}",
    "{dir}",
    "{file}/sub",
    "/proc/x",
    "/dev/null/x",
]

#: tiny settings per command (flag -> value; None: a bare flag; {rig} and {set} as in
#: _argv); --out is added per case
BASE: dict[str, dict[str, str | None]] = {
    "render": {"--resolution": "320x240"},
    "dataset": {"--resolution": "320x240", "--views": "1", "--preset": "draft"},
    "perceive": {},
    "learn-target": {"--views": "1", "--scenes": "flat"},
    "plan": {"--roi-deg": "160x36"},
    "analyze fov": {},
    "analyze search": {"--roi-widths-deg": "160", "--focal-mm": "6"},
    "bench": {"--frames": "1", "--resolutions": "320x240", "--sections": "render"},
    "mission": {"--frames": "1"},
    "record": {"--captures": "1"},
    "validate": {},
    "emulate ptz": {"--protocol": "visca-ip", "--port": "0"},
    "emulate base": {},
    "hw check": {"--rig-config": "{rig}"},
    "budget": {"--trials": "1", "--scene": "flat", "--sources": "lens"},
    "experiment": {"--trials": "1", "--scenes": "flat", "--modes": "negative", "--budget-s": "2"},
    "calibrate": {
        "--scene": "flat",
        "--camera": "left",
        "--zoom-steps-mm": "6",
        "--views": "3",
        "--resolution": "320x240",
    },
    "emulate rig": {"--dir": "{case}/emu", "--scene": "flat", "--fps": "5"},
    # the check only: a measuring run is minutes of missions
    "figures": {"--check": None, "--root": "{case}"},
}
#: where one flag needs other settings to mean anything (the serial protocols' flags)
BASE_FOR_FLAG: dict[tuple[str, str], dict[str, str | None]] = {
    ("emulate ptz", "--address"): {"--protocol": "pelco-d"},
    ("emulate ptz", "--wire-baud"): {"--protocol": "pelco-d"},
}
#: settings a fuzzed flag excludes (calibrate takes --rig-config or --scene)
DROP_FOR_FLAG = {("calibrate", "--rig-config"): ("--scene",)}
#: the output each command writes: a folder or a file (plan writes none)
OUT_KIND = {
    "perceive": "file",
    "learn-target": "file",
    "plan": None,
    "validate": None,  # writes into its DIR
    "emulate ptz": None,
    "emulate base": None,
    "hw check": None,
    "emulate rig": None,  # writes into its --dir
    "calibrate": "toml",
    "figures": None,  # writes under its --root
}
#: files a command replaces when the fuzz names the case's file (as cp does)
REPLACES_FILE = {("perceive", "--out"), ("learn-target", "--out"), ("calibrate", "--report")}
#: the positional argument each command is given when it is not the one fuzzed
POSITIONAL = {"perceive": "{cap}", "validate": "{set}", "experiment": "search"}


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    """ "render" -> its parser, "analyze fov" -> that of the study, ..."""

    def subs(p: argparse.ArgumentParser):
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                return a.choices
        return {}

    out = {}
    for name, p in subs(build_parser()).items():
        inner = subs(p)
        for study, q in inner.items():
            out[f"{name} {study}"] = q
        if not inner:
            out[name] = p
    return out


PARSERS = _subparsers()


def _fuzzable(p: argparse.ArgumentParser) -> list[tuple[str | None, argparse.Action]]:
    """(flag or None for a positional, action) of every argument that takes a value."""
    out = []
    for a in p._actions:
        if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        if a.option_strings:
            if a.nargs == 0:  # store_true: nothing to malform
                continue
            out.append((max(a.option_strings, key=len), a))
        else:
            out.append((None, a))
    return out


def _cases() -> list[tuple[str, str, str]]:
    """(command, flag or '<positional>', value template), drawn with a fixed seed."""
    rng = random.Random(SEED)
    cases = []
    for _ in range(ROUNDS):
        for cmd in BASE:
            for flag, _a in _fuzzable(PARSERS[cmd]):
                cases.append((cmd, flag or "<positional>", rng.choice(POOL)))
    return cases


def test_every_command_and_flag_is_covered():
    assert set(BASE) == set(PARSERS), "a new command: give it tiny settings in BASE"
    flags = {(c, f) for c, f, _ in _cases()}
    for cmd, p in PARSERS.items():
        for flag, _a in _fuzzable(p):
            assert (cmd, flag or "<positional>") in flags


@pytest.fixture(scope="module")
def capture(tmp_path_factory) -> Path:
    cap = tmp_path_factory.mktemp("fuzzcap") / "cap"
    assert main(["render", "--resolution", "320x240", "--out", str(cap)]) == 0
    return cap


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """A one-sample validation set, for `validate`."""
    out = tmp_path_factory.mktemp("fuzzset") / "set"
    argv = ["dataset", "--count", "1", "--resolution", "320x240", "--realism", "ideal"]
    assert main([*argv, "--out", str(out)]) == 0
    return out


def _write_rig_config(case_dir: Path) -> Path:
    """A rig config of one playback camera (three tiny frames): `hw check` passes on it."""
    import cv2
    import numpy as np

    frames = case_dir / "frames"
    frames.mkdir()
    for i in range(3):
        cv2.imwrite(str(frames / f"{i}.png"), np.full((48, 64, 3), 40 * i, np.uint8))
    rig = case_dir / "rig.toml"
    rig.write_text(f'[cameras.left]\nsource = "{frames}/*.png"\n')
    return rig


def _tree(d: Path) -> dict[str, bytes]:
    """Every file under `d` by relative path, with its bytes."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _argv(cmd: str, flag: str, value: str, case_dir: Path) -> list[str]:
    places = {"rig": case_dir / "rig.toml", "set": case_dir / "set", "cap": case_dir / "cap"}
    places["case"] = case_dir
    opts: dict[str, str | None] = {**BASE[cmd], **BASE_FOR_FLAG.get((cmd, flag), {})}
    opts = {k: None if v is None else v.format(**places) for k, v in opts.items()}
    for k in DROP_FOR_FLAG.get((cmd, flag), ()):
        opts.pop(k)
    kind = OUT_KIND.get(cmd, "dir")
    if kind is not None:
        name = {"file": "out.json", "toml": "out.toml"}.get(kind, "out")
        opts["--out"] = str(case_dir / name)
    positional = [POSITIONAL[cmd].format(**places)] if cmd in POSITIONAL else []
    if flag == "<positional>":
        positional = [value]
    else:
        opts[flag] = value
    argv = cmd.split()
    for k, v in opts.items():
        argv += [k] if v is None else [f"{k}={v}"]  # '=' keeps '-5' a value
    return argv + positional


class _CtrlCWhenReady:
    """While a case runs: an emulator's ready line is followed by SIGINT (the user's
    Ctrl-C), and any command still running after `limit_s` gets one too."""

    def __init__(self, monkeypatch, limit_s: float = 30.0):
        import cli.emulate_cmd as emulate_cmd

        real = emulate_cmd._ready

        def ready_then_ctrl_c(payload: dict) -> None:
            real(payload)
            signal.raise_signal(signal.SIGINT)  # the command's handler is installed by now

        monkeypatch.setattr(emulate_cmd, "_ready", ready_then_ctrl_c)
        self.timer = threading.Timer(limit_s, os.kill, (os.getpid(), signal.SIGINT))

    def __enter__(self):
        self.timer.start()
        return self

    def __exit__(self, *exc):
        self.timer.cancel()


@pytest.mark.parametrize(
    ("cmd", "flag", "template"),
    _cases(),
    ids=[f"{c}|{f}|{v[:12]!r}" for c, f, v in _cases()],
)
def test_malformed_values_never_give_a_traceback(
    cmd, flag, template, tmp_path, capture, dataset, capsys, monkeypatch
):
    case_dir = tmp_path / "case"
    case_dir.mkdir()
    (case_dir / "afile.txt").write_text("keep me\n")
    (case_dir / "adir").mkdir()
    shutil.copytree(capture, case_dir / "cap")
    if cmd == "validate":
        shutil.copytree(dataset, case_dir / "set")
    if cmd == "hw check":
        _write_rig_config(case_dir)
    value = template.format(
        file=case_dir / "afile.txt", dir=case_dir / "adir", cap=case_dir / "cap"
    )
    monkeypatch.chdir(case_dir)  # what a bad --out would write to the cwd stays here
    argv = _argv(cmd, flag, value, case_dir)
    capsys.readouterr()
    try:
        with _CtrlCWhenReady(monkeypatch):
            code = main(argv)
    except BaseException as exc:  # noqa: BLE001 - the test's whole point
        pytest.fail(f"{argv}: uncaught {''.join(traceback.format_exception(exc))}")
    err = capsys.readouterr().err
    assert code in (0, 1, 2), (argv, code, err)
    assert "Traceback" not in err, (argv, err)
    if code == 2:
        assert err.strip(), (argv, "exit 2 without a message")
    named_it = (cmd, flag) in REPLACES_FILE and template == "{file}"
    if not (named_it and code == 0):  # a file named as the output file is replaced, as cp does
        assert (case_dir / "afile.txt").read_text() == "keep me\n", argv
    # the inputs a command reads are left as they were, file for file
    assert _tree(case_dir / "cap") == _tree(capture), argv
    for path in case_dir.rglob("*.json"):
        try:
            strict_json(path.read_text())
        except ValueError as exc:
            pytest.fail(f"{argv}: {path} is not strict JSON: {exc}")


def test_a_refused_case_leaves_its_folder_as_it_was(tmp_path, capsys, monkeypatch):
    """One case per command with a value every command refuses, checked file by file."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile.txt").write_text("keep me\n")
    #: a refused value for the commands without --out (and plan and analyze)
    refused = {
        "plan": ["--rig=/proc/x"],
        "analyze search": ["--rig=/proc/x"],
        "analyze fov": ["--distance-m=nan"],
        "perceive": [str(tmp_path / "nowhere")],
        "validate": [str(tmp_path / "nowhere")],
        "emulate ptz": ["--rig=/proc/x"],
        "emulate base": ["--wire-baud=-1"],
        "hw check": ["--timeout-s=nan"],
        "experiment": ["search"],  # and --out under a file
        "emulate rig": ["--jpeg-quality=0"],
    }
    places = {"rig": tmp_path / "rig.toml", "set": tmp_path / "set", "cap": tmp_path / "cap"}
    places["case"] = tmp_path
    for cmd in BASE:
        before = snapshot(tmp_path)
        argv = cmd.split() + [f"{k}={v}".format(**places) for k, v in BASE[cmd].items()]
        argv += refused.get(cmd, [])
        if OUT_KIND.get(cmd, "dir") is not None:
            argv += ["--out", f"{tmp_path / 'afile.txt'}/sub"]
        with _CtrlCWhenReady(monkeypatch):  # should one start running after all
            code = main(argv)
        err = capsys.readouterr().err
        assert code == 2, (argv, err)
        assert snapshot(tmp_path) == before, argv


#: what a corrupted file may hold in place of any one value
JUNK = [None, "x", "", [], {}, [[1, 2]], -1, 0, 1e308, -1e308, True, {"a": 1}]


def _paths(doc, where=()):
    """Every key path of a JSON document (dict keys and list indices)."""
    yield where
    items = (
        doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else []
    )
    for k, v in items:
        yield from _paths(v, (*where, k))


def _replace(doc, path, value):
    if not path:
        return value
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return doc


@pytest.mark.parametrize("k", range(40 * ROUNDS))
def test_corrupted_capture_json_gives_a_message_not_a_traceback(k, tmp_path, capture, capsys):
    import json

    rng = random.Random(SEED + k)
    cap = tmp_path / "cap"
    shutil.copytree(capture, cap)
    doc = json.loads((cap / "capture.json").read_text())
    path = rng.choice(list(_paths(doc)))
    doc = _replace(doc, path, rng.choice(JUNK))
    (cap / "capture.json").write_text(json.dumps(doc))
    capsys.readouterr()
    try:
        code = main(["perceive", str(cap)])
    except BaseException as exc:  # noqa: BLE001
        pytest.fail(f"{path}: uncaught {''.join(traceback.format_exception(exc))}")
    err = capsys.readouterr().err
    assert code in (0, 2), (path, err)
    assert code == 0 or str(cap / "capture.json") in err or str(cap) in err, (path, err)
    assert "Traceback" not in err
    if (cap / "perception.json").exists():
        strict_json((cap / "perception.json").read_text())
