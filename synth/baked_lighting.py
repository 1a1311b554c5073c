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
    terrain point, leaves the grid, or passes TERRAIN_EPS_M below the bilinear surface
    (looked up only where the ray is not clear above the highest corner of its cell).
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
    # the highest corner of each grid cell: where a ray point lies above it (with a
    # margin far beyond rounding) the bilinear surface cannot be above it, so the surface
    # is looked up only for the points near or below their cell's top
    top = np.maximum(np.maximum(h[:-1, :-1], h[:-1, 1:]), np.maximum(h[1:, :-1], h[1:, 1:]))
    active = np.flatnonzero(p[:, 2] < hmax)
    t = dt
    while active.size:
        q = p[active] + t * s
        inside = (q[:, 0] >= x_lo) & (q[:, 0] <= x_hi) & (q[:, 1] >= y_lo) & (q[:, 1] <= y_hi)
        ix, iy = hf.cell_of(q[:, 0], q[:, 1])
        near = np.flatnonzero(q[:, 2] < top[iy, ix] - TERRAIN_EPS_M + 1e-9)
        below = np.zeros(len(q), bool)
        if near.size:
            qn = q[near]
            below[near] = qn[:, 2] < hf.height_at(qn[:, 0], qn[:, 1]) - TERRAIN_EPS_M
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
    points are bucketed along u (fine buckets, a radix sort); each caster's points within
    its radius along u come from bisection on the buckets, then the exact range and the
    distance test; each caster's disc is cut into bands along v as tall as its tallest
    triangle box, the candidates are sorted by (band, u), and each triangle's points in
    its box's u range come from bisection in each band its box spans, then v is tested.
    The result is that of testing every pair.
    """

    #: padding (m) of the triangles' 2-D bounding boxes (float64 rounding is ~1e-14 m)
    BOX_PAD_M = 1e-9
    #: buckets along u over the casters' reach (int16 keys: numpy sorts them by radix)
    BUCKETS = 30_000
    #: the most bands along v a caster's disc is cut into
    MAX_BANDS = 4096

    def __init__(self, sun_dir: np.ndarray, casters: list[Caster], chunk_elems: int = 2_000_000):
        n = len(casters)
        tris = [np.asarray(c.triangles_world, float).reshape(-1, 3) for c in casters]
        self._setup(
            sun_dir,
            np.array([c.centre_world for c in casters], float).reshape(n, 3),
            np.array([c.radius_m for c in casters], float),
            np.concatenate(tris) if tris else np.zeros((0, 3)),
            np.repeat(np.arange(n), [len(c.triangles_world) for c in casters]),
            chunk_elems,
        )

    @classmethod
    def from_meshes(
        cls,
        sun_dir: np.ndarray,
        meshes: list[tuple[np.ndarray, np.ndarray]],
        chunk_elems: int = 2_000_000,
    ) -> CasterShadows:
        """The shadows of (vertices (world, m), faces) meshes, each a `Caster.from_mesh`
        (the same bounding spheres), prepared in one pass over all of them."""
        self = cls.__new__(cls)
        n = len(meshes)
        sizes = np.array([len(v) for v, _ in meshes], np.int64)
        V = np.concatenate([np.asarray(v, float) for v, _ in meshes]) if n else np.zeros((0, 3))
        starts = np.cumsum(sizes) - sizes
        nonempty = sizes > 0
        centres = np.zeros((n, 3))
        radii = np.zeros(n)
        if nonempty.any():
            at = starts[nonempty]
            lo = np.minimum.reduceat(V, at, axis=0)
            hi = np.maximum.reduceat(V, at, axis=0)
            centres[nonempty] = 0.5 * (lo + hi)
            d = np.linalg.norm(V - np.repeat(centres, sizes, axis=0), axis=1)
            radii[nonempty] = np.maximum.reduceat(d, at)
        faces = [np.asarray(f, np.int64).reshape(-1, 3) for _, f in meshes]
        F = np.concatenate([f + o for f, o in zip(faces, starts, strict=True)]) if n else None
        T = V[F].reshape(-1, 3) if n else np.zeros((0, 3))
        owner = np.repeat(np.arange(n), [len(f) for f in faces])
        self._setup(sun_dir, centres, radii, T, owner, chunk_elems)
        return self

    def _setup(self, sun_dir, centres, radii, T, owner, chunk_elems) -> None:
        """`centres` (n x 3, m) and `radii` (n, m) of the casters' bounding spheres, `T`
        the corners of all their triangles (3M x 3, world), `owner` (M,) their casters."""
        self.s = np.asarray(sun_dir, float)
        self.u, self.v = perpendicular_basis(self.s)
        self.chunk_elems = chunk_elems
        basis = np.stack([self.u, self.v], axis=1)  # 3x2
        n = len(radii)
        self.centres2 = np.array([c @ basis for c in centres]).reshape(n, 2)
        self.centres_t = np.array([c @ self.s for c in centres])
        self.radii = radii
        # each corner's projection (2-D) and distance along the sun, corner by corner
        a0, a1, a2 = (T @ basis).reshape(-1, 3, 2).transpose(1, 0, 2).copy()  # 3 x M x 2
        At = (T @ self.s).reshape(-1, 3)
        e1, e2 = a1 - a0, a2 - a0
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        ok = np.abs(det) > 1e-14  # triangles seen edge-on along the ray cast nothing
        if not ok.all():
            owner, a0, a1, a2 = owner[ok], a0[ok], a1[ok], a2[ok]
            At, e1, e2, det = At[ok], e1[ok], e2[ok], det[ok]
        lo = np.minimum(np.minimum(a0, a1), a2) - self.BOX_PAD_M  # M x 2
        hi = np.maximum(np.maximum(a0, a1), a2) + self.BOX_PAD_M
        # each caster's disc cut into bands along v as tall as its tallest triangle box, so
        # that a triangle spans one or two bands (a few at most)
        pad = self.BOX_PAD_M
        tall = np.zeros(n)
        if len(owner):  # owner never decreases: each caster's triangles are one run
            runs = np.flatnonzero(np.diff(owner, prepend=-1))
            tall[owner[runs]] = np.maximum.reduceat(hi[:, 1] - lo[:, 1], runs)
        reach = 2 * (self.radii + pad)
        tall = np.maximum(tall, reach / self.MAX_BANDS)
        self._band_v0 = self.centres2[:, 1] - self.radii - pad
        self._band_per_m = 1.0 / tall
        self._bands = np.floor(reach * self._band_per_m).astype(np.int64) + 2
        self._band0 = np.cumsum(self._bands) - self._bands  # the casters' first band ids
        band_lo = self._band(lo[:, 1], owner)
        self._band_count = self._band(hi[:, 1], owner) - band_lo + 1
        # the triangles by band, then by the low end of their boxes along u: the order in
        # which `visible` looks them up (bisection is fastest on sorted keys)
        by_u = np.argsort(lo[:, 0])
        order = by_u[np.argsort(band_lo[by_u], kind="stable")]
        #: per kept triangle, in that order: its caster, first band, band count, box, and
        #: a table of what the pair test reads (one row gather per pair): first corner
        #: (2-D), edges, determinant, the corners' distances along the sun
        self._owner, self._band_lo = owner[order], band_lo[order]
        self._band_count = self._band_count[order]
        self._lo_u, self._hi_u = lo[order, 0], hi[order, 0]
        self._lo_v, self._hi_v = lo[order, 1], hi[order, 1]
        self._table = np.concatenate([a0, e1, e2, det[:, None], At], axis=1)[order]  # M x 10
        self._has = np.bincount(self._owner, minlength=n) > 0  # casters with a triangle
        # the casters' reach along u (padded), which the buckets divide
        self._u_lo = self.centres2[:, 0] - self.radii - pad
        self._u_hi = self.centres2[:, 0] + self.radii + pad
        if self._has.any():
            self._reach = (float(self._u_lo[self._has].min()), float(self._u_hi[self._has].max()))
            span = self._reach[1] - self._reach[0]
            self._per_m = self.BUCKETS / span if span > 0 else 1.0

    def _band(self, v: np.ndarray, caster: np.ndarray) -> np.ndarray:
        """Global id of the band of caster `caster` holding each v (m); never decreasing in
        v for one caster, so a v range's points lie in its ends' bands and those between."""
        k = np.floor((v - self._band_v0[caster]) * self._band_per_m[caster])
        k = np.clip(k, 0, self._bands[caster] - 1).astype(np.int64)
        return self._band0[caster] + k

    def _bucket(self, u: np.ndarray) -> np.ndarray:
        """Bucket of each u (m): 1..BUCKETS across the casters' reach, 0 before it and
        BUCKETS + 1 beyond; never decreasing in u, so a u range's points lie in its ends'
        buckets and those between."""
        lo, hi = self._reach
        k = np.clip(np.floor((u - lo) * self._per_m), 0, self.BUCKETS - 1) + 1
        k[u < lo] = 0
        k[u > hi] = self.BUCKETS + 1
        return k.astype(np.int16)

    def visible(self, points_world: np.ndarray) -> np.ndarray:
        """N bools: True where no caster triangle lies between the point and the sun."""
        p = np.asarray(points_world, float).reshape(-1, 3)
        P2 = np.stack([p @ self.u, p @ self.v], axis=1)
        Pt = p @ self.s
        visible = np.ones(len(p), bool)
        if not self._has.any() or not len(p):
            return visible
        # the points by bucket along u (stable radix sort of int16 keys)
        bucket = self._bucket(P2[:, 0])
        order = np.argsort(bucket, kind="stable")
        sorted_buckets = bucket[order]
        # the bounding-sphere cull, every caster at once: the points of the buckets its
        # radius spans along u, then the exact range (padded so that rounding drops none)
        # and the distance
        first = np.searchsorted(sorted_buckets, self._bucket(self._u_lo), side="left")
        last = np.searchsorted(sorted_buckets, self._bucket(self._u_hi), side="right")
        count = np.where(self._has, last - first, 0)
        ci, pos = _ranges(first, count)  # (caster, place), by caster then bucket
        pt = order[pos]
        u = P2[pt, 0]
        d2 = ((P2[pt] - self.centres2[ci]) ** 2).sum(axis=1)
        r = self.radii[ci]
        near = (u >= self._u_lo[ci]) & (u <= self._u_hi[ci])
        near &= (d2 <= r**2) & (Pt[pt] < self.centres_t[ci] + r)
        ci, pt = ci[near], pt[near]
        if not pt.size:
            return visible
        # each triangle's candidates: those in its box's bands whose u lies in its box's
        # u range, found by bisection on the key (band, rank of u among the candidates'),
        # in whose order they are put (rank: how many candidates' u are smaller)
        u = u[near]
        us = np.sort(u)
        stride = len(us) + 1
        key = self._band(P2[pt, 1], ci) * stride + np.searchsorted(us, u, side="left")
        by_key = np.argsort(key, kind="stable")
        key, pt = key[by_key], pt[by_key]
        lo_rank = np.searchsorted(us, self._lo_u, side="left")  # how many u < lo
        hi_rank = np.searchsorted(us, self._hi_u, side="right")  # how many u <= hi
        tris, firsts, counts = [], [], []
        for m in range(int(self._band_count.max())):  # the triangles' first bands, ...
            tri = np.flatnonzero(self._band_count > m) if m else np.arange(len(lo_rank))
            base = (self._band_lo[tri] + m) * stride
            first = np.searchsorted(key, base + lo_rank[tri], side="left")
            tris.append(tri)
            firsts.append(first)
            counts.append(np.searchsorted(key, base + hi_rank[tri], side="left") - first)
        tri, first, count = (np.concatenate(x) for x in (tris, firsts, counts))
        visible[self._hidden(tri, first, count, pt, P2, Pt)] = False
        return visible

    def _hidden(self, tri_of, tfirst, tcount, cand, P2, Pt) -> np.ndarray:
        """The points that a triangle hides: triangle tri_of[m] has the candidates
        cand[tfirst[m] : tfirst[m] + tcount[m]] (a triangle may have several such runs)."""
        hidden = []
        # triangles in chunks of at most chunk_elems candidate pairs
        ends = np.cumsum(tcount)
        m0 = 0
        while m0 < len(tcount):
            start = ends[m0 - 1] if m0 else 0
            m1 = max(m0 + 1, int(np.searchsorted(ends, start + self.chunk_elems, side="right")))
            run, at = _ranges(tfirst[m0:m1], tcount[m0:m1])
            if run.size:
                tri = tri_of[m0:m1][run]
                pt = cand[at]
                v = P2[pt, 1]
                keep = (v >= self._lo_v[tri]) & (v <= self._hi_v[tri])
                row, pt = self._table[tri[keep]], pt[keep]
                # the same arithmetic as a test of every pair
                d = P2[pt] - row[:, 0:2]
                det = row[:, 6]
                b1 = (d[:, 0] * row[:, 5] - d[:, 1] * row[:, 4]) / det
                b2 = (row[:, 2] * d[:, 1] - row[:, 3] * d[:, 0]) / det
                inside = (b1 >= 0) & (b2 >= 0) & (b1 + b2 <= 1)
                t_hit = (1 - b1 - b2) * row[:, 7] + b1 * row[:, 8] + b2 * row[:, 9]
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

    def __init__(self, sun_dir: np.ndarray, hf: Heightfield, casters: list[Caster] | CasterShadows):
        """`casters`: the meshes, or their shadows prepared for this sun already."""
        self.sun_dir = np.asarray(sun_dir, float)
        self.hf = hf
        if isinstance(casters, CasterShadows):
            self.casters = casters
        else:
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
