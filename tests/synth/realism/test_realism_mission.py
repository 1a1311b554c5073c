"""The default mission under the CLI's default, realistic, profile still succeeds on both
scenes and reports its evaluation under the profile's name."""

import json

import pytest

from cli.main import main


@pytest.mark.parametrize("scene", ["sand", "flat"])
def test_default_mission_succeeds_under_realistic(scene, tmp_path, capsys):
    assert main(["mission", "--scene", scene, "--frames", "30", "--out", str(tmp_path)]) == 0
    d = json.loads((tmp_path / "mission.json").read_text())
    ev = d["evaluation"]
    assert d["mission"]["success"] and d["rig"]["realism"] == "realistic"
    t = ev["tracking"]
    for k in ("filter_px", "refined_px", "gaze_deg", "world_m"):
        assert set(t[k]) >= {"rms", "max"} and t[k]["rms"] > 0
    # the rig's errors show against the ideal rig's (README: 0.003 m, 0.05 deg)
    assert t["world_m"]["rms"] > 0.02 and t["gaze_deg"]["rms"] > 0.1
