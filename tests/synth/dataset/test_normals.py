"""Surface normals from both renderers against analytic geometry: the flat scene's floor
(a plane: world +z in the camera frame) and its target sphere ((p - c) / |p - c|, with p
the pixel's surface point from its own depth), and the normals PNG round trip."""

import numpy as np
import pytest

from hw.optics import intrinsics_for
from hw.spec import RigSpec
from hw.transforms import make_T
from synth.backend import RenderView, make_backend
from synth.dataset.labels import INDEX_TERRAIN, label_parts
from synth.dataset.normals import normals_to_png16, png16_to_normals
from synth.scene import compile_scene, load_scene


def _view_of_target():
    """The flat scene and a camera 1.2 m up at the origin looking at its sphere (12 mm)."""
    scene, _ = label_parts(compile_scene(load_scene("flat"), 0))
    c = np.array(scene.target.position_world_m)
    cam = np.array([0.0, 0.0, 1.2])
    z = (c - cam) / np.linalg.norm(c - cam)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = make_T(np.stack([x, np.cross(z, x), z], 1), cam)
    intr = intrinsics_for(RigSpec(), 12.0, "320x240")
    view = RenderView(T, intr, make_T(t=c), want_depth=True, want_instances=True, want_normals=True)
    return scene, view, c


def _angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def _errors(out, view, centre):
    """Angles (deg) between rendered and analytic normals on the floor and the sphere."""
    n, ids, depth = out.normals_cam, out.instance_ids, out.depth_m
    R, t = view.T_world_cam[:3, :3], view.T_world_cam[:3, 3]
    floor = ids == INDEX_TERRAIN
    floor_err = _angles_deg(n[floor], R.T @ np.array([0.0, 0.0, 1.0]))
    v, u = np.nonzero(ids == 1)
    rays = np.linalg.solve(view.intrinsics.K, np.stack([u, v, np.ones_like(u)]).astype(float))
    p = rays.T * depth[v, u][:, None]
    want = p - R.T @ (centre - t)
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    sphere_err = _angles_deg(n[v, u], want)
    assert floor.sum() > 10000 and len(u) > 1000  # both fill much of the view
    sky = ids == 0
    return floor_err, sphere_err, n[sky]


def test_pyrender_normals_are_the_plane_and_the_sphere():
    scene, view, centre = _view_of_target()
    b = make_backend("pyrender", scene)
    try:
        out = b.render(view)
    finally:
        b.close()
    floor, sphere, sky = _errors(out, view, centre)
    # measured: floor 0.04 deg max (half-float colour buffer), sphere median 0.08, max
    # 0.34 deg (the icosphere's facets: its smooth normals are not the sphere's between
    # vertices); bounds with a margin of ~1.5x to 3x
    assert floor.max() < 0.1
    assert np.median(sphere) < 0.2 and sphere.max() < 0.6
    assert not sky.any()
    norms = np.linalg.norm(out.normals_cam[out.instance_ids > 0], axis=-1)
    assert np.allclose(norms, 1.0, atol=1e-5)


def test_normals_png_round_trip_within_its_step():
    rng = np.random.default_rng(3)
    n = rng.normal(size=(7, 9, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    n[2, 3] = 0.0  # no surface
    back = png16_to_normals(normals_to_png16(n))
    assert np.isnan(back[2, 3]).all()
    ok = ~np.isnan(back[..., 0])
    assert np.abs(back[ok] - n[ok]).max() <= 1.0 / 65535 + 1e-7


@pytest.mark.blender
def test_blender_normals_are_the_plane_and_the_sphere():
    pytest.importorskip("bpy")
    scene, view, centre = _view_of_target()
    b = make_backend("blender", scene, preset="draft", samples=4, denoise=False)
    try:
        out = b.render(view)
    finally:
        b.close()
    floor, sphere, sky = _errors(out, view, centre)
    assert not sky.any()
    # Cycles' Normal pass carries the floor's grit bump and averages a pixel's samples
    # (edge pixels mix surfaces, or the sky's zero): measured (4 samples) floor median
    # 0.84 deg, 90th percentile 1.5; sphere 0.33 and 0.70; bounds about twice those
    assert np.median(floor) < 1.7 and np.percentile(floor, 90) < 3.0
    assert np.median(sphere) < 0.7 and np.percentile(sphere, 90) < 1.5
    surface = out.instance_ids > 0
    assert (~out.normals_cam[surface].any(axis=-1)).mean() < 0.01  # few edge pixels lack one


def test_dataset_normals_follow_the_lens_and_warp_as_ids_do(tmp_path):
    """`--normals` under the realistic profile (lens distortion, exposure warp): a normal
    exactly where the instance image sees a surface, the flat floor's the world's +z in
    the camera's true frame (capture.json's T_world_cam)."""
    import json

    import cv2

    from cli.main import main

    out = tmp_path / "n"
    args = ["dataset", "--resolution", "320x240", "--seed", "2", "--scene", "flat"]
    assert main([*args, "--count", "1", "--normals", "--out", str(out)]) == 0
    sdir = out / "samples" / "000000"
    cap = json.loads((sdir / "capture.json").read_text())
    for side, cam in cap["cameras"].items():
        assert any(cam["dist"])  # the realistic lens
        n = png16_to_normals(cv2.imread(str(sdir / f"{side}_normals.png"), -1), bgr=True)
        ids = cv2.imread(str(sdir / f"{side}_instances.png"), -1)
        assert np.array_equal(~np.isnan(n[..., 0]), ids > 0)
        R = np.array(cam["T_world_cam"])[:3, :3]
        floor = n[ids == INDEX_TERRAIN]
        err = _angles_deg(floor, R.T @ np.array([0.0, 0.0, 1.0]))
        assert len(floor) > 1000 and err.max() < 0.1  # pyrender's 0.04 deg, and the PNG's step
