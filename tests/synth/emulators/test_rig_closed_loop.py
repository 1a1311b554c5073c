"""The mission closed loop through emulated devices, as a user runs it: `chameleon emulate
rig` as a process (Pelco-D heads and a RoboClaw base on ptys, two MJPEG cameras on
127.0.0.1), `chameleon mission --rig-config DIR/rig.toml --truth DIR` as another process
(the real drivers: bytes on a pty, JPEG frames over HTTP), the emulator stopped by SIGINT.

The check is against the emulator's truth: what the renderer drew at each served frame's
mid-exposure (true head angles, body pose, target), which the mission never sees. The
tolerances are the figures measured over the trials of benchmarks/bench_emulated_rig.py
with a margin, next to the ideal simulator's (below).
"""

from __future__ import annotations

import json
import os
import select
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.evaluation.mission_schema import check as check_schema
from tests.evaluation.mission_schema import key_paths

ROOT = Path(__file__).resolve().parents[3]

# Measured with benchmarks/bench_emulated_rig.py (Pelco-D at 9600 baud polled at 10 Hz,
# 320x240 JPEG 90, 10 tracked frames; 16 trials at 15 and 10 fps on 2 cores at load ~10;
# README "Hardware: the emulated robot"): the worst trial, then a margin of 2-3x. Tracking
# figures are medians over the tracked frames (a machine that stalls the loop spoils a few
# frames; one 15 fps trial in 16 lost the target's centre for most frames: its refined
# median 7.7 px, against 0.30-0.34 px for the others). The ideal simulator in brackets.
#: detection bearing, azimuth and elevation (deg): measured <= 0.23 [0.03]
TOL_BEARING_DEG = 0.5
#: body heading after alignment (deg): measured <= 0.79 [0.08]
TOL_BODY_DEG = 2.0
#: refined centre vs the true projection (px, median): 0.30-0.34, 7.7 once [0.40]
TOL_REFINED_PX = 10.0
#: each eye's optical axis vs the true direction to the target (deg, median): <= 0.81 [0.09]
TOL_GAZE_DEG = 2.5
#: the mission's world position of the target (m, median): <= 1.03 [0.003]; joint readings
#: held 0.12-0.17 s old at exposure while the heads follow the target (at 38400 baud and
#: 30 Hz polling: 0.04 s and 0.14 m rms)
TOL_WORLD_M = 2.5
#: the camera driver's frame stamp vs the true start of exposure (s, |median|): <= 0.033
TOL_STAMP_S = 0.1


def _median(rows: list[dict], key: str) -> float:
    """Median of a per-frame error over the tracked frames and both eyes."""
    return statistics.median(r[f"{s}_{key}"] for r in rows for s in ("left", "right")
                             if f"{s}_{key}" in r)  # fmt: skip


def _start(cmd: list[str], stderr_path: Path) -> subprocess.Popen:
    """The CLI as a process; stderr goes to a file (a pipe nobody reads could fill up)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with open(stderr_path, "w") as err:
        return subprocess.Popen(
            [sys.executable, "-m", "cli.main", *cmd],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=err,
            text=True,
        )


def _ready_line(proc: subprocess.Popen, timeout_s: float) -> dict:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        r, _, _ = select.select([proc.stdout], [], [], 0.5)
        if r:
            line = proc.stdout.readline()
            if line.startswith("{"):
                return json.loads(line)
            if not line and proc.poll() is not None:
                break
        if proc.poll() is not None:
            break
    proc.kill()
    proc.wait(timeout=10)
    pytest.fail(f"emulate rig gave no ready line within {timeout_s:g} s (see its stderr)")


#: whole closed-loop runs tried before the test fails. The loop is bound to the wall clock
#: on 2 cores shared by the emulator's renderer, its MJPEG servers and the mission: a run
#: starved of the CPU loses the target's centre for most frames (measured: about 1 run in
#: 5 in a full suite at load 4, refined median 16-23 px; alone, 0 in 3). A regression
#: fails every attempt; each attempt's failure is reported.
ATTEMPTS = 3


@pytest.mark.slow
def test_mission_finds_and_tracks_through_emulated_devices(tmp_path):
    failures = []
    for attempt in range(ATTEMPTS):
        try:
            _closed_loop_run(tmp_path / f"try{attempt}")
            return
        except AssertionError as exc:
            failures.append(f"attempt {attempt + 1}: {exc}"[:1500])
    pytest.fail("every closed-loop run failed:\n" + "\n".join(failures))


def _closed_loop_run(tmp_path: Path) -> None:
    tmp_path.mkdir(parents=True)
    emu_dir = tmp_path / "emu"
    emu_err = tmp_path / "emulator.stderr"
    emu = _start(["emulate", "rig", "--scene", "sand", "--seed", "0", "--dir", str(emu_dir),
                  "--fps", "10"], emu_err)  # fmt: skip
    try:
        ready = _ready_line(emu, timeout_s=120)
        assert ready["ready"] is True
        rig_toml = Path(ready["rig_config"])
        assert rig_toml == emu_dir / "rig.toml" and rig_toml.is_file()
        assert all(u.startswith("http://127.0.0.1:") for u in ready["cameras"].values())
        out = tmp_path / "mission"
        m = subprocess.run(
            [sys.executable, "-m", "cli.main", "mission", "--rig-config", str(rig_toml),
             "--truth", str(emu_dir), "--frames", "10", "--out", str(out)],
            cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)),
            capture_output=True, text=True, timeout=240,
        )  # fmt: skip
    finally:
        emu.send_signal(signal.SIGINT)
        try:
            rc = emu.wait(timeout=30)
        except subprocess.TimeoutExpired:
            emu.kill()
            rc = emu.wait()
    assert m.returncode == 0, m.stdout[-3000:] + m.stderr[-3000:]
    assert rc == 0, emu_err.read_text()[-3000:]
    doc = json.loads((out / "mission.json").read_text())
    check_schema(doc)
    # the job done; on a loaded machine graded degraded (measured: 5 of 10 frames
    # predicted, not measured, on main too, whose hardware document said "success")
    assert doc["mission"]["success"], doc["message"]
    assert doc["outcome"] in ("success", "degraded"), doc["degraded_reasons"]
    assert doc["rig"]["kind"] == "hardware" and doc["rig"]["realism"] == "emulated devices"
    # times run from the mission's start, not the machine's monotonic clock
    assert doc["rig"]["clock_origin_s"] > 0
    assert 0 <= doc["mission"]["phases"][0]["start_s"] < 1.0
    ev = doc["evaluation"]
    assert ev["truth"] == doc["truth"]["source"] == "emulator"

    # every frame the mission used is matched to a served frame, stamps agree
    for side, match in doc["truth"]["match"].items():
        assert match["matched"] == match["frames"] > 0, (side, match)
        # the driver stamps at grab time: a grab thread starved of the CPU stamps late
        # (measured: up to 5 of 21 frames off the median by more than half a period)
        assert match["within_half_period"] >= 0.5 * match["frames"], (side, match)
        assert abs(match["stamp_error_s"]["median"]) < TOL_STAMP_S, (side, match)

    det = ev["detection"]["bearing_error_deg"]
    assert abs(det["azimuth"]) < TOL_BEARING_DEG and abs(det["elevation"]) < TOL_BEARING_DEG
    assert abs(ev["alignment"]["body_error_deg"]) < TOL_BODY_DEG
    tr = ev["tracking"]
    assert tr["frames"] == 10
    rows = tr["per_frame"]
    assert _median(rows, "refined_px") < TOL_REFINED_PX, tr["refined_px"]
    assert _median(rows, "gaze_deg") < TOL_GAZE_DEG, tr["gaze_deg"]
    assert statistics.median(r["world_m"] for r in rows) < TOL_WORLD_M, tr["world_m"]
    # the emulator recorded the truth of every frame it served, and the head commands
    served = (emu_dir / "truth" / "left.jsonl").read_text().splitlines()
    assert len(served) >= doc["rig"]["frames"]["left"]
    assert (emu_dir / "truth" / "commands.jsonl").read_text().strip()


def _emulated_missions(tmp_path: Path, missions: list[list[str]]) -> list[tuple]:
    """`chameleon emulate rig` (sand, seed 0, 10 fps) as a process and each mission of
    `missions` (extra argv) against it in turn: [(CompletedProcess, mission.json)]."""
    emu_dir = tmp_path / "emu"
    emu = _start(["emulate", "rig", "--scene", "sand", "--seed", "0", "--dir", str(emu_dir),
                  "--fps", "10"], tmp_path / "emulator.stderr")  # fmt: skip
    done = []
    try:
        ready = _ready_line(emu, timeout_s=120)
        for k, argv in enumerate(missions):
            out = tmp_path / f"mission{k}"
            # an entry starting "experiment" runs `experiment search` on the rig instead
            cmd, name = (["mission", "--no-progress"], "mission.json")
            if argv[:1] == ["experiment"]:
                cmd, name, argv = (["experiment", "search"], "experiment.json", argv[1:])
            m = subprocess.run(
                [sys.executable, "-m", "cli.main", *cmd, "--rig-config",
                 ready["rig_config"], "--out", str(out), *argv],
                cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT)),
                capture_output=True, text=True, timeout=300,
            )  # fmt: skip
            path = out / name
            assert path.is_file(), m.stdout[-3000:] + m.stderr[-3000:]
            done.append((m, json.loads(path.read_text())))
    finally:
        emu.send_signal(signal.SIGINT)
        try:
            emu.wait(timeout=30)
        except subprocess.TimeoutExpired:
            emu.kill()
            emu.wait()
    return done


@pytest.mark.slow
def test_mission_flags_act_on_the_hardware_rig(tmp_path, capsys):
    """Through the emulated devices: --search synchronous searches with synchronous eyes,
    --fail-eye left@0 blackens the left camera's frames (the left eye fails and takes no
    part after), the same mission.json keys as the simulator's; without --truth the
    mission is not scored, and the document says so; --record records the rig."""
    from cli.main import main

    (scored, a), (unscored, b), (_, exp) = _emulated_missions(
        tmp_path,
        [
            ["--truth", str(tmp_path / "emu"), "--search", "synchronous", "--fail-eye",
             "left@0", "--frames", "5", "--search-budget-s", "30"],
            ["--frames", "1", "--search-budget-s", "2", "--shift-budget-m", "0", "--record"],
            ["experiment", "--truth", str(tmp_path / "emu"), "--trials", "1", "--modes",
             "negative", "--budget-s", "30"],
        ],
    )  # fmt: skip
    # the search experiment runs on the rig config too, scored against the emulator
    from tests.docs.schema_check import validator

    validator("experiment").validate(exp)
    (row,) = exp["rows"]
    assert exp["scenes"] == ["rig"] and exp["rig"]["truth"]["source"] == "emulator"
    assert row["mode"] == "negative" and row["detected"], row
    assert 0 < row["time_to_detect_s"] < 30  # from the trial's start, not the machine's clock
    assert row["bearing_error_deg"] is not None and row["bearing_error_deg"] < TOL_BEARING_DEG
    for doc in (a, b):
        check_schema(doc)
    m = a["mission"]
    assert a["config"]["search_mode"] == m["search_mode"] == "synchronous"
    assert m["searches"] and all(s["mode"] == "synchronous" for s in m["searches"])
    assert a["config"]["fail_eye"] == {"camera": "left", "from_s": 0.0}
    failed = [e for e in m["events"] if e["kind"] == "eye_failed"]
    assert failed and "left" in failed[0]["message"], m["events"]
    t_fail = failed[0]["stamp_s"]
    assert all(d["camera"] == "right" for d in m["scan_detections"] if d["stamp_s"] > t_fail)
    assert all("left" not in t["center_px"] for t in m["track"])
    if m["alignment"] is not None:
        assert set(m["alignment"]["check_seq"]) == {"right"}
        assert a["evaluation"]["alignment"]["camera"] == "right"
    assert a["evaluation"]["truth"] == "emulator"
    # the emulated rig's document has the simulator's keys
    assert main(["mission", "--scene", "sand", "--frames", "3", "--no-progress",
                 "--out", str(tmp_path / "sim")]) == 0  # fmt: skip
    capsys.readouterr()
    sim = json.loads((tmp_path / "sim" / "mission.json").read_text())
    assert key_paths(a, 1) == key_paths(sim, 1)
    # no truth: nothing scored, nothing invented
    assert b["truth"] is None and b["rig"]["realism"] == "hardware"
    assert b["evaluation"]["truth"] is None and set(b["evaluation"]) == {"truth", "message"}
    assert "no truth" in unscored.stdout
    assert key_paths(b, 0) == key_paths(sim, 0)
    # --record records the hardware rig too: every capture the mission took, replayable
    from synth.replay import ReplayRig

    rec = tmp_path / "mission1" / "frames"
    index = json.loads((rec / "recording.json").read_text())
    assert index["rig_config"] == str((tmp_path / "emu" / "rig.toml").resolve())
    captured = sum(s["images"] for s in b["mission"]["searches"])
    assert captured > 0 and len(ReplayRig(rec)) >= captured / 2


def _cli(capsys, *argv) -> tuple[int, str]:
    from cli.main import main

    rc = main(list(argv))
    return rc, capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "msg"),
    [
        (["--wire-baud", "1234"], "--wire-baud must be a standard rate"),
        (["--poll-hz", "0"], "--poll-hz must be in"),
        (["--jpeg-quality", "0"], "--jpeg-quality must be 1..100"),
        (["--target-xyz", "1"], "--target-xyz takes two or three"),
        (["--fps", "1000"], "--fps must be 0.5..120"),
        (["--scene", "moon"], "moon"),
    ],
)
def test_emulate_rig_bad_input_exits_2(capsys, tmp_path, argv, msg):
    rc, err = _cli(capsys, "emulate", "rig", "--dir", str(tmp_path / "d"), *argv)
    assert rc == 2 and msg in err
    assert not (tmp_path / "d" / "rig.toml").exists()


def test_mission_rig_config_bad_input(capsys, tmp_path):
    rc, err = _cli(capsys, "mission", "--rig-config", str(tmp_path / "none.toml"))
    assert rc == 2 and "none.toml: no such file" in err
    rc, err = _cli(capsys, "mission", "--truth", str(tmp_path), "--out", str(tmp_path / "o"))
    assert rc == 2 and "give --rig-config too" in err
    cfg = tmp_path / "rig.toml"
    cfg.write_text('[heads.left]\nbus = "ptz"\nmodel = "pelco-d"\n')
    rc, err = _cli(capsys, "mission", "--rig-config", str(cfg), "--truth", str(tmp_path))
    assert rc == 2 and "no emulator.json" in err
    rc, err = _cli(capsys, "mission", "--rig-config", str(cfg))
    assert rc == 2 and "buses" in err  # names the missing [buses.ptz] table
    cfg.write_text(
        '[buses.ptz]\nport = "/dev/nonexistent-rigemu"\n'
        '[heads.left]\nbus = "ptz"\nmodel = "pelco-d"\n'
        '[heads.right]\nbus = "ptz"\nmodel = "pelco-d"\naddress = 2\n'
    )
    # a port that is not there is a device that failed (exit 1), named with its port
    rc, err = _cli(capsys, "mission", "--rig-config", str(cfg), "--out", str(tmp_path / "o"))
    assert rc == 1 and "bus ptz" in err and "/dev/nonexistent-rigemu" in err
    assert not (tmp_path / "o").exists()


def test_emulate_rig_keeps_an_earlier_truth(capsys, tmp_path):
    (tmp_path / "d" / "truth").mkdir(parents=True)
    earlier = tmp_path / "d" / "truth" / "left.jsonl"
    earlier.write_text('{"index": 0}\n')
    rc, err = _cli(capsys, "emulate", "rig", "--dir", str(tmp_path / "d"))
    assert rc == 2 and "already holds" in err
    assert earlier.read_text() == '{"index": 0}\n'


@pytest.mark.slow
@pytest.mark.parametrize("ptz", ["pelco-d", "visca-ip"])
def test_rig_toml_drives_the_emulated_devices(tmp_path, ptz):
    """rig.toml opened by hw.hardware_rig's own loader and drivers moves the emulated heads,
    the neck and the body as commanded (signs and units through the calibrations): checked
    against the emulator's device state, not through the drivers' readings alone."""
    import math

    from hw.hardware_rig import load_rig_config, open_devices
    from synth.emulators.rig import EmulatedRig

    with EmulatedRig(tmp_path / "emu", ptz=ptz, fps=5) as emu:
        devs = open_devices(load_rig_config(tmp_path / "emu" / "rig.toml"), cameras=False)
        try:
            devs.heads["left"].command_position(math.radians(12.0), math.radians(-7.0))
            devs.heads["left"].command_focal(14.0)
            devs.heads["right"].command_position(math.radians(-20.0), math.radians(5.0))
            devs.neck.command_position(math.radians(-15.0), 0.0)
            t0 = time.monotonic()
            while time.monotonic() - t0 < 1.2:  # turn left on the spot, within the watchdog
                devs.base.drive(0.0, math.radians(30.0))
                time.sleep(0.1)
            devs.base.drive(0.0, 0.0)
            time.sleep(0.6)  # every head has arrived (the neck's 15 deg take ~0.5 s)
            j = emu.head_axes.joints_at(time.monotonic())
            # Pelco-D counts 0.01 deg, VISCA 1/14.4 deg; the zoom table 65535 or 16384 counts
            q = math.radians(0.01 if ptz == "pelco-d" else 1 / 14.4)
            assert abs(j.left_pan_rad - math.radians(12.0)) <= q
            assert abs(j.left_tilt_rad - math.radians(-7.0)) <= q
            assert abs(j.right_pan_rad - math.radians(-20.0)) <= q
            assert abs(j.right_tilt_rad - math.radians(5.0)) <= q
            assert abs(j.neck_pan_rad - math.radians(-15.0)) <= q
            assert abs(j.left_focal_mm - 14.0) < 0.01
            r = devs.heads["left"].read_position()
            assert abs(r.pan_rad - j.left_pan_rad) <= q and abs(r.focal_mm - 14.0) < 0.01
            # 30 deg/s for 1.2 s, plus or minus a drive's round trip on the line: the body
            # turned left by about 36 deg, as the encoders say
            yaw = math.degrees(emu.body.yaw)
            odo = math.degrees(devs.base.read_odometry().yaw_rad)
            assert 25.0 < yaw < 45.0
            assert abs(odo - yaw) < 0.5
        finally:
            devs.close()


@pytest.mark.slow
def test_a_head_that_stops_answering_stops_the_mission_safely(tmp_path, capsys):
    """Mid-mission the emulated left head goes silent (an RS-485 line cut): the mission ends
    as failed naming left_head, exit 1, and the base and the other heads were stopped."""
    import threading

    from cli.main import main
    from synth.emulators.rig import EmulatedRig

    with EmulatedRig(tmp_path / "emu", fps=10) as emu:
        bus = emu.head_emulators[0]
        muted = threading.Event()

        def cut_the_line():
            end = time.monotonic() + 60
            while emu.frames_served["left"] < 20 and time.monotonic() < end:
                time.sleep(0.05)  # ~2 s into the mission: the search is under way
            bus.faults.muted.add(1)  # address 1: the left head
            muted.set()

        threading.Thread(target=cut_the_line, daemon=True).start()
        out = tmp_path / "mission"
        rc = main(
            ["mission", "--rig-config", str(tmp_path / "emu" / "rig.toml"),
             "--truth", str(tmp_path / "emu"), "--frames", "10", "--out", str(out)]
        )  # fmt: skip
        assert muted.is_set()
        err_out = capsys.readouterr()
        assert rc == 1, err_out
        doc = json.loads((out / "mission.json").read_text())
        assert doc["outcome"] == "failed"
        assert doc["error"]["device"] == "left_head", doc["error"]
        assert "left_head" in doc["message"]
        # the safe stop reached the devices that still answer: no wheel turns, the right
        # head and the neck are at rest
        assert emu.base.controller.speeds == [0, 0]
        for role in ("right", "neck"):
            assert all(emu.heads[role].arrived(a) for a in ("pan", "tilt", "zoom")), role
