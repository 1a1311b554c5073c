"""Scene files (``scenes/*.toml``) -> validated scene definitions -> compiled geometry.

`load_scene("sand")` reads a built-in scene, `load_scene(path)` any file of the same
schema; `compile_scene(scene, seed)` turns it into a `CompiledScene` that both renderers
draw. The same (scene, seed) always compiles to the same geometry. World frame REP-103
(x forward, y left, z up), metres; colours linear RGB albedo. A scene file without a
`[target]` table is a scene with no target (`SceneDef.target` and `CompiledScene.target`
None): it compiles, renders and has truth like any other, the truth saying the target is
absent.
"""

from __future__ import annotations

import difflib
import functools
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import trimesh

from hw.transforms import make_T, rot_z
from synth.compiled import (
    INDEX_BACKGROUND,
    INDEX_TARGET,
    CompiledScene,
    Heightfield,
    MeshPart,
    Sky,
    Sun,
    TargetInfo,
)

SCENES_DIR = Path(__file__).resolve().parent.parent / "scenes"
SHAPES = ("sphere", "box", "cylinder")
#: the flat skirt that carries the ground from the terrain grid's border to the horizon (m)
SKIRT_RADIUS_M = 400.0


class SceneError(ValueError):
    """A scene name or scene file is wrong; the message names the file and key."""


@dataclass(frozen=True)
class Wave:
    amplitude_m: float
    wavelength_m: float
    direction_deg: float


@dataclass(frozen=True)
class TerrainDef:
    centre_m: tuple[float, float]
    size_m: tuple[float, float]
    cell_m: float
    border_fade_m: float
    albedo: tuple[float, float, float]
    albedo_variation: float
    roughness_m: float
    roughness_scale_m: float
    waves: tuple[Wave, ...]


@dataclass(frozen=True)
class ObjectDef:
    kind: str  # "target" or "distractor"
    shape: str
    size_m: float
    position_m: tuple[float, ...]  # (x, y) on the ground, or (x, y, z) centre
    albedo: tuple[float, float, float]


@dataclass(frozen=True)
class RocksDef:
    count: int
    radius_m: tuple[float, float]
    region_m: tuple[tuple[float, float], tuple[float, float]]
    keep_clear_m: float
    albedo: tuple[float, float, float]


@dataclass(frozen=True)
class LightDef:
    sun_azimuth_deg: float
    sun_elevation_deg: float
    sun_irradiance: float
    ambient: tuple[float, float, float]
    sky: tuple[float, float, float]


@dataclass(frozen=True)
class SceneDef:
    name: str
    description: str
    ground: str
    terrain: TerrainDef
    #: the red target, None for a scene without one (a scene file with no [target] table)
    target: ObjectDef | None
    objects: tuple[ObjectDef, ...]
    rocks: RocksDef
    light: LightDef
    source: str
    #: mesh files placed in the world (synth.scene_assets)
    assets: tuple = ()


def builtin_scenes() -> list[str]:
    """Names of the scenes shipped in scenes/."""
    return sorted(p.stem for p in SCENES_DIR.glob("*.toml"))


def load_scene(name_or_path: str | Path, require_target: bool = True) -> SceneDef:
    """A built-in scene by name ("flat", "sand") or a scene file by path. A file without
    a [target] table is refused ("target is missing") unless `require_target` is False,
    when it loads as a scene with no target (`SceneDef.target` None)."""
    p = Path(name_or_path)
    if p.suffix != ".toml":
        if str(name_or_path) not in builtin_scenes():
            raise SceneError(
                f"unknown scene {str(name_or_path)!r}; built-in scenes are "
                f"{', '.join(builtin_scenes())}, or give the path of a .toml scene file"
            )
        p = SCENES_DIR / f"{name_or_path}.toml"
    if not p.is_file():
        raise SceneError(f"scene file {p} does not exist")
    try:
        data = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{p}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:  # unreadable, or not text
        why = getattr(exc, "strerror", None) or type(exc).__name__
        raise SceneError(f"cannot read scene file {p} ({why}); give a TOML scene file") from None
    return _parse(data, str(p), require_target)


# --- parsing with errors that name file and key ------------------------------------------


class _Table:
    def __init__(self, data: Any, path: str, file: str):
        if not isinstance(data, dict):
            raise SceneError(f"{file}: {path or 'top level'} must be a table")
        self.data, self.path, self.file = data, path, file
        self.used: set[str] = set()

    def _key(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def err(self, key: str, msg: str) -> SceneError:
        return SceneError(f"{self.file}: {self._key(key)} {msg}")

    def get(self, key: str, default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                close = difflib.get_close_matches(key, [str(k) for k in self.data], n=1)
                hint = f" (found {close[0]!r}: misspelt?)" if close else ""
                raise self.err(key, f"is missing{hint}")
            return default
        return self.data[key]

    def number(self, key: str, default: Any = ..., lo: float = -math.inf, hi: float = math.inf):
        v = self.get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.err(key, f"must be a number, got {v!r}")
        if not lo <= v <= hi:
            raise self.err(key, f"must be in [{lo}, {hi}], got {v}")
        return float(v)

    def vector(
        self, key: str, n: int | tuple[int, ...], default: Any = ..., lo=-math.inf, hi=math.inf
    ):
        v = self.get(key, default)
        ns = (n,) if isinstance(n, int) else n
        if not isinstance(v, list) or len(v) not in ns:
            raise self.err(key, f"must be a list of {' or '.join(map(str, ns))} numbers, got {v!r}")
        out = []
        for x in v:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not lo <= x <= hi:
                raise self.err(key, f"must hold numbers in [{lo}, {hi}], got {v!r}")
            out.append(float(x))
        return tuple(out)

    def table(self, key: str, default: Any = ...) -> _Table:
        return _Table(self.get(key, default), self._key(key), self.file)

    def done(self) -> None:
        unknown = set(self.data) - self.used
        if unknown:
            k = sorted(unknown)[0]
            raise self.err(
                k, f"is not a known key; known keys here: {', '.join(sorted(self.used))}"
            )


def _albedo(t: _Table, key: str = "albedo") -> tuple[float, float, float]:
    return t.vector(key, 3, lo=0.0, hi=1.0)


def _object(t: _Table, kind: str) -> ObjectDef:
    shape = t.get("shape", "sphere")
    if shape not in SHAPES:
        raise t.err("shape", f"must be one of {', '.join(SHAPES)}, got {shape!r}")
    obj = ObjectDef(
        kind=kind,
        shape=shape,
        size_m=t.number("size_m", lo=0.01, hi=10.0),
        position_m=t.vector("position_m", (2, 3)),
        albedo=_albedo(t),
    )
    t.done()
    return obj


def _parse(data: dict, file: str, require_target: bool = True) -> SceneDef:
    top = _Table(data, "", file)
    name = top.get("name")
    ground = top.get("ground")
    if ground not in ("flat", "sand"):
        raise top.err("ground", f"must be 'flat' or 'sand', got {ground!r}")
    description = top.get("description", "")

    tt = top.table("terrain")
    waves_raw = tt.get("waves", [])
    if not isinstance(waves_raw, list):
        raise tt.err("waves", "must be an array of tables ([[terrain.waves]])")
    waves = []
    for i, w in enumerate(waves_raw):
        wt = _Table(w, f"terrain.waves[{i}]", file)
        waves.append(
            Wave(
                wt.number("amplitude_m", lo=0.0, hi=5.0),
                wt.number("wavelength_m", lo=0.05, hi=1000.0),
                wt.number("direction_deg"),
            )
        )
        wt.done()
    terrain = TerrainDef(
        centre_m=tt.vector("centre_m", 2),
        size_m=tt.vector("size_m", 2, lo=1.0, hi=500.0),
        cell_m=tt.number("cell_m", lo=0.02, hi=10.0),
        border_fade_m=tt.number("border_fade_m", 0.0, lo=0.0),
        albedo=_albedo(tt),
        albedo_variation=tt.number("albedo_variation", 0.0, lo=0.0, hi=0.5),
        roughness_m=tt.number("roughness_m", 0.0, lo=0.0, hi=1.0),
        roughness_scale_m=tt.number("roughness_scale_m", 1.0, lo=0.05),
        waves=tuple(waves),
    )
    if terrain.size_m[0] / terrain.cell_m * terrain.size_m[1] / terrain.cell_m > 1_000_000:
        raise tt.err("cell_m", "gives more than a million terrain cells; use a larger cell")
    tt.done()

    has = "target" in data or require_target  # a missing table: "target is missing"
    target = _object(top.table("target"), "target") if has else None
    objs_raw = top.get("objects", [])
    if not isinstance(objs_raw, list):
        raise top.err("objects", "must be an array of tables ([[objects]])")
    objects = []
    for i, o in enumerate(objs_raw):
        ot = _Table(o, f"objects[{i}]", file)
        kind = ot.get("kind", "distractor")
        if kind != "distractor":
            raise ot.err(
                "kind", f"must be 'distractor' (the target has its own table), got {kind!r}"
            )
        objects.append(_object(ot, kind))

    rt = top.table("rocks", {"count": 0, "albedo": [0.3, 0.3, 0.3]})
    region = rt.get("region_m", [[0.0, 1.0], [0.0, 1.0]])
    if (
        not isinstance(region, list)
        or len(region) != 2
        or not all(isinstance(r, list) and len(r) == 2 for r in region)
    ):
        raise rt.err("region_m", "must be [[x_min, x_max], [y_min, y_max]]")
    count = rt.get("count", 0)
    if isinstance(count, bool) or not isinstance(count, int) or not 0 <= count <= 500:
        raise rt.err("count", f"must be an integer 0..500, got {count!r}")
    rocks = RocksDef(
        count=count,
        radius_m=rt.vector("radius_m", 2, [0.05, 0.2], lo=0.005, hi=2.0),
        region_m=(tuple(map(float, region[0])), tuple(map(float, region[1]))),
        keep_clear_m=rt.number("keep_clear_m", 1.0, lo=0.0),
        albedo=_albedo(rt),
    )
    rt.done()

    lt = top.table("light")
    light = LightDef(
        sun_azimuth_deg=lt.number("sun_azimuth_deg"),
        sun_elevation_deg=lt.number("sun_elevation_deg", lo=1.0, hi=90.0),
        sun_irradiance=lt.number("sun_irradiance", lo=0.0, hi=10.0),
        ambient=lt.vector("ambient", 3, lo=0.0, hi=5.0),
        sky=lt.vector("sky", 3, lo=0.0, hi=5.0),
    )
    lt.done()
    from synth.scene_assets import parse_assets

    assets = parse_assets(top, file)
    top.done()
    return SceneDef(
        name=str(name),
        description=str(description),
        ground=ground,
        terrain=terrain,
        target=target,
        objects=tuple(objects),
        rocks=rocks,
        light=light,
        source=file,
        assets=assets,
    )


# --- compilation -------------------------------------------------------------------------


@functools.lru_cache(maxsize=8)
def _terrain_grid(centre_m, size_m, cell_m: float, border_fade_m: float):
    """What a terrain grid of this extent keeps from one seed to the next (read-only):
    the x and y coordinates (m, 1-D and meshed), the border fade's weight per grid point
    (None without a fade), the grid's vertices with z = 0 and its faces (CCW from above)."""
    nx = int(round(size_m[0] / cell_m)) + 1
    ny = int(round(size_m[1] / cell_m)) + 1
    x0 = centre_m[0] - size_m[0] / 2
    y0 = centre_m[1] - size_m[1] / 2
    xs = x0 + np.arange(nx) * cell_m
    ys = y0 + np.arange(ny) * cell_m
    X, Y = np.meshgrid(xs, ys)
    fade = None
    if border_fade_m > 0:
        edge = np.minimum.reduce([X - xs[0], xs[-1] - X, Y - ys[0], ys[-1] - Y])
        s = np.clip(edge / border_fade_m, 0.0, 1.0)
        fade = s * s * (3 - 2 * s)
    V = np.stack([X.ravel(), Y.ravel(), np.zeros(nx * ny)], axis=1)
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    F = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]).astype(np.int64)
    for arr in (xs, ys, X, Y, V, F) + (() if fade is None else (fade,)):
        arr.flags.writeable = False
    return float(x0), float(y0), xs, ys, X, Y, fade, V, F


def terrain_heightfield(t: TerrainDef, seed: int) -> Heightfield:
    """The terrain grid: waves (seeded phases), smooth seeded roughness, border fade."""
    rng = np.random.default_rng([seed, 1])
    x0, y0, xs, ys, X, Y, fade, _, _ = _terrain_grid(
        t.centre_m, t.size_m, t.cell_m, t.border_fade_m
    )
    Z = np.zeros_like(X)
    for w in t.waves:
        d = math.radians(w.direction_deg)
        phase = rng.uniform(0, 2 * math.pi)
        Z += w.amplitude_m * np.sin(
            2 * math.pi * (X * math.cos(d) + Y * math.sin(d)) / w.wavelength_m + phase
        )
    if t.roughness_m > 0:
        Z += _smooth_noise(rng, X.shape, t.roughness_scale_m / t.cell_m) * t.roughness_m
    if fade is not None:
        Z *= fade
    return Heightfield(x0, y0, t.cell_m, t.cell_m, Z)


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], scale_cells: float):
    """Unit-std Gaussian noise low-passed to a correlation length of `scale_cells`."""
    from scipy.ndimage import gaussian_filter

    n = gaussian_filter(rng.standard_normal(shape), sigma=max(scale_cells / 2, 0.5), mode="wrap")
    return n / (n.std() + 1e-12)


def _terrain_mesh(hf: Heightfield, t: TerrainDef, seed: int) -> MeshPart:
    """The terrain's mesh: the grid of `t` (cached across seeds) at the heights of `hf`,
    the heightfield `terrain_heightfield(t, seed)` made."""
    ny, nx = hf.heights.shape
    *_, V, F = _terrain_grid(t.centre_m, t.size_m, t.cell_m, t.border_fade_m)
    V = V.copy()
    V[:, 2] = hf.heights.ravel()
    gy, gx = np.gradient(hf.heights, hf.dy, hf.dx)
    N = np.stack([-gx.ravel(), -gy.ravel(), np.ones(nx * ny)], axis=1)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    rng = np.random.default_rng([seed, 2])
    var = 1 + t.albedo_variation * _smooth_noise(rng, (ny, nx), 2.0).ravel()
    albedo = np.clip(np.asarray(t.albedo)[None, :] * var[:, None], 0, 1)
    return MeshPart("terrain", V, F, N, albedo, "ground")


def _skirt_mesh(hf: Heightfield, t: TerrainDef) -> MeshPart:
    """A flat ring at z=0 from the grid's border out to SKIRT_RADIUS_M."""
    ny, nx = hf.heights.shape
    x1, y1 = hf.x0 + (nx - 1) * hf.dx, hf.y0 + (ny - 1) * hf.dy
    cx, cy = (hf.x0 + x1) / 2, (hf.y0 + y1) / 2
    R = SKIRT_RADIUS_M
    inner = np.array([[hf.x0, hf.y0], [x1, hf.y0], [x1, y1], [hf.x0, y1]])
    outer = np.array([[cx - R, cy - R], [cx + R, cy - R], [cx + R, cy + R], [cx - R, cy + R]])
    V = np.concatenate([inner, outer])
    V = np.concatenate([V, np.zeros((8, 1))], axis=1)
    F = []
    for i in range(4):
        j = (i + 1) % 4
        F += [[i, 4 + i, 4 + j], [i, 4 + j, j]]
    F = np.array(F, dtype=np.int64)
    N = np.tile([0.0, 0.0, 1.0], (8, 1))
    albedo = np.tile(np.asarray(t.albedo), (8, 1))
    return MeshPart("skirt", V, F, N, albedo, "ground")


def _trimesh():
    """trimesh, imported when a scene is first compiled (~0.4 s with scipy's parts): a
    process that only reads scene files (the dataset's parent, say) never pays it."""
    import trimesh

    return trimesh


def _shape_mesh(shape: str, size_m: float) -> trimesh.Trimesh:
    """trimesh's mesh of a shape of size `size_m` (m; the slow reference of _shape_arrays)."""
    trimesh = _trimesh()
    if shape == "sphere":
        return trimesh.creation.icosphere(subdivisions=3, radius=size_m / 2)
    if shape == "box":
        return trimesh.creation.box(extents=(size_m, size_m, size_m))
    return trimesh.creation.cylinder(radius=size_m / 2, height=size_m, sections=32)


@functools.lru_cache(maxsize=4)
def _icosphere_topology(subdivisions: int):
    """What trimesh's icosphere builds that does not depend on the radius: the
    icosahedron's vertices, each subdivision's (K, 2) vertex pairs whose midpoints it
    appends (in trimesh's order), and the final faces (read-only)."""
    tm = _trimesh()
    ico = tm.creation.icosahedron()
    v0, f = np.array(ico.vertices, float), np.array(ico.faces, np.int64)
    v, pairs = v0, []
    for _ in range(subdivisions):
        edges = np.sort(tm.geometry.faces_to_edges(f), axis=1)
        unique, _inverse = tm.grouping.unique_rows(edges)
        pairs.append(edges[unique])
        v, f = tm.remesh.subdivide(v, f)
    for a in (v0, f, *pairs):
        a.flags.writeable = False
    return v0, tuple(pairs), f


def _icosphere(subdivisions: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of trimesh.creation.icosphere(subdivisions, radius), with the
    same arithmetic (so the same bits) but none of trimesh's per-mesh bookkeeping."""
    v, pairs, faces = _icosphere_topology(subdivisions)
    radius = float(radius)
    for p in pairs:
        v = np.vstack((v, v[p].mean(axis=1)))
        scalar = np.sqrt(np.dot(v**2, [1, 1, 1]))
        unit = v / scalar.reshape((-1, 1))
        v += unit * (radius - scalar).reshape((-1, 1))
    if not pairs:
        scalar = np.sqrt(np.dot(v**2, [1, 1, 1]))
        v = v + (v / scalar.reshape((-1, 1))) * (radius - scalar).reshape((-1, 1))
    return v, faces


@functools.lru_cache(maxsize=4)
def _unit_shape(shape: str):
    """trimesh's box or cylinder of size 1 m (vertices, faces, face normals or None), which
    scales to any size exactly: trimesh builds both as unit coordinates times the size
    (checked bit for bit in tests/synth/test_scene.py). The box's face normals are
    trimesh's stored ones, which its vertex normals use."""
    m = _shape_mesh(shape, 1.0)
    v, f = np.array(m.vertices, float), np.array(m.faces, np.int64)
    fn = np.array(m.face_normals, float) if shape == "box" else None
    for a in (v, f) if fn is None else (v, f, fn):
        a.flags.writeable = False
    return v, f, fn


def _shape_arrays(shape: str, size_m: float):
    """(vertices (m, object frame), faces, face normals or None) of `_shape_mesh(shape,
    size_m)`, the same numbers without building a trimesh."""
    if shape == "sphere":
        v, f = _icosphere(3, size_m / 2)
        return v, f, None
    v, f, fn = _unit_shape(shape)
    return v * float(size_m), f, fn


def _half_height(shape: str, size_m: float) -> float:
    return size_m / 2


def vertex_normals(meshes: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]]):
    """Unit vertex normals of each (vertices, faces, face normals or None) mesh, as trimesh's
    `Trimesh.vertex_normals` computes them (face normals weighted by the corner angles,
    Thuerrner & Wuethrich 1998) and with its own triangle helpers, but all meshes in one
    batch and summed by `np.bincount` instead of a scipy sparse matrix built per mesh
    (which summed in the same order). `face normals` stands for normals a trimesh holds
    already (its box's); None computes them from the triangles. Frames as given."""
    from trimesh import util

    if not meshes:
        return []
    sizes = [len(v) for v, _, _ in meshes]
    starts = np.cumsum([0] + sizes[:-1])
    V = np.concatenate([np.asarray(v, float) for v, _, _ in meshes])
    F = np.concatenate(
        [np.asarray(f, np.int64) + o for (_, f, _), o in zip(meshes, starts, strict=True)]
    )
    fn, valid, angles = _face_normals_and_angles(V, F)
    if not valid.all():  # trimesh pads degenerate faces' normals with zeros
        padded = np.zeros((len(F), 3))
        padded[valid] = fn
        fn = padded
    f0 = 0
    for _, f, given in meshes:
        if given is not None:
            fn[f0 : f0 + len(f)] = given
        f0 += len(f)
    ok = util.diagonal_dot(fn, fn) > 0.5  # faces without a normal add nothing
    if not ok.all():
        F, fn, angles = F[ok], fn[ok], angles[ok]
    flat = F.ravel()
    if not angles.all():  # thin faces with zero angles: trimesh's equal weights
        weight = np.bincount(flat, weights=angles.ravel(), minlength=len(V))
        angles = np.where(weight[F] > 0.0, angles, 1.0)
    terms = (angles[:, :, None] * fn[:, None, :]).reshape(-1, 3)
    summed = np.stack(
        [np.bincount(flat, weights=terms[:, k], minlength=len(V)) for k in range(3)], axis=1
    )
    N = util.unitize(summed)
    return [N[a : a + n] for a, n in zip(starts, sizes, strict=True)]


def _face_normals_and_angles(V: np.ndarray, F: np.ndarray):
    """trimesh.triangles.normals (unit normals of the valid faces, the valid mask) and
    trimesh.triangles.angles (corner angles, rad; zero for degenerate faces) of the
    triangles `V[F]`, with the same arithmetic (numpy's cross product written out,
    trimesh's unitize and row dot) but each edge made once and contiguous."""
    from trimesh import util
    from trimesh.constants import tol

    c0, c1, c2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    e01, e02, e12 = c1 - c0, c2 - c0, c2 - c1
    cross = np.empty_like(e01)  # numpy.cross(e01, e12): a1 b2 - a2 b1, a2 b0 - a0 b2, ...
    cross[:, 0] = e01[:, 1] * e12[:, 2] - e01[:, 2] * e12[:, 1]
    cross[:, 1] = e01[:, 2] * e12[:, 0] - e01[:, 0] * e12[:, 2]
    cross[:, 2] = e01[:, 0] * e12[:, 1] - e01[:, 1] * e12[:, 0]
    normals, valid = util.unitize(cross, check_valid=True)
    u, v, w = util.unitize(e01), util.unitize(e02), util.unitize(e12)
    angles = np.zeros((len(F), 3))
    angles[:, 0] = np.arccos(np.clip(util.diagonal_dot(u, v), -1, 1))
    angles[:, 1] = np.arccos(np.clip(util.diagonal_dot(-u, w), -1, 1))
    angles[:, 2] = np.pi - angles[:, 0] - angles[:, 1]
    angles[(angles < tol.merge).any(axis=1), :] = 0.0
    return normals, valid, angles


def mesh_part(
    name: str, mesh: trimesh.Trimesh, albedo, material: str, index: int, pos, static=True
) -> MeshPart:
    """A compiled-scene part: `mesh` (object frame, m) with one linear `albedo`, placed at
    world position `pos` (m); `index` is its instance-id class (synth.compiled)."""
    return _part(
        name,
        np.asarray(mesh.vertices, float),
        np.asarray(mesh.faces, np.int64),
        np.asarray(mesh.vertex_normals, float),
        albedo,
        material,
        index,
        pos,
        static,
    )


def _part(name, vertices, faces, normals, albedo, material, index, pos, static=True):
    albedo_v = np.tile(np.asarray(albedo, float), (len(vertices), 1))
    return MeshPart(
        name,
        vertices,
        faces,
        normals,
        albedo_v,
        material,
        index,
        make_T(t=np.asarray(pos, float)),
        static,
    )


def _ground_positions(hf: Heightfield, objs) -> list[tuple[float, float, float]]:
    """Each object's centre (m, world): as given, or resting on the terrain at its (x, y)
    (the terrain under all of them looked up at once, the same numbers as one by one)."""
    flat = [o.position_m for o in objs if len(o.position_m) == 2]
    ground = iter(hf.height_at(*np.array(flat, float).T) if flat else ())
    out = []
    for o in objs:
        if len(o.position_m) == 3:
            out.append(o.position_m)  # centre given
        else:
            x, y = o.position_m
            out.append((x, y, float(next(ground)) + _half_height(o.shape, o.size_m)))
    return out


def _rocks(hf: Heightfield, r: RocksDef, keep_clear: list[np.ndarray], seed: int):
    """Rock placements, each an icosphere with a seeded bump, stretch and yaw: a list of
    (name, vertices (m, part frame), faces, albedo, centre (m, world)) and their bounding
    spheres. The draws come in a fixed order per try, so a rejected try shifts nothing."""
    rng = np.random.default_rng([seed, 3])
    rocks, spheres = [], []
    clear = np.array([np.asarray(c, float)[:2] for c in keep_clear]).reshape(-1, 2)
    tries = 0
    v, faces = _icosphere(2, 1.0)  # trimesh's unit icosphere, bit for bit
    while len(rocks) < r.count and tries < 100 * max(r.count, 1):
        tries += 1
        x = rng.uniform(*r.region_m[0])
        y = rng.uniform(*r.region_m[1])
        rad = rng.uniform(*r.radius_m)
        p = np.array([x, y])
        if _too_close(p, clear, r.keep_clear_m + rad):
            continue
        bump = 1 + 0.25 * np.sin(v @ rng.normal(size=3) * 2.5 + rng.uniform(0, 6))
        scale = np.array([1.0, rng.uniform(0.7, 1.1), rng.uniform(0.45, 0.8)]) * rad
        yaw = rng.uniform(0, 2 * math.pi)
        verts = (v * bump[:, None] * scale) @ rot_z(yaw).T
        shade = np.clip(np.asarray(r.albedo) * rng.uniform(0.8, 1.2), 0, 1)
        rocks.append((f"rock{len(rocks)}", verts, faces, shade, x, y, 0.25 * scale[2], rad))
        clear = np.concatenate([clear, p[None, :]])
    # the ground under every rock at once (the same arithmetic, element by element)
    ground = hf.height_at(np.array([rk[4] for rk in rocks]), np.array([rk[5] for rk in rocks]))
    out = []
    for (name, verts, faces, shade, x, y, dz, rad), g in zip(rocks, ground, strict=True):
        z = float(g) + dz
        out.append((name, verts, faces, shade, (x, y, z)))
        spheres.append((np.array([x, y, z]), float(rad * 1.25)))
        keep_clear.append(np.array([x, y, z]))
    return out, spheres


def _too_close(p: np.ndarray, centres: np.ndarray, limit: float) -> bool:
    """Whether any centre (K x 2, m) lies closer to `p` (2,) than `limit` (m), decided as
    `np.linalg.norm(p - c) < limit` decides it for each (its BLAS dot may round otherwise
    than a vectorised sum, so those within rounding of the limit are asked that way)."""
    if not len(centres):
        return False
    d = np.sqrt(((centres - p) ** 2).sum(axis=1))
    if bool((d < limit - 1e-9 * (1 + limit)).any()):
        return True
    near = np.flatnonzero(np.abs(d - limit) <= 1e-9 * (1 + limit))
    return any(np.linalg.norm(p - centres[k]) < limit for k in near)


def compile_scene(scene: SceneDef, seed: int = 0) -> CompiledScene:
    """Geometry, materials and light of `scene` for `seed` (deterministic)."""
    hf = terrain_heightfield(scene.terrain, seed)
    parts = [_terrain_mesh(hf, scene.terrain, seed), _skirt_mesh(hf, scene.terrain)]
    # (name, vertices, faces, face normals or None, albedo, material, index, pos, static)
    meshes = []
    tgt = scene.target
    placed = _ground_positions(hf, ([] if tgt is None else [tgt]) + list(scene.objects))
    tpos, object_pos = (None, placed) if tgt is None else (placed[0], placed[1:])
    keep = [np.zeros(3)]
    if tgt is not None:
        tv, tf, tfn = _shape_arrays(tgt.shape, tgt.size_m)
        meshes.append(("target", tv, tf, tfn, tgt.albedo, "target", INDEX_TARGET, tpos, False))
        keep.append(np.asarray(tpos))
    spheres = []
    for i, (o, pos) in enumerate(zip(scene.objects, object_pos, strict=True)):
        ov, of, ofn = _shape_arrays(o.shape, o.size_m)
        meshes.append(
            (f"object{i}", ov, of, ofn, o.albedo, "distractor", INDEX_BACKGROUND, pos, True)
        )
        rad = TargetInfo(o.shape, o.size_m, pos, o.albedo).bounding_radius_m
        spheres.append((np.asarray(pos, float), rad))
        keep.append(np.asarray(pos, float))
    rocks, rock_spheres = _rocks(hf, scene.rocks, keep, seed)
    for name, rv, rf, shade, pos in rocks:
        meshes.append((name, rv, rf, None, shade, "rock", INDEX_BACKGROUND, pos, True))
    spheres += rock_spheres
    normals = vertex_normals([(m[1], m[2], m[3]) for m in meshes])
    for m, n in zip(meshes, normals, strict=True):
        parts.append(_part(m[0], m[1], m[2], n, m[4], m[5], m[6], m[7], m[8]))
    if scene.assets:
        from synth.scene_assets import asset_parts, bounding_sphere

        for part in asset_parts(hf, scene.assets):
            parts.append(part)
            spheres.append(bounding_sphere(part))
    L = scene.light
    az, el = math.radians(L.sun_azimuth_deg), math.radians(L.sun_elevation_deg)
    sun_dir = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
    return CompiledScene(
        name=scene.name,
        seed=seed,
        parts=parts,
        target=None if tgt is None else TargetInfo(tgt.shape, tgt.size_m, tpos, tgt.albedo),
        sun=Sun(sun_dir, L.sun_irradiance),
        sky=Sky(L.ambient, L.sky),
        terrain=hf,
        ground=scene.ground,
        occluder_spheres=spheres,
    )


def target_rest_position(compiled: CompiledScene, x: float, y: float) -> tuple[float, float, float]:
    """Centre of the scene's target resting on the terrain at (x, y); a SceneError for a
    scene without a target."""
    t = compiled.target
    if t is None:
        raise SceneError(f"scene {compiled.name!r} has no target to place")
    return (x, y, float(compiled.terrain.height_at(x, y)) + _half_height(t.shape, t.size_m))
