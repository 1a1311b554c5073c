"""--target-xyz places the target on the ground by X,Y, the same in every command, and
refuses a placement inside an object, naming it."""

import json

import pytest

from cli.main import main
from synth.scene import compile_scene, load_scene, target_rest_position


@pytest.mark.parametrize("xyz", ["5,1", "5,1,ground"])
def test_render_puts_the_target_on_the_ground_by_x_y(xyz, tmp_path):
    out = tmp_path / "r"
    args = ["render", "--scene", "sand", "--resolution", "320x240", "--target-xyz", xyz]
    assert main([*args, "--out", str(out)]) == 0
    cap = json.loads((out / "capture.json").read_text())
    rest = target_rest_position(compile_scene(load_scene("sand"), 0), 5.0, 1.0)
    assert cap["target"]["position_world_m"] == pytest.approx(rest, abs=1e-9)


def test_a_target_inside_an_object_is_refused_naming_it(tmp_path, capsys):
    out = tmp_path / "r"
    # the flat scene's box object0 stands at 6,-2 (scenes/flat.toml)
    args = ["render", "--scene", "flat", "--resolution", "320x240", "--target-xyz", "6,-2"]
    assert main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--target-xyz at 6,-2 stands inside object0" in err and "farther out" in err
    assert not out.exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["mission", "--scene", "flat", "--target-xyz", "6,-2", "--no-progress"],
        ["emulate", "rig", "--scene", "flat", "--target-xyz", "6,-2"],
    ],
    ids=["mission", "emulate-rig"],
)
def test_every_command_refuses_a_target_inside_an_object(argv, tmp_path, capsys):
    out = tmp_path / "o"
    flag = "--dir" if argv[0] == "emulate" else "--out"
    assert main([*argv, flag, str(out)]) == 2
    err = capsys.readouterr().err
    assert "--target-xyz at 6,-2 stands inside object0" in err
    assert not out.exists()


def test_the_mission_places_its_target_by_x_y(tmp_path):
    out = tmp_path / "m"
    args = ["mission", "--scene", "sand", "--target-xyz", "5,1", "--frames", "5"]
    assert main([*args, "--target-speed-m-s", "0", "--no-progress", "--out", str(out)]) in (0, 1)
    doc = json.loads((out / "mission.json").read_text())
    rest = target_rest_position(compile_scene(load_scene("sand"), 0), 5.0, 1.0)
    assert doc["target"]["start_world_m"] == pytest.approx(rest, abs=1e-9)
