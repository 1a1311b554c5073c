"""The renderer-agnostic compiled scene: what both backends draw.

A scene file (``scenes/*.toml``) compiles, for a seed, into triangle meshes with per-vertex
albedo, one sun and a sky, and a terrain that can be queried for height. Geometry is in the
world frame (REP-103: x forward, y left, z up; metres). The target is a separate part with
its own pose so that it can move between frames without recompiling anything; a scene
without a target has no such part (`CompiledScene.target` None).

Colours are *linear* RGB albedo in [0, 1]; backends return linear radiance and the sensor
model (``synth.sensor``) turns it into 8-bit sRGB-encoded pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

#: object indices in masks and Blender's IndexOB pass
INDEX_BACKGROUND = 0
INDEX_TARGET = 1


@dataclass
class MeshPart:
    """One triangle mesh in its own frame, placed in the world by `T_world_part`.

    `vertices` Nx3 float (m, part frame), `faces` Mx3 int, `normals` Nx3 unit vertex
    normals (part frame), `albedo` Nx3 linear RGB in [0, 1]. `material` names the surface
    kind ("sand", "floor", "target", "rock", "distractor") for backends with real materials.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    albedo: np.ndarray
    material: str
    object_index: int = INDEX_BACKGROUND
    T_world_part: np.ndarray = field(default_factory=lambda: np.eye(4))
    #: True for parts whose lighting can be baked (static): everything but the target
    static: bool = True
    #: whether the part shadows the sun (an asset may not: `casts_shadows = false`)
    casts_shadows: bool = True
    #: the semantic class of an asset's part (None for the built-in kinds)
    semantic_class: str | None = None


@dataclass(frozen=True)
class Sun:
    """A distant light. `direction_world` points from the scene towards the sun (unit)."""

    direction_world: tuple[float, float, float]
    irradiance: float  # linear radiance multiplier of a white Lambertian surface facing it
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class Sky:
    """Uniform ambient (sky) light, linear RGB, plus the background colour seen above it."""

    ambient: tuple[float, float, float]
    background: tuple[float, float, float]


@dataclass(frozen=True)
class Heightfield:
    """Terrain height z(x, y) on a regular grid (m). heights[iy, ix] at (x0 + ix*dx, y0 + iy*dy)."""

    x0: float
    y0: float
    dx: float
    dy: float
    heights: np.ndarray

    def cell_of(self, x: np.ndarray | float, y: np.ndarray | float):
        """(ix, iy): the grid cell whose corners `height_at` interpolates at (x, y) (m)."""
        ny, nx = self.heights.shape
        fx = np.clip((np.asarray(x, float) - self.x0) / self.dx, 0, nx - 1 - 1e-9)
        fy = np.clip((np.asarray(y, float) - self.y0) / self.dy, 0, ny - 1 - 1e-9)
        return np.floor(fx).astype(int), np.floor(fy).astype(int)

    def height_at(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Bilinear height (m); points outside the grid take the nearest edge."""
        ny, nx = self.heights.shape
        fx = np.clip((np.asarray(x, float) - self.x0) / self.dx, 0, nx - 1 - 1e-9)
        fy = np.clip((np.asarray(y, float) - self.y0) / self.dy, 0, ny - 1 - 1e-9)
        ix, iy = np.floor(fx).astype(int), np.floor(fy).astype(int)
        tx, ty = fx - ix, fy - iy
        h = self.heights
        return (
            h[iy, ix] * (1 - tx) * (1 - ty)
            + h[iy, ix + 1] * tx * (1 - ty)
            + h[iy + 1, ix] * (1 - tx) * ty
            + h[iy + 1, ix + 1] * tx * ty
        )


@dataclass(frozen=True)
class TargetInfo:
    """The red target: shape ("sphere", "box", "cylinder"), size (m: diameter, edge, or
    diameter with height equal to it), centre position in the world (m), albedo."""

    shape: str
    size_m: float
    position_world_m: tuple[float, float, float]
    albedo: tuple[float, float, float]

    @property
    def bounding_radius_m(self) -> float:
        if self.shape == "box":
            return self.size_m * np.sqrt(3) / 2
        if self.shape == "cylinder":
            return self.size_m * np.sqrt(2) / 2
        return self.size_m / 2


@dataclass
class CompiledScene:
    """Everything a backend needs. `target_part` is the target mesh; `target` is None (and
    no part has INDEX_TARGET) for a scene without a target."""

    name: str
    seed: int
    parts: list[MeshPart]
    target: TargetInfo | None
    sun: Sun
    sky: Sky
    terrain: Heightfield
    #: kind of ground: "flat" or "sand" (backends choose materials by it)
    ground: str
    #: occluders for cheap visibility: (centre xyz, radius) of every non-terrain part
    occluder_spheres: list[tuple[np.ndarray, float]] = field(default_factory=list)

    @property
    def has_target(self) -> bool:
        """Whether the scene has a target (a scene file without [target] has none)."""
        return self.target is not None

    @property
    def target_part(self) -> MeshPart:
        """The target's mesh; a ValueError for a scene without a target."""
        part = next((p for p in self.parts if p.object_index == INDEX_TARGET), None)
        if part is None:
            raise ValueError(f"scene {self.name!r} has no target")
        return part

    def with_target_at(self, position_world_m: tuple[float, float, float]) -> CompiledScene:
        """A shallow copy with the target moved (the target part's pose changes only); a
        ValueError for a scene without a target."""
        if self.target is None:
            raise ValueError(f"scene {self.name!r} has no target to move")
        pos = tuple(float(v) for v in position_world_m)
        parts = []
        for p in self.parts:
            if p.object_index == INDEX_TARGET:
                T = p.T_world_part.copy()
                T[:3, 3] = pos
                p = replace(p, T_world_part=T)
            parts.append(p)
        return replace(self, parts=parts, target=replace(self.target, position_world_m=pos))
