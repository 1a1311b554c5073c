"""Pinhole intrinsics for any focal length and readout mode, derived from the sensor.

Pixel convention: OpenCV (pixel centres at integer coordinates, origin at the centre of
the top-left pixel), so the optical axis through the array centre lands at
``((W - 1) / 2, (H - 1) / 2)``. Every FOV follows from focal length and sensor size;
nothing here hard-codes an angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hw.spec import RigSpec, SpecError


@dataclass(frozen=True)
class Intrinsics:
    """Camera intrinsics valid at one zoom setting and readout mode.

    fx, fy, cx, cy in pixels (OpenCV convention); `pixel_m` is the effective (binned)
    pixel pitch; `sensor_w_m` x `sensor_h_m` the active area imaged by this mode.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    focal_mm: float
    pixel_m: float
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def sensor_w_m(self) -> float:
        return self.width * self.pixel_m

    @property
    def sensor_h_m(self) -> float:
        return self.height * self.pixel_m

    @property
    def fov_h_rad(self) -> float:
        """Full horizontal field of view, 2*atan(sensor width / 2f)."""
        return 2.0 * math.atan(self.sensor_w_m / (2.0 * self.focal_mm * 1e-3))

    @property
    def fov_v_rad(self) -> float:
        """Full vertical field of view, 2*atan(sensor height / 2f)."""
        return 2.0 * math.atan(self.sensor_h_m / (2.0 * self.focal_mm * 1e-3))

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Nx3 points in the optical frame (m) -> Nx2 pixels (no distortion applied).

        Points at or behind the camera plane give NaN.
        """
        p = np.atleast_2d(np.asarray(points_cam, dtype=float))
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * p[:, 0] / z + self.cx
            v = self.fy * p[:, 1] / z + self.cy
        bad = z <= 0
        u[bad] = np.nan
        v[bad] = np.nan
        return np.stack([u, v], axis=1)

    def rays(self, uv: np.ndarray) -> np.ndarray:
        """Nx2 pixels -> Nx3 unit rays in the optical frame (no distortion removed)."""
        q = np.atleast_2d(np.asarray(uv, dtype=float))
        d = np.stack(
            [(q[:, 0] - self.cx) / self.fx, (q[:, 1] - self.cy) / self.fy, np.ones(len(q))],
            axis=1,
        )
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def to_json(self) -> dict:
        return {
            "width": self.width,
            "height": self.height,
            "K": self.K.tolist(),
            "dist": list(self.dist),
            "focal_mm": self.focal_mm,
            "pixel_um": self.pixel_m * 1e6,
        }


def intrinsics_for(spec: RigSpec, focal_mm: float, resolution: str) -> Intrinsics:
    """Intrinsics of `spec`'s camera at `focal_mm` in readout mode `resolution`.

    Raises SpecError when the focal length is outside the lens's range or the mode is
    unknown.
    """
    lens = spec.lens
    if not lens.focal_min_mm - 1e-9 <= focal_mm <= lens.focal_max_mm + 1e-9:
        raise SpecError(
            f"focal length {focal_mm} mm is outside the lens range "
            f"{lens.focal_min_mm}..{lens.focal_max_mm} mm"
        )
    mode = spec.sensor.mode(resolution)
    pixel_m = spec.sensor.pixel_um * 1e-6 * mode.binning
    f_px = focal_mm * 1e-3 / pixel_m
    ox, oy = spec.sensor.principal_offset_px
    return Intrinsics(
        width=mode.width,
        height=mode.height,
        fx=f_px,
        fy=f_px,
        cx=(mode.width - 1) / 2.0 + ox / mode.binning,
        cy=(mode.height - 1) / 2.0 + oy / mode.binning,
        focal_mm=float(focal_mm),
        pixel_m=pixel_m,
        dist=tuple(spec.sensor.distortion),
    )


def parse_resolution(text: str) -> tuple[int, int]:
    """'640x480' -> (640, 480); a clear error for anything else."""
    try:
        w, h = text.lower().split("x")
        return int(w), int(h)
    except ValueError:
        raise SpecError(f"resolution must look like 640x480, got {text!r}") from None
