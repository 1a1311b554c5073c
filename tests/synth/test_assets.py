"""synth.assets: mesh files read into the project's axes, with clear errors for broken ones."""

import json

import numpy as np
import PIL.Image
import pytest
import trimesh
from trimesh.exchange.gltf import export_gltf

from synth.assets import AssetError, load_asset, srgb_to_linear


def _cone(colour=(200, 30, 20, 255)) -> trimesh.Trimesh:
    m = trimesh.creation.cone(radius=0.15, height=0.4, sections=24)
    m.visual.vertex_colors = colour
    return m


def test_gltf_is_y_up_and_obj_ply_are_taken_as_z_up(tmp_path):
    m = _cone()
    m.export(tmp_path / "c.glb")
    m.export(tmp_path / "c.obj")
    m.export(tmp_path / "c.ply")
    gl, obj, ply = (load_asset(tmp_path / f"c.{s}") for s in ("glb", "obj", "ply"))
    # the file's apex (0, 0, 0.4): OBJ and PLY as given; glTF's +Z is the asset's front,
    # so it maps to the project's +x (x = Z, y = X, z = Y, the glTF specification's axes)
    for a in (obj, ply):
        assert a.vertices[:, 2].max() == pytest.approx(0.4)
        assert a.extent_m == pytest.approx([0.3, 0.3, 0.4], abs=1e-6)
    assert gl.vertices[:, 0].max() == pytest.approx(0.4)
    assert gl.extent_m == pytest.approx([0.4, 0.3, 0.3], abs=1e-6)
    # a file authored +Y up stands upright
    up = m.copy()
    up.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    up.export(tmp_path / "up.glb")
    assert load_asset(tmp_path / "up.glb").extent_m == pytest.approx([0.3, 0.3, 0.4], abs=1e-6)
    assert load_asset(tmp_path / "c.obj", up="y").extent_m == pytest.approx([0.4, 0.3, 0.3])
    assert obj.triangles == len(m.faces)


def test_colours_are_linear_albedo(tmp_path):
    _cone((200, 30, 20, 255)).export(tmp_path / "c.ply")
    a = load_asset(tmp_path / "c.ply")
    # sRGB 200/255 by the IEC 61966-2-1 formula, written out here
    c = 200 / 255
    assert a.albedo[0, 0] == pytest.approx(((c + 0.055) / 1.055) ** 2.4)
    assert srgb_to_linear(0.04) == pytest.approx(0.04 / 12.92)
    # a texture is sampled at the vertices: a uniform green image gives green vertices
    box = trimesh.creation.box((0.4, 0.4, 0.4))
    uv = np.random.default_rng(0).uniform(0.1, 0.9, (len(box.vertices), 2))
    img = PIL.Image.fromarray(np.full((8, 8, 3), [20, 180, 40], np.uint8))
    box.visual = trimesh.visual.TextureVisuals(uv=uv, image=img)
    box.export(tmp_path / "t.glb")
    t = load_asset(tmp_path / "t.glb")
    assert t.albedo == pytest.approx(
        np.broadcast_to(srgb_to_linear([20 / 255, 180 / 255, 40 / 255]), t.albedo.shape), abs=1e-6
    )


def test_the_cache_reads_a_file_once_by_its_bytes(tmp_path):
    _cone().export(tmp_path / "a.ply")
    (tmp_path / "b.ply").write_bytes((tmp_path / "a.ply").read_bytes())
    a, b = load_asset(tmp_path / "a.ply"), load_asset(tmp_path / "b.ply")
    assert a is b and a.sha256 == b.sha256


def test_broken_assets_are_refused_naming_the_file_and_the_fix(tmp_path):
    with pytest.raises(AssetError, match=r"nope\.glb does not exist"):
        load_asset(tmp_path / "nope.glb")
    (tmp_path / "x.stl").write_text("solid x\nendsolid x\n")
    with pytest.raises(AssetError, match=r"x\.stl: unknown mesh format '\.stl'.*\.glb"):
        load_asset(tmp_path / "x.stl")
    (tmp_path / "junk.glb").write_bytes(b"not a mesh at all" * 10)
    with pytest.raises(AssetError, match=r"junk\.glb: cannot read it as GLB.*export it again"):
        load_asset(tmp_path / "junk.glb")
    trimesh.PointCloud(np.random.default_rng(1).uniform(size=(30, 3))).export(tmp_path / "p.ply")
    with pytest.raises(AssetError, match=r"p\.ply: the file has no triangles"):
        load_asset(tmp_path / "p.ply")
    with pytest.raises(AssetError, match="up must be 'y' or 'z'"):
        load_asset(tmp_path / "p.ply", up="x")


def test_a_texture_that_cannot_be_read_is_named(tmp_path):
    box = trimesh.creation.box((0.4, 0.4, 0.4))
    uv = np.random.default_rng(0).uniform(size=(len(box.vertices), 2))
    img = PIL.Image.fromarray(np.full((8, 8, 3), 128, np.uint8))
    box.visual = trimesh.visual.TextureVisuals(uv=uv, image=img)
    for name, data in export_gltf(trimesh.Scene(box)).items():
        (tmp_path / name).write_bytes(data)
    # the image as a file beside the .gltf, as exporters write it, instead of a buffer
    doc = json.loads((tmp_path / "model.gltf").read_text())
    doc["images"] = [{"uri": "tex.png", "mimeType": "image/png"}]
    (tmp_path / "model.gltf").write_text(json.dumps(doc))
    with pytest.raises(
        AssetError, match=r"model\.gltf: its texture image .*tex\.png does not exist"
    ):
        load_asset(tmp_path / "model.gltf")
    (tmp_path / "tex.png").write_bytes(b"this is no image")
    with pytest.raises(AssetError, match=r"tex\.png is no image"):
        load_asset(tmp_path / "model.gltf")
    img.save(tmp_path / "tex.png")
    albedo = load_asset(tmp_path / "model.gltf").albedo
    assert np.allclose(albedo, srgb_to_linear(128 / 255), atol=1e-6)
