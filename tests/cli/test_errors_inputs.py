"""Bad values are refused with exit status 2 and a message naming the value and the fix;
nothing is written and what the output folder held stays as it was."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from tests.cli.errors_support import run, snapshot


@pytest.fixture
def out(tmp_path):
    """An output folder that already holds a file the refusal must not touch."""
    d = tmp_path / "out"
    d.mkdir()
    (d / "keep.txt").write_text("earlier work\n")
    return d


def _refused(capsys, out, argv, words):
    before = snapshot(out.parent)
    target = out / "model.json" if argv[0] == "learn-target" else out  # it writes one file
    code, err = run(capsys, *argv, "--out", str(target))
    assert code == 2, err
    assert "Traceback" not in err
    for w in words:
        assert w in err, (w, err)
    assert snapshot(out.parent) == before


@pytest.mark.parametrize("value", ["inf", "-inf", "nan", "1e999"])
def test_mission_heading_must_be_finite(value, capsys, out):
    _refused(
        capsys,
        out,
        ["mission", "--target-heading-deg", value],
        ["--target-heading-deg", repr(value), "one finite number in -360..360"],
    )


def test_mission_frames_are_bounded(capsys, out):
    _refused(
        capsys, out, ["mission", "--frames", "100000000"], ["100000000", "<= 100000", "in parts"]
    )


@pytest.mark.parametrize("cmd", ["render"])  # a still render keeps a Z as given
def test_a_target_under_the_ground_is_refused_with_the_terrain_height(cmd, capsys, out):
    from synth.scene import compile_scene, load_scene

    ground = float(compile_scene(load_scene("sand"), 0).terrain.height_at(0.0, 0.0))
    _refused(
        capsys,
        out,
        [cmd, "--scene", "sand", "--target-xyz", "0,0,-50"],
        ["--target-xyz 0,0,-50", "under the ground", f"Z = {ground:.3f} m", "give Z >="],
    )


def test_the_missions_target_rests_on_the_ground_whatever_z_says(capsys, tmp_path):
    # the mission's target moves on the ground: Z = 0 on sand (under it) is replaced by the
    # resting height, with a note, not refused
    from cli.main import main

    args = ["mission", "--scene", "sand", "--target-xyz", "5,1,0", "--frames", "3"]
    assert main([*args, "--no-progress", "--out", str(tmp_path / "m")]) in (0, 1)
    err = capsys.readouterr().err
    assert "note: --target-xyz Z = 0 m replaced by" in err and "give X,Y alone" in err


def test_tilt_170_is_refused(capsys, out):
    _refused(
        capsys,
        out,
        ["render", "--tilt-deg", "170"],
        ["left_tilt = 170 deg", "-60..45 deg", "--rig"],
    )


@pytest.mark.parametrize(
    ("toml", "words"),
    [
        ("[limits.tilt_deg]\nmin = -200\nmax = 200\n", ["limits.tilt_deg", "-200..200", "-90..90"]),
        ("[limits.tilt_deg]\nmin = -30\nmax = 91\n", ["limits.tilt_deg", "-30..91", "-90..90"]),
        (
            "[limits.pan_deg]\nmin = -500\nmax = 500\n",
            ["limits.pan_deg", "1000 deg", "at most 360"],
        ),
        (
            "[limits.neck_pan_deg]\nmin = -181\nmax = 180\n",
            ["limits.neck_pan_deg", "361 deg", "at most 360"],
        ),
    ],
)
def test_rig_limits_past_physical_bounds_name_key_and_file(toml, words, tmp_path, capsys, out):
    rig = tmp_path / "rig.toml"
    rig.write_text(toml)
    _refused(capsys, out, ["render", "--rig", str(rig)], [str(rig), *words])


def test_rig_limits_at_the_physical_bounds_are_accepted(tmp_path):
    from hw.spec import RigSpec

    rig = tmp_path / "rig.toml"
    rig.write_text(
        "[limits.tilt_deg]\nmin = -90\nmax = 90\n[limits.pan_deg]\nmin = -180\nmax = 180\n"
    )
    spec = RigSpec.load(rig)
    assert (spec.limits["tilt_deg"].min, spec.limits["pan_deg"].max) == (-90.0, 180.0)


@pytest.mark.parametrize("flag", ["--count", "--workers"])
def test_dataset_list_for_one_value_says_one_value(flag, capsys, out):
    """(dataset's --focal-mm, which the issue named, is gone: its zoom is randomised by
    --config; its one-value integer flags say the same instead of argparse's bare words)"""
    _refused(
        capsys,
        out,
        ["dataset", flag, "6,12"],
        [flag, "'6,12'", "one value, not a list"],
    )


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["render", "--neck-deg", "1,2"], ["--neck-deg takes one finite number, got '1,2'"]),
        (["render", "--pan-deg", "1,2,3"], ["--pan-deg takes one or two finite comma-separated"]),
        (["render", "--focal-mm", "nan"], ["--focal-mm", "'nan'"]),
        (["render", "--robot-pose", "0,0"], ["--robot-pose takes three", "'0,0'"]),
        (["render", "--target-xyz", "1e9,0,0"], ["lies off the ground", "-400..400"]),
        (["mission", "--target-speed-m-s", "nan"], ["--target-speed-m-s", "0..2"]),
        (["plan", "--roi-deg", "160x36", "--capture-s", "-1"], ["--capture-s", "0..60"]),
        (["plan", "--roi-deg", "160x36", "--overlap-deg", "inf"], ["--overlap-deg", "'inf'"]),
        (["analyze", "search", "--overlap-fraction", "nan"], ["--overlap-fraction", "[0, 0.5]"]),
        (["analyze", "fov", "--distance-m", "-inf"], ["--distance-m", "positive"]),
        (["learn-target", "--views", "-3"], ["--views", "'-3'", "0..1000"]),
        (["learn-target", "--resolution", "7x7"], ["7x7"]),
        (["learn-target", "--scenes", "moon"], ["moon"]),
        (["dataset", "--seed", "-1"], ["seed", "non-negative"]),
    ],
)
def test_bad_values_name_the_flag_and_value(argv, words, capsys, out):
    if argv[0] == "plan":  # plan writes nothing and has no --out
        code, err = run(capsys, *argv)
        assert code == 2 and "Traceback" not in err
        for w in words:
            assert w in err, (w, err)
        return
    _refused(capsys, out, argv, words)


def test_python_dash_m_reports_bad_input_as_the_entry_point_does(tmp_path):
    """`python -m cli.main` once printed a traceback for every CliError (the module ran as
    __main__ caught a different class than the one the commands raise)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    p = subprocess.run(
        [sys.executable, "-m", "cli.main", "render", "--tilt-deg", "170", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(root)),
        timeout=120,
    )
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr and "left_tilt = 170 deg" in p.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        # a move under the read-back tolerance (0.05 deg) would pass without moving
        (["hw", "check", "--move-deg", "1e-300"], ["--move-deg", "0.1..20", "1e-300"]),
        # nan made every wait end at once; inf waited forever on a silent device
        (["hw", "check", "--timeout-s", "nan"], ["--timeout-s", "(0, 600]", "nan"]),
        (["hw", "check", "--timeout-s", "inf"], ["--timeout-s", "(0, 600]", "inf"]),
        (["emulate", "base", "--wire-baud", "-5"], ["--wire-baud", ">= 0", "-5"]),
        (["emulate", "ptz", "--protocol", "pelco-d", "--wire-baud", "-5"], ["--wire-baud", "-5"]),
        (["validate", "{file}"], ["is not a directory", "give a dataset or recording"]),
        (["validate", "{dir}/x"], ["does not exist", "give a dataset or recording"]),
    ],
)
def test_commands_without_out_refuse_bad_values_before_starting(argv, words, capsys, tmp_path):
    """hw check (against a config its devices are never opened for), the emulators (which
    would run until Ctrl-C) and validate refuse at once, exit 2, writing nothing."""
    cfg = tmp_path / "rig.toml"
    cfg.write_text('[cameras.left]\nsource = "/nonexistent/*.png"\n')
    (tmp_path / "afile.txt").write_text("keep me\n")
    argv = [a.format(file=tmp_path / "afile.txt", dir=tmp_path) for a in argv]
    if argv[:2] == ["hw", "check"]:
        argv += ["--rig-config", str(cfg)]
    before = snapshot(tmp_path)
    # an emulator that accepted the value would run until Ctrl-C: send one after 30 s
    # (exit 0 or 130, and the case fails)
    timer = threading.Timer(30.0, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        code, err = run(capsys, *argv)
    finally:
        timer.cancel()
    assert code == 2, err
    assert "Traceback" not in err
    for w in words:
        assert w in err, (w, err)
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        # 1e-300 fps overflowed a timestamp; nan degrees indexed a path with INT_MIN
        (["emulate", "rig", "--fps", "1e-300"], ["--fps", "0.5..120", "1e-300"]),
        (["emulate", "rig", "--fps", "0"], ["--fps", "0.5..120"]),
        (["emulate", "rig", "--target-heading-deg", "nan"], ["--target-heading-deg", "nan"]),
        (["emulate", "rig", "--target-speed-m-s", "inf"], ["--target-speed-m-s", "0..2"]),
    ],
)
def test_emulate_rig_refuses_bad_values_before_starting(argv, words, capsys, tmp_path):
    d = tmp_path / "emu"
    timer = threading.Timer(30.0, os.kill, (os.getpid(), signal.SIGINT))  # as above
    timer.start()
    try:
        code, err = run(capsys, *argv, "--scene", "flat", "--dir", str(d))
    finally:
        timer.cancel()
    assert code == 2, err
    assert "Traceback" not in err
    for w in words:
        assert w in err, (w, err)
    assert not d.exists()


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        # each would have run for hours, or raised a traceback deep in the work
        (["calibrate", "--views", "99999999999999999999"], ["--views", "3..500"]),
        (["calibrate", "--square-mm", "1e308"], ["--square-mm", "(0, 1000] mm", "1e+308"]),
        (["calibrate", "--timeout-s", "1e308"], ["--timeout-s", "(0, 3600]"]),
        (["experiment", "search", "--workers", "99999999999999999999"], ["--workers", "256"]),
        (["budget", "--trials", "99999999999999999999"], ["--trials", "1..1000"]),
    ],
)
def test_unbounded_counts_and_sizes_are_refused(argv, words, capsys, out):
    target = out / "zoom.toml" if argv[0] == "calibrate" else out
    extra = ["--scene", "flat", "--camera", "left"] if argv[0] == "calibrate" else []
    before = snapshot(out.parent)
    code, err = run(capsys, *argv, *extra, "--out", str(target))
    assert code == 2, err
    assert "Traceback" not in err
    for w in words:
        assert w in err, (w, err)
    assert snapshot(out.parent) == before
