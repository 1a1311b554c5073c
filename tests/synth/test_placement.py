"""synth.placement against independent geometry: scipy's convex hull and a brute-force
distance to densely sampled outline points."""

import numpy as np
import pytest
from matplotlib.path import Path as MplPath
from scipy.spatial import ConvexHull

from synth.placement import (
    PATH_STEP_S,
    PlacementError,
    footprints,
    obstacle_at,
    place_target,
    stop_at_objects,
    target_radius_m,
)
from synth.scene import compile_scene, load_scene, target_rest_position


@pytest.fixture(scope="module", params=["flat", "sand"])
def scene(request):
    return compile_scene(load_scene(request.param), 0)


def test_footprints_are_the_convex_hulls_of_the_parts(scene):
    fps = {f.name: f for f in footprints(scene)}
    solid = [p for p in scene.parts if p.material in ("distractor", "rock")]
    assert solid and set(fps) == {p.name for p in solid}
    rng = np.random.default_rng(0)
    for p in solid:
        V = p.vertices @ p.T_world_part[:3, :3].T + p.T_world_part[:3, 3]
        hull = ConvexHull(V[:, :2])
        ring = V[hull.vertices, :2]
        path = MplPath(ring)
        # brute force: distance to 200 points on each edge of scipy's hull
        edges = [
            ring[i] + np.linspace(0, 1, 200)[:, None] * (ring[(i + 1) % len(ring)] - ring[i])
            for i in range(len(ring))
        ]
        dense = np.concatenate(edges)
        for q in ring.mean(axis=0) + rng.normal(0, 0.6, (40, 2)):
            d = fps[p.name].distance_m(*q)
            want = np.min(np.linalg.norm(dense - q, axis=1))
            assert abs(abs(d) - want) < 2e-3, (p.name, q)
            assert (d < 0) == path.contains_point(q), (p.name, q)


def test_a_placement_inside_an_object_is_refused_naming_it(scene):
    fp = footprints(scene)[0]
    x, y = fp.centre_xy
    with pytest.raises(PlacementError, match=rf"--target-xyz at .* stands inside {fp.name}"):
        place_target(scene, float(x), float(y), "--target-xyz")
    # the scene's own target place is clear, and rests on the terrain there
    tx, ty, _ = scene.target.position_world_m
    assert place_target(scene, tx, ty) == target_rest_position(scene, tx, ty)


def test_a_path_through_an_object_stops_at_its_edge(scene):
    fp = footprints(scene)[0]
    c = fp.centre_xy
    start = c + np.array([-3.0, 0.0])
    while obstacle_at(scene, *start) is not None:
        start = start + np.array([-0.5, 0.0])
    speed = 0.5  # m/s, straight at the object's centre

    def path(t):
        return (float(start[0] + speed * t), float(start[1]))

    stopped = stop_at_objects(scene, path)
    end = np.array(stopped(60.0))
    assert end[0] < c[0]  # it never went through
    assert obstacle_at(scene, *end) is None
    # it stopped within one path step of touching the object
    clearance = fp.distance_m(*end) - target_radius_m(scene)
    assert 0 <= clearance <= speed * PATH_STEP_S + 1e-9
    # before it stopped, it is where the path says; afterwards it stays put
    assert stopped(0.5) == path(0.5)
    assert stopped(30.0) == stopped(60.0) == tuple(end)
