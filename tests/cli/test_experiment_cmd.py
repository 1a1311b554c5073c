"""`chameleon experiment search` with a tiny N: the JSON the issue specifies, the same rows
serially and in worker processes (and on a local Ray), bad input named."""

from __future__ import annotations

import json

import pytest

import cli.main as cli_main


def _run(capsys, *argv):
    rc = cli_main.main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("exp")
    rc = cli_main.main(
        ["experiment", "search", "--trials", "2", "--scenes", "flat", "--out", str(out)]
    )
    assert rc == 0
    return out, json.loads((out / "experiment.json").read_text())


def test_json_has_every_mode_and_metric(serial):
    out, d = serial
    assert set(d["modes"]) == {"negative", "synchronous", "fixed"}
    for b in d["modes"].values():
        assert b["trials"] == 2 and 0 <= b["detected"] <= 2
        for k in ("time_to_detect_s", "body_rotations", "images", "servo_travel_deg"):
            assert set(b[k]) >= {"mean", "std"}
    assert len(d["rows"]) == 6
    assert (out / "experiment.png").stat().st_size > 1000
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "http" not in html
    # per-trial rows agree with the summary they feed (an independent recount)
    neg = [r for r in d["rows"] if r["mode"] == "negative" and r["detected"]]
    if neg:
        mean = sum(r["images"] for r in neg) / len(neg)
        assert d["modes"]["negative"]["images"]["mean"] == pytest.approx(mean)


def test_experiment_json_conforms_to_its_schema(serial):
    from tests.docs.schema_check import assert_conforms, assert_rejects

    _, d = serial
    assert_conforms(d, "experiment")
    assert_rejects(d, "experiment", ["rows", 0, "mode"], "spiral")
    assert_rejects(d, "experiment", ["modes", "negative", "images", "std"], delete=True)
    assert_rejects(d, "experiment", ["realism"], delete=True)


def test_the_realism_profile_reaches_the_rig_and_the_json(serial, tmp_path, capsys):
    """The ideal rig by default, recorded; --realism realistic runs the realistic rig
    (its reported calibration is off the truth, so the detection's bearing error grows)
    and records that profile whole."""
    from synth.realism.profile import load_realism

    _, d = serial
    assert d["realism"] == "ideal"
    assert d["realism_profile"] == json.loads(json.dumps(load_realism("ideal").to_json()))
    argv = ["--trials", "1", "--scenes", "flat", "--modes", "negative", "--realism", "realistic"]
    rc, _, err = _run(capsys, "experiment", "search", *argv, "--out", str(tmp_path))
    assert rc == 0, err
    e = json.loads((tmp_path / "experiment.json").read_text())
    assert e["realism"] == "realistic"
    assert e["realism_profile"] == json.loads(json.dumps(load_realism("realistic").to_json()))
    ideal = next(r for r in d["rows"] if r["mode"] == "negative" and r["placement"]["index"] == 0)
    real = e["rows"][0]
    assert real["placement"] == ideal["placement"]
    assert (real["detected"], real["bearing_error_deg"]) != (
        ideal["detected"],
        ideal["bearing_error_deg"],
    )


def test_the_modes_move_as_they_promise(serial):
    _, d = serial
    rows = {(r["placement"]["index"], r["mode"]): r for r in d["rows"]}
    for i in range(2):
        neg, syn, fix = (rows[(i, m)] for m in ("negative", "synchronous", "fixed"))
        assert fix["servo_travel_deg"] < neg["servo_travel_deg"]  # only the tilt moves
        if all(r["detected"] and r["vantage_shifts"] == 0 for r in (neg, syn)):
            # same scans: the synchronous plan images each slot with both eyes, the
            # negative one each slot once (docs/models.md: positions_negative vs synchronous)
            assert syn["images"] >= 2 * neg["images"] - 2
            assert neg["bearing_error_deg"] < 0.3 and syn["bearing_error_deg"] < 0.3


@pytest.mark.slow
def test_processes_give_the_same_rows(serial, tmp_path, capsys):
    _, d = serial
    rc, _, _ = _run(
        capsys,
        "experiment",
        "search",
        "--trials",
        "2",
        "--scenes",
        "flat",
        "--workers",
        "2",
        "--out",
        str(tmp_path),
    )
    assert rc == 0
    e = json.loads((tmp_path / "experiment.json").read_text())
    assert e["rows"] == d["rows"] and e["modes"] == d["modes"]


@pytest.mark.slow
def test_ray_gives_the_same_rows(serial, tmp_path):
    """`--executor ray` as a user runs it: its own process (so no Ray state of another test
    in this interpreter leaks in), a local Ray the command starts on loopback, HOME under
    the test's folder and its session files in a short folder of the run."""
    pytest.importorskip("ray")
    import os
    import shutil
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    # Ray's sockets live under its temp dir, whose path must stay short (AF_UNIX: 107 bytes)
    short = tempfile.mkdtemp(prefix="rx", dir="/tmp")
    # no RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER here: the command keeps its Ray on loopback
    # itself (synth.ray_local, whose test checks the sockets)
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.update(PYTHONPATH=str(root), HOME=str(tmp_path), RAY_TMPDIR=short)  # $HOME/.ray
    _, d = serial
    argv = ["--trials", "2", "--scenes", "flat", "--modes", "negative", "--executor", "ray"]
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "cli.main", "experiment", "search", *argv, "--workers", "2",
             "--out", str(tmp_path / "o")],
            cwd=root, env=env, capture_output=True, text=True, timeout=600,
        )  # fmt: skip
    finally:
        shutil.rmtree(short, ignore_errors=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    e = json.loads((tmp_path / "o" / "experiment.json").read_text())
    assert e["rows"] == [r for r in d["rows"] if r["mode"] == "negative"]


@pytest.mark.parametrize(
    ("argv", "msg"),
    [
        (["--trials", "0"], "--trials must be in"),
        (["--scenes", "moon"], "--scenes takes"),
        (["--modes", "spiral"], "--modes takes"),
        (["--workers", "0"], "--workers must be at least 1"),
        (["--address", "x:1"], "--address needs --executor ray"),
        (["--realism", "moon"], "--realism"),
    ],
)
def test_bad_input_exits_2(capsys, tmp_path, argv, msg):
    rc, _, err = _run(capsys, "experiment", "search", *argv, "--out", str(tmp_path / "x"))
    assert rc == 2 and msg in err
    assert not (tmp_path / "x").exists()


def test_report_opens_offline_in_chromium_and_matches_the_json(serial):
    from tests.evaluation.test_report_html import CHROMIUM, _get

    if CHROMIUM is None:
        pytest.skip("chromium-headless-shell is not installed")
    from playwright.sync_api import sync_playwright

    out, d = serial
    url = (out / "report.html").resolve().as_uri()
    requests: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page()
        page.on("request", lambda r: requests.append(r.url))
        page.goto(url)
        sizes = page.eval_on_selector_all("img", "els => els.map(e => e.naturalWidth)")
        cells = page.eval_on_selector_all(
            "td[data-key]", "els => els.map(e => [e.dataset.key, e.textContent])"
        )
        browser.close()
    assert sizes and all(w > 0 for w in sizes)
    assert len(cells) >= 30
    for key, text in cells:
        v = _get(d, key)
        if v is None:
            assert text == "None"
        else:
            assert float(text) == pytest.approx(v, rel=1e-5, abs=1e-9), key
    assert [r for r in requests if r != url and not r.startswith("data:")] == []
