"""`chameleon mission` on a scene file without a [target] table: the scene has no target
(synth.scene), so the mission searches its whole budget and ends "not found", no lock."""

from __future__ import annotations

import json

import cli.main as cli_main
from synth.scene import SCENES_DIR


def _scene_without_target(tmp_path):
    text = (SCENES_DIR / "flat.toml").read_text()
    start = text.index("[target]")
    end = text.index("[[objects]]", start)
    scene = tmp_path / "empty.toml"
    scene.write_text(text[:start] + text[end:])
    return scene


def test_mission_on_a_scene_without_target_searches_its_budget_and_finds_nothing(capsys, tmp_path):
    scene = _scene_without_target(tmp_path)
    out_dir = tmp_path / "m"
    rc = cli_main.main(
        ["mission", "--scene", str(scene), "--search-budget-s", "6", "--frames", "5"]
        + ["--realism", "ideal", "--no-progress", "--record", "--out", str(out_dir)]
    )
    out = capsys.readouterr().out
    assert rc == 1, out
    assert "outcome: no target found" in out and "the scene has no target" in out
    d = json.loads((out_dir / "mission.json").read_text())
    m = d["mission"]
    assert d["target"] is None and m["outcome"] == "no target found"
    assert m["detection"] is None and m["scan_detections"] == [] and m["track"] == []
    assert d["evaluation"]["false_detections"] == 0
    assert 6.0 <= d["benchmark"]["rig_s"] <= 6.0 + 15.0  # stops at the first check past 6 s
    # the recorded truth: no target, in every frame, and no position for it
    from synth.replay import ReplayRig

    replay = ReplayRig(out_dir / "frames")
    assert len(replay) > 0
    cap = json.loads((out_dir / "frames" / "000000" / "capture.json").read_text())
    assert cap["target"] is None
    for c in cap["cameras"].values():
        assert c["target"]["present"] is False and c["target"]["bearing_deg"] is None
    f = replay.frame("left")
    t = replay.truth(f)
    assert not t.target.present and not t.target.visible and t.target_position_world_m is None


def test_target_xyz_on_a_scene_without_target_is_refused(capsys, tmp_path):
    scene = _scene_without_target(tmp_path)
    rc = cli_main.main(
        ["mission", "--scene", str(scene), "--target-xyz", "4,0,0.15", "--out", str(tmp_path)]
    )
    assert rc == 2
    assert "has no [target]" in capsys.readouterr().err


def test_other_commands_refuse_a_scene_without_target_in_one_line(capsys, tmp_path):
    scene = _scene_without_target(tmp_path)
    rc = cli_main.main(["render", "--scene", str(scene), "--out", str(tmp_path / "r")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "target is missing" in err and "chameleon mission" in err and len(err.splitlines()) == 1
