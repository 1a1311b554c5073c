"""Static sun-and-sky lighting baked into vertex radiance, with cast sun shadows.

The fast renderer draws unlit (flat) triangles whose vertex colours already hold the
radiance of a Lambertian surface: ``albedo * (sky.ambient + sun.color * sun.irradiance *
max(0, n . s) * visible)``, where ``s`` is the unit direction towards the sun and
``visible`` says whether the sun is seen from the vertex. Visibility is found once, by
casting a ray from each vertex towards the sun against

- the terrain heightfield (a vectorised march at half a grid cell per step), and
- the triangles of every caster mesh (`CasterShadows`: parallel rays, so each caster's
  triangles are projected onto the plane perpendicular to the sun and each point is
  tested in 2-D, after a bounding-sphere cull).

Units: metres, world frame (x forward, y left, z up). Radiance is linear (1.0 = a white
Lambertian surface facing the full sun).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synth.compiled import Heightfield, Sky, Sun

#: a ray must pass this far (m) below the heightfield to count as blocked by it
TERRAIN_EPS_M = 0.005
#: a caster triangle must lie this far (m) beyond the point along the ray to block it
MESH_EPS_M = 0.002


@dataclass(frozen=True)
class Caster:
    """A mesh that casts sun shadows: world-frame triangles and a bounding sphere (m)."""

    triangles_world: np.ndarray  # Mx3x3
    centre_world: np.ndarray  # (3,)
    radius_m: float

    @classmethod
    def from_mesh(cls, vertices_world: np.ndarray, faces: np.ndarray) -> Caster:
        v = np.asarray(vertices_world, float)
        centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
        radius = float(np.linalg.norm(v - centre, axis=1).max())
        return cls(v[np.asarray(faces)], centre, radius)


def unit_sun(sun: Sun) -> np.ndarray:
    """The unit vector towards the sun (world)."""
    s = np.asarray(sun.direction_world, float)
    n = np.linalg.norm(s)
    if not n > 0:
        raise ValueError(f"sun direction {sun.direction_world} has zero length")
    return s / n


def heightfield_sun_visibility(
    points_world: np.ndarray, sun_dir: np.ndarray, hf: Heightfield
) -> np.ndarray:
    """N bools: True where the ray from the point towards the sun clears the terrain.

    Marches every ray at half a grid cell per step until it rises above the highest
    terrain point, leaves the grid, or passes TERRAIN_EPS_M below the bilinear surface.
    """
    p = np.asarray(points_world, float).reshape(-1, 3)
    s = np.asarray(sun_dir, float)
    visible = np.ones(len(p), bool)
    if s[2] <= 0:
        return np.zeros(len(p), bool)  # sun at or below the horizon
    h = hf.heights
    hmax = float(h.max())
    if hmax - float(h.min()) < TERRAIN_EPS_M and np.all(p[:, 2] >= hmax - TERRAIN_EPS_M):
        return visible  # flat ground cannot shade anything on or above it
    horiz = float(np.hypot(s[0], s[1]))
    step_m = 0.5 * min(hf.dx, hf.dy)
    dt = step_m / max(horiz, 1e-6)  # ray length per step: half a cell horizontally
    ny, nx = h.shape
    x_lo, x_hi = hf.x0, hf.x0 + (nx - 1) * hf.dx
    y_lo, y_hi = hf.y0, hf.y0 + (ny - 1) * hf.dy
    active = np.flatnonzero(p[:, 2] < hmax)
    t = dt
    while active.size:
        q = p[active] + t * s
        inside = (q[:, 0] >= x_lo) & (q[:, 0] <= x_hi) & (q[:, 1] >= y_lo) & (q[:, 1] <= y_hi)
        below = q[:, 2] < hf.height_at(q[:, 0], q[:, 1]) - TERRAIN_EPS_M
        blocked = inside & below
        visible[active[blocked]] = False
        keep = inside & ~blocked & (q[:, 2] < hmax)
        active = active[keep]
        t += dt
    return visible


def perpendicular_basis(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (u, v) with (s, u, v) orthonormal, for a unit vector `s`."""
    a = np.array([1.0, 0.0, 0.0]) if abs(s[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(s, a)
    u /= np.linalg.norm(u)
    return u, np.cross(s, u)


class CasterShadows:
    """Sun shadows of caster meshes for one sun direction, prepared once.

    Every ray runs parallel to the sun, so the casters' triangles are projected onto the
    plane perpendicular to it (2-D edges and determinants kept) and a point is tested by
    2-D barycentrics, after a bounding-sphere cull. Only the (point, triangle) pairs whose
    point lies in the triangle's 2-D bounding box (padded by BOX_PAD_M, so rounding cannot
    drop a pair the barycentrics would accept) are tested. All casters go at once: the
    points are sorted along u once; each caster's points within its radius along u come
    from bisection, then the distance test; each triangle's points from bisection on
    (caster, rank along u) among those, then v. The result is that of testing every pair.
    """

    #: padding (m) of the triangles' 2-D bounding boxes (float64 rounding is ~1e-14 m)
    BOX_PAD_M = 1e-9

    def __init__(self, sun_dir: np.ndarray, casters: list[Caster], chunk_elems: int = 2_000_000):
        self.s = np.asarray(sun_dir, float)
        self.u, self.v = perpendicular_basis(self.s)
        self.chunk_elems = chunk_elems
        basis = np.stack([self.u, self.v], axis=1)  # 3x2
        n = len(casters)
        self.centres2 = np.array([c.centre_world @ basis for c in casters]).reshape(n, 2)
        self.centres_t = np.array([c.centre_world @ self.s for c in casters])
        self.radii = np.array([c.radius_m for c in casters])
        tris = [c.triangles_world.reshape(-1, 3) for c in casters]
        T = np.concatenate(tris) if tris else np.zeros((0, 3))  # 3M x 3
        owner = np.repeat(np.arange(n), [len(c.triangles_world) for c in casters])
        A2 = (T @ basis).reshape(-1, 3, 2)  # M x 3 corners x 2
        e1, e2 = A2[:, 1] - A2[:, 0], A2[:, 2] - A2[:, 0]
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        ok = np.abs(det) > 1e-14  # triangles seen edge-on along the ray cast nothing
        #: per kept triangle: its caster, first corner (2-D), edges, determinant, corners'
        #: distances along the sun, and padded 2-D bounding box
        self._owner = owner[ok]
        self._A0, self._e1, self._e2, self._det = A2[ok, 0], e1[ok], e2[ok], det[ok]
        self._At = (T @ self.s).reshape(-1, 3)[ok]
        A2 = A2[ok]
        self._lo = np.minimum(np.minimum(A2[:, 0], A2[:, 1]), A2[:, 2]) - self.BOX_PAD_M  # M x 2
        self._hi = np.maximum(np.maximum(A2[:, 0], A2[:, 1]), A2[:, 2]) + self.BOX_PAD_M
        self._has = np.bincount(self._owner, minlength=n) > 0  # casters with a triangle

    def visible(self, points_world: np.ndarray) -> np.ndarray:
        """N bools: True where no caster triangle lies between the point and the sun."""
        p = np.asarray(points_world, float).reshape(-1, 3)
        P2 = np.stack([p @ self.u, p @ self.v], axis=1)
        Pt = p @ self.s
        visible = np.ones(len(p), bool)
        if not self._has.any() or not len(p):
            return visible
        # the points sorted along u once; rank[i] is point i's place in that order
        order = np.argsort(P2[:, 0], kind="stable")
        us = P2[order, 0]
        rank = np.empty(len(p), np.int64)
        rank[order] = np.arange(len(p))
        # the bounding-sphere cull, every caster at once: the points within its radius
        # along u (bisection, padded so that rounding drops none), then the distance
        pad = self.BOX_PAD_M
        first = np.searchsorted(us, self.centres2[:, 0] - self.radii - pad, side="left")
        last = np.searchsorted(us, self.centres2[:, 0] + self.radii + pad, side="right")
        count = np.where(self._has, last - first, 0)
        ci, pos = _ranges(first, count)  # (caster, place along u), by caster then u
        pt = order[pos]
        d2 = ((P2[pt] - self.centres2[ci]) ** 2).sum(axis=1)
        r = self.radii[ci]
        near = (d2 <= r**2) & (Pt[pt] < self.centres_t[ci] + r)
        ci, pt = ci[near], pt[near]
        if not pt.size:
            return visible
        # each triangle's candidates: those of its caster whose u lies in its box's u range,
        # found by bisection on the key (caster, rank along u), which increases along them
        stride = len(p) + 1
        key = ci * stride + rank[pt]
        base = self._owner * stride
        lo_rank = np.searchsorted(us, self._lo[:, 0], side="left")  # first u >= lo
        hi_rank = np.searchsorted(us, self._hi[:, 0], side="right")  # first u > hi
        tfirst = np.searchsorted(key, base + lo_rank, side="left")
        tcount = np.searchsorted(key, base + hi_rank, side="left") - tfirst
        visible[self._hidden(tfirst, tcount, pt, P2, Pt)] = False
        return visible

    def _hidden(self, tfirst, tcount, cand, P2, Pt) -> np.ndarray:
        """The points that a triangle hides: triangle m's candidates are
        cand[tfirst[m] : tfirst[m] + tcount[m]]."""
        A0, e1, e2, det, At, lo, hi = (
            self._A0,
            self._e1,
            self._e2,
            self._det,
            self._At,
            self._lo,
            self._hi,
        )
        hidden = []
        # triangles in chunks of at most chunk_elems candidate pairs
        ends = np.cumsum(tcount)
        m0 = 0
        while m0 < len(tcount):
            start = ends[m0 - 1] if m0 else 0
            m1 = max(m0 + 1, int(np.searchsorted(ends, start + self.chunk_elems, side="right")))
            tri, at = _ranges(tfirst[m0:m1], tcount[m0:m1])
            if tri.size:
                tri += m0
                pt = cand[at]
                v = P2[pt, 1]
                keep = (v >= lo[tri, 1]) & (v <= hi[tri, 1])
                tri, pt = tri[keep], pt[keep]
                # the same arithmetic as a test of every pair
                d = P2[pt] - A0[tri]
                b1 = (d[:, 0] * e2[tri, 1] - d[:, 1] * e2[tri, 0]) / det[tri]
                b2 = (e1[tri, 0] * d[:, 1] - e1[tri, 1] * d[:, 0]) / det[tri]
                inside = (b1 >= 0) & (b2 >= 0) & (b1 + b2 <= 1)
                a = At[tri]
                t_hit = (1 - b1 - b2) * a[:, 0] + b1 * a[:, 1] + b2 * a[:, 2]
                hidden.append(pt[inside & (t_hit > Pt[pt] + MESH_EPS_M)])
            m0 = m1
        return np.concatenate(hidden) if hidden else np.zeros(0, np.intp)


def _ranges(first: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The concatenated integer ranges first[k] .. first[k] + count[k] - 1: (k of each
    element, the element)."""
    total = int(count.sum())
    k = np.repeat(np.arange(len(count)), count)
    start = np.repeat(first - (np.cumsum(count) - count), count)
    return k, start + np.arange(total)


def mesh_sun_visibility(
    points_world: np.ndarray, sun_dir: np.ndarray, casters: list[Caster]
) -> np.ndarray:
    """N bools: True where no caster triangle lies between the point and the sun."""
    return CasterShadows(sun_dir, casters).visible(points_world)


class SunOcclusion:
    """Whether points see the sun past the terrain and the casters, for one sun, prepared
    once (the fast backend asks again whenever the target moves)."""

    def __init__(self, sun_dir: np.ndarray, hf: Heightfield, casters: list[Caster]):
        self.sun_dir = np.asarray(sun_dir, float)
        self.hf = hf
        self.casters = CasterShadows(self.sun_dir, casters)

    def visible(self, points_world: np.ndarray) -> np.ndarray:
        p = np.asarray(points_world, float).reshape(-1, 3)
        vis = heightfield_sun_visibility(p, self.sun_dir, self.hf)
        idx = np.flatnonzero(vis)
        if idx.size:
            vis[idx] = self.casters.visible(p[idx])
        return vis


def sun_visibility(
    points_world: np.ndarray, sun_dir: np.ndarray, hf: Heightfield, casters: list[Caster]
) -> np.ndarray:
    """N bools: the sun is seen from each point past both terrain and caster meshes."""
    return SunOcclusion(sun_dir, hf, casters).visible(points_world)


def sun_cosine(normals_world: np.ndarray, sun: Sun) -> np.ndarray:
    """N cosines of the sun's incidence, clipped at 0 (facing away): `lambert_radiance`'s
    own, so where this is 0 a vertex's visibility of the sun changes nothing."""
    n = np.asarray(normals_world, float)
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return np.clip(n @ unit_sun(sun), 0.0, None)


def lambert_radiance(
    albedo: np.ndarray,
    normals_world: np.ndarray,
    sun: Sun,
    sky: Sky,
    sun_fraction: np.ndarray | float = 1.0,
    sun_cos: np.ndarray | None = None,
) -> np.ndarray:
    """Nx3 linear radiance of Lambertian vertices under sun and uniform sky.

    `sun_fraction` (N or scalar, in [0, 1]) scales the direct term: 0 in full shadow.
    `sun_cos`: `sun_cosine(normals_world, sun)` where the caller has it already.
    """
    n = np.asarray(normals_world, float)
    if sun_cos is None:
        sun_cos = sun_cosine(n, sun)
    cos = sun_cos * np.broadcast_to(sun_fraction, len(n))
    direct = sun.irradiance * cos[:, None] * np.asarray(sun.color, float)[None, :]
    return np.asarray(albedo, float) * (np.asarray(sky.ambient, float)[None, :] + direct)
