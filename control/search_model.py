"""The search model (docs/models.md section 1; paper Eqs. 2-6): how many positions and where.

A region of interest (ROI) of width `roi_h` and height `roi_v` is scanned with images of
field of view alpha x beta that overlap their neighbours by `overlap`. All angles are in
radians; azimuths right positive, elevations up positive, about the ROI's centre.

- negative correlation (mode "negative"): the two eyes look to opposite sides; r_ng
  positions cover 2 r alpha - (2 r - 1) delta, the left camera at -c_p, the right at +c_p;
- synchronous (mode "synchronous"): both eyes look the same way; r_co positions cover
  r alpha - (r - 1) delta, both cameras at c_p;
- vertically, both modes: s rows at theta_q.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hw.optics import intrinsics_for
from hw.spec import RigSpec

MODES = ("negative", "synchronous")

_EPS = 1e-9  # counts are integers: do not let rounding in radians add a position


class SearchModelError(ValueError):
    """An ROI, field of view or overlap the search model cannot use."""


@dataclass(frozen=True)
class SearchCounts:
    """Counts for one ROI and FOV: positions of each mode and rows (both modes)."""

    positions_negative: int
    positions_synchronous: int
    rows: int

    def positions(self, mode: str) -> int:
        return (
            self.positions_negative if _mode(mode) == "negative" else (self.positions_synchronous)
        )

    def images(self, mode: str) -> int:
        """Images a full scan takes: two per position and row (one per eye)."""
        return 2 * self.positions(mode) * self.rows


def check_inputs(roi: float, fov: float, overlap: float, axis: str = "horizontal") -> None:
    """Raise SearchModelError unless 0 <= overlap < fov and roi > 0 (radians)."""
    for name, v in (("roi", roi), ("fov", fov), ("overlap", overlap)):
        if not math.isfinite(v):
            raise SearchModelError(f"{axis} {name} must be finite, got {v!r}")
    if roi <= 0:
        raise SearchModelError(f"{axis} ROI must be > 0 deg, got {math.degrees(roi):g} deg")
    if fov <= 0 or fov > 2 * math.pi:
        raise SearchModelError(f"{axis} FOV must be in (0, 360] deg, got {math.degrees(fov):g} deg")
    if not 0 <= overlap < fov:
        raise SearchModelError(
            f"overlap must be >= 0 and smaller than the {axis} FOV "
            f"({math.degrees(fov):g} deg), got {math.degrees(overlap):g} deg"
        )


def positions_negative(roi: float, fov: float, overlap: float) -> int:
    """r_ng = ceil((Psi - delta) / (2 (alpha - delta))), at least 1."""
    check_inputs(roi, fov, overlap)
    return max(1, math.ceil((roi - overlap) / (2.0 * (fov - overlap)) - _EPS))


def positions_synchronous(roi: float, fov: float, overlap: float) -> int:
    """r_co = ceil((Psi - delta) / (alpha - delta)), at least 1."""
    check_inputs(roi, fov, overlap)
    return max(1, math.ceil((roi - overlap) / (fov - overlap) - _EPS))


def rows(roi_v: float, fov_v: float, overlap: float) -> int:
    """s = ceil((Phi - delta) / (beta - delta)), at least 1 (both modes)."""
    check_inputs(roi_v, fov_v, overlap, "vertical")
    return max(1, math.ceil((roi_v - overlap) / (fov_v - overlap) - _EPS))


def counts(roi_h: float, roi_v: float, fov_h: float, fov_v: float, overlap: float) -> SearchCounts:
    """All three counts for one ROI (rad)."""
    return SearchCounts(
        positions_negative=positions_negative(roi_h, fov_h, overlap),
        positions_synchronous=positions_synchronous(roi_h, fov_h, overlap),
        rows=rows(roi_v, fov_v, overlap),
    )


def slot_centres(roi: float, fov: float, overlap: float, n: int) -> np.ndarray:
    """c_p = Psi/2 - (2p - 1) alpha / 2 + (p - 1) delta for p = 1..n (rad), from the
    outer (right) edge of the ROI inward. Also the row centres theta_q with Phi, beta.

    A single slot on an ROI narrower than the FOV (c_1 < 0) is centred (c_1 = 0): the
    formula would turn the image away from the ROI's centre, and a negative-correlation
    pair would cross and overlap by less than asked."""
    if n < 1:
        raise SearchModelError(f"need at least one slot, got {n}")
    p = np.arange(1, n + 1, dtype=float)
    c = 0.5 * roi - 0.5 * (2.0 * p - 1.0) * fov + (p - 1.0) * overlap
    return np.maximum(c, 0.0) if n == 1 else c


def camera_slots(roi: float, fov: float, overlap: float, mode: str) -> dict[str, np.ndarray]:
    """Net azimuths (neck + pan, rad) each camera must image, by camera.

    negative: left at -c_p, right at +c_p (p = 1..r_ng); synchronous: both at c_p
    (p = 1..r_co)."""
    if _mode(mode) == "negative":
        c = slot_centres(roi, fov, overlap, positions_negative(roi, fov, overlap))
        return {"left": -c, "right": c}
    c = slot_centres(roi, fov, overlap, positions_synchronous(roi, fov, overlap))
    return {"left": c.copy(), "right": c.copy()}


def camera_fov_rad(spec: RigSpec, focal_mm: float, resolution: str) -> tuple[float, float]:
    """(alpha, beta): the camera model's full horizontal and vertical FOV (rad) at
    `focal_mm` in readout mode `resolution`."""
    intr = intrinsics_for(spec, focal_mm, resolution)
    return intr.fov_h_rad, intr.fov_v_rad


def _mode(mode: str) -> str:
    if mode not in MODES:
        raise SearchModelError(f"mode must be one of {', '.join(MODES)}; got {mode!r}")
    return mode
