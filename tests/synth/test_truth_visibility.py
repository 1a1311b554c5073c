"""`visible_fraction`: the cheap (ray) path against the rendered mask, over random views.

The instrument is the pyrender backend's pixel-centre target mask, an independent
rasteriser: from it the fraction is (mask pixels) / (silhouette pixels). Views cover
both scenes, 0.6 to 14 m, 6 to 24 mm, 320x240 and 640x480, the target in the open, pushed
over the image border, near the camera and put behind rocks, boxes and cylinders.

Measured with these views at N_VIEWS = 200 a scene (seed 1; 400 views, `MAX_RAYS` = 400):
|cheap - mask| median 0.000 on both scenes, 95th percentile 0.008 (flat) / 0.020 (sand),
max 0.032 (flat) / 0.035 (sand); the `visible` flags agreed in every view; the bbox agreed
within 1 px in 366 of 368 views with the target visible (2 on sand by 3 px). Of the 400,
54 views on flat and 77 on sand had a visible fraction between 0.05 and 0.95. (An earlier
set of 400 on seed-1 scenes: max 0.027, and one lone pixel leaking past a box edge put one
bbox 30 px wide of the cheap one, which rays on a grid cannot see.)
"""

import dataclasses
import math

import numpy as np
import pytest

from hw.optics import intrinsics_for
from hw.spec import RigSpec
from hw.transforms import invert_T, make_T
from synth.backend import RenderView, make_backend
from synth.scene import target_rest_position
from synth.truth import silhouette, target_truth

KINDS = ("open", "edge", "behind", "near")
N_VIEWS = 48  # a scene: 12 of each kind


def _look(cam: np.ndarray, at: np.ndarray, pan: float, tilt: float) -> np.ndarray:
    """OpenCV optical frame at `cam` looking at `at`, then turned by (pan, tilt) rad."""
    f = (at - cam) / np.linalg.norm(at - cam)
    x = np.cross(f, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(f, x), f], axis=1)
    cp, sp, ct, st = math.cos(pan), math.sin(pan), math.cos(tilt), math.sin(tilt)
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, ct, -st], [0, st, ct]])
    return make_T(R @ Ry @ Rx, cam)


def _views(scene, seed: int):
    rng = np.random.default_rng(seed)
    spec = RigSpec()
    occluders = [p for p in scene.parts if p.material not in ("ground", "target")]
    for i in range(N_VIEWS):
        kind = KINDS[i % 4]
        cx, cy = rng.uniform(-1, 1, 2)
        cam = np.array([cx, cy, float(scene.terrain.height_at(cx, cy)) + rng.uniform(0.3, 0.7)])
        intr = intrinsics_for(
            spec, float(rng.choice([6.0, 6.0, 12.0, 24.0])), str(rng.choice(["320x240", "640x480"]))
        )
        a = rng.uniform(-0.6, 0.6)
        if kind == "behind":  # beyond an object, on or beside the line of sight
            c = occluders[rng.integers(len(occluders))].T_world_part[:3, 3]
            d = np.array([c[0] - cam[0], c[1] - cam[1], 0.0])
            d /= np.linalg.norm(d)
            q = (
                c
                + d * rng.uniform(0.3, 1.5)
                + np.array([-d[1], d[0], 0]) * rng.uniform(-0.35, 0.35)
            )
        else:
            r = rng.uniform(0.6, 2.0) if kind == "near" else rng.uniform(2.0, 14.0)
            q = cam + r * np.array([math.cos(a), math.sin(a), 0.0])
        t = np.array(target_rest_position(scene, q[0], q[1]))
        half_h, half_v = math.atan(intr.width / 2 / intr.fx), math.atan(intr.height / 2 / intr.fy)
        if kind == "edge":  # the target's centre near or over the border
            pan = rng.choice([-1, 1]) * rng.uniform(0.8, 1.1) * half_h
            tilt = rng.uniform(-0.5, 0.5) * half_v
        else:
            pan, tilt = rng.uniform(-0.6, 0.6) * half_h, rng.uniform(-0.6, 0.6) * half_v
        yield kind, _look(cam, t, pan, tilt), intr, t


def _compare(scene, seed):
    backend = make_backend("pyrender", scene)
    rows = []
    try:
        for kind, T, intr, t in _views(scene, seed):
            out = backend.render(RenderView(T, intr, make_T(t=t), want_mask=True))
            by_mask = target_truth(scene, t, np.eye(4), T, intr, out.mask)
            ys, xs = np.nonzero(out.mask)  # the mask's own extent, by numpy
            want = (xs.min(), ys.min(), xs.max(), ys.max()) if len(xs) else None
            assert by_mask.bbox_px == want and by_mask.visible == (len(xs) > 0)
            cheap = target_truth(scene, t, np.eye(4), T, intr)
            part = scene.target_part
            V = part.vertices @ part.T_world_part[:3, :3].T + t
            sil = silhouette(V, invert_T(T), intr)
            rows.append((kind, by_mask, cheap, int(out.mask.sum()), sil))
    finally:
        backend.close()
    return rows


@pytest.mark.slow
@pytest.mark.parametrize("scene_name", ["flat", "sand"])
def test_cheap_visible_fraction_agrees_with_the_mask(scene_name, request):
    scene = request.getfixturevalue(f"{scene_name}_scene")
    rows = _compare(scene, seed=1)
    diff = np.array([abs(m.visible_fraction - c.visible_fraction) for _, m, c, _, _ in rows])
    # measured max 0.035 over 400 views (module docstring): twice that is allowed for any
    # one view; the median was 0.000, allowed 0.005
    assert diff.max() <= 0.07, sorted(diff)[-5:]
    assert np.median(diff) <= 0.005
    # the flags agreed in every measured view
    for kind, m, c, npx, _ in rows:
        assert m.visible == c.visible == (npx > 0), (kind, npx, m, c)
    # bbox: within 1 px in 366 of 368 measured views (3 px at worst, one 30 px outlier in
    # an earlier set); allow 1 in 12 views beyond 1 px
    bb = [np.abs(np.subtract(m.bbox_px, c.bbox_px)).max() for _, m, c, _, _ in rows if m.visible]
    assert sum(b > 1 for b in bb) <= len(bb) / 12, bb
    # the set covers what it should: partial views from the border and from occluders
    partial = {
        k: sum(0.05 < m.visible_fraction < 0.95 for kk, m, _, _, _ in rows if kk == k)
        for k in KINDS
    }
    assert partial["edge"] >= 4 and partial["behind"] >= 2, partial


@pytest.mark.slow
@pytest.mark.parametrize("scene_name", ["flat", "sand"])
def test_the_silhouette_count_is_the_mask_of_an_unhidden_target(scene_name, request):
    """The denominator, checked against the renderer: where the silhouette lies wholly in
    the image and the cheap path finds nothing in front of it, the mask holds as many
    pixels, to the renderer's edge rule."""
    scene = request.getfixturevalue(f"{scene_name}_scene")
    checked = 0
    for _, m, c, npx, sil in _compare(scene, seed=2):
        if c.visible_fraction == 1.0 and len(sil.xs) == sil.total_px and npx > 0:
            checked += 1
            # measured: 192 such views in 400, 29 of them off by 1 to 3 px; allowed 6 px
            assert abs(npx - sil.total_px) <= 6, (npx, sil.total_px)
            assert m.visible_fraction >= 1.0 - 6 / sil.total_px
    assert checked >= 8


def test_visible_fraction_counts_the_image_border_and_occluders(flat_scene):
    """Hand-built cases: the target's centre on the image's right border shows half its
    disc; behind a box it shows nothing; buried in the floor nothing."""
    spec = RigSpec()
    intr = intrinsics_for(spec, 12.0, "320x240")
    cam = np.array([0.0, 0.0, 0.5])
    t = np.array(target_rest_position(flat_scene, 4.0, 0.0))
    # put the centre on the pixel column x = W - 0.5 (the border): half the disc is out
    T = _look(cam, t, math.atan((intr.width - 0.5 - intr.cx) / intr.fx), 0.0)
    tt = target_truth(flat_scene, t, np.eye(4), T, intr)
    assert tt.visible and tt.visible_fraction == pytest.approx(0.5, abs=0.03)
    box = next(p for p in flat_scene.parts if p.name == "object0").T_world_part[:3, 3]
    d = (box - cam) / np.linalg.norm(box - cam)
    behind = box + d * 1.0
    behind[2] = box[2]
    hidden = target_truth(flat_scene, behind, np.eye(4), _look(cam, behind, 0, 0), intr)
    assert not hidden.visible and hidden.visible_fraction == 0.0 and hidden.bbox_px is None
    buried = np.array([4.0, 0.0, -0.4])
    b = target_truth(flat_scene, buried, np.eye(4), _look(cam, buried, 0, 0), intr)
    assert not b.visible and b.visible_fraction == 0.0


def test_a_ray_along_a_face_plane_enters_within_the_target(flat_scene):
    """A ray through the silhouette that runs (almost) parallel to a face plane the camera
    is outside of divides by ~0 there: its "entry" came out a million metres away, and the
    terrain march then stepped along it for minutes (a realistic sand mission took 782 s).
    Against a brute force: the entry is where the ray is nearest the mesh's vertices, and
    every entry lies within the target's bounding sphere."""
    from synth.truth import _convex_entry, _target_geometry

    centre = np.array(target_rest_position(flat_scene, 4.0, 0.5))
    geo = _target_geometry(flat_scene, centre)
    o = np.array([0.2, 0.1, 0.5])
    radius = float(np.linalg.norm(geo.vertices - centre, axis=1).max())
    t_far = float(np.linalg.norm(centre - o)) + radius
    outside = geo.plane_c - geo.plane_n @ o < 0
    rays = []
    for n, c in zip(geo.plane_n[outside], geo.plane_c[outside], strict=True):
        foot = centre + n * (c - n @ centre)  # a point on the face plane near the target
        d = foot - o
        d -= n * (n @ d)  # exactly along the plane
        rays.append(d / np.linalg.norm(d))
    d = np.array(rays)
    t = _convex_entry(geo, o, d)
    hit = np.isfinite(t)
    assert hit.sum() >= 0.9 * len(d)
    assert t[hit].max() <= t_far + 1e-9
    # brute force: the mesh's vertices nearest each ray lie along it at about the entry
    p = geo.vertices - o
    along = p @ d.T  # V x N
    off = np.linalg.norm(p[:, :, None] - along[:, None, :] * d.T[None], axis=1)
    t_near = along[np.argmin(off, axis=0), np.arange(len(d))]
    assert np.abs(t[hit] - t_near[hit]).max() <= 2 * radius


@pytest.mark.parametrize(
    "dist",
    [(-0.05, 0.0, 0.0, 0.0, 0.0), (0.06, -0.02, 0.0, 0.0, 0.01), (-0.12, 0.03, 1e-3, -2e-3, 0.0)],
)
def test_project_distorted_is_opencvs_plumb_bob(dist):
    """The truth's own projection through the lens against cv2.projectPoints, on points
    filling a 640x480 view out past its corners (measured agreement 1e-13 px; held 1e-9)."""
    import cv2

    from synth.truth import project_distorted

    intr = dataclasses.replace(intrinsics_for(RigSpec(), 6.0, "640x480"), dist=dist)
    rng = np.random.default_rng(3)
    z = rng.uniform(0.5, 20.0, 500)
    P = np.stack([rng.uniform(-0.5, 0.5, 500) * z, rng.uniform(-0.4, 0.4, 500) * z, z], 1)
    ref, _ = cv2.projectPoints(P.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), intr.K, dist)
    assert np.abs(project_distorted(P, intr) - ref.reshape(-1, 2)).max() < 1e-9


# -- a scene without a target -----------------------------------------------------------------


def _drop_target(scene):
    """`scene` with its target part removed, built independently of the scene loader."""
    from synth.compiled import INDEX_TARGET

    parts = [p for p in scene.parts if p.object_index != INDEX_TARGET]
    assert len(parts) == len(scene.parts) - 1
    return dataclasses.replace(scene, parts=parts, target=None)


def _view_of_target(scene, size: str = "320x240"):
    intr = intrinsics_for(RigSpec(), 12.0, size)
    t = np.array(target_rest_position(scene, 4.0, 0.0))
    return _look(np.array([0.0, 0.0, 0.5]), t, 0.05, 0.02), intr, t


def test_no_target_truth_is_absent_with_no_position(flat_scene):
    from synth.ground_truth import TargetTruth

    T, intr, _ = _view_of_target(flat_scene)
    empty = _drop_target(flat_scene)
    tt = target_truth(empty, None, np.eye(4), T, intr)
    assert tt == TargetTruth.absent()
    assert not tt.present and not tt.visible and tt.visible_fraction == 0.0
    assert tt.center_px is tt.bbox_px is tt.azimuth_rad is tt.range_m is None
    with pytest.raises(ValueError, match="has no target"):
        target_truth(empty, np.zeros(3), np.eye(4), T, intr)
    with pytest.raises(ValueError, match="has target"):
        target_truth(flat_scene, None, np.eye(4), T, intr)


@pytest.mark.parametrize("backend_name", ["pyrender", "blender"])
def test_renderers_draw_a_scene_without_target_as_the_scene_less_its_target(
    flat_scene, backend_name
):
    """Both backends: the view of a scene without a target is the view of the same scene
    with it, but for the target's pixels (and, with Cycles, its shadow and bounced light),
    and its mask is empty."""
    small = backend_name == "blender"
    T, intr, t = _view_of_target(flat_scene, "320x240")
    if small:  # a few Cycles samples on a quarter-size image: seconds
        intr = dataclasses.replace(
            intr, width=80, height=60, fx=intr.fx / 4, fy=intr.fy / 4, cx=39.5, cy=29.5
        )
    opts = {"preset": "draft", "samples": 4} if small else {}
    empty = _drop_target(flat_scene)
    outs = []
    for scene, Tt in ((flat_scene, make_T(t=t)), (empty, None)):
        b = make_backend(backend_name, scene, **opts)
        try:
            outs.append(b.render(RenderView(T, intr, Tt, want_mask=True, want_depth=True)))
        finally:
            b.close()
    full, none = outs
    assert full.mask.sum() > (20 if small else 200)  # the target fills part of the view
    assert not none.mask.any()
    import cv2

    near = cv2.dilate(full.mask.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    red = full.radiance[..., 0] / (full.radiance[..., 1] + 1e-6)
    red_none = none.radiance[..., 0] / (none.radiance[..., 1] + 1e-6)
    # where the target was, the empty scene shows no red (the floor's R/G is ~1.05)
    assert np.median(red[full.mask]) > 5 and np.median(red_none[full.mask]) < 1.5
    # its depth there is the floor's, behind the target's surface
    assert (none.depth_m[full.mask] > full.depth_m[full.mask]).all()
    if backend_name == "pyrender":  # static light baked: all else the same, bit for bit
        np.testing.assert_array_equal(none.radiance[~near], full.radiance[~near])
    else:  # path tracing: the same seed, away from the target all but its shadow's light
        far = ~cv2.dilate(near.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
        diff = np.abs(none.radiance[far] - full.radiance[far]).mean()
        assert diff < 0.02 * full.radiance[far].mean()


def test_sim_rig_frames_of_a_scene_without_target(tmp_path):
    from synth.ground_truth import TargetTruth, TruthRequest
    from synth.scene import load_scene
    from synth.sim_rig import SimRig

    text = open(load_scene("flat").source).read()
    start = text.index("[target]")
    scene_file = tmp_path / "empty.toml"
    scene_file.write_text(text[:start] + text[text.index("[[objects]]", start) :])
    rig = SimRig(scene_file, sensor_noise=False)
    try:
        assert rig.target_position() is None
        with pytest.raises(ValueError, match="has no target"):
            rig.set_target((4.0, 0.0, 0.15))
        with pytest.raises(ValueError, match="has no target"):
            rig.set_target_trajectory(lambda t: (4.0, 0.0, 0.15))
        frames, truths = rig.capture_truth(request=TruthRequest(mask=True, depth=True))
    finally:
        rig.close()
    for side, tr in truths.items():
        assert tr.target == TargetTruth.absent() and tr.target_position_world_m is None
        assert not tr.mask.any() and np.isfinite(tr.depth_m).any()
        assert frames[side].image.shape == (240, 320, 3)
