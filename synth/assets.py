"""Mesh assets from files (glTF/GLB, OBJ, PLY), read with trimesh, for any backend.

One loader per suffix in a small registry (`LOADERS`); each returns an `AssetMesh`: one
triangle mesh in the asset's own frame converted to the project's axes (x forward, y left,
z up, metres), with a per-vertex linear-RGB albedo from its material (a base colour, vertex
colours, or its texture sampled at the vertices). Files are cached by the SHA-256 of their
bytes, so a scene that names one file many times reads it once. Every problem is an
`AssetError` naming the file and the fix, raised before any rendering starts.

Axes: glTF is +Y up with the asset's front along +Z (glTF 2.0 specification, "Coordinate
System and Units"); it maps to the project's axes by x = Z, y = X, z = Y. OBJ and PLY carry
no convention: `up="z"` (the default for them) takes the file's axes as the project's,
`up="y"` converts as for glTF.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synth.scene import SceneError

#: the project's axes from a +Y-up file's axes (x = Z, y = X, z = Y); a rotation
R_PROJECT_FROM_Y_UP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
#: at most this many triangles in one asset (a scan larger than this: decimate it first)
MAX_TRIANGLES = 2_000_000


class AssetError(SceneError):
    """An asset file that cannot be used: the message names the file and the fix."""


@dataclass(frozen=True)
class AssetMesh:
    """A loaded asset: `vertices` N x 3 (m, the asset's frame in the project's axes),
    `faces` M x 3 int, `albedo` N x 3 linear RGB in [0, 1], `sha256` of the file's bytes."""

    path: str
    sha256: str
    vertices: np.ndarray
    faces: np.ndarray
    albedo: np.ndarray

    @property
    def triangles(self) -> int:
        return int(len(self.faces))

    @property
    def extent_m(self) -> np.ndarray:
        """The axis-aligned size (x, y, z) of the mesh (m)."""
        return self.vertices.max(axis=0) - self.vertices.min(axis=0)


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] to linear (IEC 61966-2-1)."""
    c = np.asarray(c, float)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _trimesh_load(path: Path, file_type: str):
    import trimesh

    try:
        loaded = trimesh.load(str(path), file_type=file_type, force="scene", process=False)
    except Exception as exc:  # noqa: BLE001 - any parser failure is the file's
        raise AssetError(
            f"asset {path}: cannot read it as {file_type.upper()} ({type(exc).__name__}: "
            f"{exc}); export it again as glTF 2.0 (.glb), OBJ or PLY"
        ) from None
    meshes = [g for g in loaded.geometry.values() if hasattr(g, "faces")]
    if not meshes or sum(len(m.faces) for m in meshes) == 0:
        raise AssetError(
            f"asset {path}: the file has no triangles (a point cloud, lines, or an empty "
            "scene); give a mesh with faces"
        )
    return loaded


def _albedo_of(mesh, path: Path) -> np.ndarray:
    """Per-vertex linear albedo of one trimesh mesh (texture sampled at the vertices)."""
    visual = mesh.visual
    if visual.kind == "texture":
        material = getattr(visual, "material", None)
        image = getattr(material, "image", None) or getattr(material, "baseColorTexture", None)
        if image is None:
            raise AssetError(
                f"asset {path}: its texture image cannot be read (a missing or unreadable "
                "file next to it); put the image beside the asset or embed it (.glb)"
            )
    try:
        colours = (visual.to_color() if visual.kind == "texture" else visual).vertex_colors
    except Exception as exc:  # noqa: BLE001 - a texture trimesh cannot sample
        raise AssetError(
            f"asset {path}: its material cannot be sampled ({type(exc).__name__}: {exc}); "
            "give the mesh vertex colours or a PNG/JPEG texture"
        ) from None
    rgb = np.asarray(colours, float)[:, :3] / 255.0
    if len(rgb) != len(mesh.vertices):
        rgb = np.broadcast_to(rgb[:1], (len(mesh.vertices), 3))
    return srgb_to_linear(rgb)


def _from_scene(loaded, path: Path, up: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, faces, albedo) of every mesh of a trimesh scene, in world (scene) axes."""
    V, F, A, offset = [], [], [], 0
    for node in loaded.graph.nodes_geometry:
        T, name = loaded.graph[node]
        mesh = loaded.geometry[name]
        if not hasattr(mesh, "faces") or len(mesh.faces) == 0:
            continue
        v = np.asarray(mesh.vertices, float) @ T[:3, :3].T + T[:3, 3]
        V.append(v)
        F.append(np.asarray(mesh.faces, np.int64) + offset)
        A.append(_albedo_of(mesh, path))
        offset += len(v)
    vertices = np.concatenate(V)
    if up == "y":
        vertices = vertices @ R_PROJECT_FROM_Y_UP.T
    return vertices, np.concatenate(F), np.concatenate(A)


def _check_gltf_images(path: Path) -> None:
    """A .gltf's external images exist and decode (PIL), else AssetError naming them."""
    import json

    import PIL.Image

    try:
        doc = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError, OSError):
        return  # not JSON: trimesh's reader names the problem
    for image in doc.get("images", []) if isinstance(doc, dict) else []:
        uri = image.get("uri") if isinstance(image, dict) else None
        if not isinstance(uri, str) or uri.startswith("data:"):
            continue
        file = path.parent / uri
        try:
            with PIL.Image.open(file) as im:
                im.load()
        except (OSError, ValueError) as exc:
            why = "does not exist" if not file.exists() else f"is no image ({exc})"
            raise AssetError(
                f"asset {path}: its texture image {file} {why}; put a PNG or JPEG there, "
                "or embed the texture (.glb)"
            ) from None


def _loader(file_type: str, default_up: str) -> Callable[[Path, str | None], tuple]:
    def load(path: Path, up: str | None) -> tuple:
        if file_type == "gltf":
            _check_gltf_images(path)
        return _from_scene(_trimesh_load(path, file_type), path, up or default_up)

    return load


#: suffix -> loader(path, up) -> (vertices, faces, albedo)
LOADERS: dict[str, Callable[[Path, str | None], tuple]] = {
    ".glb": _loader("glb", "y"),
    ".gltf": _loader("gltf", "y"),
    ".obj": _loader("obj", "z"),
    ".ply": _loader("ply", "z"),
}
_CACHE: dict[tuple[str, str | None], AssetMesh] = {}


def load_asset(path: str | Path, up: str | None = None) -> AssetMesh:
    """The mesh of an asset file (cached by its bytes' hash); AssetError names the file
    and the fix for a missing file, an unknown suffix, an unreadable mesh or texture, a
    mesh with no faces or non-finite vertices, or `up` not "y" or "z"."""
    p = Path(path)
    if up not in (None, "y", "z"):
        raise AssetError(f"asset {p}: up must be 'y' or 'z', got {up!r}")
    loader = LOADERS.get(p.suffix.lower())
    if loader is None:
        raise AssetError(
            f"asset {p}: unknown mesh format {p.suffix or '(no suffix)'!r}; give a "
            f"{', '.join(sorted(LOADERS))} file"
        )
    if not p.is_file():
        raise AssetError(f"asset {p} does not exist; give the path of a mesh file")
    digest = _sha256(p)
    key = (digest, up)
    if key not in _CACHE:
        vertices, faces, albedo = loader(p, up)
        if not np.all(np.isfinite(vertices)):
            raise AssetError(f"asset {p}: some vertices are not finite numbers; repair the mesh")
        if len(faces) > MAX_TRIANGLES:
            raise AssetError(
                f"asset {p}: {len(faces):,} triangles, more than {MAX_TRIANGLES:,}; "
                "decimate it first"
            )
        _CACHE[key] = AssetMesh(str(p), digest, vertices, faces, np.ascontiguousarray(albedo))
    return _CACHE[key]
