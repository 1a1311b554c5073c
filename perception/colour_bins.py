"""Hue x saturation histogram bins of RGB pixels, shared by the target model and tracker."""

from __future__ import annotations

import cv2
import numpy as np


def hue_saturation_bins(rgb: np.ndarray, h_bins: int, s_bins: int, v_min: int) -> np.ndarray:
    """HxW int32 bin of every pixel of an HxWx3 uint8 RGB image: hue (OpenCV 0..179) in
    `h_bins` x saturation (0..255) in `s_bins`, and one extra bin, h_bins * s_bins, for
    pixels darker than `v_min` (their hue is noise)."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    idx = (hsv[..., 0].astype(np.int32) * h_bins // 180) * s_bins + (
        hsv[..., 1].astype(np.int32) * s_bins >> 8
    )
    idx[hsv[..., 2] < v_min] = h_bins * s_bins
    return idx
