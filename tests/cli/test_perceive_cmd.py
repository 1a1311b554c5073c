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
        # one eye's range from the packaged model's known target size: measured -1.8 / -1.4 %;
        # 10 % is about the p90 of the mono range test's worst (6 %) with margin
        assert c["range_source"] == "known size"
        assert abs(c["range_mono_m"] - t["range_m"]) < 0.1 * t["range_m"]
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


def test_learn_target_records_the_targets_size(tmp_path, capsys):
    """The scenes' ball (0.30 m across) is the size recorded; --diameter-m states another
    size without changing the width bias, which each example measures against its own
    ball."""
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    argv = ["learn-target", "--views", "3", "--scenes", "flat"]
    assert main([*argv, "--out", str(a)]) == 0
    assert "target diameter 0.3 m (the examples' target)" in capsys.readouterr().out
    assert main([*argv, "--diameter-m", "0.5", "--out", str(b)]) == 0
    assert "target diameter 0.5 m (--diameter-m)" in capsys.readouterr().out
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    assert da["diameter_m"] == 0.3 and db["diameter_m"] == 0.5
    # the detections' regions fall short of the true angular diameter by about a pixel
    # (measured +1.34 px with the defaults' 48 images; rim pixels mix with the ground)
    assert 0.3 < da["width_bias_px"] < 2.5
    assert db["width_bias_px"] == da["width_bias_px"]
    assert main([*argv, "--diameter-m", "0", "--out", str(b)]) == 2


def test_learn_target_records_no_size_for_mixed_targets():
    import argparse

    from cli.learn_target_cmd import Examples, _diameter

    args = argparse.Namespace(diameter_m=None)
    for targets, why in [
        ([("sphere", 0.3), ("sphere", 0.45)], "0.3-0.45 m across"),
        ([("sphere", 0.3), ("box", 0.3)], "not all balls"),
        ([("sphere", 0.3), None], "do not say"),
    ]:
        d, msg = _diameter(args, Examples(targets=targets))
        assert d is None and why in msg
    assert _diameter(args, Examples(targets=[("sphere", 0.3)] * 2)) == (0.3, "the examples' target")


def test_learn_target_takes_roundness_from_the_recorded_shapes():
    """A set of balls, boxes and cylinders is not a round target, whatever the median
    silhouette looks like (learned from such a set, the silhouettes said round); without
    a recorded shape for every example the silhouettes decide."""
    from cli.learn_target_cmd import Examples, _round

    mixed = Examples(targets=[("sphere", 0.3), ("box", 0.3), ("cylinder", 0.2)])
    why = "not round (the examples' targets are box/cylinder/sphere)"
    assert _round(mixed, True) == (False, why)
    assert _round(Examples(targets=[("sphere", 0.3), ("sphere", 0.4)]), False)[0] is True
    for silhouettes in (True, False):
        assert _round(Examples(targets=[("box", 0.3), None]), silhouettes)[0] is silhouettes


def test_learn_target_names_a_set_whose_list_of_captures_is_unreadable(tmp_path, capsys):
    (tmp_path / "recording.json").write_text("{not json")
    assert main(["learn-target", str(tmp_path), "--views", "0"]) == 2
    assert "recording.json: cannot read its list of captures" in capsys.readouterr().err
