"""The renderer backend contract shared by pyrender (fast) and Blender Cycles (realistic)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from hw.optics import Intrinsics
from synth.compiled import CompiledScene


@dataclass(frozen=True)
class RenderView:
    """One camera view: optical-frame pose in the world (OpenCV axes), intrinsics, the
    target's pose this frame (None in a scene without a target, whose mask is empty), and
    which extra outputs to make."""

    T_world_cam: np.ndarray
    intrinsics: Intrinsics
    T_world_target: np.ndarray | None
    want_depth: bool = False
    want_mask: bool = False
    want_instances: bool = False
    want_normals: bool = False


@dataclass
class RenderOutput:
    """`radiance` HxWx3 float32 linear RGB (1.0 = white Lambertian under full sun);
    `depth_m` HxW float32 metres along the optical axis (z), inf where nothing was hit;
    `mask` HxW bool, the target's visible pixels; `instance_ids` HxW uint16, the
    `MeshPart.object_index` of the surface each pixel's centre sees (0 for the sky and for
    parts left at INDEX_BACKGROUND); `normals_cam` HxWx3 float32, the unit surface normal
    each pixel's centre sees in the camera's optical frame (OpenCV axes), zeros where
    nothing was hit. Extras are None unless asked for."""

    radiance: np.ndarray
    depth_m: np.ndarray | None = None
    mask: np.ndarray | None = None
    instance_ids: np.ndarray | None = None
    normals_cam: np.ndarray | None = None


class Backend(ABC):
    """Renders a compiled scene. One instance holds its renderer for many frames."""

    name: str

    def __init__(self, scene: CompiledScene):
        self.scene = scene

    @abstractmethod
    def render(self, view: RenderView) -> RenderOutput:
        """Render one view. Must honour the OpenCV K exactly (half-pixel conventions!)."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Free the renderer."""


def make_backend(name: str, scene: CompiledScene, **options) -> Backend:
    """Backend by name ("pyrender" or "blender"); imports the heavy library lazily."""
    if name == "pyrender":
        from synth.pyrender_backend import PyrenderBackend

        return PyrenderBackend(scene, **options)
    if name == "blender":
        from synth.blender_backend import BlenderBackend

        return BlenderBackend(scene, **options)
    raise ValueError(f"unknown backend {name!r}; choose pyrender or blender")
