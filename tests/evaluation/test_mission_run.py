"""The one mission runner (evaluation.mission_run) on every rig: the simulator, a replay of
a recording and the hardware rig through the emulated devices, each writing the same
mission.json layout, checked against docs/schemas/mission.schema.json (jsonschema); a
mission stopped by SIGTERM; the report's bounded frame memory."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import cli.main as cli_main
from control.mission import Mission, MissionConfig
from evaluation.mission_rigs import replay_mission_rig, sim_mission_rig
from evaluation.mission_run import run_mission
from evaluation.report_html import TRACK_SAMPLES, FrameKeeper, track_sample_indices
from hw.interface import rig_view
from synth.replay import ReplayRig
from synth.scene import target_rest_position
from synth.sim_rig import SimRig
from tests.evaluation.mission_schema import check, key_paths, validator

ROOT = Path(__file__).resolve().parents[2]


def _sim(scene="flat", seed=0, xy=(4.0, 0.5)):
    sim = SimRig(scene=scene, resolution="320x240", seed=seed)
    sim.set_target(target_rest_position(sim.scene, *xy))
    return sim


def test_the_schema_refuses_what_breaks_the_layout(tmp_path):
    """The schema is no rubber stamp: a sim mission's document passes, and each of a few
    breaks of the layout is caught."""
    sim = _sim()
    doc = run_mission(
        sim_mission_rig(sim, "flat", 0), MissionConfig(track_frames=3), tmp_path / "m"
    )
    check(doc)
    assert doc == json.loads((tmp_path / "m" / "mission.json").read_text())
    v = validator()
    broken = [
        {**doc, "extra": 1},
        {**doc, "outcome": "fine"},
        {**doc, "evaluation": {**doc["evaluation"], "track_world_m": {"rms": 0.1}}},
        {**doc, "rig": {**doc["rig"], "joints_age_s": {"mean": 0.1}}},
        {k: v_ for k, v_ in doc.items() if k != "truth"},
    ]
    for b in broken:
        assert list(v.iter_errors(b)), b.keys()


def test_keeper_holds_only_the_reports_frames(tmp_path):
    """200 tracked looks: the keeper holds at most the sampled looks, the last one and
    the frames of a phase under way, never the whole mission; at the end exactly the
    frames the report shows, every one of them."""
    sim = _sim()
    keeper = FrameKeeper(sim)
    mission = Mission(rig_view(keeper), MissionConfig(track_frames=200, follow=False))
    keeper.follow(mission.log)
    log = mission.run()
    sim.close()
    assert log.success, log.reason
    captured = len(log.telemetry)
    assert captured > 400
    peak = keeper.peak
    keeper.settle()
    assert set(keeper.jpeg) == keeper.wanted()
    # the bound, from the keeper's rules: the sampled looks and the last (two eyes each),
    # the detections and the check look, plus the frames of the largest open record (a
    # scan's images, or an alignment's or the zoom's looks)
    open_max = max(
        [s.images for s in log.searches] + [2 * MissionConfig().align_attempts, 2 * 8 + 2]
    )
    bound = 2 * (TRACK_SAMPLES + 1) + len(log.detections) + 2 + open_max
    assert peak <= bound < captured / 5, (peak, bound, captured)
    assert len(track_sample_indices(len(log.track))) <= TRACK_SAMPLES


def test_a_replayed_recording_runs_the_same_runner(tmp_path):
    """A mission recorded on the simulator (--record as the runner's wrapper), then the
    mission on the ReplayRig of that recording: the same layout, scored against the truth
    the recording holds."""
    sim = _sim()
    rec = run_mission(
        sim_mission_rig(sim, "flat", 0),
        MissionConfig(track_frames=5),
        tmp_path / "sim",
        record=True,
    )
    check(rec)
    frames = tmp_path / "sim" / "frames"
    index = json.loads((frames / "recording.json").read_text())
    assert index["scene"] == "flat" and len(index["captures"]) >= 5
    replay = ReplayRig(frames)
    doc = run_mission(
        replay_mission_rig(replay, frames), MissionConfig(track_frames=5), tmp_path / "replay"
    )
    check(doc)
    assert doc["rig"]["kind"] == "replay" and doc["rig"]["recording"] == str(frames)
    assert doc["truth"]["source"] == doc["evaluation"]["truth"] == "recording"
    # every replayed frame the mission logged is a recorded one, with its truth
    assert doc["mission"]["scan_detections"]
    assert doc["evaluation"]["frames_without_truth"] == 0
    assert all(r["pixel_error_px"] is not None for r in doc["evaluation"]["scan_detections"])
    assert key_paths(doc, 1) == key_paths(rec, 1)


def _progress_reached(err_path: Path, phase: str, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if any(
            ln.startswith("mission: rig") and phase in ln
            for ln in err_path.read_text().splitlines()
        ):
            return True
        time.sleep(0.2)
    return False


@pytest.mark.slow
def test_sigterm_writes_the_partial_mission_marked_interrupted(tmp_path):
    out, err = tmp_path / "m", tmp_path / "stderr"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with open(err, "w") as e:
        p = subprocess.Popen(
            [sys.executable, "-m", "cli.main", "mission", "--scene", "flat", "--frames",
             "100000", "--out", str(out)],
            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=e, text=True,
        )  # fmt: skip
    try:
        assert _progress_reached(err, "TRACK", 300), err.read_text()[-2000:]
        p.send_signal(signal.SIGTERM)
        stdout, _ = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, stdout[-2000:] + err.read_text()[-2000:]
    assert "interrupted by SIGTERM" in err.read_text()
    doc = json.loads((out / "mission.json").read_text())
    check(doc)
    assert doc["outcome"] == "interrupted" and doc["interrupted"]["signal"] == "SIGTERM"
    assert doc["message"] == "interrupted by SIGTERM" and not doc["mission"]["success"]
    assert 0 < len(doc["mission"]["track"]) < 100000
    assert doc["evaluation"]["tracking"]["frames"] == len(doc["mission"]["track"])
    assert (out / "report.html").is_file() and (out / "telemetry.csv").is_file()
    assert [ln for ln in stdout.splitlines() if ln.startswith("outcome:")] == [
        "outcome: interrupted (interrupted by SIGTERM)"
    ]


def test_fail_eye_time_runs_from_the_missions_start(tmp_path):
    """--fail-eye's T is mission time on any rig: a rig whose clock does not start at 0
    (a simulator that ran 100 s before the mission) loses the eye T s into the mission,
    and the document's times run from the mission's start."""
    sim = _sim()
    sim.wait(100.0)
    doc = run_mission(
        sim_mission_rig(sim, "flat", 0),
        MissionConfig(track_frames=30),
        tmp_path / "m",
        fail_eye=("right", 5.0),
    )
    check(doc)
    m = doc["mission"]
    assert doc["rig"]["clock_origin_s"] == pytest.approx(100.0)
    assert m["phases"][0]["start_s"] == pytest.approx(0.0, abs=0.1)
    failed = [e for e in m["events"] if e["kind"] == "eye_failed"]
    assert failed and "right" in failed[0]["message"]
    assert 5.0 <= failed[0]["stamp_s"] < 7.0
    late = [t for t in m["track"] if t["stamp_s"] > 5.3]
    assert late and all("right" not in t["center_px"] for t in late)


def test_the_cli_and_the_runner_write_the_same_layout(tmp_path, capsys):
    """`chameleon mission` is the runner: its document has the runner's keys."""
    assert cli_main.main(
        ["mission", "--scene", "flat", "--frames", "3", "--no-progress", "--out",
         str(tmp_path / "cli")]
    ) == 0  # fmt: skip
    capsys.readouterr()
    cli_doc = json.loads((tmp_path / "cli" / "mission.json").read_text())
    check(cli_doc)
    sim = _sim()
    doc = run_mission(
        sim_mission_rig(sim, "flat", 0, target={"start_world_m": [0, 0, 0], "speed_m_s": 0,
                                                "heading_deg": 0, "path_file": None}),
        MissionConfig(track_frames=3),
        tmp_path / "lib",
    )  # fmt: skip
    assert key_paths(cli_doc) == key_paths(doc)
