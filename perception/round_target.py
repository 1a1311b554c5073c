"""The centre of a round target whose silhouette is partly hidden.

The centroid of a region is the centre of what is visible. When a box, a ripple of sand,
a low rock or the image border hides part of a ball, that is not the ball's centre. What
hides it leaves the region's outline inside the ball's circle, while the ball's own
silhouette lies on it: `arc_circle` finds the circle through the most outline points that
holds the whole region, whatever the shape of the cut (straight, slanted, a box's corner,
a sliver of less than half the ball). `cut_disc_centre` is the older estimate for a ball
cut straight from one side, from its full extent across the cut (wrong when less than
half of the ball shows: the extent is then a chord); the pipeline falls back on it when
no circle can be fitted.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import cv2
import numpy as np


def outline_points(mask: np.ndarray) -> np.ndarray:
    """Nx2 (u, v) pixel centres on the outer boundary of a boolean region."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2))
    c = max(contours, key=len)
    return c.reshape(-1, 2).astype(np.float64)


def _on_circle(points: np.ndarray, cx: float, cy: float, r: float, tol_px: float) -> int:
    return int((np.abs(np.hypot(points[:, 0] - cx, points[:, 1] - cy) - r) < tol_px).sum())


def cut_disc_centre(
    bbox: tuple[int, int, int, int],
    outline: np.ndarray,
    max_aspect: float = 0.85,
    tol_px: float = 0.75,
) -> tuple[float, float] | None:
    """Centre of a disc cut straight along one side, from its uncut extent.

    A ball hidden from below by a ripple keeps its full width: the radius is half of it,
    the centre lies one radius inside the uncut (top) edge. When the box is clearly
    flatter than it is wide (`max_aspect`; a whole pixelated disc is within a pixel of
    square), the cut is at the top or the bottom, whichever leaves more outline points on
    the circle; likewise left or right for a box clearly narrower than it is tall. None
    when the box is not cut.
    """
    x0, y0, x1, y1 = bbox
    w, h = x1 - x0 + 1, y1 - y0 + 1
    if h < max_aspect * w:
        r, u = w / 2.0, (x0 + x1) / 2.0
        cands = [(u, y0 - 0.5 + r), (u, y1 + 0.5 - r)]
    elif w < max_aspect * h:
        r, v = h / 2.0, (y0 + y1) / 2.0
        cands = [(x0 - 0.5 + r, v), (x1 + 0.5 - r, v)]
    else:
        return None
    # outline pixel centres lie half a pixel inside the silhouette's edge
    votes = [_on_circle(outline, cx, cy, r - 0.5, tol_px) for cx, cy in cands]
    return cands[int(np.argmax(votes))]


def _circles_through(p1: np.ndarray, p2: np.ndarray, p3: np.ndarray):
    """Centres (Kx2) and radii (K) of the circles through K point triples; NaN when the
    three are collinear."""
    a = p2 - p1
    b = p3 - p1
    d = 2.0 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    aa = (a**2).sum(1)
    bb = (b**2).sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = (b[:, 1] * aa - a[:, 1] * bb) / d
        uy = (a[:, 0] * bb - b[:, 0] * aa) / d
    c = p1 + np.stack([ux, uy], 1)
    return c, np.hypot(ux, uy)


def _fit_circle(points: np.ndarray) -> tuple[float, float, float]:
    """Least-squares circle (cx, cy, r) through points: the algebraic (Kasa) fit, then
    Gauss-Newton steps on the geometric distances."""
    x, y = points[:, 0], points[:, 1]
    A = np.stack([x, y, np.ones_like(x)], 1)
    sol, *_ = np.linalg.lstsq(A, x**2 + y**2, rcond=None)
    cx, cy = sol[0] / 2, sol[1] / 2
    r = math.sqrt(max(sol[2] + cx**2 + cy**2, 1e-9))
    for _ in range(5):
        dx, dy = x - cx, y - cy
        d = np.maximum(np.hypot(dx, dy), 1e-9)
        J = np.stack([-dx / d, -dy / d, -np.ones_like(d)], 1)
        step, *_ = np.linalg.lstsq(J, -(d - r), rcond=None)
        cx, cy, r = cx + step[0], cy + step[1], r + step[2]
    return float(cx), float(cy), float(r)


@dataclass(frozen=True)
class ArcCircle:
    """The circle the visible arc of a round target's outline lies on (pixels)."""

    center_px: tuple[float, float]
    radius_px: float
    #: outline points on the circle, and outline points considered (border points left out)
    n_on: int
    n_points: int
    #: the longest stretch of consecutive outline points on the circle (`longest_run`)
    run_points: int = 0

    @property
    def support(self) -> float:
        """Share of the outline's points (image border left out) on the circle."""
        return self.n_on / max(self.n_points, 1)

    @property
    def arc_fraction(self) -> float:
        """The longest unbroken stretch of the outline on the circle, as a share of the
        circle's circumference (outline points lie about a pixel apart). A ball's visible
        arc is one long stretch; a box's or a cylinder's outline meets a circle through
        its corners only there, a few pixels each."""
        return self.run_points / (2.0 * math.pi * max(self.radius_px, 1e-9))


def longest_run(on: np.ndarray, max_gap: int = 2) -> int:
    """Length in points of the longest stretch of a closed outline whose points are on
    (`on`, in outline order), bridging gaps of at most `max_gap` points off (pixel noise
    on a ball's rim); the whole outline when every gap is bridged."""
    idx = np.flatnonzero(on)
    n = len(on)
    if idx.size == 0:
        return 0
    steps = np.diff(np.concatenate([idx, idx[:1] + n]))  # from each on point to the next
    breaks = np.flatnonzero(steps > max_gap + 1)
    if breaks.size == 0:
        return n
    # a stretch runs from the on point after one break to the on point ending the next
    starts = idx[(breaks + 1) % idx.size]
    ends = idx[np.roll(breaks, -1)]
    return int(((ends - starts) % n + 1).max())


def arc_circle(
    outline: np.ndarray,
    image_size: tuple[int, int],
    tol_px: float = 0.75,
    max_vertices: int = 16,
    max_points: int = 64,
) -> ArcCircle | None:
    """The circle through the most outline points of a region that holds the whole region.

    What hides part of a ball (a box's edge, a dune's crest, the colour model missing its
    shaded side) leaves the region's outline inside the ball's circle; the ball's own
    silhouette lies on it. Candidates are the circles through triples of the outline's
    convex-hull vertices (at most `max_vertices` of them, evenly spaced): an occluder's edge
    or corner is concave or straight seen from the region, never a hull vertex except where
    it meets the circle. A candidate has a radius between half the region's extent and its
    extent, must contain every outline point (within `tol_px`: it holds every hull vertex)
    and is scored by the outline points within `tol_px` of it (at most `max_points` of
    them, evenly spaced along the outline); points on the image border (`image_size`
    (width, height)) are the border's, not the ball's, and do not score. The best candidate
    is refined by a least-squares fit to its points while that fit still holds the region
    (within 2 `tol_px`). Pixel coordinates in, pixel coordinates out; outline pixel centres
    lie about half a pixel inside the silhouette's edge, and so does the circle. None when
    fewer than three points could lie on the ball's outline.
    """
    pts = np.asarray(outline, np.float64)
    if len(pts) < 5:
        return None
    w, h = image_size
    inner = (pts[:, 0] > 0) & (pts[:, 1] > 0) & (pts[:, 0] < w - 1) & (pts[:, 1] < h - 1)
    hull = cv2.convexHull(pts.astype(np.float32)).reshape(-1, 2).astype(np.float64)
    corners = hull  # a circle holds the region when it holds these
    hull = hull[(hull[:, 0] > 0) & (hull[:, 1] > 0) & (hull[:, 0] < w - 1) & (hull[:, 1] < h - 1)]
    if len(hull) < 3 or inner.sum() < 3:
        return None
    if len(hull) > max_vertices:
        hull = hull[np.linspace(0, len(hull) - 1, max_vertices).round().astype(int)]
    some = np.linspace(0, len(pts) - 1, min(len(pts), max_points)).round().astype(int)
    extent = float(np.ptp(pts, axis=0).max()) + 1.0
    i, j, k = np.array(list(itertools.combinations(range(len(hull)), 3))).T
    c, r = _circles_through(hull[i], hull[j], hull[k])
    ok = np.isfinite(r) & (r <= extent) & (r >= 0.5 * extent - 1.0)
    c, r = c[ok], r[ok]
    if not len(r):
        return None

    def residuals(p: np.ndarray) -> np.ndarray:
        return np.hypot(p[None, :, 0] - c[:, None, 0], p[None, :, 1] - c[:, None, 1]) - r[:, None]

    holds = (residuals(corners) <= tol_px).all(1)
    score = ((np.abs(residuals(pts[some])) < tol_px) & inner[some][None, :]).sum(1)
    score = np.where(holds, score, -1)
    best = int(np.argmax(score))
    if score[best] < 3:
        return None
    on = (np.abs(np.hypot(*(pts - c[best]).T) - r[best]) < tol_px) & inner
    cx, cy, rr = float(c[best][0]), float(c[best][1]), float(r[best])
    if on.sum() >= 4:  # refined while the fit still holds the region
        fx, fy, fr = _fit_circle(pts[on])
        fres = np.hypot(pts[:, 0] - fx, pts[:, 1] - fy) - fr
        if math.isfinite(fx + fy + fr) and (fres <= 2 * tol_px).all():
            cx, cy, rr = fx, fy, fr
    on_fit = (np.abs(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - rr) < tol_px) & inner
    return ArcCircle((cx, cy), rr, int(on.sum()), int(inner.sum()), longest_run(on_fit))
