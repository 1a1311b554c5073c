"""A scene file's `[[assets]]`: mesh files placed in the world (synth.assets reads them).

    [[assets]]
    file = "crate.glb"          # glTF/GLB, OBJ or PLY, relative to the scene file
    position_m = [6.0, -2.0]    # on the ground at (x, y): its lowest point on the terrain,
                                # or [x, y, z]: the asset's origin at that world point
    yaw_deg = 30.0              # about world z, counter-clockwise (default 0)
    scale = 1.0                 # uniform (default 1)
    class = "crate"             # its semantic class (default "object")
    albedo = [0.5, 0.3, 0.1]    # replaces the file's colours (linear RGB; default: the file's)
    casts_shadows = true        # default true
    up = "y"                    # the file's up axis (default: y for glTF, z for OBJ/PLY)

Every asset is loaded when the scene is parsed, so a broken one stops the command before
any rendering, naming the file and the fix.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hw.transforms import make_T, rot_z
from synth.compiled import INDEX_BACKGROUND, Heightfield, MeshPart

#: the material kind of an asset's parts, which both backends know
ASSET_MATERIAL = "asset"


@dataclass(frozen=True)
class AssetDef:
    """One `[[assets]]` entry (see the module doc); `file` resolved to an absolute path."""

    file: str
    position_m: tuple[float, ...]
    yaw_deg: float
    scale: float
    semantic_class: str
    albedo: tuple[float, float, float] | None
    casts_shadows: bool
    up: str | None


def parse_assets(top, scene_file: str) -> tuple[AssetDef, ...]:
    """The `[[assets]]` of a scene's top-level table (synth.scene's `_Table`), each file
    loaded once to check it."""
    from synth.assets import AssetError, load_asset
    from synth.scene import SceneError, _Table

    raw = top.get("assets", [])
    if not isinstance(raw, list):
        raise top.err("assets", "must be an array of tables ([[assets]])")
    base = Path(scene_file).resolve().parent
    out = []
    for i, a in enumerate(raw):
        t = _Table(a, f"assets[{i}]", scene_file)
        name = t.get("file")
        if not isinstance(name, str) or not name:
            raise t.err("file", f"must be the path of a mesh file, got {name!r}")
        path = (base / name).resolve()
        cls = t.get("class", "object")
        if not isinstance(cls, str) or not cls.strip():
            raise t.err("class", f"must be a non-empty name, got {cls!r}")
        shadows = t.get("casts_shadows", True)
        if not isinstance(shadows, bool):
            raise t.err("casts_shadows", f"must be true or false, got {shadows!r}")
        up = t.get("up", None)
        albedo = t.vector("albedo", 3, lo=0.0, hi=1.0) if "albedo" in t.data else None
        d = AssetDef(
            file=str(path),
            position_m=t.vector("position_m", (2, 3)),
            yaw_deg=t.number("yaw_deg", 0.0),
            scale=t.number("scale", 1.0, lo=1e-4, hi=1e4),
            semantic_class=cls.strip(),
            albedo=albedo,
            casts_shadows=shadows,
            up=up,
        )
        t.done()
        try:
            load_asset(d.file, up=d.up)
        except AssetError as exc:
            raise SceneError(f"{scene_file}: assets[{i}]: {exc}") from None
        out.append(d)
    return tuple(out)


def bounding_sphere(part: MeshPart) -> tuple[np.ndarray, float]:
    """(centre, radius) (world m) of a sphere around every vertex of a placed part."""
    V = part.vertices @ part.T_world_part[:3, :3].T + part.T_world_part[:3, 3]
    c = 0.5 * (V.min(axis=0) + V.max(axis=0))
    return c, float(np.linalg.norm(V - c, axis=1).max())


def asset_parts(hf: Heightfield, assets: tuple[AssetDef, ...]) -> list[MeshPart]:
    """One MeshPart per asset, placed in the world (named `asset0`, `asset1`, ...)."""
    from synth.assets import load_asset
    from synth.scene import vertex_normals

    parts = []
    for i, d in enumerate(assets):
        mesh = load_asset(d.file, up=d.up)
        V = mesh.vertices * d.scale
        R = rot_z(np.radians(d.yaw_deg))
        if len(d.position_m) == 2:  # its lowest point on the terrain under its origin
            x, y = d.position_m
            z = float(hf.height_at(x, y)) - float((V @ R.T)[:, 2].min())
            pos = (x, y, z)
        else:
            pos = d.position_m
        normals = vertex_normals([(V, mesh.faces, None)])[0]
        albedo = (
            np.tile(np.asarray(d.albedo, float), (len(V), 1))
            if d.albedo is not None
            else mesh.albedo.copy()
        )
        part = MeshPart(
            f"asset{i}",
            V,
            np.asarray(mesh.faces, np.int64),
            normals,
            albedo,
            ASSET_MATERIAL,
            INDEX_BACKGROUND,
            make_T(R=R, t=np.asarray(pos, float)),
            True,
            casts_shadows=d.casts_shadows,
            semantic_class=d.semantic_class,
        )
        parts.append(part)
    return parts
