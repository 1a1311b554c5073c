"""The pyrender backend against independent geometry and photometry.

The scene is built here by hand (a flat floor, one box, a small red sphere), so the checks
depend on nothing but the backend: projected centres come from cv2.projectPoints, depths
from ray-sphere geometry, radiance from the Lambert formula.
"""

import math

import cv2
import numpy as np
import pytest
import trimesh

from hw.optics import Intrinsics
from hw.transforms import R_BODY_OPTICAL, invert_T, make_T, rot_x, rot_y, rot_z
from synth.backend import RenderView
from synth.compiled import (
    INDEX_TARGET,
    CompiledScene,
    Heightfield,
    MeshPart,
    Sky,
    Sun,
    TargetInfo,
)
from synth.pyrender_backend import PyrenderBackend

TARGET_RADIUS_M = 0.05
FLOOR_ALBEDO = np.array([0.5, 0.4, 0.3])
SUN = Sun(
    (
        math.cos(math.radians(50)) * -0.6,
        math.cos(math.radians(50)) * 0.8,
        math.sin(math.radians(50)),
    ),
    1.0,
)
SKY = Sky(ambient=(0.2, 0.22, 0.26), background=(0.5, 0.65, 0.9))
BOX_CENTRE = np.array([6.0, -1.0, 0.5])  # a 1 m cube standing on the floor
PIXEL_UM = {"320x240": 12.8, "640x480": 6.4, "1280x1024": 3.2}


def _part(name, mesh, albedo, material, pos, index=0, static=True):
    v = np.asarray(mesh.vertices, float)
    return MeshPart(
        name,
        v,
        np.asarray(mesh.faces, np.int64),
        np.asarray(mesh.vertex_normals, float),
        np.tile(albedo, (len(v), 1)),
        material,
        index,
        make_T(t=pos),
        static,
    )


def _floor_grid(x0, x1, y0, y1, cell) -> trimesh.Trimesh:
    """A flat z = 0 grid: baked shadows live on vertices, so the floor needs some."""
    xs, ys = np.arange(x0, x1 + cell / 2, cell), np.arange(y0, y1 + cell / 2, cell)
    X, Y = np.meshgrid(xs, ys)
    V = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    idx = np.arange(X.size).reshape(X.shape)
    a, b, c, d = (
        idx[:-1, :-1].ravel(),
        idx[:-1, 1:].ravel(),
        idx[1:, :-1].ravel(),
        idx[1:, 1:].ravel(),
    )
    F = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return trimesh.Trimesh(V, F, process=False)


@pytest.fixture(scope="module")
def scene() -> CompiledScene:
    L = 300.0
    # far floor 5 mm below a fine grid around the box
    far = trimesh.Trimesh(
        [[-L, -L, -0.005], [L, -L, -0.005], [L, L, -0.005], [-L, L, -0.005]],
        [[0, 1, 2], [0, 2, 3]],
        process=False,
    )
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=TARGET_RADIUS_M)
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    target_pos = (20.0, 0.0, 1.0)
    parts = [
        _part("far_floor", far, FLOOR_ALBEDO, "ground", (0, 0, 0)),
        _part("floor", _floor_grid(2.0, 10.0, -6.0, 3.0, 0.1), FLOOR_ALBEDO, "ground", (0, 0, 0)),
        _part("target", sphere, (0.6, 0.02, 0.02), "target", target_pos, INDEX_TARGET, False),
        _part("box", box, (0.1, 0.2, 0.6), "distractor", BOX_CENTRE),
    ]
    return CompiledScene(
        name="hand",
        seed=0,
        parts=parts,
        target=TargetInfo("sphere", 2 * TARGET_RADIUS_M, target_pos, (0.6, 0.02, 0.02)),
        sun=SUN,
        sky=SKY,
        terrain=Heightfield(-L, -L, 2 * L, 2 * L, np.zeros((2, 2))),
        ground="flat",
        occluder_spheres=[(BOX_CENTRE, math.sqrt(3) / 2)],
    )


@pytest.fixture(scope="module")
def backend(scene):
    b = PyrenderBackend(scene)
    yield b
    b.close()


def _intrinsics(resolution: str, focal_mm: float, offset_px=(0.0, 0.0)) -> Intrinsics:
    w, h = (int(v) for v in resolution.split("x"))
    pixel_m = PIXEL_UM[resolution] * 1e-6
    f = focal_mm * 1e-3 / pixel_m
    return Intrinsics(
        w, h, f, f, (w - 1) / 2 + offset_px[0], (h - 1) / 2 + offset_px[1], focal_mm, pixel_m
    )


def _camera(yaw=0.1, pitch=-0.05, roll=0.03, pos=(0.0, 0.2, 1.4)) -> np.ndarray:
    """T_world_cam (optical) of a camera looking roughly along +x, rolled a little.
    Yaw turns left, positive pitch looks down (REP-103)."""
    return make_T(rot_z(yaw) @ rot_y(pitch) @ rot_x(roll) @ R_BODY_OPTICAL, pos)


def _camera_towards(p, pos=(0.0, -3.0, 1.4)) -> np.ndarray:
    d = np.asarray(p, float) - pos
    return _camera(math.atan2(d[1], d[0]), math.atan2(-d[2], math.hypot(d[0], d[1])), 0.0, pos)


def _project(T_world_cam, K: Intrinsics, p_world) -> np.ndarray:
    T_cam_world = invert_T(T_world_cam)
    rvec, _ = cv2.Rodrigues(T_cam_world[:3, :3])
    uv, _ = cv2.projectPoints(
        np.asarray(p_world, float)[None], rvec, T_cam_world[:3, 3], K.K, np.asarray(K.dist)
    )
    return uv.ravel()


def _point_at_pixel(T_world_cam, K: Intrinsics, uv, distance_m) -> np.ndarray:
    ray = K.rays(np.asarray(uv, float)[None])[0]
    return T_world_cam[:3, :3] @ (ray * distance_m) + T_world_cam[:3, 3]


@pytest.mark.parametrize("resolution", ["320x240", "640x480", "1280x1024"])
@pytest.mark.parametrize("focal_mm", [6.0, 36.0])
def test_mask_centroid_matches_projectpoints(backend, resolution, focal_mm):
    """The target's rendered pixels centre on cv2.projectPoints of its centre, within
    0.3 px, at the image centre and near a corner, with an off-centre principal point."""
    K = _intrinsics(resolution, focal_mm, offset_px=(3.3, -2.7))
    T_wc = _camera(pitch=-0.3)  # looking 17 deg up: every corner ray clears the floor
    radius_px = 8.0  # small on the image, so the sphere's outline centres on its centre
    distance = K.fx * TARGET_RADIUS_M / radius_px
    for frac in ((0.5, 0.5), (0.06, 0.93), (0.91, 0.08)):
        uv_aim = (frac[0] * K.width, frac[1] * K.height)
        c = _point_at_pixel(T_wc, K, uv_aim, distance)
        out = backend.render(RenderView(T_wc, K, make_T(t=c), want_depth=True, want_mask=True))
        assert out.radiance.shape == (K.height, K.width, 3) and out.radiance.dtype == np.float32
        assert out.mask.shape == (K.height, K.width) and out.mask.dtype == bool
        ys, xs = np.nonzero(out.mask)
        assert len(xs) > 150, f"target hardly visible: {len(xs)} px"
        expect = _project(T_wc, K, c)
        np.testing.assert_allclose(expect, uv_aim, atol=1e-6)
        err = np.hypot(xs.mean() - expect[0], ys.mean() - expect[1])
        assert err < 0.3, f"{resolution} f={focal_mm} at {frac}: centroid off by {err:.3f} px"
        # depth at the pixel nearest the centre: the sphere's front along the optical axis
        u, v = np.round(expect).astype(int)
        ray_cam = K.rays(np.array([[u, v]], float))[0]
        oc = invert_T(T_wc)[:3, :3] @ c + invert_T(T_wc)[:3, 3]
        b = ray_cam @ oc
        t = b - math.sqrt(b * b - (oc @ oc - TARGET_RADIUS_M**2))
        assert out.depth_m[v, u] == pytest.approx(t * ray_cam[2], abs=0.01)
        # the target is red (inside its outline, which the pixel filter mixes with the sky)
        inner = cv2.erode(out.mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        px = out.radiance[inner]
        assert np.all(px[:, 0] > 3 * px[:, 1])


def test_floor_radiance_depth_and_box_shadow(backend):
    K = _intrinsics("640x480", 6.0)
    T_wc = _camera_towards((6.0, -2.5, 0.0))
    far_target = make_T(t=(-50.0, 0.0, 5.0))  # behind the camera
    out = backend.render(RenderView(T_wc, K, far_target, want_depth=True))
    assert out.mask is None
    s = np.asarray(SUN.direction_world) / np.linalg.norm(SUN.direction_world)
    lit = FLOOR_ALBEDO * (np.asarray(SKY.ambient) + SUN.irradiance * s[2])
    shaded = FLOOR_ALBEDO * np.asarray(SKY.ambient)
    # a sunlit floor point away from the box, and one in the shadow of its top face
    # (which falls 1 m / tan(elevation) down-sun of the base) but not under the box
    p_lit = np.array([5.0, -3.5, 0.0])
    top_shadow = BOX_CENTRE[:2] - (2 * BOX_CENTRE[2] / s[2]) * s[:2]
    p_shadow = np.append(top_shadow + 0.25 * (top_shadow - BOX_CENTRE[:2]), 0.0)
    assert np.any(np.abs(p_shadow[:2] - BOX_CENTRE[:2]) > 0.6)  # outside the footprint
    for p, expect in ((p_lit, lit), (p_shadow, shaded)):
        u, v = np.round(_project(T_wc, K, p)).astype(int)
        assert 0 <= u < K.width and 0 <= v < K.height
        np.testing.assert_allclose(out.radiance[v, u], expect, rtol=2e-3)
        # depth along the optical axis of the floor point seen through that pixel
        ray_w = T_wc[:3, :3] @ K.rays(np.array([[u, v]], float))[0]
        t = -T_wc[2, 3] / ray_w[2]
        z = (K.rays(np.array([[u, v]], float))[0] * t)[2]
        assert out.depth_m[v, u] == pytest.approx(z, abs=0.01)
    # sky: background radiance, infinite depth
    sky_rows = np.all(np.isinf(out.depth_m), axis=1)
    assert sky_rows[0] and not sky_rows[-1]
    np.testing.assert_allclose(out.radiance[0, 0], SKY.background, rtol=2e-3)


def test_extras_only_when_asked_and_occlusion_in_mask(backend):
    K = _intrinsics("320x240", 6.0)
    T_wc = _camera(yaw=math.atan2(BOX_CENTRE[1] - 0.2, BOX_CENTRE[0]), pitch=0.0, roll=0.0)
    behind_box = BOX_CENTRE + np.array([2.0, -0.3, 0.0])  # hidden by the cube
    beside_box = BOX_CENTRE + np.array([2.0, 1.5, 0.0])
    out = backend.render(RenderView(T_wc, K, make_T(t=behind_box)))
    assert out.depth_m is None and out.mask is None
    hidden = backend.render(RenderView(T_wc, K, make_T(t=behind_box), want_mask=True))
    assert hidden.mask.sum() == 0 and hidden.depth_m is None
    seen = backend.render(RenderView(T_wc, K, make_T(t=beside_box), want_mask=True))
    assert seen.mask.sum() > 3
    # the radiance does not depend on what extras were asked for
    again = backend.render(
        RenderView(T_wc, K, make_T(t=behind_box), want_mask=True, want_depth=True)
    )
    np.testing.assert_array_equal(again.radiance, out.radiance)


def test_target_in_box_shadow_is_darker(backend):
    K = _intrinsics("640x480", 36.0)
    s = np.asarray(SUN.direction_world) / np.linalg.norm(SUN.direction_world)
    in_shadow = BOX_CENTRE - 1.2 * s  # behind the cube as seen from the sun
    in_shadow[2] = max(in_shadow[2], 0.1)
    in_sun = in_shadow + np.array([0.0, 3.0, 0.0])
    means = []
    for c in (in_sun, in_shadow):
        T_wc = _camera_towards(c)
        out = backend.render(RenderView(T_wc, K, make_T(t=c), want_mask=True))
        assert out.mask.sum() > 50
        means.append(out.radiance[out.mask][:, 0].mean())
    # in the shadow only the sky lights it: its red is below albedo * ambient's upper bound
    assert means[1] < 0.6 * SKY.ambient[0] * 1.01 < means[0]


def test_lit_peer_draws_the_same_geometry(scene):
    K = _intrinsics("320x240", 6.0)
    T_wc = _camera()
    c = _point_at_pixel(T_wc, K, (100.0, 80.0), 3.0)
    lit = PyrenderBackend(scene, lit=True)
    try:
        out = lit.render(RenderView(T_wc, K, make_T(t=c), want_mask=True))
    finally:
        lit.close()
    ys, xs = np.nonzero(out.mask)
    assert np.hypot(xs.mean() - 100.0, ys.mean() - 80.0) < 0.3
    # its floor is Lambertian-ish: within 15 % of the baked value (pyrender adds Fresnel)
    s = np.asarray(SUN.direction_world) / np.linalg.norm(SUN.direction_world)
    expect = FLOOR_ALBEDO * (np.asarray(SKY.ambient) + s[2])
    np.testing.assert_allclose(out.radiance[-5, 160], expect, rtol=0.15)


def test_pixel_filter_keeps_radiance_and_softens_edges(scene, backend):
    K = _intrinsics("320x240", 6.0)
    T_wc = _camera(pitch=-0.3)  # the target against the sky
    view = RenderView(T_wc, K, make_T(t=_point_at_pixel(T_wc, K, (160, 60), 2.0)))
    raw_backend = PyrenderBackend(scene, pixel_filter_px=0.0)
    try:
        raw = raw_backend.render(view).radiance
    finally:
        raw_backend.close()
    filtered = backend.render(view).radiance
    np.testing.assert_allclose(filtered.mean(axis=(0, 1)), raw.mean(axis=(0, 1)), rtol=1e-3)
    # the steepest step between neighbours (the target's outline against the sky) is
    # smaller, and the filter blurs without shifting: the target's first moment stays put
    steps = [np.abs(np.diff(img[..., 0], axis=1)).max() for img in (raw, filtered)]
    assert steps[1] < 0.8 * steps[0]
    rows, cols = np.mgrid[30:90, 130:190]
    for img in (raw, filtered):
        w = img[30:90, 130:190, 0] - SKY.background[0]
        assert np.all(np.abs(img[30, 130:190, 0] - SKY.background[0]) < 1e-3)  # sky around
        centre = np.array([(w * cols).sum(), (w * rows).sum()]) / w.sum()
        if img is raw:
            centre_raw = centre
    np.testing.assert_allclose(centre, centre_raw, atol=0.01)


def test_bad_options_and_views_name_the_value(scene, backend):
    with pytest.raises(ValueError, match="msaa_samples=3"):
        PyrenderBackend(scene, msaa_samples=3)
    with pytest.raises(ValueError, match="pixel_filter_px=2"):
        PyrenderBackend(scene, pixel_filter_px=2)
    K = _intrinsics("320x240", 6.0)
    bad = Intrinsics(K.width, K.height, K.fx, K.fy, K.cx, K.cy, 6.0, K.pixel_m, (0.1, 0, 0, 0, 0))
    with pytest.raises(ValueError, match="distortion"):
        backend.render(RenderView(_camera(), bad, make_T()))


def test_rotated_target_is_rebaked(backend):
    """A target pose with a new rotation re-bakes its lighting in the new frame: a sphere
    turned by 90 degrees looks the same, lit from the same side."""
    K = _intrinsics("640x480", 36.0)
    T_wc = _camera(pitch=-0.3)
    c = _point_at_pixel(T_wc, K, (320, 240), 6.0)
    plain = backend.render(RenderView(T_wc, K, make_T(t=c), want_mask=True))
    turned = backend.render(RenderView(T_wc, K, make_T(rot_z(math.pi / 2), c), want_mask=True))
    assert backend._target_R is not None and np.allclose(backend._target_R, rot_z(math.pi / 2))
    both = plain.mask & turned.mask
    assert both.sum() > 0.98 * plain.mask.sum()
    diff = np.abs(plain.radiance[both] - turned.radiance[both]).mean()
    assert diff < 0.01 * plain.radiance[both].mean()
    # and the unrotated pose again
    again = backend.render(RenderView(T_wc, K, make_T(t=c)))
    np.testing.assert_allclose(again.radiance, plain.radiance, atol=1e-6)


def test_bake_of_a_compiled_scene_matches_every_vertex_tested(sand_scene):
    # the backend tests the sun's visibility only where a vertex faces the sun: the stored
    # colours must equal the Lambert bake with every vertex tested
    from synth.baked_lighting import Caster, SunOcclusion, lambert_radiance, unit_sun

    b = PyrenderBackend(sand_scene)
    static = [p for p in sand_scene.parts if p.static and p.object_index != INDEX_TARGET]
    V = np.concatenate([p.vertices + p.T_world_part[:3, 3] for p in static])
    N = np.concatenate([p.normals for p in static])
    A = np.concatenate([p.albedo for p in static])
    casters = [
        Caster.from_mesh(p.vertices + p.T_world_part[:3, 3], p.faces)
        for p in static
        if p.material in ("rock", "distractor")
    ]
    occ = SunOcclusion(unit_sun(sand_scene.sun), sand_scene.terrain, casters)
    vis = occ.visible(V)
    assert 100 < (~vis).sum() < len(V) - 100  # shadows on both terrain and casters
    want = lambert_radiance(A, N, sand_scene.sun, sand_scene.sky, vis.astype(float)) / b._scale
    (static_node,) = [n for n in b._pscene.mesh_nodes if n.mesh.is_visible]
    (prim,) = static_node.mesh.primitives
    np.testing.assert_array_equal(prim.color_0[:, :3], want.astype(np.float32))
    np.testing.assert_array_equal(prim.positions, V.astype(np.float32))
