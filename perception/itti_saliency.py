"""Bottom-up saliency after Itti, Koch and Niebur (1998), with pyramid levels chosen for
small images.

The 1998 model builds a nine-level Gaussian pyramid of a 640x480 image and takes
centre-surround differences between centre levels c in {2, 3, 4} and surround levels
s = c + delta, delta in {3, 4}. At 320x240 the surround levels 7 and 8 are 2x1 and 1x1
pixels: meaningless. Here the levels follow the image's angular resolution instead: with
``b = log2(width / 320)`` (0 at 320x240, 1 at 640x480), centres are ``b+1, b+2`` and
surrounds ``c+2, c+3``, and the saliency map lives at level ``b+2`` (80x60 for both
modes). So a centre cell is 2-4 pixels of a 320x240 image and the coarsest surround is
32 pixels: a target 8-40 pixels across stands out, as the paper's wide search needs.

Features (per level): intensity I = (r+g+b)/3; the broadly tuned colour channels
R = r-(g+b)/2, G = g-(r+b)/2, B = b-(r+g)/2, Y = (r+g)/2-|r-g|/2-b on chromaticity
(r, g, b divided by I where I exceeds a tenth of its maximum), clipped at 0, giving the
double-opponent differences R-G and B-Y; four Gabor orientation channels (0, 45, 90, 135
deg) on intensity. Each feature map |F(c) - F(s)| goes through the normalisation operator
N (scale to [0, 1], multiply by (1 - mean of the other local maxima)^2), maps add across
scales into conspicuity maps, and the saliency map is the mean of N of the three
conspicuity maps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

#: Gabor orientations (rad)
ORIENTATIONS_RAD = (0.0, math.pi / 4, math.pi / 2, 3 * math.pi / 4)


@dataclass(frozen=True)
class IttiLevels:
    """Pyramid levels of one image width: centre levels, surround offsets, map level."""

    centres: tuple[int, ...]
    deltas: tuple[int, ...]
    map_level: int

    @property
    def top_level(self) -> int:
        return max(self.centres) + max(self.deltas)


def levels_for_width(width: int) -> IttiLevels:
    """Levels for an image `width` px wide: scale-consistent with 320x240 (see module doc)."""
    if width < 160:
        raise ValueError(f"image width {width} px is too small for Itti saliency; need >= 160")
    b = max(0, int(round(math.log2(width / 320.0))))
    return IttiLevels(centres=(b + 1, b + 2), deltas=(2, 3), map_level=b + 2)


def normalize_map(m: np.ndarray, neighbourhood: int | None = None) -> np.ndarray:
    """Itti's N(.): scale to [0, 1], then weight by (1 - mean of the non-global local maxima)^2.

    A map with one strong peak keeps its weight; a map with many comparable peaks is
    suppressed. `neighbourhood` (odd, px) is the local-maximum window; default about a
    sixteenth of the map's larger side.
    """
    m = m.astype(np.float32, copy=False)
    lo, hi = float(m.min()), float(m.max())
    if hi - lo <= 1e-12:
        return np.zeros_like(m)
    m = (m - lo) * (1.0 / (hi - lo))
    if neighbourhood is None:
        neighbourhood = max(3, (max(m.shape) // 16) | 1)
    dil = cv2.dilate(m, np.ones((neighbourhood, neighbourhood), np.uint8))
    peaks = m[(m >= dil) & (m > 0.05)]
    if peaks.size > 1:
        mean_others = (float(peaks.sum()) - 1.0) / (peaks.size - 1)
    else:
        mean_others = 0.0
    return m * np.float32((1.0 - mean_others) ** 2)


def _gabor_kernels(size: int = 7) -> list[np.ndarray]:
    ks = []
    for th in ORIENTATIONS_RAD:
        k = cv2.getGaborKernel((size, size), sigma=1.6, theta=th, lambd=4.0, gamma=1.0, psi=0.0)
        k = k - k.mean()
        ks.append((k / np.abs(k).sum()).astype(np.float32))
    return ks


_GABORS = _gabor_kernels()


def _feature_maps(img: np.ndarray, with_orientation: bool) -> dict[str, np.ndarray]:
    """Features of one pyramid level (float32 RGB in [0, 1])."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    intensity = (r + g + b) * np.float32(1.0 / 3.0)
    feats = {"I": intensity}
    # chromaticity: divide by intensity where bright enough (decouples hue from brightness)
    bright = intensity > np.float32(0.1 * max(float(intensity.max()), 1e-6))
    inv = np.where(bright, 1.0 / np.maximum(intensity, 1e-6), 0.0).astype(np.float32)
    rn, gn, bn = r * inv, g * inv, b * inv
    R = np.maximum(rn - (gn + bn) * 0.5, 0)
    G = np.maximum(gn - (rn + bn) * 0.5, 0)
    B = np.maximum(bn - (rn + gn) * 0.5, 0)
    Y = np.maximum((rn + gn) * 0.5 - np.abs(rn - gn) * 0.5 - bn, 0)
    feats["RG"] = R - G
    feats["BY"] = B - Y
    if with_orientation:
        for i, k in enumerate(_GABORS):
            feats[f"O{i}"] = np.abs(cv2.filter2D(intensity, -1, k, borderType=cv2.BORDER_REFLECT))
    return feats


def itti_saliency(rgb: np.ndarray, levels: IttiLevels | None = None) -> np.ndarray:
    """Saliency map (float32 in [0, 1]) of an HxWx3 uint8 RGB image, at pyramid level
    `levels.map_level` (80x60 for 320x240 and 640x480)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(
            f"itti_saliency needs an HxWx3 uint8 RGB image, got {rgb.dtype} {rgb.shape}"
        )
    lv = levels or levels_for_width(rgb.shape[1])
    pyr = [rgb.astype(np.float32) * np.float32(1.0 / 255.0)]
    for _ in range(lv.top_level):
        pyr.append(cv2.pyrDown(pyr[-1]))
    used = sorted({c for c in lv.centres} | {c + d for c in lv.centres for d in lv.deltas})
    feats = {lvl: _feature_maps(pyr[lvl], with_orientation=True) for lvl in used}
    mh, mw = pyr[lv.map_level].shape[:2]

    def across_scales(name: str) -> np.ndarray:
        acc = np.zeros((mh, mw), np.float32)
        for c in lv.centres:
            fc = feats[c][name]
            for d in lv.deltas:
                fs = cv2.resize(
                    feats[c + d][name], (fc.shape[1], fc.shape[0]), interpolation=cv2.INTER_LINEAR
                )
                nm = normalize_map(np.abs(fc - fs))
                acc += cv2.resize(nm, (mw, mh), interpolation=cv2.INTER_AREA)
        return acc

    cons_i = normalize_map(across_scales("I"))
    cons_c = normalize_map(across_scales("RG") + across_scales("BY"))
    orient = np.zeros((mh, mw), np.float32)
    for i in range(len(ORIENTATIONS_RAD)):
        orient += normalize_map(across_scales(f"O{i}"))
    cons_o = normalize_map(orient)
    sal = (cons_i + cons_c + cons_o) * np.float32(1.0 / 3.0)
    peak = float(sal.max())
    return sal / np.float32(peak) if peak > 0 else sal
