"""The Blender Cycles backend for real (bpy 5.0.1): geometry agrees with pyrender and with
the projection, truth comes from Blender's passes, images are deterministic.

Nothing here is skipped: without bpy these tests fail with the install hint. Geometry-only
checks render one sample per pixel: the depth and object-index passes come
from the first sample, so more samples change nothing they measure.
"""

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

from hw.interface import JointState
from hw.optics import intrinsics_for
from hw.spec import RigSpec
from hw.transforms import invert_T, make_T
from synth.backend import RenderView
from synth.blender_backend import (
    PRESETS,
    SUN_STRENGTH_PER_UNIT_RADIANCE,
    BlenderBackend,
    BlenderError,
    import_bpy,
)
from synth.compiled import MeshPart
from synth.ground_truth import TruthRequest

pytestmark = pytest.mark.blender


def _look_at(eye, target) -> np.ndarray:
    """T_world_cam (OpenCV optical) at `eye` looking at `target`, image x level."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    return make_T(np.stack([x, np.cross(z, x), z], axis=1), eye)


def _centroid_uv(mask: np.ndarray) -> np.ndarray:
    vu = np.argwhere(mask).mean(axis=0)
    return vu[::-1]


def test_missing_bpy_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "bpy", None)
    with pytest.raises(
        BlenderError, match=r"pip install bpy==5\.0\.1.*pip install -e \.\[blender\]"
    ):
        import_bpy()


def test_import_synth_does_not_import_bpy():
    code = (
        "import sys, synth, synth.blender_backend, synth.backend\n"
        "assert 'bpy' not in sys.modules, 'bpy imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_bad_preset_and_bad_mesh_are_named(sand_scene):
    with pytest.raises(ValueError, match=r"'ultra'.*draft.*validation"):
        BlenderBackend(sand_scene, "ultra")
    bad = dataclasses.replace(sand_scene.parts[3], name="broken")
    bad.vertices = bad.vertices.copy()
    bad.vertices[0, 0] = np.nan
    scene = dataclasses.replace(sand_scene, parts=[*sand_scene.parts, bad])
    with pytest.raises(BlenderError, match=r"'broken'.*finite"):
        BlenderBackend(scene)


@pytest.mark.parametrize("focal_mm, distance_m", [(6.0, 12.0), (36.0, 60.0)])
def test_small_distant_target_centroid_on_projected_centre(sand_scene, focal_mm, distance_m):
    """Off-centre, at both ends of the zoom, with a principal point off the array centre."""
    base = RigSpec()
    spec = dataclasses.replace(
        base, sensor=dataclasses.replace(base.sensor, principal_offset_px=(13.0, -7.0))
    )
    intr = intrinsics_for(spec, focal_mm, "640x480")
    assert (intr.cx, intr.cy) == (319.5 + 6.5, 239.5 - 3.5)
    eye = np.array([0.0, 0.0, 1.2])
    T_world_cam = _look_at(eye, eye + [10.0, 0.0, 1.0])  # looking up a little: sky behind
    backend = BlenderBackend(sand_scene, "draft", samples=1, spec=spec)
    try:
        for du, dv in [(0.3, -0.25), (-0.35, 0.2)]:
            uv_goal = np.array([intr.cx + du * intr.width, intr.cy + dv * intr.height])
            ray_cam = intr.rays(uv_goal[None])[0]
            p_world = (T_world_cam @ np.r_[ray_cam * distance_m, 1.0])[:3]
            out = backend.render(
                RenderView(T_world_cam, intr, make_T(t=p_world), want_depth=True, want_mask=True)
            )
            centre = intr.project((invert_T(T_world_cam) @ np.r_[p_world, 1.0])[None, :3])[0]
            np.testing.assert_allclose(centre, uv_goal, atol=1e-9)
            mask = out.mask
            diameter_px = 2 * math.sqrt(mask.sum() / math.pi)
            expect_px = sand_scene.target.size_m / distance_m * intr.fx
            assert diameter_px == pytest.approx(expect_px, rel=0.1)  # off-axis stretch
            err = np.linalg.norm(_centroid_uv(mask) - centre)
            assert err < 0.3, f"centroid {_centroid_uv(mask)} vs projected {centre}: {err:.3f} px"
            # depth along the optical axis at the sphere's centre pixel: z of its near surface
            u, v = np.round(centre).astype(int)
            z_near = ray_cam[2] * (distance_m - sand_scene.target.size_m / 2)
            assert out.depth_m[v, u] == pytest.approx(z_near, abs=0.01)
            assert np.isinf(out.depth_m[5, 5])  # sky
    finally:
        backend.close()


def test_geometry_agrees_with_pyrender_at_640x480():
    """Same capture through both backends: masks, depth, K and poses agree."""
    from synth.sim_rig import SimRig

    r = math.radians
    joints = JointState(0.0, r(-4.0), r(-8.0), r(3.0), r(-7.0), 6.0, 9.0)
    frames = {}
    for name, options in (("pyrender", {}), ("blender", {"samples": 1})):
        rig = SimRig(
            "sand", "640x480", seed=0, backend=name, backend_options=options, joints=joints
        )
        try:
            frames[name] = rig.capture_truth(
                request=TruthRequest(target=True, mask=True, depth=True)
            )[1]
        finally:
            rig.close()
    for side in ("left", "right"):
        p, b = frames["pyrender"][side], frames["blender"][side]
        np.testing.assert_array_equal(p.intrinsics.K, b.intrinsics.K)
        np.testing.assert_array_equal(p.T_world_cam, b.T_world_cam)
        mp, mb = p.mask, b.mask
        assert mp.sum() > 500, "the target should be well inside the view"
        iou = (mp & mb).sum() / (mp | mb).sum()
        assert iou >= 0.95, f"{side}: IoU {iou:.3f}"
        d = np.linalg.norm(_centroid_uv(mp) - _centroid_uv(mb))
        assert d < 0.25, f"{side}: centroids differ by {d:.3f} px"
        u, v = np.round(p.target.center_px).astype(int)
        assert abs(p.depth_m[v, u] - b.depth_m[v, u]) < 0.01
        assert p.target.center_px == b.target.center_px


@pytest.mark.slow
@pytest.mark.parametrize("scene_name", ["sand", "flat"])
def test_red_target_reads_red_in_sun_and_shade(scene_name, request):
    scene = request.getfixturevalue(f"{scene_name}_scene")
    intr = intrinsics_for(RigSpec(), 12.0, "320x240")
    target = np.asarray(scene.target.position_world_m)
    T_world_cam = _look_at([target[0] - 3.0, target[1] - 0.5, 1.0], target)
    backend = BlenderBackend(scene, "draft")
    try:
        out = backend.render(RenderView(T_world_cam, intr, make_T(t=target), want_mask=True))
    finally:
        backend.close()
    rgb = out.radiance[out.mask]
    assert len(rgb) > 200
    lum = rgb.mean(axis=1)
    lit, shade = rgb[lum >= np.quantile(lum, 0.8)], rgb[lum <= np.quantile(lum, 0.2)]
    assert lit.mean(axis=0)[0] > 2 * shade.mean(axis=0)[0], "sun and shade should differ"
    for part in (lit, shade):
        r, g, b = part.mean(axis=0)
        assert r > 4 * g and r > 4 * b, f"not red: {r:.4f} {g:.4f} {b:.4f}"
    # the ground around it has its albedo's colour (sand is yellow-brown, not grey)
    ground = out.radiance[~out.mask].reshape(-1, 3)
    assert np.all(np.isfinite(ground)) and ground.mean() > 0.05


def test_sun_strength_makes_white_lambertian_facing_sun_one(flat_scene):
    """A white diffuse plane facing the sun (no sky) renders at the sun's irradiance."""
    white = MeshPart(
        "white",
        np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float),
        np.array([[0, 1, 2], [0, 2, 3]]),
        np.tile([0.0, 0.0, 1.0], (4, 1)),
        np.ones((4, 3)),
        "distractor",
        T_world_part=make_T(t=(0.0, 0.0, 5.0)),
    )
    from synth.compiled import Sky, Sun

    scene = dataclasses.replace(
        flat_scene,
        parts=[white, flat_scene.target_part],
        sun=Sun((0.0, 0.0, 1.0), 0.8),
        sky=Sky((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    )
    backend = BlenderBackend(scene, "draft", samples=4)
    try:
        bsdf = next(
            n
            for n in backend.bpy.data.materials["distractor"].node_tree.nodes
            if n.type == "BSDF_PRINCIPLED"
        )
        bsdf.inputs["Specular IOR Level"].default_value = 0.0  # pure Lambertian
        down = make_T(np.array([[0.0, -1, 0], [-1, 0, 0], [0, 0, -1]]), (0.3, 0.0, 8.0))
        intr = intrinsics_for(RigSpec(), 12.0, "320x240")
        out = backend.render(RenderView(down, intr, make_T(t=(50.0, 0, 0)), want_depth=True))
    finally:
        backend.close()
    np.testing.assert_allclose(out.radiance[80:160, 100:220], 0.8, rtol=1e-4)
    np.testing.assert_allclose(out.depth_m[80:160, 100:220], 3.0, rtol=1e-5)  # planar depth
    assert SUN_STRENGTH_PER_UNIT_RADIANCE == pytest.approx(math.pi)


@pytest.mark.slow
def test_deterministic_for_seed_and_preset_without_new_datablocks(sand_scene):
    intr = intrinsics_for(RigSpec(), 6.0, "320x240")
    target = np.asarray(sand_scene.target.position_world_m)
    T_world_cam = _look_at([0.0, 0.3, 1.1], target)
    view = RenderView(T_world_cam, intr, make_T(t=target), want_depth=True, want_mask=True)
    other_view = RenderView(T_world_cam, intr, make_T(t=target + [0.5, 0.2, 0.0]))
    images = {}
    for preset in ("draft", "validation"):
        backend = BlenderBackend(sand_scene, preset, samples=4)
        try:
            assert backend.preset.dof == PRESETS[preset].dof
            first = backend.render(view).radiance
            counts = backend.datablock_counts()
            backend.render(other_view)
            again = backend.render(view).radiance
            assert backend.datablock_counts() == counts
        finally:
            backend.close()
        assert first.dtype == np.float32 and first.shape == (240, 320, 3)
        assert first.tobytes() == again.tobytes(), f"{preset}: same view, different image"
        images[preset] = first
    fresh = BlenderBackend(sand_scene, "draft", samples=4)
    reseeded = BlenderBackend(sand_scene, "draft", samples=4, seed=sand_scene.seed + 1)
    with pytest.raises(BlenderError, match="closed"):
        fresh.render(view)  # the newer backend took over the session
    try:
        other = reseeded.render(view).radiance
    finally:
        reseeded.close()
    fresh = BlenderBackend(sand_scene, "draft", samples=4)
    try:
        assert fresh.render(view).radiance.tobytes() == images["draft"].tobytes()
    finally:
        fresh.close()
    assert other.tobytes() != images["draft"].tobytes(), "the seed should change the noise"
    assert images["validation"].tobytes() != images["draft"].tobytes()


@pytest.mark.slow
def test_render_command_with_blender_backend(tmp_path):
    import json

    import cv2

    from cli.main import main

    out = tmp_path / "cap"
    args = ["render", "--backend", "blender", "--preset", "draft", "--scene", "flat"]
    args += ["--resolution", "320x240", "--pan-deg", "-3,3", "--out", str(out)]
    assert main(args) == 0
    cap = json.loads((out / "capture.json").read_text())
    assert cap["backend"] == "blender"
    for side in ("left", "right"):
        image = cv2.imread(str(out / f"{side}.png"))
        mask = cv2.imread(str(out / f"{side}_mask.png"), cv2.IMREAD_GRAYSCALE) > 0
        assert image.shape == (240, 320, 3) and mask.sum() > 50
        centre = cap["cameras"][side]["target"]["center_px"]
        assert np.linalg.norm(_centroid_uv(mask) - centre) < 0.5


def _edge_width_px(radiance: np.ndarray, centre_uv: np.ndarray, radius_px: float) -> float:
    """Pixels the target's left silhouette edge takes to rise from 20 % to 80 % redness,
    along the rows through its centre."""
    u, v = np.round(centre_uv).astype(int)
    red = radiance[v - 2 : v + 3, :, 0] - radiance[v - 2 : v + 3, :, 1]
    profile = red.mean(axis=0)[: u + 1]
    lo = np.median(profile[: int(u - radius_px - 20)])
    hi = profile[u - 3 : u + 1].mean()
    p = (profile - lo) / (hi - lo)
    return float(np.sum((p > 0.2) & (p < 0.8)))


def test_depth_of_field_blurs_a_target_nearer_than_min_focus(sand_scene):
    """Focus follows the target but never nearer than 1.3 m: a 3 cm target at 0.6 m blurs
    through a 20 mm f/1.6 lens (a blur disc of ~18 px), the same target at 3 m stays sharp."""
    part = sand_scene.target_part
    size_m = 0.03
    small = dataclasses.replace(part, vertices=part.vertices * (size_m / sand_scene.target.size_m))
    parts = [small if p is part else p for p in sand_scene.parts]
    scene = dataclasses.replace(sand_scene, parts=parts)
    intr = intrinsics_for(RigSpec(), 20.0, "320x240")
    eye = np.array([0.0, 0.0, 1.5])
    T_world_cam = _look_at(eye, eye + [1.0, 0.0, 0.1])
    widths = {}
    for dof in (False, True):
        backend = BlenderBackend(scene, "draft", samples=16, dof=dof)
        try:
            for d in (0.6, 3.0):
                p_world = (T_world_cam @ np.r_[0.0, 0.0, d, 1.0])[:3]
                out = backend.render(RenderView(T_world_cam, intr, make_T(t=p_world)))
                radius_px = size_m / 2 / d * intr.fx
                centre = np.array([intr.cx, intr.cy])
                widths[dof, d] = _edge_width_px(out.radiance, centre, radius_px)
                if dof:
                    assert backend.cam.data.dof.focus_distance == pytest.approx(max(d, 1.3))
        finally:
            backend.close()
    assert widths[False, 0.6] <= 2 and widths[False, 3.0] <= 2, widths
    assert widths[True, 3.0] <= 2, widths
    assert widths[True, 0.6] >= 5, widths
