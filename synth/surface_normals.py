"""Shading normals for the renderers' normal passes: smooth, but sharp across creases.

A compiled part carries one normal per vertex (synth.scene.vertex_normals), which is right
where the surface is smooth (terrain, spheres, rocks) and wrong across a crease: the eight
shared corners of a box average three faces into a diagonal. `crease_split` gives each
triangle corner its own normal: the vertex normal where it lies within CREASE_DEG of the
face's normal, else the face's (Blender's "auto smooth" rule). Frames as given.
"""

from __future__ import annotations

import math

import numpy as np

#: a corner whose vertex normal is further than this from its face's takes the face's
CREASE_DEG = 30.0


def crease_split(
    vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, crease_deg: float = CREASE_DEG
) -> tuple[np.ndarray, np.ndarray]:
    """(positions, normals): (3M, 3) each, triangle k's corners at rows 3k..3k+2 (no
    sharing), unit normals per `crease_deg` (see the module). A face wound against its
    vertex normals takes its normal flipped to their side."""
    V = np.asarray(vertices, float)
    F = np.asarray(faces, np.int64)
    N = np.asarray(normals, float)
    c = V[F]  # M x 3 x 3
    fn = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    length = np.linalg.norm(fn, axis=1, keepdims=True)
    fn = np.divide(fn, length, out=np.zeros_like(fn), where=length > 0)
    vn = N[F]  # M x 3 x 3
    dots = np.einsum("mkj,mj->mk", vn, fn)
    fn *= np.where(dots.sum(axis=1) < 0, -1.0, 1.0)[:, None]
    dots = np.einsum("mkj,mj->mk", vn, fn)
    sharp = dots < math.cos(math.radians(crease_deg))
    out = np.where(sharp[..., None], fn[:, None, :], vn)
    out /= np.maximum(np.linalg.norm(out, axis=2, keepdims=True), 1e-12)
    return c.reshape(-1, 3), out.reshape(-1, 3)


def world_to_camera_normals(normals_world: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """HxWx3 world-frame normals -> the camera's optical frame (R_world_cam^T n), zeros
    (no surface) kept zero; float32."""
    R = np.asarray(T_world_cam, float)[:3, :3]
    n = np.asarray(normals_world, np.float32) @ R.astype(np.float32)
    return np.ascontiguousarray(n, dtype=np.float32)
