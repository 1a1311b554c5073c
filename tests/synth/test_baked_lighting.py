"""Baked sun visibility and Lambert radiance against closed-form geometry."""

import math

import numpy as np
import trimesh

from synth.baked_lighting import (
    MESH_EPS_M,
    Caster,
    CasterShadows,
    heightfield_sun_visibility,
    lambert_radiance,
    mesh_sun_visibility,
    sun_visibility,
)
from synth.compiled import Heightfield, Sky, Sun


def _sun(az_deg: float, el_deg: float) -> np.ndarray:
    az, el = math.radians(az_deg), math.radians(el_deg)
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


def test_wall_in_heightfield_shadows_exactly_its_shadow_length():
    # a 1 m high wall across x in [0, 0.5), flat ground elsewhere; sun low in +x at 30 deg
    dx = 0.05
    xs = np.arange(-10, 10 + dx / 2, dx)
    h = np.zeros((11, len(xs)))
    h[:, (xs >= 0) & (xs < 0.5)] = 1.0
    hf = Heightfield(float(xs[0]), -0.25, dx, 0.05, h)
    s = _sun(0.0, 30.0)
    shadow_len = 1.0 / math.tan(math.radians(30))  # 1.732 m behind the wall (towards -x)
    x = np.array([-3.0, -shadow_len - 0.15, -shadow_len + 0.15, -1.0, -0.3, 1.0, 3.0])
    pts = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1)
    vis = heightfield_sun_visibility(pts, s, hf)
    np.testing.assert_array_equal(vis, [True, True, False, False, False, True, True])
    # a point on top of the wall sees the sun; a sun below the horizon lights nothing
    assert heightfield_sun_visibility(np.array([[0.2, 0.0, 1.0]]), s, hf).all()
    assert not heightfield_sun_visibility(pts, _sun(0, -5), hf).any()


def test_box_caster_shadow_footprint():
    # a 1 m cube floating with its base at 2 m over (0, 0); sun at azimuth 90, elevation 60
    box = trimesh.creation.box(extents=(1, 1, 1))
    v = np.asarray(box.vertices) + [0, 0, 2.5]
    caster = Caster.from_mesh(v, box.faces)
    s = _sun(90.0, 60.0)
    shift = -2.5 * s[:2] / s[2]  # centre of the cube's shadow on z = 0
    rng = np.random.default_rng(0)
    p = np.concatenate([rng.uniform(-3, 3, (4000, 2)), np.zeros((4000, 1))], axis=1)
    vis = mesh_sun_visibility(p, s, [caster])
    # the shadow of a cube is the union of the shadows of its bottom and top faces
    d_bot = np.abs(p[:, :2] - (-2.0 * s[:2] / s[2]))
    d_top = np.abs(p[:, :2] - (-3.0 * s[:2] / s[2]))
    in_bot, in_top = np.all(d_bot < 0.5, axis=1), np.all(d_top < 0.5, axis=1)
    margin_bot, margin_top = np.all(d_bot < 0.48, axis=1), np.all(d_top < 0.48, axis=1)
    assert np.all(~vis[margin_bot | margin_top])
    # points clearly outside both faces' shadows and the strip between them are lit
    far = np.linalg.norm(p[:, :2] - shift, axis=1) > 2.0
    assert np.all(vis[far])
    assert (~vis).sum() > 0.9 * (in_bot | in_top).sum()
    # points above the cube, or with the cube behind them, are lit
    assert mesh_sun_visibility(np.array([[0.0, 0.0, 3.5], [0.0, 3.0, 0.0]]), s, [caster]).all()
    # the combination with a flat heightfield changes nothing
    flat = Heightfield(-10.0, -10.0, 1.0, 1.0, np.zeros((21, 21)))
    np.testing.assert_array_equal(sun_visibility(p, s, flat, [caster]), vis)


def test_lambert_radiance():
    sun = Sun(tuple(_sun(0.0, 40.0)), irradiance=1.2, color=(1.0, 0.9, 0.8))
    sky = Sky(ambient=(0.2, 0.25, 0.3), background=(0.5, 0.6, 0.9))
    albedo = np.array([[0.5, 0.4, 0.3], [0.5, 0.4, 0.3], [0.5, 0.4, 0.3]])
    normals = np.array([[0, 0, 1.0], [0, 0, -1.0], [0, 0, 2.0]])  # unnormalised is fine
    r = lambert_radiance(albedo, normals, sun, sky, np.array([1.0, 1.0, 0.0]))
    cos = math.sin(math.radians(40))
    np.testing.assert_allclose(
        r[0], albedo[0] * (np.array(sky.ambient) + 1.2 * cos * np.array(sun.color))
    )
    np.testing.assert_allclose(r[1], albedo[1] * sky.ambient)  # facing away
    np.testing.assert_allclose(r[2], albedo[2] * sky.ambient)  # in shadow


def test_caster_shadows_match_every_ray_against_every_triangle():
    # ellipsoidal rocks and a thin box, random points around and on them (their own
    # vertices: self-shadowing); the pruned 2-D test against Moller-Trumbore in 3-D of
    # every ray with every triangle, in small chunks so that chunking is exercised too
    rng = np.random.default_rng(3)
    casters = []
    for k in range(6):
        m = trimesh.creation.icosphere(subdivisions=int(rng.integers(1, 4)), radius=0.6)
        scale, centre = rng.uniform(0.6, 1.4, 3), rng.uniform([-3, -3, 0.2], [3, 3, 2])
        v = np.asarray(m.vertices) * scale + centre
        if k == 5:
            m = trimesh.creation.box(extents=(1.5, 0.2, 1.0))
            v = np.asarray(m.vertices) + [0, 0, 0.6]
        casters.append(Caster.from_mesh(v, m.faces))
    T = np.concatenate([c.triangles_world for c in casters])
    own = [c.triangles_world[:, 0] for c in casters]
    p = np.concatenate([rng.uniform([-5, -5, 0], [5, 5, 2.5], (1500, 3)), *own])
    s = _sun(-30.0, 50.0)
    vis = CasterShadows(s, casters, chunk_elems=5000).visible(p)

    class OneBand(CasterShadows):  # each disc one band along v: the plain u bisection
        MAX_BANDS = 1

    one = OneBand(s, casters, chunk_elems=5000)
    assert one._bands.max() <= 3 < CasterShadows(s, casters)._bands.max()
    np.testing.assert_array_equal(one.visible(p), vis)
    e1, e2 = T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]
    pv = np.cross(s, e2)
    det = np.einsum("mj,mj->m", e1, pv)
    tv = p[:, None, :] - T[None, :, 0]
    qv = np.cross(tv, e1[None])
    u = np.einsum("nmj,mj->nm", tv, pv) / det
    w = (qv @ s) / det
    t = np.einsum("nmj,mj->nm", qv, e2) / det
    inside = (u >= 0) & (w >= 0) & (u + w <= 1) & (np.abs(det) > 1e-12)
    hidden = (inside & (t > MESH_EPS_M)).any(axis=1)
    # a hit within 1 um of the threshold could go either way in rounding: none here
    assert not (inside & (np.abs(t - MESH_EPS_M) < 1e-6)).any()
    assert 300 < hidden.sum() < len(p) - 300  # both kinds well represented
    np.testing.assert_array_equal(~vis, hidden)


def test_caster_shadows_edge_cases():
    # no points; no casters; a caster seen edge-on along the sun (casts nothing) beside
    # one that shades; points in no caster's reach
    s = _sun(0.0, 90.0)  # straight down: the vertical fin is edge-on
    fin = Caster.from_mesh(
        np.array([[0.0, -1, 0.5], [0.0, 1, 0.5], [0.0, 0, 1.5]]), np.array([[0, 1, 2]])
    )
    roof = Caster.from_mesh(
        np.array([[2.0, -1, 1], [4.0, -1, 1], [3.0, 1, 1]]), np.array([[0, 1, 2]])
    )
    shadows = CasterShadows(s, [fin, roof])
    assert shadows.visible(np.zeros((0, 3))).shape == (0,)
    p = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [3.0, 0.0, 2.0], [30.0, 0.0, 0.0]])
    np.testing.assert_array_equal(shadows.visible(p), [True, False, True, True])
    assert CasterShadows(s, []).visible(p).all()
    assert CasterShadows(s, [fin]).visible(p).all()


def test_shadows_from_meshes_equal_those_of_casters():
    rng = np.random.default_rng(8)
    meshes = []
    for _ in range(5):
        m = trimesh.creation.icosphere(subdivisions=2, radius=0.5)
        centre = rng.uniform([-3, -3, 0.8], [3, 3, 2])
        meshes.append((m.vertices * rng.uniform(0.5, 1.5, 3) + centre, m.faces))
    s = _sun(40.0, 60.0)
    a = CasterShadows(s, [Caster.from_mesh(v, f) for v, f in meshes])
    b = CasterShadows.from_meshes(s, meshes)
    np.testing.assert_array_equal(a.radii, b.radii)
    np.testing.assert_array_equal(a.centres2, b.centres2)
    p = rng.uniform([-5, -5, -0.5], [5, 5, 0.3], (3000, 3))
    vis = a.visible(p)
    assert 100 < (~vis).sum() < len(p) - 100
    np.testing.assert_array_equal(b.visible(p), vis)
    assert CasterShadows.from_meshes(s, []).visible(p).all()


def _march_every_step(p, s, hf):
    """The heightfield march looking the surface up at every step (the plain version)."""
    from synth.baked_lighting import TERRAIN_EPS_M

    visible = np.ones(len(p), bool)
    hmax = float(hf.heights.max())
    ny, nx = hf.heights.shape
    dt = 0.5 * min(hf.dx, hf.dy) / max(float(np.hypot(s[0], s[1])), 1e-6)
    active, t = np.flatnonzero(p[:, 2] < hmax), dt
    while active.size:
        q = p[active] + t * s
        inside = (q[:, 0] >= hf.x0) & (q[:, 0] <= hf.x0 + (nx - 1) * hf.dx)
        inside &= (q[:, 1] >= hf.y0) & (q[:, 1] <= hf.y0 + (ny - 1) * hf.dy)
        blocked = inside & (q[:, 2] < hf.height_at(q[:, 0], q[:, 1]) - TERRAIN_EPS_M)
        visible[active[blocked]] = False
        active = active[inside & ~blocked & (q[:, 2] < hmax)]
        t += dt
    return visible


def test_heightfield_visibility_equals_the_march_at_every_step():
    # rough random relief, points on it, just above it and below it, suns low and high
    rng = np.random.default_rng(4)
    h = np.cumsum(np.cumsum(rng.normal(0, 0.01, (60, 80)), 0), 1)
    hf = Heightfield(-4.0, -3.0, 0.1, 0.1, h - h.mean())
    x, y = rng.uniform(-4.5, 4.5, 4000), rng.uniform(-3.5, 3.5, 4000)
    z = hf.height_at(x, y) + rng.choice([0.0, 0.004, 0.006, -0.01, 0.05], 4000)
    p = np.stack([x, y, z], axis=1)
    shaded = []
    for az, el in ((20.0, 8.0), (200.0, 15.0), (300.0, 70.0)):
        s = _sun(az, el)
        want = _march_every_step(p, s, hf)
        shaded.append(int((~want).sum()))
        np.testing.assert_array_equal(heightfield_sun_visibility(p, s, hf), want)
    assert min(shaded[:2]) > 300 and max(shaded) < len(p) - 300, shaded
