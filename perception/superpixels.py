"""SLIC superpixels around the attended region: the target's region and centre, refined.

Pixel-wise colour evidence is ragged at the target's edge, misses its specular highlight
and lets single noisy pixels in or out. SLIC (``cv2.ximgproc.createSuperpixelSLIC``, SLICO
variant, in Lab) on a window around the candidate groups pixels that belong together; a
superpixel joins the target when most of its pixels are target-like (stray target-like
pixels in background superpixels stay out), the region is the target-like pixels of the
chosen superpixels with the holes inside filled (the highlight), and the refined centre is
its centroid, in full-image pixel coordinates (OpenCV convention).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from perception.round_target import outline_points


@dataclass(frozen=True)
class RefinedRegion:
    """The refined target region: centre (u, v) px, bbox (x0, y0, x1, y1) inclusive, area."""

    center_px: tuple[float, float]
    bbox: tuple[int, int, int, int]
    area_px: int
    n_superpixels: int
    #: Nx2 (u, v) pixel centres on the region's outer boundary (full-image pixels)
    outline_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), compare=False)


def roi_around(
    bbox: tuple[int, int, int, int], shape: tuple[int, int], pad_frac: float = 0.5, pad_min: int = 4
) -> tuple[int, int, int, int]:
    """A window (x0, y0, x1, y1 exclusive ends) around `bbox`, padded and clipped to the image."""
    x0, y0, x1, y1 = bbox
    px = max(pad_min, int(round((x1 - x0 + 1) * pad_frac)))
    py = max(pad_min, int(round((y1 - y0 + 1) * pad_frac)))
    h, w = shape
    return max(0, x0 - px), max(0, y0 - py), min(w, x1 + px + 1), min(h, y1 + py + 1)


def refine_region(
    rgb: np.ndarray,
    target_like: np.ndarray,
    bbox: tuple[int, int, int, int],
    majority: float = 0.5,
) -> RefinedRegion | None:
    """Refine a candidate target region with SLIC superpixels.

    `rgb` HxWx3 uint8, `target_like` HxW bool (the target model's pixel decision), `bbox`
    the candidate region's box. Returns None when no superpixel is mostly target-like.
    """
    x0, y0, x1, y1 = roi_around(bbox, rgb.shape[:2])
    roi = np.ascontiguousarray(rgb[y0:y1, x0:x1])
    tl = target_like[y0:y1, x0:x1]
    diam = max(bbox[2] - bbox[0] + 1, bbox[3] - bbox[1] + 1)
    region_size = int(np.clip(round(diam / 4), 3, 16))
    lab = cv2.cvtColor(roi, cv2.COLOR_RGB2Lab)
    slic = cv2.ximgproc.createSuperpixelSLIC(
        lab, algorithm=cv2.ximgproc.SLICO, region_size=region_size
    )
    slic.iterate(5)
    labels = slic.getLabels()
    n = int(labels.max()) + 1
    frac = np.bincount(labels.ravel(), tl.ravel().astype(np.float64), n) / np.maximum(
        np.bincount(labels.ravel(), minlength=n), 1
    )
    chosen = frac > majority
    if not chosen.any():
        return None
    # the chosen superpixels' target-like pixels (edge superpixels straddle the background:
    # their background pixels stay out), then holes inside (highlights, noise) filled in
    region = _fill_holes(chosen[labels] & tl)
    ys, xs = np.nonzero(region)
    return RefinedRegion(
        center_px=(float(xs.mean()) + x0, float(ys.mean()) + y0),
        bbox=(int(xs.min()) + x0, int(ys.min()) + y0, int(xs.max()) + x0, int(ys.max()) + y0),
        area_px=int(xs.size),
        n_superpixels=int(chosen.sum()),
        outline_px=outline_points(region) + np.array([x0, y0], np.float64),
    )


def _fill_holes(mask: np.ndarray) -> np.ndarray:
    m = mask.astype(np.uint8)
    h, w = m.shape
    flood = np.zeros((h + 2, w + 2), np.uint8)
    flood[1:-1, 1:-1] = m
    ff_mask = np.zeros((h + 4, w + 4), np.uint8)
    cv2.floodFill(flood, ff_mask, (0, 0), 2)
    return (flood[1:-1, 1:-1] != 2) | mask
