"""Search plans: the sequence of rig waypoints that scans a region of interest.

A plan is a list of waypoints, each a joint target for the neck, both pans, both tilts
and both lenses (names from `hw.interface.JOINTS`; radians, focal lengths in mm; pan right
+, tilt up +, the paper's signs) with the cameras that take an image there. Angles are
about the robot's straight-ahead, level direction; a camera's net azimuth is neck + pan.

How a plan is made (docs/models.md section 1):

- negative correlation, both eyes: the exact decomposition (pans fixed at
  -/+ (c_1 + c_r) / 2, only the neck steps) when it fits the joint limits; otherwise
  `scipy.optimize.differential_evolution` chooses the slot assignment and the neck angles
  that minimise the scan time under the actuators' speed and acceleration limits; if no
  paired assignment fits the pan limits, each eye images its slots in turn;
- synchronous: both eyes image the same slot c_p; the pans take the angle, the neck moves
  only as far as the pan limits require;
- one eye (the other unavailable or contaminated): that eye images every slot of the
  negative-correlation model, -c_p and +c_p.

Every plan proves its coverage (`verify_coverage`): the union of its image footprints
covers the ROI, with at least the requested overlap between neighbours. The footprint
model is the paper's: an image at net azimuth phi and tilt theta covers
[phi - alpha/2, phi + alpha/2] x [theta - beta/2, theta + beta/2].

Scan time: from the start state, each move is rest-to-rest on every joint at once
(trapezoidal profiles of `hw.motion.move_duration`), the zoom runs with the first move
(its own trapezoid: the whole range in `lens.zoom_travel_s`), and each waypoint then
waits `capture_s` for its exposure.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import differential_evolution
from scipy.stats import qmc

from control import search_model as sm
from hw.interface import JOINTS, JointState
from hw.motion import move_duration
from hw.spec import SIDES, RigSpec

METHODS = ("auto", "exact", "optimise")
_MOVING = ("neck_pan_rad", "left_pan_rad", "right_pan_rad", "left_tilt_rad", "right_tilt_rad")
_TOL = 1e-7  # rad: coverage and limit checks tolerate rounding


class PlanError(ValueError):
    """A scan that cannot be planned (ROI out of reach, bad input); the message says why."""


@dataclass(frozen=True)
class Waypoint:
    """Joint targets (JOINTS names; rad, focal mm) and the cameras that image there."""

    joints: dict[str, float]
    images: tuple[str, ...]

    def net_azimuth_rad(self, side: str) -> float:
        return self.joints["neck_pan_rad"] + self.joints[f"{side}_pan_rad"]

    def to_json(self) -> dict:
        j = self.joints
        return {
            "neck_deg": _deg(j["neck_pan_rad"]),
            "pan_deg": {s: _deg(j[f"{s}_pan_rad"]) for s in SIDES},
            "tilt_deg": {s: _deg(j[f"{s}_tilt_rad"]) for s in SIDES},
            "focal_mm": round(float(j["left_focal_mm"]), 6),
            "images": list(self.images),
        }


@dataclass(frozen=True)
class Footprint:
    """What one image covers (rad): azimuth and elevation intervals."""

    waypoint: int
    camera: str
    az: tuple[float, float]
    el: tuple[float, float]


@dataclass(frozen=True)
class Coverage:
    """Result of `verify_coverage` (rad). `ok` when nothing is uncovered and every
    neighbouring pair overlaps by at least the requested overlap."""

    ok: bool
    extent_az: tuple[float, float]
    extent_el: tuple[float, float]
    uncovered_az: float
    uncovered_el: float
    min_overlap_az: float
    min_overlap_el: float


@dataclass(frozen=True)
class ScanPlan:
    """A search scan. `positions` counts waypoints per row, `rows` the rows."""

    mode: str
    method: str
    positions: int
    rows: int
    waypoints: tuple[Waypoint, ...]
    roi_rad: tuple[float, float]
    centre_rad: tuple[float, float]
    fov_rad: tuple[float, float]
    overlap_rad: float
    scan_time_s: float
    coverage: Coverage
    eyes: tuple[str, ...] = field(default=SIDES)

    @property
    def images(self) -> int:
        return sum(len(w.images) for w in self.waypoints)

    def footprints(self) -> list[Footprint]:
        return footprints(self.waypoints, self.fov_rad)

    def to_json(self) -> dict:
        """The `chameleon plan --json` form (degrees at the edge)."""
        return {
            "positions": self.positions,
            "rows": self.rows,
            "images": self.images,
            "waypoints": [w.to_json() for w in self.waypoints],
            "coverage_deg": [_deg(self.coverage.extent_az[0]), _deg(self.coverage.extent_az[1])],
            "scan_time_s": round(self.scan_time_s, 6),
        }

    def dumps(self) -> str:
        return json.dumps(self.to_json(), indent=2, allow_nan=False)


# --- public entry point ------------------------------------------------------------------


def plan_search(
    spec: RigSpec,
    roi_rad: tuple[float, float],
    overlap_rad: float,
    mode: str = "negative",
    fov_rad: tuple[float, float] | None = None,
    focal_mm: float | None = None,
    resolution: str = "320x240",
    centre_rad: tuple[float, float] = (0.0, 0.0),
    one_eye: str | None = None,
    method: str = "auto",
    start: JointState | None = None,
    capture_s: float | None = None,
    seed: int = 0,
) -> ScanPlan:
    """Plan a scan of the ROI `roi_rad` = (width, height) centred on `centre_rad` =
    (azimuth, elevation) with neighbouring images overlapping by `overlap_rad`.

    `fov_rad` = (alpha, beta) defaults to the camera model's at `focal_mm` (default: the
    lens's shortest, the paper's wide search mode) in readout mode `resolution`.
    `one_eye` ("left"/"right") plans for that camera alone. `method`: "auto" (exact
    decomposition when it fits, else the optimiser), "exact" (an error when it does not
    fit) or "optimise". `start` is the joint state the scan begins from (default: all
    joints at 0, lenses at the plan's focal length); `capture_s` the wait for an exposure
    at each waypoint (default: one frame at the mode's rate). `seed` makes the optimiser
    deterministic. Raises PlanError when the ROI cannot be covered within the limits.
    """
    sm._mode(mode)
    if method not in METHODS:
        raise PlanError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    if one_eye is not None and one_eye not in SIDES:
        raise PlanError(f"one_eye must be 'left' or 'right' (or None), got {one_eye!r}")
    lens = spec.lens
    focal = float(lens.focal_min_mm if focal_mm is None else focal_mm)
    if not lens.focal_min_mm - 1e-9 <= focal <= lens.focal_max_mm + 1e-9:
        raise PlanError(
            f"focal length {focal:g} mm is outside the lens range "
            f"{lens.focal_min_mm:g}..{lens.focal_max_mm:g} mm"
        )
    if fov_rad is None:
        fov_rad = sm.camera_fov_rad(spec, focal, resolution)
    alpha, beta = (float(v) for v in fov_rad)
    psi, phi = (float(v) for v in roi_rad)
    delta = float(overlap_rad)
    if not psi <= 2 * math.pi + _TOL or not phi <= math.pi + _TOL:
        raise PlanError(
            f"the ROI must be at most 360 x 180 deg, got {math.degrees(psi):g} x "
            f"{math.degrees(phi):g} deg"
        )
    sm.check_inputs(psi, alpha, delta, "horizontal")
    sm.check_inputs(phi, beta, delta, "vertical")
    if capture_s is None:
        capture_s = 1.0 / spec.sensor.mode(resolution).fps
    if start is None:
        start = JointState(left_focal_mm=focal, right_focal_mm=focal)
    ctx = _Context(spec, alpha, beta, delta, focal, start, float(capture_s))
    az0, el0 = (float(v) for v in centre_rad)
    _check_reach(spec, psi, phi, alpha, beta, az0, el0, one_eye)

    n_rows = sm.rows(phi, beta, delta)
    # rows laid from the top edge down can overshoot a tilt limit at the bottom; pulled
    # back inside it, the row still reaches the edge (_check_reach) and overlaps more
    t_lo, t_hi = spec.joint_limits_rad("left_tilt_rad")
    tilts = np.clip(el0 + sm.slot_centres(phi, beta, delta, n_rows), t_lo, t_hi)
    if one_eye is not None:
        c = sm.slot_centres(psi, alpha, delta, sm.positions_negative(psi, alpha, delta))
        targets = az0 + np.sort(np.concatenate([-c, c]))
        wps = _sweep(ctx, targets, tilts, (one_eye,))
        result = ("single", len(targets))
    elif mode == "synchronous":
        c = sm.slot_centres(psi, alpha, delta, sm.positions_synchronous(psi, alpha, delta))
        wps = _sweep(ctx, az0 + np.sort(c), tilts, SIDES)
        result = ("direct", len(c))
    else:
        c = sm.slot_centres(psi, alpha, delta, sm.positions_negative(psi, alpha, delta))
        wps, result = _plan_negative(ctx, az0, c, tilts, method, seed)
    how, per_row = result
    if wps is None:
        raise PlanError(
            "the exact decomposition (pans fixed at -/+(c_1 + c_r)/2, only the neck "
            "stepping) does not fit the joint limits; use method 'auto' or 'optimise'"
        )
    if not ctx.fits(wps):
        raise PlanError("the plan's joint angles do not fit the rig's joint limits")
    cov = verify_coverage(wps, (alpha, beta), (psi, phi), (az0, el0), delta)
    if not cov.ok:
        raise PlanError(_coverage_message(cov, delta))
    return ScanPlan(
        mode=mode if one_eye is None else f"one-eye-{one_eye}",
        method=how,
        positions=per_row,
        rows=n_rows,
        waypoints=tuple(wps),
        roi_rad=(psi, phi),
        centre_rad=(az0, el0),
        fov_rad=(alpha, beta),
        overlap_rad=delta,
        scan_time_s=scan_time_s(spec, wps, start, ctx.capture_s),
        coverage=cov,
        eyes=SIDES if one_eye is None else (one_eye,),
    )


# --- coverage -----------------------------------------------------------------------------


def footprints(waypoints, fov_rad: tuple[float, float]) -> list[Footprint]:
    """Each image's azimuth/elevation footprint (rad)."""
    a2, b2 = 0.5 * fov_rad[0], 0.5 * fov_rad[1]
    out = []
    for k, w in enumerate(waypoints):
        for cam in w.images:
            az = w.net_azimuth_rad(cam)
            el = w.joints[f"{cam}_tilt_rad"]
            out.append(Footprint(k, cam, (az - a2, az + a2), (el - b2, el + b2)))
    return out


def verify_coverage(
    waypoints,
    fov_rad: tuple[float, float],
    roi_rad: tuple[float, float],
    centre_rad: tuple[float, float],
    overlap_rad: float,
) -> Coverage:
    """Check that the footprints cover the ROI and overlap their neighbours by at least
    `overlap_rad`, horizontally within each row and vertically between rows."""
    fps = footprints(waypoints, fov_rad)
    roi_az = (centre_rad[0] - 0.5 * roi_rad[0], centre_rad[0] + 0.5 * roi_rad[0])
    roi_el = (centre_rad[1] - 0.5 * roi_rad[1], centre_rad[1] + 0.5 * roi_rad[1])
    if not fps:
        return Coverage(False, (0.0, 0.0), (0.0, 0.0), roi_rad[0], roi_rad[1], 0.0, 0.0)
    rows: dict[float, list[tuple[float, float]]] = {}
    for fp in fps:
        key = round(0.5 * (fp.el[0] + fp.el[1]), 9)
        rows.setdefault(key, []).append(fp.az)
    uncovered_az, min_ov_az, lo_az, hi_az = 0.0, math.inf, math.inf, -math.inf
    for intervals in rows.values():
        unc, ov, lo, hi = _interval_cover(intervals, roi_az)
        uncovered_az = max(uncovered_az, unc)
        min_ov_az = min(min_ov_az, ov)
        lo_az, hi_az = min(lo_az, lo), max(hi_az, hi)
    b2 = 0.5 * fov_rad[1]
    uncovered_el, min_ov_el, lo_el, hi_el = _interval_cover(
        [(el - b2, el + b2) for el in rows], roi_el
    )
    ok = (
        uncovered_az <= _TOL
        and uncovered_el <= _TOL
        and min_ov_az >= overlap_rad - _TOL
        and min_ov_el >= overlap_rad - _TOL
    )
    return Coverage(
        ok, (lo_az, hi_az), (lo_el, hi_el), uncovered_az, uncovered_el, min_ov_az, min_ov_el
    )


def _interval_cover(intervals, roi) -> tuple[float, float, float, float]:
    """(uncovered length of roi, smallest overlap of neighbours, union lo, union hi)."""
    iv = sorted(intervals, key=lambda t: 0.5 * (t[0] + t[1]))
    min_ov = math.inf
    for (_, hi0), (lo1, _) in itertools.pairwise(iv):
        min_ov = min(min_ov, hi0 - lo1)
    covered, cur_lo, cur_hi = 0.0, None, None
    for lo, hi in sorted(iv):
        lo, hi = max(lo, roi[0]), min(hi, roi[1])
        if hi <= lo:
            continue
        if cur_hi is None or lo > cur_hi:
            if cur_hi is not None:
                covered += cur_hi - cur_lo
            cur_lo, cur_hi = lo, hi
        else:
            cur_hi = max(cur_hi, hi)
    if cur_hi is not None:
        covered += cur_hi - cur_lo
    return (
        max(0.0, (roi[1] - roi[0]) - covered),
        min_ov,
        min(t[0] for t in iv),
        max(t[1] for t in iv),
    )


def _coverage_message(cov: Coverage, delta: float) -> str:
    parts = []
    if cov.uncovered_az > _TOL:
        parts.append(f"{math.degrees(cov.uncovered_az):.2f} deg of azimuth left uncovered")
    if cov.uncovered_el > _TOL:
        parts.append(f"{math.degrees(cov.uncovered_el):.2f} deg of elevation left uncovered")
    for name, ov in (("azimuth", cov.min_overlap_az), ("elevation", cov.min_overlap_el)):
        if ov < delta - _TOL:
            parts.append(
                f"neighbouring images overlap by only {math.degrees(ov):.2f} deg in {name} "
                f"(asked for {math.degrees(delta):.2f} deg)"
            )
    return "the plan does not cover the ROI: " + "; ".join(parts)


def _check_reach(spec, psi, phi, alpha, beta, az0, el0, one_eye) -> None:
    """PlanError saying how many degrees of ROI lie beyond what the footprints can reach."""
    n_lo, n_hi = spec.joint_limits_rad("neck_pan_rad")
    p_lo, p_hi = spec.joint_limits_rad("left_pan_rad")
    t_lo, t_hi = spec.joint_limits_rad("left_tilt_rad")
    reach_az = (n_lo + p_lo - 0.5 * alpha, n_hi + p_hi + 0.5 * alpha)
    reach_el = (t_lo - 0.5 * beta, t_hi + 0.5 * beta)
    roi_az = (az0 - 0.5 * psi, az0 + 0.5 * psi)
    roi_el = (el0 - 0.5 * phi, el0 + 0.5 * phi)
    miss_az = max(0.0, reach_az[0] - roi_az[0]) + max(0.0, roi_az[1] - reach_az[1])
    miss_el = max(0.0, reach_el[0] - roi_el[0]) + max(0.0, roi_el[1] - reach_el[1])
    if miss_az > _TOL or miss_el > _TOL:
        bits = []
        if miss_az > _TOL:
            bits.append(
                f"{math.degrees(miss_az):.2f} deg of azimuth left uncovered (ROI "
                f"{math.degrees(roi_az[0]):.1f}..{math.degrees(roi_az[1]):.1f} deg, footprints "
                f"reach {math.degrees(reach_az[0]):.1f}..{math.degrees(reach_az[1]):.1f} deg "
                "with neck + pan at their limits)"
            )
        if miss_el > _TOL:
            bits.append(
                f"{math.degrees(miss_el):.2f} deg of elevation left uncovered (ROI "
                f"{math.degrees(roi_el[0]):.1f}..{math.degrees(roi_el[1]):.1f} deg, footprints "
                f"reach {math.degrees(reach_el[0]):.1f}..{math.degrees(reach_el[1]):.1f} deg "
                "with the tilt at its limits)"
            )
        raise PlanError(
            "the ROI cannot be covered within the joint limits: "
            + "; ".join(bits)
            + ". Shrink the ROI, move its centre, or widen the limits in the rig spec"
        )


# --- timing -------------------------------------------------------------------------------


def scan_time_s(spec: RigSpec, waypoints, start: JointState, capture_s: float) -> float:
    """Seconds from `start` to the last exposure: rest-to-rest moves on all joints at
    once (`hw.motion.move_duration`), the zoom, and `capture_s` at each waypoint."""
    prev = start.as_dict()
    total = 0.0
    for w in waypoints:
        t = 0.0
        for name in JOINTS:
            d = w.joints[name] - prev[name]
            if name.endswith("_focal_mm"):
                t = max(t, move_duration(d, *spec.joint_speed_accel(name)))
            else:
                act = spec.actuator(name)
                t = max(
                    t,
                    move_duration(
                        d, math.radians(act.max_speed_deg_s), math.radians(act.max_accel_deg_s2)
                    ),
                )
        total += t + capture_s
        prev = w.joints
    return total


def move_durations_vec(d: np.ndarray, speed: np.ndarray, accel: np.ndarray) -> np.ndarray:
    """`hw.motion.move_duration` elementwise (|d| with broadcast speed/accel limits)."""
    d = np.abs(d)
    tri = 2.0 * np.sqrt(d / accel)
    trap = d / speed + speed / accel
    return np.where(d <= speed * speed / accel, tri, trap)


# --- planners -----------------------------------------------------------------------------


@dataclass
class _Context:
    spec: RigSpec
    alpha: float
    beta: float
    delta: float
    focal: float
    start: JointState
    capture_s: float

    def limits(self, joint: str) -> tuple[float, float]:
        return self.spec.joint_limits_rad(joint)

    def waypoint(self, neck, pan_l, pan_r, tilt_l, tilt_r, images) -> Waypoint:
        j = {
            "neck_pan_rad": float(neck),
            "left_pan_rad": float(pan_l),
            "left_tilt_rad": float(tilt_l),
            "right_pan_rad": float(pan_r),
            "right_tilt_rad": float(tilt_r),
            "left_focal_mm": self.focal,
            "right_focal_mm": self.focal,
        }
        return Waypoint(j, tuple(images))

    def fits(self, wps: list[Waypoint]) -> bool:
        for w in wps:
            for name in _MOVING:
                lo, hi = self.limits(name)
                if not lo - _TOL <= w.joints[name] <= hi + _TOL:
                    return False
        return True


def _rows_serpentine(seq: list, n_rows: int) -> list[tuple[int, int, object]]:
    """(row, index, item) visiting `seq` forward on even rows and backward on odd rows."""
    out = []
    for q in range(n_rows):
        order = range(len(seq)) if q % 2 == 0 else range(len(seq) - 1, -1, -1)
        out.extend((q, k, seq[k]) for k in order)
    return out


def _plan_negative(ctx: _Context, az0: float, c: np.ndarray, tilts: np.ndarray, method, seed):
    """Both eyes, negative correlation; `c` are the slot centres c_p about the ROI centre
    az0. Returns (waypoints or None, (method used, positions per row))."""
    r = len(c)
    if method in ("auto", "exact"):
        wps = _exact_negative(ctx, az0, c, tilts)
        if ctx.fits(wps):
            return wps, ("exact", r)
        if method == "exact":
            return None, ("exact", r)
    best = optimise_negative(ctx, az0, c, tilts, seed)
    if best is not None:
        return best, ("optimised", r)
    return _sequential_negative(ctx, az0, c, tilts), ("sequential", 2 * r)


def _exact_negative(ctx: _Context, az0: float, c: np.ndarray, tilts: np.ndarray):
    """Left slot q with right slot r+1-q: pans fixed at -/+(c_1 + c_r)/2 and the neck at
    az0 + (c_1 + c_r)/2 - c_q, stepping by alpha - delta."""
    r = len(c)
    pan = 0.5 * (c[0] + c[-1])
    wps = []
    for row, q, _ in _rows_serpentine(list(range(r)), len(tilts)):
        t = tilts[row]
        wps.append(ctx.waypoint(az0 + pan - c[q], -pan, pan, t, t, SIDES))
    return wps


class _NegativeProblem:
    """Decision vector: r keys ordering the left slots, r keys ordering the right slots,
    r neck angles (one per waypoint of a row). Vectorised cost over a population."""

    def __init__(self, ctx: _Context, az0: float, c: np.ndarray, tilts: np.ndarray):
        self.ctx, self.r, self.tilts = ctx, len(c), np.asarray(tilts, dtype=float)
        self.left = az0 - c  # slot azimuths, index p-1
        self.right = az0 + c
        self.neck_lim = ctx.limits("neck_pan_rad")
        self.pan_lim = ctx.limits("left_pan_rad")
        names = _MOVING
        acts = [ctx.spec.actuator(n) for n in names]
        self.speed = np.radians([a.max_speed_deg_s for a in acts])
        self.accel = np.radians([a.max_accel_deg_s2 for a in acts])
        s = ctx.start
        self.start = np.array([getattr(s, n) for n in names])
        dz = max(abs(ctx.focal - s.left_focal_mm), abs(ctx.focal - s.right_focal_mm))
        self.zoom_s = move_duration(dz, *ctx.spec.joint_speed_accel("left_focal_mm"))
        order = []
        for q in range(len(self.tilts)):
            order.extend(range(self.r) if q % 2 == 0 else range(self.r - 1, -1, -1))
        self.order = np.array(order)
        self.row_of = np.repeat(np.arange(len(self.tilts)), self.r)
        self.bounds = [(0.0, 1.0)] * (2 * self.r) + [self.neck_lim] * self.r

    def decode(self, x: np.ndarray):
        """x (dim, S) -> (sigma (S, r), tau (S, r), neck (S, r))."""
        r = self.r
        sigma = np.argsort(x[:r].T, axis=1)
        tau = np.argsort(x[r : 2 * r].T, axis=1)
        return sigma, tau, x[2 * r :].T

    def joints(self, x: np.ndarray):
        """(S, W, 5) joint targets for every waypoint, and the pan-limit violation (S,)."""
        sigma, tau, neck = self.decode(x)
        pan_l = self.left[sigma] - neck
        pan_r = self.right[tau] - neck
        o = self.order
        tilt = np.broadcast_to(self.tilts[self.row_of], (neck.shape[0], len(o)))
        q = np.stack([neck[:, o], pan_l[:, o], pan_r[:, o], tilt, tilt], axis=2)
        lo, hi = self.pan_lim
        pans = np.stack([pan_l, pan_r])
        viol = (np.maximum(pans - hi, 0.0) + np.maximum(lo - pans, 0.0)).sum(axis=(0, 2))
        return q, viol

    def cost(self, x: np.ndarray) -> np.ndarray:
        """Scan time (s) plus a penalty of 100 s per radian outside the pan limits."""
        x = np.asarray(x, dtype=float)
        if x.ndim == 1:
            x = x[:, None]
        q, viol = self.joints(x)
        prev = np.concatenate([np.broadcast_to(self.start, (q.shape[0], 1, 5)), q[:, :-1]], 1)
        t = move_durations_vec(q - prev, self.speed, self.accel).max(axis=2)
        t[:, 0] = np.maximum(t[:, 0], self.zoom_s)
        total = t.sum(axis=1) + q.shape[1] * self.ctx.capture_s
        return total + 100.0 * viol + np.where(viol > _TOL, 10.0, 0.0)

    def initial_population(self, n: int, seed: int) -> np.ndarray:
        """Latin-hypercube members plus seeds: the four monotone pairings (left and right
        slots each in or against order) with the exact decomposition's neck angles, the
        neck nearest 0 that fits both pans, and the neck held where the previous waypoint
        left it, each clipped to the limits."""
        r = self.r
        lo = np.array([b[0] for b in self.bounds])
        hi = np.array([b[1] for b in self.bounds])
        pop = lo + qmc.LatinHypercube(d=len(lo), seed=seed).random(n) * (hi - lo)
        ident, rev = np.arange(r), np.arange(r)[::-1]
        n_lo, n_hi = self.neck_lim
        p_lo, p_hi = self.pan_lim
        seeds = []
        for sig in (ident, rev):
            for tau in (ident, rev):
                L, R = self.left[sig], self.right[tau]
                f_lo = np.maximum(np.maximum(L, R) - p_hi, n_lo)
                f_hi = np.minimum(np.minimum(L, R) - p_lo, n_hi)
                exact = np.clip(0.5 * (L + R), f_lo, f_hi)  # pans at -/+ (R - L) / 2
                zero = np.clip(0.0, f_lo, f_hi)
                held, prev = np.empty(r), float(self.start[0])
                for k in range(r):
                    prev = held[k] = min(max(prev, f_lo[k]), f_hi[k])
                for neck in (exact, zero, held):
                    keys_l, keys_r = np.empty(r), np.empty(r)
                    keys_l[sig] = (np.arange(r) + 0.5) / r
                    keys_r[tau] = (np.arange(r) + 0.5) / r
                    seeds.append(np.concatenate([keys_l, keys_r, np.clip(neck, n_lo, n_hi)]))
        k = min(len(seeds), n)
        pop[:k] = np.array(seeds[:k])
        return pop

    def waypoints(self, x: np.ndarray) -> list[Waypoint]:
        q, _ = self.joints(np.asarray(x, dtype=float)[:, None])
        return [self.ctx.waypoint(*row[:5], SIDES) for row in q[0]]


def optimise_negative(
    ctx: _Context, az0: float, c: np.ndarray, tilts: np.ndarray, seed: int = 0
) -> list[Waypoint] | None:
    """Differential evolution over slot assignment and neck angles minimising scan time;
    None when no paired assignment fits the pan limits."""
    prob = _NegativeProblem(ctx, az0, c, tilts)
    dim = len(prob.bounds)
    popsize = max(15, 60 // dim)
    res = differential_evolution(
        prob.cost,
        prob.bounds,
        seed=seed,
        popsize=popsize,
        maxiter=100 + 60 * dim,
        tol=1e-8,
        atol=1e-6,
        mutation=(0.5, 1.0),
        recombination=0.9,
        polish=False,
        init=prob.initial_population(popsize * dim, seed),
        updating="deferred",
        vectorized=True,
    )
    x = res.x
    _, viol = prob.joints(x[:, None])
    if viol[0] > _TOL:
        return None
    return prob.waypoints(x)


def _sequential_negative(ctx: _Context, az0: float, c: np.ndarray, tilts: np.ndarray):
    """Fallback when no pairing fits the pans: the left eye images its slots, then the
    right eye its own, each row in turn."""
    targets = np.concatenate([np.sort(az0 - c), np.sort(az0 + c)])
    cams = ["left"] * len(c) + ["right"] * len(c)
    return _sweep(ctx, targets, tilts, None, cams)


def _sweep(ctx: _Context, targets, tilts, eyes, cams_per_target=None) -> list[Waypoint]:
    """Visit each net azimuth in `targets` (serpentine over rows). The eyes in `eyes`
    (or the one named per target) image; the pans take the angle and the neck moves only
    as far as the pan limits require (the neck is the slowest axis); an idle eye keeps
    its pan and tilt."""
    n_lo, n_hi = ctx.limits("neck_pan_rad")
    p_lo, p_hi = ctx.limits("left_pan_rad")
    s = ctx.start
    neck, pans, tlt = (
        s.neck_pan_rad,
        dict(left=s.left_pan_rad, right=s.right_pan_rad),
        dict(left=s.left_tilt_rad, right=s.right_tilt_rad),
    )
    wps = []
    for row, k, az in _rows_serpentine(list(targets), len(tilts)):
        cams = tuple(eyes) if cams_per_target is None else (cams_per_target[k],)
        neck = min(max(neck, az - p_hi), az - p_lo)
        neck = min(max(neck, n_lo), n_hi)
        for cam in cams:
            pans[cam] = az - neck
            tlt[cam] = tilts[row]
        for cam in SIDES:  # an idle eye's pan is relative to the neck: keep it in limits
            pans[cam] = min(max(pans[cam], p_lo), p_hi)
        wps.append(ctx.waypoint(neck, pans["left"], pans["right"], tlt["left"], tlt["right"], cams))
    return wps


def _deg(rad: float) -> float:
    v = round(math.degrees(float(rad)), 6)
    return 0.0 if v == 0 else v
