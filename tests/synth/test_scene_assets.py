"""A scene's [[assets]]: placed on the ground, drawn by both backends where trimesh's ray
casts against the placed mesh say they are, and refused clearly when broken."""

import numpy as np
import pytest
import trimesh

from hw.optics import Intrinsics
from synth.backend import RenderView, make_backend
from synth.placement import PlacementError, place_target
from synth.scene import SceneError, compile_scene, load_scene

SCENE = """
name = "asset-test"
ground = "flat"
[terrain]
centre_m = [5.0, 0.0]
size_m = [20.0, 20.0]
cell_m = 0.5
albedo = [0.42, 0.40, 0.37]
[target]
shape = "sphere"
size_m = 0.3
position_m = [9.0, 4.0]
albedo = [0.6, 0.02, 0.02]
[light]
sun_azimuth_deg = 200.0
sun_elevation_deg = 60.0
sun_irradiance = 0.85
ambient = [0.3, 0.3, 0.3]
sky = [0.6, 0.6, 0.6]
[[assets]]
file = "cone.glb"
position_m = [4.0, -0.5]
yaw_deg = 30.0
scale = 2.0
class = "cone"
"""


def _write_cone(path):
    """A 0.2 m radius, 0.5 m cone authored +Y up, as glTF says (apex along +Y)."""
    m = trimesh.creation.cone(radius=0.2, height=0.5, sections=32)
    m.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    m.visual.vertex_colors = (30, 160, 40, 255)
    m.export(path)


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("assets")
    _write_cone(d / "cone.glb")
    (d / "s.toml").write_text(SCENE)
    return d / "s.toml"


def _view():
    # 2 m behind the cone, 0.6 m up, looking along +x (OpenCV optical axes in the world)
    R = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, [2.0, -0.5, 0.6]
    K = Intrinsics(320, 240, 300.0, 300.0, 159.5, 119.5, 6.0, 6.4e-6)
    return T, K


def _ray_depths(part, T, K, uv):
    """Depth (m along the optical axis) of the first hit on the placed part: a brute-force
    Moller-Trumbore intersection of every pixel ray with every triangle."""
    V = part.vertices @ part.T_world_part[:3, :3].T + part.T_world_part[:3, 3]
    a, b, c = (V[part.faces[:, i]] for i in range(3))
    e1, e2 = b - a, c - a
    d = np.c_[(uv[:, 0] - K.cx) / K.fx, (uv[:, 1] - K.cy) / K.fy, np.ones(len(uv))] @ T[:3, :3].T
    o = T[:3, 3]
    p = np.cross(d[:, None, :], e2[None])  # rays x triangles x 3
    det = np.einsum("rtk,tk->rt", p, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = o - a  # triangles x 3
        u = np.einsum("rtk,tk->rt", p, s) * inv
        q = np.cross(s, e1)  # triangles x 3
        v = np.einsum("rk,tk->rt", d, q) * inv
        t = np.einsum("tk,tk->t", e2, q)[None] * inv
    ok = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    t = np.where(ok, t, np.inf).min(axis=1)
    return t  # d has unit z in the camera frame, so the ray parameter is the depth


def test_an_asset_rests_on_the_ground_scaled_and_turned(scene_file):
    c = compile_scene(load_scene(scene_file), 0)
    (part,) = [p for p in c.parts if p.material == "asset"]
    assert part.semantic_class == "cone" and part.name == "asset0"
    V = part.vertices @ part.T_world_part[:3, :3].T + part.T_world_part[:3, 3]
    assert V[:, 2].min() == pytest.approx(float(c.terrain.height_at(4.0, -0.5)), abs=1e-9)
    assert V[:, 2].max() - V[:, 2].min() == pytest.approx(1.0)  # 0.5 m, scaled 2x
    # a target cannot be put inside it
    with pytest.raises(PlacementError, match="stands inside asset0"):
        place_target(c, 4.0, -0.5)


@pytest.mark.parametrize(
    "backend", ["pyrender", pytest.param("blender", marks=pytest.mark.blender)]
)
def test_both_backends_draw_the_asset_where_ray_casts_find_it(scene_file, backend):
    if backend == "blender":
        pytest.importorskip("bpy")
    c = compile_scene(load_scene(scene_file), 0)
    (part,) = [p for p in c.parts if p.material == "asset"]
    T, K = _view()
    opts = {"samples": 4} if backend == "blender" else {}
    b = make_backend(backend, c, **opts)
    try:
        out = b.render(RenderView(T, K, c.target_part.T_world_part, want_depth=True))
    finally:
        b.close()
    uu, vv = np.meshgrid(np.arange(0, 320, 4), np.arange(0, 240, 4))
    uv = np.c_[uu.ravel(), vv.ravel()].astype(float)
    want = _ray_depths(part, T, K, uv)
    got = out.depth_m[uv[:, 1].astype(int), uv[:, 0].astype(int)]
    hit = np.isfinite(want)
    assert hit.sum() > 150  # the cone covers a good part of the view
    # away from its silhouette (where a pixel's centre may fall either side), the rendered
    # depth is the ray cast's to a millimetre
    with np.errstate(invalid="ignore"):
        inner = hit & np.isfinite(got) & (np.abs(got - want) < 0.05)
    assert inner.sum() >= 0.9 * hit.sum()
    assert np.median(np.abs(got[inner] - want[inner])) < 1e-3


def test_a_broken_asset_stops_the_scene_naming_file_and_fix(tmp_path):
    (tmp_path / "s.toml").write_text(SCENE.replace("cone.glb", "missing.glb"))
    with pytest.raises(SceneError, match=r"assets\[0\]: asset .*missing\.glb does not exist"):
        load_scene(tmp_path / "s.toml")
    _write_cone(tmp_path / "cone.glb")
    (tmp_path / "t.toml").write_text(SCENE.replace('class = "cone"', 'colour = "red"'))
    with pytest.raises(SceneError, match=r"assets\[0\]\.colour is not a known key"):
        load_scene(tmp_path / "t.toml")
