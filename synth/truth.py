"""Ground truth of the target in one camera view.

`visible_fraction` has one definition, whichever path computes it: the share of the
target's projected area that the camera sees, counted in pixels,

    visible_fraction = (pixels whose centre sees the target)
                       / (pixels whose centre the target's silhouette covers),

where the silhouette is the target's unoccluded projection on the image's pixel lattice
*extended beyond the image border*, so occlusion by the terrain, by objects and by the
border all lower it. The denominator is geometry: the target meshes are convex, so the
silhouette is the convex hull of the projected vertices (clipped at the renderer's near
plane), and its pixel-centre count is taken row by row. The numerator:

- from the rendered mask (when one was rendered): its pixel count (the backends' masks
  are pixel-centre masks);
- cheaply (closed loops, no render): rays through the silhouette's in-image pixel
  centres (all of them up to `MAX_RAYS`, an even grid of them beyond) meet the target's
  convex mesh, and each is tested against the terrain (a march over the heightfield
  with the terrain mesh's own triangulation) and the triangles of every other object
  (Moller-Trumbore after a bounding-sphere cull); the visible share of the rays times
  the in-image share of the silhouette is the fraction.

`visible` is True when at least one pixel sees the target (mask) or one ray does (cheap);
the bbox bounds those pixels. A scene without a target has truth too: the target is
absent (`TargetTruth.absent()`: not visible, no centre, bearing or range). Units: metres,
world frame, OpenCV pixels (centre of the top-left pixel at (0, 0)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from hw.kinematics import bearing_of_direction
from hw.optics import Intrinsics
from hw.transforms import apply_T, invert_T
from synth.compiled import CompiledScene, Heightfield
from synth.ground_truth import TargetTruth

#: rays cast per view at most (the cheap path); beyond, an even grid of pixels is cast
MAX_RAYS = 400
#: the renderers' near clip plane (m): target parts nearer the camera are not drawn
NEAR_M = 0.05
#: a ray counts as blocked by the terrain when it passes this far below it (m)
TERRAIN_EPS_M = 1e-3
#: an occluder hit must lie this far (m) in front of the target's surface along the ray
HIT_EPS_M = 1e-3
#: silhouettes taller than this (px) are counted by area, not row by row
_MAX_ROWS = 8192
_GROUND_MATERIALS = ("ground",)


def target_truth(
    scene: CompiledScene,
    target_world: np.ndarray | None,
    T_world_robot: np.ndarray,
    T_world_cam: np.ndarray,
    intr: Intrinsics,
    mask: np.ndarray | None = None,
) -> TargetTruth:
    """Truth of the target (centre `target_world`, m) seen by a camera at `T_world_cam`.

    With `mask` (HxW bool, the rendered target pixels) visibility, bbox and the fraction's
    numerator come from it; without, from rays (see the module docstring). A scene
    without a target (`target_world` None) gives `TargetTruth.absent()`.
    """
    if target_world is None or not scene.has_target:
        if target_world is not None or scene.has_target:
            raise ValueError(
                f"scene {scene.name!r} {'has' if scene.has_target else 'has no'} target but "
                f"the target position is {'None' if target_world is None else 'given'}"
            )
        return TargetTruth.absent()
    target_world = np.asarray(target_world, float)
    T_cam_world = invert_T(T_world_cam)
    c_cam = apply_T(T_cam_world, target_world[None])[0]
    center = intr.project(c_cam[None])[0]
    origin = T_world_cam[:3, 3]
    d_robot = T_world_robot[:3, :3].T @ (target_world - origin)
    az, el = bearing_of_direction(d_robot[None])
    rng_m = float(np.linalg.norm(target_world - origin))

    geo = _target_geometry(scene, target_world)
    sil = silhouette(geo.vertices, T_cam_world, intr)
    if mask is not None:
        mask = np.asarray(mask, bool)
        if mask.shape != (intr.height, intr.width):
            raise ValueError(f"mask shape {mask.shape} != image ({intr.height}, {intr.width})")
        # the mask's pixel count and extent by OpenCV (~10x np.nonzero on 640x480)
        m8 = np.ascontiguousarray(mask).view(np.uint8)
        n = int(cv2.countNonZero(m8))
        visible = n > 0
        x, y, w, h = cv2.boundingRect(m8)
        bbox = (int(x), int(y), int(x + w - 1), int(y + h - 1)) if visible else None
        fraction = n / max(sil.total_px, n) if visible else 0.0
    else:
        fraction, bbox = _cast_fraction(scene, geo, sil, T_world_cam, intr)
        visible = bbox is not None
    return TargetTruth(
        visible=bool(visible),
        center_px=(float(center[0]), float(center[1])) if c_cam[2] > 0 else None,
        bbox_px=bbox,
        azimuth_rad=float(az[0]),
        elevation_rad=float(el[0]),
        range_m=rng_m,
        visible_fraction=float(fraction),
    )


# --- the target's silhouette ---------------------------------------------------------------


@dataclass(frozen=True)
class _TargetGeometry:
    vertices: np.ndarray  # Nx3 world (m)
    plane_n: np.ndarray  # Fx3 outward unit normals of the convex mesh's faces
    plane_c: np.ndarray  # F: n . x <= c inside
    centre: np.ndarray  # (3,) world (m): the mesh is built around it
    radius_m: float  # of the bounding sphere about `centre`


_PLANE_CACHE: list = [None, None]


def _target_geometry(scene: CompiledScene, target_world: np.ndarray) -> _TargetGeometry:
    """The target mesh placed at `target_world` (its face planes cached per scene)."""
    part = scene.target_part
    R = part.T_world_part[:3, :3]
    key = (id(part.vertices), R.tobytes())
    if _PLANE_CACHE[0] != key:
        tri = part.vertices[part.faces] @ R.T  # centred at the target's centre
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        norm = np.linalg.norm(n, axis=1)
        ok = norm > 1e-12
        n = n[ok] / norm[ok, None]
        c = np.einsum("ij,ij->i", n, tri[ok, 0])
        n[c < 0] *= -1  # outward: the convex mesh contains its centre
        V = part.vertices @ R.T
        _PLANE_CACHE[:] = [key, (V, n, np.abs(c), float(np.linalg.norm(V, axis=1).max()))]
    V, n, c, radius = _PLANE_CACHE[1]
    centre = np.asarray(target_world, float)
    return _TargetGeometry(V + centre, n, c + n @ centre, centre, radius)


@dataclass(frozen=True)
class Silhouette:
    """The target's projection on the extended pixel lattice.

    `total_px`: pixel centres it covers, in the image or not; `rows`, `c0`, `c1`: its span
    of columns [c0, c1] on each image row (clipped to the image; empty where c1 < c0);
    `hull_px`: the convex outline (Kx2, px), or None when nothing of the target lies in
    front of the near plane.
    """

    total_px: int
    rows: np.ndarray
    c0: np.ndarray
    c1: np.ndarray
    hull_px: np.ndarray | None

    @property
    def n_in(self) -> int:
        """Pixels of the silhouette inside the image."""
        return int(np.maximum(self.c1 - self.c0 + 1, 0).sum())

    @property
    def xs(self) -> np.ndarray:
        return self.pixels()[0]

    @property
    def ys(self) -> np.ndarray:
        return self.pixels()[1]

    def pixels(self, box=None, stride: int = 1, phase: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(xs, ys) of the in-image silhouette pixels inside `box` (x0, y0, x1, y1,
        inclusive; None: all) whose x and y are both `phase` modulo `stride`."""
        rows, c0, c1 = self.rows, self.c0, self.c1
        if box is not None:
            x0, y0, x1, y1 = box
            sel = (rows >= y0) & (rows <= y1)
            rows, c0, c1 = rows[sel], np.maximum(c0[sel], x0), np.minimum(c1[sel], x1)
        if stride > 1:
            sel = (rows - phase) % stride == 0
            rows, c0, c1 = rows[sel], c0[sel], c1[sel]
            c0 = c0 + (phase - c0) % stride
        n = np.maximum((c1 - c0) // stride + 1, 0)
        ys = np.repeat(rows, n)
        first = np.repeat(c0 - stride * np.concatenate([[0], np.cumsum(n)[:-1]]), n)
        xs = stride * np.arange(int(n.sum())) + first
        return xs.astype(int), ys.astype(int)


def project_distorted(points_cam: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Nx3 points in the optical frame (m, z > 0) -> Nx2 pixels through the lens's
    distortion: OpenCV's plumb_bob model (k1, k2, p1, p2, k3), as cv2.projectPoints has
    it, in numpy (a fifth of projectPoints' time for a target's few hundred vertices)."""
    if not any(intr.dist):
        return intr.project(points_cam)
    k1, k2, p1, p2, k3 = (float(v) for v in intr.dist)
    P = np.asarray(points_cam, float).reshape(-1, 3)
    x, y = P[:, 0] / P[:, 2], P[:, 1] / P[:, 2]
    xy, x2, y2 = x * y, x * x, y * y
    r2 = x2 + y2
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x2)
    yd = y * radial + p1 * (r2 + 2.0 * y2) + 2.0 * p2 * xy
    return np.stack([intr.fx * xd + intr.cx, intr.fy * yd + intr.cy], axis=1)


def silhouette(vertices_world: np.ndarray, T_cam_world: np.ndarray, intr: Intrinsics) -> Silhouette:
    """Pixel centres covered by the projection of a convex mesh (vertices, world m)."""
    none = np.zeros(0, int)
    empty = Silhouette(0, none, none, none, None)
    P = apply_T(T_cam_world, vertices_world)
    front = P[:, 2] > NEAR_M
    if not front.any():
        return empty
    if not front.all():  # clip at the near plane: the hull of the vertices in front plus
        # the near-plane crossings of every vertex pair (a superset of the mesh's edges)
        a, b = P[front], P[~front]
        t = (NEAR_M - a[:, None, 2]) / (b[None, :, 2] - a[:, None, 2])
        cross = a[:, None] + t[..., None] * (b[None] - a[:, None])
        P = np.concatenate([a, cross.reshape(-1, 3)])
    uv = project_distorted(P, intr)
    hull = cv2.convexHull(uv.astype(np.float32)).reshape(-1, 2).astype(float)
    if len(hull) < 3:
        return Silhouette(0, none, none, none, hull)
    r0, r1 = math.ceil(hull[:, 1].min()), math.floor(hull[:, 1].max())
    total = None
    if r1 - r0 + 1 > _MAX_ROWS:  # huge: its area is its pixel count to well under 1e-3
        x, y = hull[:, 0], hull[:, 1]
        total = int(round(0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1)))))
        r0, r1 = max(r0, 0), min(r1, intr.height - 1)
    rows = np.arange(r0, r1 + 1)
    if len(rows) == 0:
        return Silhouette(total or 0, none, none, none, hull)
    lo, hi = _row_spans(hull, rows.astype(float))
    c0, c1 = np.ceil(lo).astype(np.int64), np.floor(hi).astype(np.int64)
    if total is None:
        total = int(np.maximum(c1 - c0 + 1, 0).sum())
    inside = (rows >= 0) & (rows < intr.height)
    c0, c1 = np.maximum(c0[inside], 0), np.minimum(c1[inside], intr.width - 1)
    return Silhouette(total, rows[inside], c0, c1, hull)


def _row_spans(hull: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x extent [lo, hi] of a convex polygon on each horizontal line y = row."""
    p, q = hull, np.roll(hull, -1, axis=0)
    y0, y1 = p[:, 1][None], q[:, 1][None]
    r = rows[:, None]
    dy = y1 - y0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (r - y0) / dy
    hit = (dy != 0) & (t >= 0) & (t <= 1)
    x = p[:, 0][None] + t * (q[:, 0] - p[:, 0])[None]
    lo = np.where(hit, x, np.inf).min(axis=1)
    hi = np.where(hit, x, -np.inf).max(axis=1)
    return lo, hi


# --- rays ------------------------------------------------------------------------------------


def _cast_fraction(scene, geo, sil: Silhouette, T_world_cam, intr):
    """(visible_fraction, bbox or None) from rays through the silhouette's pixels."""
    n_in = sil.n_in
    if sil.total_px == 0 or n_in == 0:
        return 0.0, None
    stride = 1 if n_in <= MAX_RAYS else int(math.ceil(math.sqrt(n_in / MAX_RAYS)))
    xs, ys = sil.pixels(stride=stride, phase=stride // 2)
    if stride > 1 and len(xs) < MAX_RAYS // 4:  # a thin sliver the grid misses
        xs, ys = sil.pixels()
        k = int(math.ceil(len(xs) / MAX_RAYS))
        xs, ys = xs[k // 2 :: k], ys[k // 2 :: k]
    ok = _rays_see_target(scene, geo, xs, ys, T_world_cam, intr)
    if not ok.any():
        return 0.0, None
    fraction = min(1.0, (n_in / sil.total_px) * float(ok.mean()))
    if ok.all():  # nothing hides the rays: the silhouette's in-image extent is the bbox
        full = np.flatnonzero(sil.c1 >= sil.c0)
        box = (
            int(sil.c0[full].min()),
            int(sil.rows[full].min()),
            int(sil.c1[full].max()),
            int(sil.rows[full].max()),
        )
        return fraction, box
    box = [int(xs[ok].min()), int(ys[ok].min()), int(xs[ok].max()), int(ys[ok].max())]
    if stride > 1:
        box = _grow_box(scene, geo, sil, T_world_cam, intr, box, stride)
    return fraction, tuple(box)


def _grow_box(scene, geo, sil, T_world_cam, intr, box, s):
    """The visible samples' box grown by testing the silhouette's pixels in the ring the
    grid's spacing `s` leaves around it, again around the grown box while it grows (a
    visible strip narrower than the grid is followed), each ring at most 2 * MAX_RAYS
    rays (an even subset beyond) and at most 8 rings."""
    for _ in range(8):
        x0, y0, x1, y1 = box
        strips = [
            (x0 - s, y0 - s, x1 + s, y0 - 1),  # above
            (x0 - s, y1 + 1, x1 + s, y1 + s),  # below
            (x0 - s, y0, x0 - 1, y1),  # left
            (x1 + 1, y0, x1 + s, y1),  # right
        ]
        parts = [sil.pixels(b) for b in strips]
        xs = np.concatenate([p[0] for p in parts])
        ys = np.concatenate([p[1] for p in parts])
        if len(xs) == 0:
            break
        if len(xs) > 2 * MAX_RAYS:
            k = int(math.ceil(len(xs) / (2 * MAX_RAYS)))
            xs, ys = xs[::k], ys[::k]
        ok = _rays_see_target(scene, geo, xs, ys, T_world_cam, intr)
        if not ok.any():
            break
        box = [
            min(x0, int(xs[ok].min())),
            min(y0, int(ys[ok].min())),
            max(x1, int(xs[ok].max())),
            max(y1, int(ys[ok].max())),
        ]
    return box


def _rays_see_target(scene, geo: _TargetGeometry, xs, ys, T_world_cam, intr) -> np.ndarray:
    """N bools: the ray through each pixel centre reaches the target unblocked."""
    uv = np.stack([xs, ys], axis=1).astype(float)
    if any(intr.dist):
        uv = cv2.undistortPoints(
            uv.reshape(-1, 1, 2), intr.K, np.asarray(intr.dist), P=intr.K
        ).reshape(-1, 2)
    d = intr.rays(uv) @ T_world_cam[:3, :3].T
    o = T_world_cam[:3, 3]
    t_hit = _convex_entry(geo, o, d)
    ok = np.isfinite(t_hit)
    if ok.any():
        idx = np.flatnonzero(ok)
        ok[idx] = ~_terrain_blocks(scene.terrain, o, d[idx], t_hit[idx])
    if ok.any():
        idx = np.flatnonzero(ok)
        ok[idx] = ~_objects_block(_occluders(scene), o, d[idx], t_hit[idx] - HIT_EPS_M)
    return ok


def _convex_entry(geo: _TargetGeometry, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Distance along each unit ray to where it enters the convex target (the largest of
    its crossings of the face planes the camera is outside of). The rays pass through the
    silhouette, so they hit it; one through a pixel centre on the hull's very edge may
    graze past by rounding, or run almost parallel to a face plane whose crossing then lies
    absurdly far (a million metres, which a terrain march then stepped along for minutes):
    an entry beyond the target's bounding sphere is taken as the ray's nearest approach to
    the target's centre instead."""
    num = geo.plane_c - geo.plane_n @ o  # n . (x - o) <= num inside
    outside = num < 0
    if not outside.any():
        return np.zeros(len(d))  # the camera is inside the target
    n, num = geo.plane_n[outside], num[outside]
    # for a plane the camera is outside of, a ray moving away from it crosses it behind
    # the camera (t < 0), so no mask is needed: the largest crossing is the entry
    nd = d.astype(np.float32) @ n.T.astype(np.float32)  # N x F; float32: um at 10 m
    nd += np.float32(1e-30)  # an exact -0.0 would give +inf
    t_in = (num.astype(np.float32)[None] / nd).max(axis=1).astype(np.float64)
    t_far = float(np.linalg.norm(geo.centre - o)) + geo.radius_m
    t_in = np.where(t_in > t_far, np.clip(d @ (geo.centre - o), 0.0, t_far), t_in)
    return np.where(t_in > 0, t_in, np.inf)


def _terrain_height(hf: Heightfield, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Height (m) of the terrain *mesh* (each cell split along its (ix, iy)-(ix+1, iy+1)
    diagonal, as synth.scene builds it); 0 outside the grid, where the flat skirt is."""
    ny, nx = hf.heights.shape
    fx = (x - hf.x0) / hf.dx
    fy = (y - hf.y0) / hf.dy
    out = (fx < 0) | (fy < 0) | (fx > nx - 1) | (fy > ny - 1)
    fx = np.clip(fx, 0, nx - 1 - 1e-9)
    fy = np.clip(fy, 0, ny - 1 - 1e-9)
    ix, iy = np.floor(fx).astype(int), np.floor(fy).astype(int)
    tx, ty = fx - ix, fy - iy
    h = hf.heights
    ha, hb = h[iy, ix], h[iy, ix + 1]
    hc, hd = h[iy + 1, ix], h[iy + 1, ix + 1]
    z = np.where(
        tx >= ty,
        ha + tx * (hb - ha) + ty * (hd - hb),
        ha + ty * (hc - ha) + tx * (hd - hc),
    )
    return np.where(out, 0.0, z)


def _terrain_blocks(hf: Heightfield, o: np.ndarray, d: np.ndarray, t_end: np.ndarray):
    """N bools: the ray o + t d (t in (0, t_end)) passes below the terrain mesh."""
    h = hf.heights
    hmax, hmin = max(float(h.max()), 0.0), min(float(h.min()), 0.0)
    end = o + t_end[:, None] * d
    if hmax - hmin < TERRAIN_EPS_M:  # a plane: a straight segment between two points
        # above it stays above it, so only an end point below it is hidden
        return (end[:, 2] < hmax - TERRAIN_EPS_M) | (o[2] < hmax - TERRAIN_EPS_M)
    step = 0.5 * min(hf.dx, hf.dy)
    blocked = np.zeros(len(d), bool)
    # only the part of each ray below the terrain's highest point can be blocked
    with np.errstate(divide="ignore", invalid="ignore"):
        t_top = np.where(d[:, 2] < 0, (hmax - o[2]) / d[:, 2], 0.0)
    t0 = np.clip(np.nan_to_num(t_top, nan=0.0, posinf=0.0), 0.0, None)
    t1 = t_end - HIT_EPS_M
    n = int(np.ceil(max(float((t1 - t0).max()), 0.0) / step)) + 1
    for k in range(n):
        t = t0 + k * step
        live = t < t1
        if not live.any():
            break
        t = np.where(live, t, t1)
        p = o + t[:, None] * d
        below = p[:, 2] < _terrain_height(hf, p[:, 0], p[:, 1]) - TERRAIN_EPS_M
        blocked |= live & below
    # and the ray's last point (the target's surface), which the steps may skip
    p = o + np.maximum(t1, 0.0)[:, None] * d
    blocked |= p[:, 2] < _terrain_height(hf, p[:, 0], p[:, 1]) - TERRAIN_EPS_M
    return blocked


@dataclass(frozen=True)
class _Occluder:
    A: np.ndarray  # Mx3 float32 first corners (world m)
    e1: np.ndarray  # Mx3 float32 edges A->B
    e2: np.ndarray  # Mx3 float32 edges A->C
    normal: np.ndarray  # Mx3 outward (unnormalised)
    centre: np.ndarray
    radius: float


_OCCLUDER_CACHE: list = [None, None]


def _occluders(scene: CompiledScene) -> list[_Occluder]:
    """World triangles of every static non-ground, non-target part (cached per scene)."""
    if _OCCLUDER_CACHE[0] is scene:
        return _OCCLUDER_CACHE[1]
    target = scene.target_part if scene.has_target else None
    out = []
    for p in scene.parts:
        if p is target or p.material in _GROUND_MATERIALS:
            continue
        R, t = p.T_world_part[:3, :3], p.T_world_part[:3, 3]
        V = p.vertices @ R.T + t
        c = 0.5 * (V.min(axis=0) + V.max(axis=0))
        tri = V[p.faces]
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        n = np.cross(e1, e2)
        if np.einsum("ij,ij->", n, tri.mean(axis=1) - c) < 0:  # wound inwards
            n = -n
        f32 = np.float32
        out.append(
            _Occluder(
                tri[:, 0].astype(f32),
                e1.astype(f32),
                e2.astype(f32),
                n,
                c,
                float(np.linalg.norm(V - c, axis=1).max()),
            )
        )
    _OCCLUDER_CACHE[:] = [scene, out]
    return out


def _objects_block(occ: list[_Occluder], o, d, t_max) -> np.ndarray:
    """N bools: some occluder triangle lies on the ray at 0 < t < t_max (Moller-Trumbore
    over the triangles facing the camera: a ray from outside a closed mesh enters it
    through one of them)."""
    blocked = np.zeros(len(d), bool)
    d32 = d.astype(np.float32)
    for ob in occ:
        oc = ob.centre - o
        tc = d @ oc
        dist2 = oc @ oc - tc**2
        near = (dist2 < ob.radius**2) & (tc - ob.radius < t_max) & (tc + ob.radius > 0)
        near &= ~blocked
        idx = np.flatnonzero(near)
        if idx.size == 0:
            continue
        front = np.einsum("ij,ij->i", ob.normal, o[None] - ob.A) > 0
        A, e1, e2 = ob.A[front], ob.e1[front], ob.e2[front]
        s = (o[None] - A).astype(np.float32)  # M x 3
        qvec = np.cross(s, e1)  # M x 3
        tq = np.einsum("mi,mi->m", e2, qvec)
        for lo in range(0, idx.size, 256):
            k = idx[lo : lo + 256]
            dd = d32[k]
            pvec = np.cross(dd[:, None, :], e2[None])  # k x M x 3
            det = np.einsum("kmi,mi->km", pvec, e1)
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = np.float32(1.0) / det
                u = np.einsum("mi,kmi->km", s, pvec) * inv
                v = (dd @ qvec.T) * inv
                t = tq[None] * inv
            hit = (np.abs(det) > 1e-12) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
            hit &= t < t_max[k, None]
            blocked[k] = hit.any(axis=1)
    return blocked
