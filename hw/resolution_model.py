"""Spatial resolution of the two-camera rig (docs/models.md section 3; paper Eqs. 8 and 10).

Same plane as `hw.fov_model`: x right, z forward, optical centres at x = -l/2 (left) and
x = +l/2 (right) on z = 0; each camera's axis is turned `outward_rad` outward in the
negative-correlation mode (left camera to the left), 0 in the synchronous mode. A point
(x, z) images at u = f * x_c / z_c on each camera's image line (same length unit as f;
`pixel` is the pixel pitch dw in that unit).

The resolution is the size in space of a one-pixel change in the image:

- dX: the point's lateral change when its image moves one pixel in both eyes (the disparity
  unchanged); the smaller of the two directions;
- dZ: the point's depth change for a one-pixel change of one image coordinate (one pixel of
  disparity); the smallest over both eyes and both directions.

Closed form, synchronous mode (first principles): dX = z dw / f,
dZ = z^2 dw / (f l + z dw). For both modes `resolution_numeric` triangulates the point,
perturbs the image coordinates by one pixel and takes the change of the triangulated point.
Pure numpy; every function works elementwise on arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Resolution:
    """Lateral (dX) and depth (dZ) resolution, in the unit of the inputs."""

    dX: float
    dZ: float


def resolution_synchronous_closed(x, z, f, l, pixel) -> Resolution:
    """dX = z dw / f and dZ = z^2 dw / (f l + z dw) (parallel axes; independent of x)."""
    z = np.asarray(z, dtype=float)
    return Resolution(
        dX=_f(z * pixel / f + 0.0 * np.asarray(x, dtype=float)),
        dZ=_f(z * z * pixel / (f * l + z * pixel) + 0.0 * np.asarray(x, dtype=float)),
    )


def project_pair(x, z, f, l, outward_rad=0.0):
    """Image-line coordinates (u_left, u_right) of point (x, z); NaN behind a camera."""
    x = np.asarray(x, dtype=float)
    z = np.asarray(z, dtype=float)
    out = []
    for x0, psi in ((-0.5 * l, -outward_rad), (0.5 * l, outward_rad)):
        xc = (x - x0) * np.cos(psi) - z * np.sin(psi)
        zc = (x - x0) * np.sin(psi) + z * np.cos(psi)
        with np.errstate(divide="ignore", invalid="ignore"):
            out.append(np.where(zc > 0, f * xc / zc, np.nan))
    return out[0], out[1]


def triangulate_pair(u_left, u_right, f, l, outward_rad=0.0):
    """The point (x, z) whose images are (u_left, u_right): intersect the two rays.

    NaN where the rays are parallel or meet behind the baseline."""
    th_l = -outward_rad + np.arctan(np.asarray(u_left, dtype=float) / f)
    th_r = outward_rad + np.arctan(np.asarray(u_right, dtype=float) / f)
    # ray i: (x0_i + t_i sin th_i, t_i cos th_i); solve for the left ray's length t_l
    sl, cl, sr, cr = np.sin(th_l), np.cos(th_l), np.sin(th_r), np.cos(th_r)
    det = sl * cr - cl * sr  # = sin(th_l - th_r), > 0 when the rays converge ahead
    with np.errstate(divide="ignore", invalid="ignore"):
        t_l = np.where(np.abs(det) > 1e-15, l * cr / det, np.nan)
    x = -0.5 * l + t_l * sl
    z = t_l * cl
    return np.where(z > 0, x, np.nan), np.where(z > 0, z, np.nan)


def resolution_numeric(x, z, f, l, pixel, outward_rad=0.0) -> Resolution:
    """dX and dZ by triangulating the point's one-pixel-perturbed images (both modes)."""
    ul, ur = project_pair(x, z, f, l, outward_rad)
    x0, z0 = triangulate_pair(ul, ur, f, l, outward_rad)
    dxs = []
    for s in (1.0, -1.0):  # the image moves one pixel in both eyes
        xp, _ = triangulate_pair(ul + s * pixel, ur + s * pixel, f, l, outward_rad)
        dxs.append(np.abs(xp - x0))
    dzs = []
    for du_l, du_r in ((pixel, 0.0), (-pixel, 0.0), (0.0, pixel), (0.0, -pixel)):
        _, zp = triangulate_pair(ul + du_l, ur + du_r, f, l, outward_rad)
        dzs.append(np.abs(zp - z0))
    return Resolution(dX=_f(np.fmin(*dxs)), dZ=_f(np.fmin.reduce(dzs)))


def visible_in_both(x, z, sensor_w, f, l, outward_rad=0.0):
    """Whether (x, z) images inside both cameras' sensors (width `sensor_w`)."""
    ul, ur = project_pair(x, z, f, l, outward_rad)
    half = 0.5 * sensor_w
    return (np.abs(ul) <= half) & (np.abs(ur) <= half)


def _f(x):
    arr = np.asarray(x, dtype=float)
    return float(arr) if arr.ndim == 0 else arr
