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


# --- the fast paths of compile_scene against trimesh and the plain loops ------------------


def _trimesh_normals(v, f, face_normals=None):
    import trimesh

    m = trimesh.Trimesh(v, f, process=False)
    if face_normals is not None:
        m.face_normals = face_normals
    return np.asarray(m.vertex_normals)


def test_vertex_normals_match_trimesh():
    import trimesh

    from synth.scene import vertex_normals

    rng = np.random.default_rng(5)
    ico = trimesh.creation.icosphere(2)
    meshes = []
    for _ in range(4):  # bumped, stretched icospheres like the rocks
        bump = 1 + 0.3 * np.sin(ico.vertices @ rng.normal(size=3) * 2.5)
        meshes.append((ico.vertices * bump[:, None] * rng.uniform(0.1, 2, 3), ico.faces, None))
    # a soup with a degenerate face (no normal) and a sliver (zero corner angles)
    v = rng.normal(size=(8, 3))
    v[7] = v[5] + 1e-9 * (v[6] - v[5])
    f = np.array([[0, 1, 2], [0, 2, 3], [1, 3, 4], [5, 5, 6], [5, 6, 7], [2, 4, 6]])
    meshes.append((v, f, None))
    box = trimesh.creation.box(extents=(0.3, 0.3, 0.3))
    meshes.append((box.vertices, box.faces, box.face_normals))  # the normals trimesh holds
    got = vertex_normals(meshes)
    assert len(got) == len(meshes)
    for (v, f, fn), n in zip(meshes, got, strict=True):
        np.testing.assert_allclose(n, _trimesh_normals(v, f, fn), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got[-1], box.vertex_normals, rtol=0, atol=1e-12)


@pytest.mark.parametrize("shape", ["sphere", "box", "cylinder"])
def test_shape_arrays_match_trimesh(shape):
    from synth.scene import _shape_arrays, _shape_mesh, vertex_normals

    for size in (0.01, 0.2, 0.3377, 1.0, 4.1, 10.0):
        ref = _shape_mesh(shape, size)
        v, f, fn = _shape_arrays(shape, size)
        np.testing.assert_array_equal(f, ref.faces)
        np.testing.assert_allclose(v, ref.vertices, rtol=1e-13, atol=0)
        (n,) = vertex_normals([(v, f, fn)])
        np.testing.assert_allclose(n, ref.vertex_normals, rtol=0, atol=1e-12)


def test_compiled_normals_match_trimesh(sand_scene, flat_scene):
    for scene in (sand_scene, flat_scene):
        parts = [p for p in scene.parts if p.material not in ("ground", "sand", "floor")]
        assert {"rock", "distractor", "target"} <= {p.material for p in parts}
        for p in parts:
            # a box's cross-product face normals differ from trimesh's stored ones by rounding
            np.testing.assert_allclose(
                p.normals, _trimesh_normals(p.vertices, p.faces), rtol=0, atol=1e-9
            )


def _grid_mesh(hf):
    """Vertices and faces (CCW from above) of a heightfield's grid, built from it alone:
    the reference for the compiled terrain's cached grid."""
    ny, nx = hf.heights.shape
    X, Y = np.meshgrid(hf.x0 + np.arange(nx) * hf.dx, hf.y0 + np.arange(ny) * hf.dy)
    V = np.stack([X.ravel(), Y.ravel(), hf.heights.ravel()], axis=1)
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    return V, np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])


def test_terrain_grid_reused_across_seeds():
    sand = load_scene("sand")
    for seed in (0, 3):
        c = compile_scene(sand, seed)
        V, F = _grid_mesh(c.terrain)  # built from the heightfield alone
        np.testing.assert_array_equal(c.parts[0].vertices, V)
        np.testing.assert_array_equal(c.parts[0].faces, F)
    assert not c.parts[0].faces.flags.writeable  # shared between variants: read-only


def test_too_close_decides_as_norm_does():
    from synth.scene import _too_close

    rng = np.random.default_rng(2)
    for _ in range(300):
        p = rng.uniform(-10, 10, 2)
        k = int(rng.integers(0, 6))
        c = p + rng.uniform(-2, 2, (k, 2))
        if k and rng.random() < 0.5:  # a centre at exactly the limit, as far as rounding says
            c[0] = p + np.array([0.3, 0.4]) * rng.uniform(0.5, 2)
            limit = float(np.linalg.norm(p - c[0]))
        else:
            limit = float(rng.uniform(0.1, 2))
        want = any(np.linalg.norm(p - ci) < limit for ci in c)
        assert _too_close(p, c.reshape(-1, 2), limit) == want
        assert _too_close(p, c.reshape(-1, 2), np.nextafter(limit, 10)) == any(
            np.linalg.norm(p - ci) < np.nextafter(limit, 10) for ci in c
        )


def _without_target(tmp_path, name: str = "flat"):
    """The built-in scene's file with its [target] table cut out, in `tmp_path`."""
    text = open(load_scene(name).source).read()
    start = text.index("[target]")
    end = text.index("[[objects]]", start)
    f = tmp_path / f"{name}_no_target.toml"
    f.write_text(text[:start] + text[end:])
    return f


def test_a_scene_file_without_a_target_is_a_scene_with_none(tmp_path, flat_scene):
    from synth.scene import target_rest_position

    f = _without_target(tmp_path)
    with pytest.raises(SceneError, match="target is missing"):
        load_scene(f)  # where a target is required (the default)
    scene = load_scene(f, require_target=False)
    assert scene.target is None and len(scene.objects) == 3
    compiled = compile_scene(scene, seed=0)
    assert compiled.target is None and not compiled.has_target and flat_scene.has_target
    assert INDEX_TARGET not in {p.object_index for p in compiled.parts}
    assert "target" not in {p.material for p in compiled.parts}
    # the same terrain and objects as the scene with its target (the seed draws them)
    np.testing.assert_array_equal(compiled.terrain.heights, flat_scene.terrain.heights)
    for name in ("object0", "object1", "object2"):
        a = next(p for p in compiled.parts if p.name == name)
        b = next(p for p in flat_scene.parts if p.name == name)
        np.testing.assert_array_equal(a.T_world_part, b.T_world_part)
        np.testing.assert_array_equal(a.vertices, b.vertices)
    with pytest.raises(ValueError, match="has no target"):
        _ = compiled.target_part
    with pytest.raises(ValueError, match="has no target"):
        compiled.with_target_at((4.0, 0.0, 0.15))
    with pytest.raises(SceneError, match="has no target"):
        target_rest_position(compiled, 4.0, 0.0)
