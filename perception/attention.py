"""Winner-take-all with inhibition of return: a saliency map -> ranked attention foci.

The winner of a WTA network over the saliency map is its global maximum; attention then
goes there and the neighbourhood of the winner is inhibited (Koch and Ullman 1985; Itti
et al. 1998), so the next winner is the next most salient *place*, not a neighbour of the
last one. The inhibited disc has the radius of a focus of attention (by default a
twelfth of the image width, about a target's size in the wide search), and the shift
stops once the winner falls below `min_relative` of the first one.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Focus:
    """One attention focus: image pixel (OpenCV convention), saliency in [0, 1], rank 0..."""

    u: float
    v: float
    saliency: float
    rank: int


def map_to_image(
    u_map: float, v_map: float, map_shape: tuple[int, int], image_shape: tuple[int, int]
) -> tuple[float, float]:
    """Pixel of a (coarser) map -> pixel of the image it covers, pixel centres aligned."""
    sy = image_shape[0] / map_shape[0]
    sx = image_shape[1] / map_shape[1]
    return (u_map + 0.5) * sx - 0.5, (v_map + 0.5) * sy - 0.5


def winner_take_all(
    saliency: np.ndarray,
    image_shape: tuple[int, int],
    n_foci: int = 5,
    ior_radius_px: float | None = None,
    min_relative: float = 0.2,
) -> list[Focus]:
    """Ranked foci of `saliency` (HxW float map covering an image of `image_shape` (H, W)).

    `ior_radius_px` is the inhibition-of-return radius in image pixels.
    """
    if saliency.ndim != 2:
        raise ValueError(f"saliency must be a 2-D map, got shape {saliency.shape}")
    if n_foci < 1:
        raise ValueError(f"n_foci must be >= 1, got {n_foci}")
    s = saliency.astype(np.float32, copy=True)
    mh, mw = s.shape
    scale = image_shape[1] / mw
    r_img = ior_radius_px if ior_radius_px is not None else image_shape[1] / 12.0
    r_map = max(1, int(round(r_img / scale)))
    foci: list[Focus] = []
    first = None
    for rank in range(n_foci):
        idx = int(np.argmax(s))
        val = float(s.flat[idx])
        if first is None:
            first = val
            if val <= 0:
                break
        elif val < min_relative * first or val <= 0:
            break
        vm, um = divmod(idx, mw)
        # sub-cell peak by a parabola through the neighbours
        du = _parabola(s, vm, um, axis=1)
        dv = _parabola(s, vm, um, axis=0)
        u, v = map_to_image(um + du, vm + dv, (mh, mw), image_shape)
        foci.append(Focus(u=u, v=v, saliency=val, rank=rank))
        cv2.circle(s, (um, vm), r_map, 0.0, thickness=-1)
    return foci


def _parabola(s: np.ndarray, y: int, x: int, axis: int) -> float:
    n = s.shape[axis]
    i = x if axis == 1 else y
    if i <= 0 or i >= n - 1:
        return 0.0
    if axis == 1:
        a, b, c = s[y, x - 1], s[y, x], s[y, x + 1]
    else:
        a, b, c = s[y - 1, x], s[y, x], s[y + 1, x]
    den = a - 2 * b + c
    if den >= 0:
        return 0.0
    return float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))
