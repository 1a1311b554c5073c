"""Studies of the rig's models as pure numbers: the paper's orthogonal experiments on the
FOV and resolution models (its Figs. 6-9) and a sweep of the search model (its Sec. 3).

Orthogonal experiment (Taguchi): each factor takes three levels spread over its range; the
runs follow a three-level orthogonal array (L9 for up to 4 factors, L27 for up to 7), so
every level of one factor meets every level of another equally often. For each factor:

- level means of the response and the *main effect* (mean at the high level minus mean at
  the low level; its sign says the direction);
- its *share*: the factor's sum of squares over the sum over all factors (ANOVA percent
  contribution), and, for comparison, its range of level means over the sum of ranges.

Units: the tables hold SI values (m, rad); `levels_display` gives each factor in the unit a
person reads (mm, deg, um).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from control import search_model as sm
from control.search_planner import PlanError, plan_search
from hw import fov_model as fm
from hw import resolution_model as rm
from hw.spec import RigSpec

# --- orthogonal arrays ----------------------------------------------------------------------

#: Taguchi's column choice in L27 for up to 7 factors, as (a, b, c) coefficients over GF(3):
#: columns 1, 2, 5, 9, 10, 12 and 13 of the standard array (main effects kept clear of the
#: two-factor interactions of the first two columns).
_L27_COLUMNS = ((1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1), (1, 2, 2), (1, 2, 1), (1, 1, 2))
_L9_COLUMNS = ((1, 0), (0, 1), (1, 1), (1, 2))


def orthogonal_array(n_factors: int) -> np.ndarray:
    """A three-level orthogonal array (runs x n_factors) of level indices 0, 1, 2:
    L9 for up to 4 factors, L27 for 5 to 7."""
    if 1 <= n_factors <= 4:
        base, cols = np.array(list(itertools.product(range(3), repeat=2))), _L9_COLUMNS
    elif n_factors <= 7:
        base, cols = np.array(list(itertools.product(range(3), repeat=3))), _L27_COLUMNS
    else:
        raise ValueError(f"up to 7 three-level factors are supported, got {n_factors}")
    return np.stack([(base @ np.array(c)) % 3 for c in cols[:n_factors]], axis=1)


@dataclass(frozen=True)
class Factor:
    """A factor of a study: `name`, three SI levels, and how to show them (unit, scale)."""

    name: str
    levels: tuple[float, float, float]
    unit: str
    scale: float  # displayed = SI * scale

    @classmethod
    def spread(cls, name: str, lo: float, hi: float, unit: str, scale: float) -> Factor:
        return cls(name, (lo, 0.5 * (lo + hi), hi), unit, scale)

    def levels_display(self) -> list[float]:
        return [round(v * self.scale, 9) for v in self.levels]


@dataclass(frozen=True)
class MainEffects:
    """Result of one response in an orthogonal experiment."""

    response: str
    factors: tuple[Factor, ...]
    design: np.ndarray  # runs x factors, level indices
    values: np.ndarray  # response per run (SI)
    level_means: np.ndarray  # factors x 3
    effect: np.ndarray  # high-level mean minus low-level mean, per factor
    share_ss: np.ndarray  # per factor, fractions summing to 1
    share_range: np.ndarray

    def dominant(self) -> str:
        return self.factors[int(np.argmax(self.share_ss))].name

    def to_json(self) -> dict:
        return {
            "response": self.response,
            "runs": int(len(self.values)),
            "factors": {
                f.name: {
                    "unit": f.unit,
                    "levels": f.levels_display(),
                    "level_means": self.level_means[i].tolist(),
                    "main_effect": float(self.effect[i]),
                    "sign": "positive" if self.effect[i] > 0 else "negative",
                    "share_ss_percent": round(100 * float(self.share_ss[i]), 2),
                    "share_range_percent": round(100 * float(self.share_range[i]), 2),
                }
                for i, f in enumerate(self.factors)
            },
            "dominant": self.dominant(),
        }


def full_factorial(n_factors: int) -> np.ndarray:
    """Every combination of three levels (3**n runs x n factors): no aliasing at all."""
    return np.array(list(itertools.product(range(3), repeat=n_factors)))


DESIGNS = {"orthogonal": orthogonal_array, "full": full_factorial}


def main_effects(
    response: str,
    factors: tuple[Factor, ...],
    fn: Callable[..., np.ndarray],
    design: str = "orthogonal",
) -> MainEffects:
    """Run `fn(**{factor: values})` (vectorised over the runs) on the orthogonal array
    (`design="orthogonal"`, the paper's method) or the full factorial (`"full"`)."""
    if design not in DESIGNS:
        raise ValueError(f"design must be one of {', '.join(DESIGNS)}, got {design!r}")
    design = DESIGNS[design](len(factors))
    args = {f.name: np.array(f.levels)[design[:, i]] for i, f in enumerate(factors)}
    y = np.asarray(fn(**args), dtype=float)
    grand = y.mean()
    means = np.array([[y[design[:, i] == k].mean() for k in range(3)] for i in range(len(factors))])
    per_level = len(y) / 3
    ss = per_level * ((means - grand) ** 2).sum(axis=1)
    rng = means.max(axis=1) - means.min(axis=1)
    return MainEffects(
        response=response,
        factors=factors,
        design=design,
        values=y,
        level_means=means,
        effect=means[:, 2] - means[:, 0],
        share_ss=ss / ss.sum() if ss.sum() > 0 else ss,
        share_range=rng / rng.sum() if rng.sum() > 0 else rng,
    )


# --- the FOV study ------------------------------------------------------------------------

#: Table 2 of the paper, SI; the outward angle over the search mode's pans (0..36 deg)
FOV_FACTORS = (
    Factor.spread("a", 3.6e-3, 12.7e-3, "mm", 1e3),
    Factor.spread("f", 6e-3, 36e-3, "mm", 1e3),
    Factor.spread("l", 0.09, 0.36, "mm", 1e3),
    Factor.spread("outward", 0.0, math.radians(36.0), "deg", 180.0 / math.pi),
)


def fov_study(
    distance_m: float = 5.0, design: str = "full", signed_overlap: bool = True
) -> dict[str, MainEffects]:
    """Main effects of a, f, l and the outward angle on the negative-correlation overlap
    r_12 and merge r_0 at object distance `distance_m` (paper Figs. 6 and 7).

    `signed_overlap` uses Eq. 9's r_12 as a signed value (negative: no overlap yet);
    otherwise the physical radius, clamped at 0."""

    def overlap(a, f, l, outward):
        if signed_overlap:
            return fm.overlap_signed_negative(a, f, l, distance_m, outward)
        return fm.radii_negative_closed(a, f, l, distance_m, outward).overlap

    def merge(a, f, l, outward):
        return fm.radii_negative_closed(a, f, l, distance_m, outward).merge

    return {
        "overlap": main_effects("r_12", FOV_FACTORS, overlap, design),
        "merge": main_effects("r_0", FOV_FACTORS, merge, design),
    }


# --- the resolution study -----------------------------------------------------------------

RESOLUTION_FACTORS = (
    Factor.spread("a", 3.6e-3, 12.7e-3, "mm", 1e3),
    Factor.spread("f", 6e-3, 36e-3, "mm", 1e3),
    Factor.spread("l", 0.09, 0.36, "mm", 1e3),
    Factor.spread("x", 0.0, 1.0, "m", 1.0),
    Factor.spread("z", 1.0, 10.0, "m", 1.0),
    Factor.spread("pixel", 2e-6, 10e-6, "um", 1e6),
)
OUTWARD_FACTOR = Factor.spread("outward", 0.0, math.radians(36.0), "deg", 180.0 / math.pi)


def resolution_study(design: str = "full") -> dict[str, dict[str, MainEffects]]:
    """Main effects on dX and dZ (paper Figs. 8 and 9): the negative-correlation mode
    (numeric triangulation, the outward angle as a seventh factor) and the synchronous
    mode (closed form). The sensor width a enters neither model: its share is 0."""

    def neg(a, f, l, x, z, pixel, outward):
        return rm.resolution_numeric(x, z, f, l, pixel, outward)

    def syn(a, f, l, x, z, pixel):
        return rm.resolution_synchronous_closed(x, z, f, l, pixel)

    nf = (*RESOLUTION_FACTORS, OUTWARD_FACTOR)
    return {
        "negative": {
            "dX": main_effects("dX", nf, lambda **k: neg(**k).dX, design),
            "dZ": main_effects("dZ", nf, lambda **k: neg(**k).dZ, design),
        },
        "synchronous": {
            "dX": main_effects("dX", RESOLUTION_FACTORS, lambda **k: syn(**k).dX, design),
            "dZ": main_effects("dZ", RESOLUTION_FACTORS, lambda **k: syn(**k).dZ, design),
        },
    }


def response_surface(
    fn: Callable[..., np.ndarray],
    factors: tuple[Factor, ...],
    x_name: str,
    y_name: str,
    n: int = 41,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X, Y, Z) grids of `fn` over two factors' ranges (SI), the others at mid-level."""
    by = {f.name: f for f in factors}
    fx, fy = by[x_name], by[y_name]
    X, Y = np.meshgrid(
        np.linspace(fx.levels[0], fx.levels[2], n), np.linspace(fy.levels[0], fy.levels[2], n)
    )
    args = {f.name: np.full_like(X, f.levels[1]) for f in factors}
    args[x_name], args[y_name] = X, Y
    return X, Y, np.asarray(fn(**args), dtype=float)


# --- the search sweep ---------------------------------------------------------------------


def search_sweep(
    spec: RigSpec,
    roi_widths_deg: list[float],
    focals_mm: list[float],
    roi_height_deg: float = 36.0,
    overlap_fraction: float = 1.0 / 6.0,
    resolution: str = "320x240",
) -> list[dict]:
    """Positions, rotations (waypoints), images and scan time of both modes for each ROI
    width and focal length. The FOV comes from the camera model at each focal length; the
    overlap is `overlap_fraction` of the smaller FOV (the paper's 8 of 48 deg is 1/6).
    A case the joint limits cannot cover is kept with its error message."""
    rows = []
    for focal in focals_mm:
        alpha, beta = sm.camera_fov_rad(spec, focal, resolution)
        delta = overlap_fraction * min(alpha, beta)
        for width in roi_widths_deg:
            row = {
                "roi_deg": [width, roi_height_deg],
                "focal_mm": focal,
                "fov_deg": [math.degrees(alpha), math.degrees(beta)],
                "overlap_deg": math.degrees(delta),
            }
            for mode in sm.MODES:
                try:
                    p = plan_search(
                        spec,
                        (math.radians(width), math.radians(roi_height_deg)),
                        delta,
                        mode=mode,
                        fov_rad=(alpha, beta),
                        focal_mm=focal,
                        resolution=resolution,
                    )
                    row[mode] = {
                        "positions": p.positions,
                        "rows": p.rows,
                        "rotations": len(p.waypoints),
                        "images": p.images,
                        "scan_time_s": p.scan_time_s,
                        "method": p.method,
                    }
                except PlanError as exc:
                    row[mode] = {"error": str(exc)}
            rows.append(row)
    return rows
