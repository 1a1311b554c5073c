"""The randomisation config: shipped defaults, overrides, and errors that name file and key."""

import pytest

from synth.dataset.config import DEFAULT_CONFIG_PATH, ConfigError, load_config, validate_defaults


def test_defaults_are_valid_and_every_key_is_documented():
    validate_defaults()
    cfg = load_config()
    assert cfg["scene"]["views_per_variant"] >= 1
    # every key line of the shipped file carries a comment, or its table has one above it
    lines = DEFAULT_CONFIG_PATH.read_text().splitlines()
    for k, line in enumerate(lines):
        if "=" in line and not line.lstrip().startswith("#"):
            documented = "#" in line or lines[k - 1].lstrip().startswith("#")
            assert documented, f"undocumented key: {line}"


def test_a_file_overrides_only_its_keys(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[target]\nsize_m = [0.3, 0.3]\n[rig.search]\nfocal_mm = [8.0, 8.0]\n")
    cfg, base = load_config(f), load_config()
    assert cfg["target"]["size_m"] == [0.3, 0.3]
    assert cfg["rig"]["search"]["focal_mm"] == [8.0, 8.0]
    assert cfg["target"]["red"] == base["target"]["red"]
    assert cfg["rig"]["tracking"] == base["rig"]["tracking"]


@pytest.mark.parametrize(
    "text, words",
    [
        ("[target]\nsize = [0.1, 0.2]\n", ["target.size", "size_m", "not a known key"]),
        ("[targets]\n", ["targets", "not a known key"]),
        ("[target]\nsize_m = [0.5, 0.2]\n", ["target.size_m", "min <= max"]),
        ('[target]\nshapes = ["cube"]\n', ["target.shapes", "sphere"]),
        ("[target]\noccluded = 1.5\n", ["target.occluded", "fraction"]),
        ("[distractors]\ncount = [1.5, 2]\n", ["distractors.count", "integers"]),
        ("[scene]\nviews_per_variant = 0\n", ["scene.views_per_variant", "1..1000"]),
        ("[rig]\nsearch = 3\n", ["rig.search", "table"]),
        ("target = [\n", ["not valid TOML"]),
    ],
)
def test_bad_files_name_file_and_key(tmp_path, text, words):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_config(f)
    for w in [str(f), *words]:
        assert w in str(e.value), str(e.value)


def test_a_config_whose_distractors_can_only_be_target_coloured_is_refused(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[distractors]\nreddish = 1.0\nreddish_green_of_red = [0.0, 0.2]\n")
    f.write_text(f.read_text() + "reddish_blue_of_red = [0.0, 0.2]\n")
    with pytest.raises(ConfigError, match="reddish distractors can only be the target's colour"):
        load_config(f)
    f.write_text("[distractors]\nreddish = 1.0\nreddish_green_of_red = [0.0, 0.3]\n")
    assert load_config(f)["distractors"]["reddish"] == 1.0  # 0.3 > 1.5 x 0.06 / 0.35
