"""`chameleon plan`, in-process through cli.main.main."""

import json

import pytest

import cli.main as cli_main


def _run(capsys, *argv):
    rc = cli_main.main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_papers_example_json(capsys):
    rc, out, _ = _run(
        capsys,
        "plan",
        "--roi-deg",
        "160x36",
        "--fov-deg",
        "48x36",
        "--overlap-deg",
        "8",
        "--mode",
        "negative",
        "--json",
    )
    assert rc == 0
    d = json.loads(out)
    assert (d["positions"], d["rows"], d["images"]) == (2, 1, 4)
    assert [w["neck_deg"] for w in d["waypoints"]] == [-20.0, 20.0]
    assert all(w["pan_deg"] == {"left": -36.0, "right": 36.0} for w in d["waypoints"])
    assert d["coverage_deg"] == [-80.0, 80.0] and d["scan_time_s"] > 0
    rc, out, _ = _run(
        capsys,
        "plan",
        "--roi-deg",
        "160x36",
        "--fov-deg",
        "48x36",
        "--overlap-deg",
        "8",
        "--mode",
        "synchronous",
        "--json",
    )
    d = json.loads(out)
    assert (d["positions"], d["images"]) == (4, 8)


def test_one_eye_and_camera_model_fov(capsys):
    rc, out, _ = _run(capsys, "plan", "--roi-deg", "160x36", "--one-eye", "left", "--json")
    d = json.loads(out)
    assert rc == 0 and all(w["images"] == ["left"] for w in d["waypoints"])
    assert d["coverage_deg"][0] <= -80 and d["coverage_deg"][1] >= 80


def test_human_table_and_negative_centre(capsys):
    rc, out, _ = _run(capsys, "plan", "--roi-deg", "100x30", "--centre-deg", "-10,20")
    assert rc == 0 and "positions" in out and "coverage" in out
    rc, out, _ = _run(capsys, "plan", "--roi-deg", "100x30", "--centre-deg", "-10,20", "--json")
    d = json.loads(out)
    # the ROI is centred at azimuth -10, elevation +20: -60..40 deg wide, rows about +20
    assert d["coverage_deg"][0] <= -60 and d["coverage_deg"][1] >= 40
    assert d["coverage_deg"][0] > -80 and d["coverage_deg"][1] < 60
    # rows are laid from the ROI's top edge (35 deg) down: the top row's footprint ends there
    tilts = [w["tilt_deg"]["left"] for w in d["waypoints"]]
    half_beta = 28.71867 / 2  # the camera model's vertical FOV at 6 mm, 320x240
    assert max(tilts) + half_beta == pytest.approx(35.0, abs=1e-3)
    assert min(tilts) - half_beta <= 5.0


def test_errors_are_one_line_and_exit_2(capsys):
    rc, _, err = _run(capsys, "plan", "--roi-deg", "160x160", "--fov-deg", "48x36")
    # tilts -60..45 deg with a 36 deg FOV reach -78..63: 2 + 17 deg of -80..80 are missed
    assert rc == 2 and "19.00 deg of elevation left uncovered" in err
    assert len(err.splitlines()) == 1
    rc, _, err = _run(capsys, "plan", "--roi-deg", "400x36", "--fov-deg", "48x36")
    assert rc == 2 and "at most 360" in err
    rc, _, err = _run(capsys, "plan", "--roi-deg", "160")
    assert rc == 2 and "WIDTHxHEIGHT" in err
    rc, _, err = _run(
        capsys, "plan", "--roi-deg", "160x36", "--overlap-deg", "60", "--fov-deg", "48x36"
    )
    assert rc == 2 and "overlap" in err
    rc, _, err = _run(capsys, "plan", "--roi-deg", "160x36", "--focal-mm", "99")
    assert rc == 2 and "lens range" in err


def test_rig_file_limits_switch_to_the_optimiser(tmp_path, capsys):
    rig = tmp_path / "rig.toml"
    rig.write_text("[limits.neck_pan_deg]\nmin = -15\nmax = 15\n")
    rc, out, _ = _run(
        capsys, "plan", "--roi-deg", "160x36", "--fov-deg", "48x36", "--rig", str(rig), "--json"
    )
    d = json.loads(out)
    assert rc == 0 and all(abs(w["neck_deg"]) <= 15 for w in d["waypoints"])
    rc, _, err = _run(
        capsys,
        "plan",
        "--roi-deg",
        "160x36",
        "--fov-deg",
        "48x36",
        "--rig",
        str(rig),
        "--method",
        "exact",
    )
    assert rc == 2 and "exact decomposition" in err


def test_help(capsys):
    assert cli_main.main(["plan", "--help"]) == 0
    assert "--roi-deg" in capsys.readouterr().out
