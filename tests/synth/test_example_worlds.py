"""The example world: its assets are what synth.example_worlds writes, and it is a scene
the commands run on like the built-in ones."""

import json
from pathlib import Path

import pytest

from cli.main import main
from synth.example_worlds import ASSETS, write_examples
from synth.scene import compile_scene, load_scene

EXAMPLES = Path(__file__).resolve().parents[2] / "scenes" / "examples"


def test_the_shipped_assets_are_the_generators_bytes(tmp_path):
    written = write_examples(tmp_path)
    assert sorted(p.name for p in written) == sorted(ASSETS)
    for p in written:
        assert (EXAMPLES / p.name).read_bytes() == p.read_bytes(), (
            f"scenes/examples/{p.name} differs from what synth/example_worlds.py writes; "
            "run `python -m synth.example_worlds scenes/examples`"
        )


def test_the_example_field_places_every_asset():
    c = compile_scene(load_scene(EXAMPLES / "field.toml"), 0)
    classes = {p.semantic_class for p in c.parts if p.material == "asset"}
    assert classes == {"traffic-cone", "crate", "rock"}


@pytest.mark.slow
def test_the_mission_runs_on_the_example_field_and_is_scored(tmp_path):
    out = tmp_path / "m"
    args = ["mission", "--scene", str(EXAMPLES / "field.toml"), "--no-progress"]
    assert main([*args, "--out", str(out)]) == 0
    doc = json.loads((out / "mission.json").read_text())
    assert doc["evaluation"]["tracking"]["frames"] == 90
