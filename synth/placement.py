"""Placing the target on the ground of a compiled scene, clear of the scene's objects.

A target is placed by its ground position (x, y) in world metres; its centre then rests on
the terrain (`synth.scene.target_rest_position`). A placement whose target would overlap an
object or a rock (their footprints: the 2-D convex hull of each part's world vertices, in
the ground plane) is refused naming the object, and a moving target's path stops where it
would first touch one (`stop_at_objects`), as a real target stops at an obstacle.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from synth.compiled import INDEX_BACKGROUND, CompiledScene
from synth.scene import SceneError, target_rest_position

#: materials of the parts a target cannot pass through (the ground is not one)
SOLID_MATERIALS = ("distractor", "rock")
#: the time step (s) at which a moving target's path is checked against the footprints
PATH_STEP_S = 0.02


class PlacementError(SceneError):
    """A target placement that cannot be: the message names the object and the fix."""


@dataclass(frozen=True)
class Footprint:
    """An object's outline on the ground: `hull_xy` its convex hull, counter-clockwise
    (K x 2, world m), `name` the scene part's name."""

    name: str
    hull_xy: np.ndarray

    @property
    def centre_xy(self) -> np.ndarray:
        return self.hull_xy.mean(axis=0)

    def distance_m(self, x: float, y: float) -> float:
        """Signed distance (m) of (x, y) from the outline: negative inside."""
        p = np.array([x, y], float)
        a = self.hull_xy
        b = np.roll(a, -1, axis=0)
        e = b - a
        t = np.clip(np.einsum("ij,ij->i", p - a, e) / np.einsum("ij,ij->i", e, e), 0.0, 1.0)
        d = float(np.min(np.linalg.norm(a + t[:, None] * e - p, axis=1)))
        # inside a counter-clockwise hull: p lies left of every edge
        inside = bool(np.all(e[:, 0] * (p[1] - a[:, 1]) - e[:, 1] * (p[0] - a[:, 0]) >= 0))
        return -d if inside else d


def _hull_ccw(xy: np.ndarray) -> np.ndarray:
    """Convex hull of 2-D points, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted({(float(x), float(y)) for x, y in np.round(xy, 9)})
    if len(pts) < 3:
        return np.array(pts, float)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], float)


def footprints(compiled: CompiledScene) -> list[Footprint]:
    """The footprint of every solid part of the scene (objects and rocks)."""
    out = []
    for p in compiled.parts:
        if p.object_index != INDEX_BACKGROUND or p.material not in SOLID_MATERIALS:
            continue
        V = np.asarray(p.vertices, float) @ p.T_world_part[:3, :3].T + p.T_world_part[:3, 3]
        out.append(Footprint(p.name, _hull_ccw(V[:, :2])))
    return out


def target_radius_m(compiled: CompiledScene) -> float:
    """The target's horizontal radius (m): half its size for a sphere or a cylinder, half
    its diagonal for a box (its yaw is free)."""
    t = compiled.target
    return t.size_m * math.sqrt(2) / 2 if t.shape == "box" else t.size_m / 2


def obstacle_at(
    compiled: CompiledScene, x: float, y: float, fps: list[Footprint] | None = None
) -> Footprint | None:
    """The first object the target would overlap with its centre over (x, y), or None."""
    r = target_radius_m(compiled)
    for fp in footprints(compiled) if fps is None else fps:
        if fp.distance_m(x, y) < r:
            return fp
    return None


def place_target(
    compiled: CompiledScene, x: float, y: float, what: str = "the target"
) -> tuple[float, float, float]:
    """The target's centre (world m) resting on the ground at (x, y); PlacementError names
    the object when the target would stand in it (`what` names the placement in it)."""
    fp = obstacle_at(compiled, x, y)
    if fp is not None:
        need = target_radius_m(compiled) - fp.distance_m(x, y)
        c = fp.centre_xy
        raise PlacementError(
            f"{what} at {x:g},{y:g} stands inside {fp.name} (centred at {c[0]:.2f},"
            f"{c[1]:.2f}); move it at least {need:.2f} m farther out"
        )
    return target_rest_position(compiled, x, y)


def stop_at_objects(
    compiled: CompiledScene, path_xy: Callable[[float], tuple[float, float]]
) -> Callable[[float], tuple[float, float]]:
    """`path_xy` (time s -> ground position, world m), stopped where the target would first
    touch an object: from then on it stays at its last clear position (checked every
    `PATH_STEP_S` s of the path; the start must be clear, see `place_target`). The returned
    function can be called at any time, in any order; the path is walked once, lazily."""
    fps = footprints(compiled)
    state = {"checked_s": 0.0, "stop_s": None}

    def walk_to(t_s: float) -> None:
        while state["stop_s"] is None and state["checked_s"] < t_s:
            nxt = state["checked_s"] + PATH_STEP_S
            if obstacle_at(compiled, *path_xy(nxt), fps=fps) is not None:
                state["stop_s"] = state["checked_s"]
            else:
                state["checked_s"] = nxt

    def stopped(t_s: float) -> tuple[float, float]:
        walk_to(t_s)
        stop = state["stop_s"]
        return path_xy(t_s if stop is None or t_s <= stop else stop)

    return stopped
