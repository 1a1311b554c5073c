"""Scene files validate with clear errors and compile deterministically."""

import numpy as np
import pytest

from synth.compiled import INDEX_TARGET
from synth.scene import SceneError, builtin_scenes, compile_scene, load_scene


def test_builtin_scenes():
    assert {"flat", "sand"} <= set(builtin_scenes())
    for name in ("flat", "sand"):
        s = load_scene(name)
        assert s.name == name and s.target.shape == "sphere"
        assert len(s.objects) >= 2


def test_unknown_scene_lists_builtins():
    with pytest.raises(SceneError, match="flat, sand"):
        load_scene("moon")


@pytest.mark.parametrize(
    "edit, words",
    [
        (('shape = "sphere"', 'shape = "cone"'), ["target.shape", "cone", "sphere, box, cylinder"]),
        (("size_m = 0.30", "size_m = -1"), ["target.size_m", "-1"]),
        (("cell_m = 0.25", "cell_mm = 0.25"), ["terrain.cell_m", "missing", "'cell_mm'"]),
        (("sun_elevation_deg = 50.0", "sun_elevation_deg = 'high'"), ["light.sun_elevation_deg"]),
        (('ground = "sand"', 'ground = "ice"'), ["ground", "ice"]),
        (
            ("albedo_variation = 0.06", "albedo_variation = 0.06\nglitter = 1"),
            ["terrain.glitter", "not a known key"],
        ),
    ],
)
def test_bad_scene_file_names_file_and_key(tmp_path, edit, words):
    text = load_scene("sand").source and open(load_scene("sand").source).read()
    assert edit[0] in text
    f = tmp_path / "bad.toml"
    f.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(SceneError) as e:
        load_scene(f)
    for w in [str(f)] + words:
        assert w in str(e.value), str(e.value)


def test_same_seed_same_geometry_other_seed_other_rocks(sand_scene):
    again = compile_scene(load_scene("sand"), seed=0)
    other = compile_scene(load_scene("sand"), seed=1)
    assert len(again.parts) == len(sand_scene.parts)
    for a, b in zip(again.parts, sand_scene.parts, strict=True):
        np.testing.assert_array_equal(a.vertices, b.vertices)
        np.testing.assert_array_equal(a.albedo, b.albedo)
        np.testing.assert_array_equal(a.T_world_part, b.T_world_part)
    rocks0 = [p.T_world_part[:3, 3] for p in sand_scene.parts if p.material == "rock"]
    rocks1 = [p.T_world_part[:3, 3] for p in other.parts if p.material == "rock"]
    assert not np.allclose(rocks0[0], rocks1[0])
    assert not np.array_equal(sand_scene.terrain.heights, other.terrain.heights)


def test_terrain_mesh_matches_heightfield(sand_scene):
    terrain = sand_scene.parts[0]
    v = terrain.vertices[::97]
    np.testing.assert_allclose(sand_scene.terrain.height_at(v[:, 0], v[:, 1]), v[:, 2], atol=1e-9)
    # sand has relief of tens of centimetres; the flat floor has none
    assert 0.05 < np.ptp(sand_scene.terrain.heights) < 1.0
    flat = compile_scene(load_scene("flat"), 0)
    assert np.ptp(flat.terrain.heights) == 0.0


def test_target_rests_on_ground_and_moves(sand_scene):
    t = sand_scene.target
    x, y, z = t.position_world_m
    assert z == pytest.approx(float(sand_scene.terrain.height_at(x, y)) + t.size_m / 2)
    moved = sand_scene.with_target_at((6.0, -1.0, 0.5))
    part = next(p for p in moved.parts if p.object_index == INDEX_TARGET)
    np.testing.assert_array_equal(part.T_world_part[:3, 3], [6.0, -1.0, 0.5])
    # the original is untouched
    assert sand_scene.target.position_world_m == (x, y, z)
