"""Horizontal field-of-view sizes of the two-camera rig (docs/models.md section 2; paper Eqs. 7, 9).

Plane geometry, horizontal plane of the rig: x to the right, z forward (depth), the two
optical centres on the baseline z = 0 at x = -l/2 (left) and x = +l/2 (right). A camera
with sensor width `a` and focal length `f` sees the wedge of half-angle h = atan(a / 2f)
about its optical axis. The *size* of a field of view at object distance `d` is the radius
of the circle inscribed in the field-of-view wedge cut by the line z = d (the paper's
"inner tangent circle").

- monocular: one camera's wedge;
- binocular overlap (r_12): the region both cameras see;
- binocular merge (r_0): the wedge bounded by the two *outer* edges, whose apex lies
  behind the baseline (the paper's Fig. 4a, vertex at distance d_0).

Modes: synchronous (both axes straight ahead, parallel; a rigid rotation of the whole beam
does not change any radius measured from the baseline) and negative correlation (each
camera turned *outward* by `outward_rad`, left one to the left, right one to the right).

Every radius is given twice: in closed form (`*_closed`) and computed from the geometry
(`*_numeric`: the wedges are clipped as polygons in the plane and the largest inscribed
circle is found by linear programming). Lengths are in any one unit (SI metres in this
project); angles in radians. Pure numpy/scipy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

#: a half-plane {q : n . q <= b}, as (nx, nz, b)
HalfPlane = tuple[float, float, float]


@dataclass(frozen=True)
class FovRadii:
    """Inscribed-circle radii (same unit as the inputs) of the three fields of view."""

    mono: float
    overlap: float
    merge: float


def half_fov_rad(sensor_w: float, focal: float) -> float:
    """Half the horizontal field of view, h = atan(a / 2f) (rad); a and f in one unit."""
    _check_positive(sensor_w=sensor_w, focal=focal)
    return math.atan(sensor_w / (2.0 * focal))


# --- closed forms -----------------------------------------------------------------------


def radii_synchronous_closed(a: float, f: float, l: float, d: float) -> FovRadii:
    """Paper Eq. 7 (parallel axes). a sensor width, f focal length, l baseline, d distance.

    The overlap value is clamped at 0: the printed form goes negative when the overlap
    wedge's apex (at d = l f / a) lies beyond d, i.e. the cameras share nothing there.
    Works elementwise on numpy arrays.
    """
    den = 2.0 * np.sqrt(np.square(a) / 4.0 + np.square(f)) + a
    return FovRadii(
        mono=_f(a * d / den),
        overlap=_f(np.maximum(a * d - l * f, 0.0) / den),
        merge=_f((a * d + l * f) / den),
    )


def radii_negative_closed(a: float, f: float, l: float, d: float, outward_rad: float) -> FovRadii:
    """Negative-correlation mode, each camera turned outward by `outward_rad` (derived).

    With h = atan(a / 2f):
      overlap r_12 = (d sin(h - alpha) - (l/2) cos(h - alpha)) / (1 + sin(h - alpha)),
                     0 when alpha >= h (the wedges diverge) or the apex lies beyond d;
      merge   r_0  = (d sin(h + alpha) + (l/2) cos(h + alpha)) / (1 + sin(h + alpha));
      mono    r_1  = d (tan(alpha+h) - tan(alpha-h))
                     / (sec(alpha-h) + sec(alpha+h) + tan(alpha+h) - tan(alpha-h))
                     (a triangle cut obliquely: inradius = 2 area / perimeter).
    Needs h + alpha < 90 deg, else the merge wedge is unbounded. Elementwise on arrays.
    """
    h = np.arctan(np.asarray(a, dtype=float) / (2.0 * np.asarray(f, dtype=float)))
    al = np.asarray(outward_rad, dtype=float)
    if np.any(h + np.abs(al) >= math.pi / 2.0):
        raise ValueError(
            "half FOV + outward angle must stay below 90 deg (got up to "
            f"{math.degrees(float(np.max(h + np.abs(al)))):.1f} deg); the merged field of "
            "view is unbounded otherwise: use a longer focal length or a smaller angle"
        )
    hm, hp = h - al, h + al
    r12 = (d * np.sin(hm) - 0.5 * l * np.cos(hm)) / (1.0 + np.sin(hm))
    r12 = np.where(hm > 0.0, np.maximum(r12, 0.0), 0.0)
    r0 = (d * np.sin(hp) + 0.5 * l * np.cos(hp)) / (1.0 + np.sin(hp))
    span = np.tan(al + h) - np.tan(al - h)
    r1 = d * span / (1.0 / np.cos(al - h) + 1.0 / np.cos(al + h) + span)
    return FovRadii(mono=_f(r1), overlap=_f(r12), merge=_f(r0))


def overlap_signed_negative(a, f, l, d, outward_rad):
    """Eq. 9's overlap radius without the clamp: negative where there is no overlap at d
    (its magnitude then says how far the rig is from one). Smooth in every factor, which is
    what a main-effect study wants; elementwise on arrays."""
    hm = np.arctan(np.asarray(a, dtype=float) / (2.0 * np.asarray(f, dtype=float))) - outward_rad
    return _f((d * np.sin(hm) - 0.5 * l * np.cos(hm)) / (1.0 + np.sin(hm)))


# --- geometry ---------------------------------------------------------------------------


def camera_wedge(x0: float, axis_rad: float, h: float) -> list[HalfPlane]:
    """Half-planes of the wedge seen by a camera at (x0, 0) whose axis is `axis_rad` from +z
    toward +x (right positive), half-angle h < 90 deg."""
    lo, hi = axis_rad - h, axis_rad + h
    # inside lies to the right of the left edge (angle lo) and to the left of the right edge
    n_lo = np.array([-math.cos(lo), math.sin(lo)])  # n . (q - p) <= 0 inside
    n_hi = np.array([math.cos(hi), -math.sin(hi)])
    p = np.array([x0, 0.0])
    return [(*n_lo, float(n_lo @ p)), (*n_hi, float(n_hi @ p))]


def clip_polygon(poly: np.ndarray, planes: list[HalfPlane]) -> np.ndarray:
    """Sutherland-Hodgman: the part of convex polygon `poly` (Nx2, x z) inside every
    half-plane n . q <= b. Returns Mx2 (M may be 0)."""
    out = np.asarray(poly, dtype=float)
    for nx, nz, b in planes:
        if len(out) == 0:
            break
        s = out @ np.array([nx, nz]) - b
        keep = []
        for i in range(len(out)):
            j = (i + 1) % len(out)
            if s[i] <= 0.0:
                keep.append(out[i])
            if (s[i] <= 0.0) != (s[j] <= 0.0):
                t = s[i] / (s[i] - s[j])
                keep.append(out[i] + t * (out[j] - out[i]))
        out = np.array(keep).reshape(-1, 2)
    return out


def inscribed_radius(poly: np.ndarray) -> float:
    """Radius of the largest circle inside convex polygon `poly` (Nx2), by linear
    programming on its edges (Chebyshev centre). 0 for an empty or degenerate polygon."""
    poly = np.asarray(poly, dtype=float)
    if len(poly) < 3:
        return 0.0
    area2 = np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    if abs(area2) < 1e-18:
        return 0.0
    sign = 1.0 if area2 > 0 else -1.0  # counter-clockwise: inside lies left of each edge
    rows, rhs = [], []
    for i in range(len(poly)):
        p, q = poly[i], poly[(i + 1) % len(poly)]
        e = q - p
        length = float(np.hypot(*e))
        if length < 1e-15:
            continue
        n = sign * np.array([e[1], -e[0]]) / length  # outward unit normal
        rows.append([n[0], n[1], 1.0])
        rhs.append(float(n @ p))
    res = linprog(
        c=[0.0, 0.0, -1.0],
        A_ub=np.array(rows),
        b_ub=np.array(rhs),
        bounds=[(None, None), (None, None), (0.0, None)],
        method="highs",
    )
    if not res.success:  # pragma: no cover - a bounded convex polygon always solves
        raise RuntimeError(f"inscribed circle LP failed: {res.message}")
    return float(res.x[2])


def fov_polygons(
    a: float, f: float, l: float, d: float, outward_rad: float = 0.0
) -> dict[str, np.ndarray]:
    """The clipped fields of view at distance d as polygons (x, z): 'left', 'right',
    'overlap' and 'merge' (the wedge of the two outer edges). outward_rad = 0 is the
    synchronous (parallel) mode."""
    h = half_fov_rad(a, f)
    if h + abs(outward_rad) >= math.pi / 2.0:
        raise ValueError(
            f"half FOV {math.degrees(h):.1f} deg + outward angle "
            f"{math.degrees(outward_rad):.1f} deg must stay below 90 deg"
        )
    _check_positive(baseline=l, distance=d)
    big = 1e3 * (d + l)
    box = np.array([[-big, -big], [big, -big], [big, d], [-big, d]])
    wl = camera_wedge(-0.5 * l, -outward_rad, h)
    wr = camera_wedge(+0.5 * l, +outward_rad, h)
    left = clip_polygon(box, wl)
    right = clip_polygon(box, wr)
    overlap = clip_polygon(left, wr)
    merge = clip_polygon(box, [wl[0], wr[1]])  # the two outer edges only
    return {"left": left, "right": right, "overlap": overlap, "merge": merge}


def radii_numeric(a: float, f: float, l: float, d: float, outward_rad: float = 0.0) -> FovRadii:
    """The three radii from the clipped polygons of `fov_polygons` (same units as inputs).

    The monocular value is the left camera's (the right one's is the same by symmetry)."""
    polys = fov_polygons(a, f, l, d, outward_rad)
    return FovRadii(
        mono=inscribed_radius(polys["left"]),
        overlap=inscribed_radius(polys["overlap"]),
        merge=inscribed_radius(polys["merge"]),
    )


def point_in_union(
    points: np.ndarray, a: float, f: float, l: float, outward_rad: float
) -> np.ndarray:
    """Whether each (x, z) point lies in the left or the right camera's wedge."""
    h = half_fov_rad(a, f)
    p = np.atleast_2d(points)
    inside = np.zeros(len(p), dtype=bool)
    for x0, ax in ((-0.5 * l, -outward_rad), (0.5 * l, outward_rad)):
        ok = np.ones(len(p), dtype=bool)
        for nx, nz, b in camera_wedge(x0, ax, h):
            ok &= p @ np.array([nx, nz]) <= b + 1e-12
        inside |= ok
    return inside


def _f(x):
    arr = np.asarray(x, dtype=float)
    return float(arr) if arr.ndim == 0 else arr


def _check_positive(**values: float) -> None:
    for name, v in values.items():
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
