"""`chameleon perceive` and `chameleon learn-target` end to end through the entry point."""

import json
import math

from cli.main import main


def test_perceive_a_rendered_capture(tmp_path, capsys):
    cap = tmp_path / "cap"
    assert main(["render", "--scene", "sand", "--resolution", "320x240", "--out", str(cap)]) == 0
    assert main(["perceive", str(cap)]) == 0
    doc = json.loads((cap / "perception.json").read_text())
    truth = json.loads((cap / "capture.json").read_text())
    assert doc["schema"] == "chameleon.perception/1"
    for side in ("left", "right"):
        c, t = doc["cameras"][side], truth["cameras"][side]["target"]
        assert c["detected"] and 0 < c["confidence"] <= 1
        assert math.dist(c["center_px"], t["center_px"]) < 1.0
        for k in ("azimuth", "elevation"):
            assert abs(c["bearing_deg"][k] - t["bearing_deg"][k]) < 0.2
    assert set(doc["stereo"]) >= {"range_m", "position_robot_m"}
    assert "wrote" in capsys.readouterr().out


def test_perceive_names_a_missing_capture(tmp_path, capsys):
    assert main(["perceive", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert "nowhere" in err and "capture.json" in err
    assert not (tmp_path / "nowhere" / "perception.json").exists()


def test_learn_target_then_perceive_with_that_model(tmp_path):
    model = tmp_path / "model.json"
    assert main(["learn-target", "--views", "2", "--out", str(model)]) == 0
    assert json.loads(model.read_text())["schema"] == "chameleon.target_model/1"
    cap = tmp_path / "cap"
    assert main(["render", "--scene", "flat", "--resolution", "320x240", "--out", str(cap)]) == 0
    assert main(["perceive", str(cap), "--model", str(model)]) == 0
    doc = json.loads((cap / "perception.json").read_text())
    assert doc["cameras"]["left"]["detected"] and doc["model"] == str(model)
    assert main(["perceive", str(cap), "--model", str(tmp_path / "none.json")]) == 2


def test_packaged_model_is_what_learn_target_makes(tmp_path):
    """The shipped model must be re-learned when scenes or renderer change: this fails
    until `chameleon learn-target` is run and its output committed."""
    from perception.target_model import DEFAULT_MODEL_PATH

    out = tmp_path / "model.json"
    assert main(["learn-target", "--out", str(out)]) == 0
    assert out.read_bytes() == DEFAULT_MODEL_PATH.read_bytes()
