"""Histogram-based contrast (HC) saliency after Cheng et al. (CVPR 2011, TPAMI 2015).

A pixel's saliency is the contrast of its colour against all colours of the image,
weighted by how often each occurs: ``S(c_i) = sum_j f_j * ||Lab(c_i) - Lab(c_j)||``.
As in the authors' reference implementation (CmSaliencyRC):

1. quantise each RGB channel to 12 levels (1728 colours);
2. keep the most frequent colours that together cover 95 % of the pixels (at most 256,
   at least 10 where there are that many); every other pixel takes the nearest kept
   colour in the quantised RGB grid;
3. each kept colour is the mean of its pixels, converted to CIE Lab; saliency is the
   frequency-weighted sum of Euclidean Lab distances to all kept colours;
4. colour-space smoothing: each colour's saliency becomes a weighted mean over its
   ``m = max(round(n / 4), 2)`` nearest colours (itself included), weights
   ``(T - d_ij)`` with ``T`` the sum of those m distances, so similar colours get similar
   saliency and quantisation artefacts fade.

The map is min-max scaled to [0, 1].
"""

from __future__ import annotations

import cv2
import numpy as np

LEVELS_PER_CHANNEL = 12
COVERAGE = 0.95
MAX_COLOURS = 256
MIN_COLOURS = 10
SMOOTH_FRACTION = 0.25


def quantize(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """HxWx3 uint8 RGB -> (HxW index of the kept colour, kx3 mean RGB in [0,1], k frequencies)."""
    n_lv = LEVELS_PER_CHANNEL
    # 12 levels of [0, 255]: level = floor(value * 12 / 256)
    q = (rgb.astype(np.uint16) * n_lv) >> 8
    idx = (q[..., 0] * (n_lv * n_lv) + q[..., 1] * n_lv + q[..., 2]).ravel()
    counts = np.bincount(idx, minlength=n_lv**3)
    present = np.flatnonzero(counts)
    order = present[np.argsort(-counts[present], kind="stable")]
    cum = np.cumsum(counts[order])
    n_keep = int(np.searchsorted(cum, COVERAGE * idx.size) + 1)
    n_keep = min(n_keep, MAX_COLOURS, order.size)
    n_keep = max(n_keep, min(MIN_COLOURS, order.size))
    kept = order[:n_keep]
    # nearest kept bin for every present bin (grid distance in quantised RGB)
    lut = np.zeros(n_lv**3, np.int32)
    grid = np.stack([present // (n_lv * n_lv), (present // n_lv) % n_lv, present % n_lv], 1)
    kgrid = np.stack([kept // (n_lv * n_lv), (kept // n_lv) % n_lv, kept % n_lv], 1)
    d2 = ((grid[:, None, :] - kgrid[None, :, :]) ** 2).sum(-1)
    lut[present] = np.argmin(d2, axis=1)
    lut[kept] = np.arange(n_keep)
    label = lut[idx]
    freq = np.bincount(label, minlength=n_keep).astype(np.float64)
    flat = rgb.reshape(-1, 3).astype(np.float64)
    mean = np.stack([np.bincount(label, flat[:, c], n_keep) for c in range(3)], 1)
    mean /= np.maximum(freq, 1)[:, None] * 255.0
    return label.reshape(rgb.shape[:2]), mean, freq / idx.size


def colour_saliency(mean_rgb: np.ndarray, freq: np.ndarray) -> np.ndarray:
    """Smoothed HC saliency of each kept colour (kx3 RGB in [0,1], k frequencies)."""
    lab = cv2.cvtColor(mean_rgb.astype(np.float32)[None], cv2.COLOR_RGB2Lab)[0].astype(np.float64)
    dist = np.sqrt(((lab[:, None, :] - lab[None, :, :]) ** 2).sum(-1))
    sal = dist @ freq
    n = len(freq)
    m = max(int(round(n * SMOOTH_FRACTION)), 2)
    if n < 2:
        return sal
    m = min(m, n)
    nearest = np.argsort(dist, axis=1, kind="stable")[:, :m]
    d_near = np.take_along_axis(dist, nearest, 1)
    total = d_near.sum(1, keepdims=True)
    w = total - d_near
    smoothed = (w * sal[nearest]).sum(1) / np.maximum((m - 1) * total[:, 0], 1e-12)
    return np.where(total[:, 0] > 1e-12, smoothed, sal)


def hc_saliency(rgb: np.ndarray) -> np.ndarray:
    """HC saliency (float32 HxW in [0, 1]) of an HxWx3 uint8 RGB image."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"hc_saliency needs an HxWx3 uint8 RGB image, got {rgb.dtype} {rgb.shape}")
    label, mean, freq = quantize(rgb)
    sal = colour_saliency(mean, freq)
    lo, hi = sal.min(), sal.max()
    sal = (sal - lo) / (hi - lo) if hi > lo else np.zeros_like(sal)
    return sal.astype(np.float32)[label]
