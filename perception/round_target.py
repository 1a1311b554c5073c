"""The centre of a round target whose silhouette is partly hidden.

The centroid of a region is the centre of what is visible. When a ripple of sand, a low
rock or the image border hides part of a ball, that is not the ball's centre. A ball cut
straight from one side keeps its full extent across the cut: the radius is half of it and
the centre lies one radius inside the uncut edge (`cut_disc_centre`). This stays reliable
on targets only ten pixels across, where fitting a circle to a short pixelated arc does
not.
"""

from __future__ import annotations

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
