"""`chameleon mission`, in-process through cli.main.main, against ground truth."""

from __future__ import annotations

import json

import numpy as np
import pytest

import cli.main as cli_main
from tests.evaluation.mission_schema import check as check_schema


def _run(capsys, *argv):
    rc = cli_main.main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_default_mission_on_the_sand_scene(capsys, tmp_path):
    # the ideal rig's figures (the CLI's default profile is realistic)
    rc, out, _ = _run(
        capsys, "mission", "--frames", "40", "--realism", "ideal", "--out", str(tmp_path)
    )
    assert rc == 0, out
    for phase in ("SEARCH", "ALIGN", "ZOOM", "TRACK"):
        assert phase in out
    # one verdict line
    assert [ln for ln in out.splitlines() if ln.startswith(("outcome:", "result:"))] == [
        "outcome: success (tracked 40 frames)"
    ]
    assert '"rig_per_wall"' in out
    d = json.loads((tmp_path / "mission.json").read_text())
    check_schema(d)
    assert d["schema"] == "chameleon.mission/2" and d["rig"]["scene"] == "sand"
    assert d["rig"]["kind"] == "simulator" and d["truth"] == {"source": "simulator"}
    m, ev = d["mission"], d["evaluation"]
    assert m["success"] and [p["phase"] for p in m["phases"]] == [
        "SEARCH",
        "ALIGN",
        "ZOOM",
        "TRACK",
    ]
    assert len(m["track"]) == 40
    e = ev["detection"]["bearing_error_deg"]
    assert abs(e["azimuth"]) < 0.3 and abs(e["elevation"]) < 0.3
    assert abs(ev["alignment"]["body_error_deg"]) < 1.0
    assert d["rig"]["realism"] == "ideal" and d["outcome"] == "success" and d["error"] is None
    t = ev["tracking"]
    assert t["refined_px"]["rms"] < 3.0 and t["refined_px"]["max"] < 5.0
    assert len(ev["tracking"]["per_frame"]) == 40
    b = d["benchmark"]
    assert b["rig_s"] > 0 and b["wall_s"] > 0
    assert d["target"]["speed_m_s"] == 0.15


def test_flat_target_on_the_right_with_recording(capsys, tmp_path):
    rc, out, _ = _run(
        capsys,
        "mission",
        "--scene",
        "flat",
        "--target-xyz",
        "3,-3.5,0",
        "--frames",
        "15",
        "--no-follow",
        "--record",
        "--out",
        str(tmp_path),
    )
    assert rc == 0, out
    d = json.loads((tmp_path / "mission.json").read_text())
    assert d["mission"]["detection"]["camera"] == "right"
    assert d["mission"]["alignment"]["gamma_deg"] > 35.0
    assert all(t["drive"]["forward_m_s"] == 0.0 for t in d["mission"]["track"])
    rec = json.loads((tmp_path / "frames" / "recording.json").read_text())
    assert rec["schema"] == "chameleon.recording/1" and len(rec["captures"]) >= 15
    assert len(list((tmp_path / "frames").glob("0*"))) == len(rec["captures"])
    from synth.replay import ReplayRig

    replay = ReplayRig(tmp_path / "frames")
    frames = replay.capture()
    assert frames["left"].image.shape == (240, 320, 3)


def test_a_side_target_is_found_by_the_second_scan(capsys, tmp_path):
    # a 60 deg ROI ahead, then the rest of the circle: a target 90 deg to the left is found
    rc, out, _ = _run(
        capsys,
        "mission",
        "--scene",
        "flat",
        "--target-xyz",
        "0.5,6,0",
        "--roi-deg",
        "60",
        "--target-speed-m-s",
        "0",
        "--frames",
        "5",
        "--no-progress",
        "--realism",
        "ideal",  # the ideal rig's geometry (the CLI default is realistic)
        "--out",
        str(tmp_path / "side"),
    )
    assert rc == 0, out
    d = json.loads((tmp_path / "side" / "mission.json").read_text())
    assert [s["found"] for s in d["mission"]["searches"]] == [False, True]
    # 90 deg left of the start heading is 90 deg right after the 180 deg turn
    assert 80.0 < d["mission"]["detection"]["bearing_deg"]["azimuth"] < 100.0


@pytest.mark.slow
def test_scene_without_target_searches_60_s_and_exits_1(capsys, tmp_path):
    from synth.scene import SCENES_DIR

    text = (SCENES_DIR / "flat.toml").read_text()
    start = text.index("[target]")
    end = text.index("[[objects]]", start)
    scene = tmp_path / "empty.toml"
    scene.write_text(text[:start] + text[end:])
    rc, out, err = _run(
        capsys, "mission", "--scene", str(scene), "--frames", "5", "--out", str(tmp_path / "m")
    )
    assert rc == 1
    assert "outcome: no target found" in out and "the scene has no target" in out
    d = json.loads((tmp_path / "m" / "mission.json").read_text())
    check_schema(d)
    m = d["mission"]
    assert d["target"] is None and m["outcome"] == "no target found"
    assert m["detection"] is None and m["scan_detections"] == []  # no false lock
    assert d["evaluation"]["false_detections"] == 0
    assert 60.0 <= d["benchmark"]["rig_s"] <= 75.0  # stops at the first check past 60 s
    assert m["vantages"] and sum(v["distance_m"] for v in m["vantages"]) <= 8.0 + 1e-6
    assert {p["phase"] for p in m["phases"]} == {"SEARCH", "SHIFT"}
    # a progress line at most every second of wall time: rig time, phase, rate
    lines = [ln for ln in err.splitlines() if ln.startswith("mission: rig")]
    assert lines and all(("SEARCH" in ln or "SHIFT" in ln) and "rig s/wall s" in ln for ln in lines)
    assert (tmp_path / "m" / "report.html").is_file()
    assert (tmp_path / "m" / "telemetry.csv").is_file()


def test_fixed_mode_and_a_failing_eye(capsys, tmp_path):
    rc, out, _ = _run(
        capsys,
        "mission",
        "--scene",
        "flat",
        "--search",
        "fixed",
        "--fail-eye",
        "right@4.0",
        "--frames",
        "20",
        "--no-progress",
        "--out",
        str(tmp_path),
    )
    assert rc == 0, out
    d = json.loads((tmp_path / "mission.json").read_text())
    check_schema(d)
    m = d["mission"]
    assert d["config"]["search_mode"] == m["search_mode"] == "fixed"
    assert d["config"]["fail_eye"] == {"camera": "right", "from_s": 4.0}
    s0 = m["searches"][0]
    assert s0["neck_travel_deg"] == 0.0 and s0["body_rotations"] >= 2
    assert m["outcome"] == "degraded" and any(
        "right eye failed" in r for r in m["degraded_reasons"]
    )
    assert any(e["kind"] == "eye_failed" for e in m["events"])
    late = [t for t in m["track"] if t["stamp_s"] > 4.2]
    assert late and all("right" not in t["center_px"] for t in late)
    assert all("left" in t["center_px"] or t["predicted"] for t in late)


@pytest.mark.parametrize(
    ("argv", "msg"),
    [
        (["--frames", "0"], "--frames must be >= 1"),
        (["--target-xyz", "1"], "--target-xyz takes two or three"),
        (["--target-speed-m-s", "9"], "--target-speed-m-s must be in"),
        (["--scene", "moon"], "moon"),
        (["--roi-deg", "5"], "--roi-deg must be WIDTHxHEIGHT"),
        (["--roi-deg", "160xfoo"], "--roi-deg takes WIDTH"),
        (["--search", "spiral"], "invalid choice"),
        (["--fail-eye", "middle@3"], "--fail-eye takes SIDE@SECONDS"),
        (["--search-budget-s", "0"], "--search-budget-s must be in"),
        (["--target-path", "/nonexistent/p.json"], "does not exist"),
    ],
)
def test_bad_input_exits_2(capsys, tmp_path, argv, msg):
    rc, _, err = _run(capsys, "mission", *argv, "--out", str(tmp_path / "x"))
    assert rc == 2 and msg in err
    assert not (tmp_path / "x").exists()


def test_unplannable_roi_with_record_writes_nothing(tmp_path, capsys):
    rig = tmp_path / "rig.toml"
    rig.write_text("[limits.neck_pan_deg]\nmin = -10\nmax = 10\n")
    out = tmp_path / "m"
    code = cli_main.main(
        ["mission", "--rig", str(rig), "--roi-deg", "300x24", "--record", "--out", str(out)]
    )
    assert code == 2
    assert "uncovered" in capsys.readouterr().err
    assert not out.exists()


def test_a_failing_device_stops_the_mission_safely(capsys, tmp_path, monkeypatch):
    """Fault injection on the simulator's side: the left camera stops delivering frames
    after 40 of them (mid-mission); the mission stops the rig, names the device, exits 1."""
    import cli.mission_cmd as mission_cmd
    from hw.errors import DeviceTimeout
    from synth.sim_rig import SimRig

    class DeadCameraSim(SimRig):
        """A test instrument: a SimRig whose left camera dies after `after` frames."""

        after = 40

        def frame(self, camera, timeout_s=1.0):
            if camera == "left" and self.frames_returned()["left"] >= self.after:
                self.wait(timeout_s)
                raise DeviceTimeout("left_camera", f"no frame within {timeout_s:g} s")
            return super().frame(camera, timeout_s)

    sims = []

    def make(args, spec, compiled, **options):
        sims.append(
            DeadCameraSim(resolution=args.resolution, seed=args.seed, spec=spec, compiled=compiled)
        )
        return sims[-1]

    monkeypatch.setattr(mission_cmd, "make_sim_rig", make)
    rc, out, _ = _run(capsys, "mission", "--frames", "40", "--out", str(tmp_path))
    assert rc == 1
    assert "safe stop: device left_camera failed" in out
    d = json.loads((tmp_path / "mission.json").read_text())
    check_schema(d)
    assert d["outcome"] == "failed"
    assert d["error"] == {"device": "left_camera", "message": "no frame within 1 s"}
    assert "left_camera" in d["message"] and d["mission"]["success"] is False
    # it failed while tracking (the body following the target), after the other phases
    assert [p["phase"] for p in d["mission"]["phases"]] == ["SEARCH", "ALIGN", "ZOOM"]
    assert 0 < len(d["mission"]["track"]) < 40 and d["evaluation"]["tracking"]["frames"] > 0
    # the rig was stopped: the body does not move and every joint is at rest
    sim = sims[-1]
    assert sim.body.v == 0.0 and sim.body.w == 0.0
    x = sim.pose()[:2, 3].copy()
    sim.wait(1.0)
    np.testing.assert_array_equal(sim.pose()[:2, 3], x)
    assert all(sim.joints.velocity(j, sim.now_s()) == 0.0 for j in sim.joints.axes)


def test_target_path_file_moves_the_target(capsys, tmp_path):
    path = tmp_path / "path.json"
    # rests at (4, 0.5) while the robot finds it, then walks left at 0.4 m/s, then stops
    path.write_text(json.dumps({"waypoints": [[0, 4.0, 0.5], [5, 4.0, 0.5], [8, 4.0, 1.7]]}))
    rc, out, _ = _run(
        capsys,
        "mission",
        "--scene",
        "flat",
        "--target-path",
        str(path),
        "--frames",
        "150",
        "--no-progress",
        "--realism",
        "ideal",  # the ideal rig's 0.1 m (the CLI default is realistic)
        "--out",
        str(tmp_path / "m"),
    )
    assert rc == 0, out
    d = json.loads((tmp_path / "m" / "mission.json").read_text())
    assert d["target"]["path_file"] == str(path)
    assert d["target"]["start_world_m"][:2] == [4.0, 0.5]
    tr = d["mission"]["track"]
    # the tracked world position follows the path: y grows while it walks, then holds
    t_end = [t for t in tr if t["stamp_s"] > 8.2]
    assert t_end and all(abs(t["position_world_m"][1] - 1.7) < 0.1 for t in t_end)
    assert d["evaluation"]["tracking"]["world_m"]["max"] < 0.2


#: the realistic default mission's body heading error after alignment: measured
#: -0.28 / -0.36 deg (sand / flat, seed 0) and at most 0.37 deg over seeds 0-3 (the heading
#: from the gyro-fused pose estimate); the bound allows about 2x the largest, and sits
#: near what the budget predicts (the 0.5 deg alignment tolerance plus the check look's
#: bearing error, `chameleon budget` all sources: 0.20 deg max)
REALISTIC_BODY_TOL_DEG = 0.75
#: frames predicted rather than measured: measured 0 of 90 on both scenes (seed 0); the
#: mission grades itself degraded beyond 10 %
REALISTIC_PREDICTED_MAX = 5


@pytest.mark.slow
@pytest.mark.parametrize("scene", ["sand", "flat"])
def test_realistic_default_mission_succeeds_aligned(capsys, tmp_path, scene):
    # the CLI's default profile is realistic: joint-reading latency and quantisation, slip
    # and acceleration limits of the base, calibration errors, motion blur, sensor noise
    rc, out, _ = _run(capsys, "mission", "--scene", scene, "--no-progress", "--out", str(tmp_path))
    d = json.loads((tmp_path / "mission.json").read_text())
    check_schema(d)
    ev = d["evaluation"]
    assert d["rig"]["realism"] == "realistic"
    assert rc == 0 and d["outcome"] == "success", (d["outcome"], d["mission"]["degraded_reasons"])
    assert abs(ev["alignment"]["body_error_deg"]) < REALISTIC_BODY_TOL_DEG
    track = d["mission"]["track"]
    assert len(track) == 90
    assert sum(r["predicted"] for r in track) <= REALISTIC_PREDICTED_MAX
    # within `chameleon budget`'s all-sources figures (sand, 10 trials): bearing at most
    # 0.198 deg (the mission measured up to 0.212 on flat, seed 2; 0.25 allows ~20 %),
    # refined centre rms 4.02 px / max 7.48 px, world position max 0.574 m (the mission:
    # 0.475 m on sand, 0.258 m on flat at seed 0; at most 0.49 m over seeds 0-3)
    b = ev["detection"]["bearing_error_deg"]
    assert abs(b["azimuth"]) <= 0.25 and abs(b["elevation"]) <= 0.25
    t = ev["tracking"]
    assert t["refined_px"]["rms"] <= 4.02 and t["refined_px"]["max"] <= 7.48
    assert t["world_m"]["max"] <= 0.574


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["--scene", "flat"], "--scene"),
        (["--target-xyz", "3,1,0"], "--target-xyz"),
        (["--target-speed-m-s", "0.3"], "--target-speed-m-s"),
        (["--target-heading-deg", "0"], "--target-heading-deg"),
        (["--realism", "ideal"], "--realism"),
        (["--resolution", "640x480"], "--resolution"),
        (["--seed", "3"], "--seed"),
    ],
)
def test_simulator_only_flags_are_refused_on_a_hardware_rig(capsys, tmp_path, argv, flag):
    # refused before any device is opened (the config need not exist) and before writing
    rc, _, err = _run(
        capsys, "mission", "--rig-config", str(tmp_path / "rig.toml"), *argv,
        "--out", str(tmp_path / "o"),
    )  # fmt: skip
    assert rc == 2 and f"{flag} acts on the simulator only" in err, err
    assert not (tmp_path / "o").exists()
