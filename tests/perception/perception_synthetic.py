"""Synthetic test images with a known target: a red disc on a textured sand-like ground
with grey and coloured distractors. Deterministic for a seed."""

from __future__ import annotations

import cv2
import numpy as np

SAND_RGB = (194, 160, 110)
RED_RGB = (200, 25, 20)


def textured_ground(
    seed: int, width: int = 320, height: int = 240, rgb: tuple[int, int, int] = SAND_RGB
) -> np.ndarray:
    """Float32 HxWx3 sand-like texture (smooth noise plus pixel noise)."""
    rng = np.random.default_rng(seed)
    base = np.array(rgb, np.float32)
    low = cv2.GaussianBlur(rng.normal(0, 18, (height, width)).astype(np.float32), (0, 0), 3)
    img = base[None, None, :] + low[..., None] * np.array([1.0, 0.9, 0.8], np.float32)
    return img + rng.normal(0, 3, img.shape).astype(np.float32)


def add_disc(img: np.ndarray, cx: float, cy: float, r: float, rgb) -> np.ndarray:
    """Anti-aliased disc of radius r px centred at (cx, cy) (OpenCV pixel convention)."""
    h, w = img.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w]
    a = np.clip(r + 0.5 - np.hypot(xx - cx, yy - cy), 0, 1)[..., None].astype(np.float32)
    return img * (1 - a) + a * np.array(rgb, np.float32)


def scene(
    seed: int = 0,
    width: int = 320,
    height: int = 240,
    center: tuple[float, float] | None = (200.3, 90.7),
    radius: float = 6.0,
    distractors: int = 4,
) -> tuple[np.ndarray, np.ndarray]:
    """(uint8 RGB image, bool target mask). `center=None` leaves the target out."""
    rng = np.random.default_rng([seed, 1])
    img = textured_ground(seed, width, height)
    colours = [(90, 88, 85), (40, 60, 150), (60, 120, 40), (200, 200, 195)]
    for i in range(distractors):
        x, y = rng.uniform(20, width - 20), rng.uniform(20, height - 20)
        if center is not None and np.hypot(x - center[0], y - center[1]) < 3 * radius + 12:
            continue
        img = add_disc(img, x, y, rng.uniform(5, 10), colours[i % len(colours)])
    mask = np.zeros((height, width), bool)
    if center is not None:
        img = add_disc(img, center[0], center[1], radius, RED_RGB)
        yy, xx = np.mgrid[0:height, 0:width]
        mask = np.hypot(xx - center[0], yy - center[1]) <= radius
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), mask
