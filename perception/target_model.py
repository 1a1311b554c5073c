"""The pre-learned target model: a colour likelihood ratio learned from example frames.

Learning takes images with the target's mask (the simulator's renders give them) and
counts, in a hue-saturation histogram (HSV; 30 hue x 8 saturation bins, plus one bin for
pixels too dark to have a reliable hue), how often each colour occurs on the target and
on everything else. Each bin's log-likelihood ratio ``log P(colour | target) /
P(colour | background)`` is the model. Applied to an image, it marks target-like pixels;
a connected region of them is the target only if it is big enough (``min_area_px``) and
its mean ratio is high enough (``region_llr_min``), so with no target in view the model
answers "no target" instead of naming the most salient rock.

Learning also notes whether the examples' silhouettes are discs (a ball): then a
partly hidden target's centre can be found from the visible arc of its outline. And it
may record the target's physical size (``diameter_m``: the known size of the target the
robot is built to find) with ``width_bias_px``, how many pixels narrower than the target's
true angular diameter the detections' regions come out on the learning frames (their rim
pixels mix with the background and darken at the limb); with them a detection's apparent
width gives its range (`perception.target_size`).

The model is saved to and loaded from a small JSON file (schema
``chameleon.target_model/1``). `DEFAULT_MODEL_PATH` is the model shipped with the
package, learned from rendered frames of the flat and sand scenes.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from hw.atomic_io import write_json_atomic
from hw.numbers import is_finite_number
from perception.colour_bins import hue_saturation_bins

SCHEMA = "chameleon.target_model/1"
H_BINS = 30
S_BINS = 8
V_MIN = 40
N_BINS = H_BINS * S_BINS + 1
DARK_BIN = N_BINS - 1
DEFAULT_MODEL_PATH = Path(__file__).with_name("models") / "red_target.json"


def colour_bins(rgb: np.ndarray) -> np.ndarray:
    """HxW int32 bin index of every pixel of an HxWx3 uint8 RGB image (DARK_BIN: dark)."""
    return hue_saturation_bins(rgb, H_BINS, S_BINS, V_MIN)


@dataclass(frozen=True)
class Region:
    """A connected target-like region: pixel count, mean LLR, centroid (u, v), bbox, mask."""

    area_px: int
    mean_llr: float
    centroid: tuple[float, float]
    bbox: tuple[int, int, int, int]
    label: int


@dataclass
class TargetModel:
    """Per-bin log-likelihood ratios and the region decision thresholds."""

    llr: np.ndarray
    min_area_px: int = 12
    region_llr_min: float = 2.0
    pixel_llr_min: float = 0.0
    n_target_px: int = 0
    n_background_px: int = 0
    #: the examples' silhouettes were discs (a ball): a cut outline can be completed
    round_target: bool = False
    #: the target's diameter (m): the known size of the target the robot is built to find
    #: (None: unknown; the monocular range then comes from the ground plane)
    diameter_m: float | None = None
    #: detections' apparent width falls short of the true angular diameter by this (px)
    width_bias_px: float = 0.0

    def __post_init__(self) -> None:
        d = self.diameter_m
        if d is not None and not (math.isfinite(d) and d > 0):
            raise ValueError(f"diameter_m must be a positive finite number (m), got {d!r}")
        if not math.isfinite(self.width_bias_px):
            raise ValueError(f"width_bias_px must be finite (px), got {self.width_bias_px!r}")

    def pixel_llr(self, rgb: np.ndarray) -> np.ndarray:
        """HxW float32 LLR of every pixel."""
        return self.llr.astype(np.float32)[colour_bins(rgb)]

    def regions(
        self, llr_map: np.ndarray, min_area_px: int | None = None
    ) -> tuple[np.ndarray, list[Region]]:
        """Connected target-like regions (8-connected, LLR > pixel_llr_min) of an LLR map,
        of at least `min_area_px` pixels (default the model's own minimum).

        Returns the label image and the regions, largest first.
        """
        if min_area_px is None:
            min_area_px = self.min_area_px
        binary = (llr_map > self.pixel_llr_min).astype(np.uint8)
        n, labels, stats, cents = cv2.connectedComponentsWithStats(binary, connectivity=8)
        if n <= 1:
            return labels, []
        sums = np.bincount(labels.ravel(), llr_map.ravel(), minlength=n)
        out = []
        big = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] >= min_area_px)
        for i in big[big > 0]:
            x, y, w, h, a = (int(t) for t in stats[i])
            out.append(
                Region(
                    area_px=a,
                    mean_llr=float(sums[i] / a),
                    centroid=(float(cents[i][0]), float(cents[i][1])),
                    bbox=(x, y, x + w - 1, y + h - 1),
                    label=int(i),
                )
            )
        out.sort(key=lambda r: -r.area_px)
        return labels, out

    def accepts(self, region: Region) -> bool:
        """Is this region the target (big and target-coloured enough)?"""
        return region.area_px >= self.min_area_px and region.mean_llr >= self.region_llr_min

    def confidence(self, region: Region) -> float:
        """Confidence in [0, 1): colour evidence times a saturating size term."""
        colour = 1.0 / (1.0 + np.exp(-(region.mean_llr - self.region_llr_min)))
        size = 1.0 - np.exp(-region.area_px / max(self.min_area_px, 1))
        return float(colour * size)

    def to_json(self) -> dict:
        return {
            "schema": SCHEMA,
            "h_bins": H_BINS,
            "s_bins": S_BINS,
            "v_min": V_MIN,
            "llr": [round(float(x), 5) for x in self.llr],
            "min_area_px": self.min_area_px,
            "region_llr_min": self.region_llr_min,
            "pixel_llr_min": self.pixel_llr_min,
            "n_target_px": self.n_target_px,
            "n_background_px": self.n_background_px,
            "round_target": self.round_target,
            "diameter_m": self.diameter_m,
            "width_bias_px": round(float(self.width_bias_px), 4),
        }

    def save(self, path: str | Path) -> None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(path, self.to_json())

    @classmethod
    def load(cls, path: str | Path = DEFAULT_MODEL_PATH) -> TargetModel:
        p = Path(path)
        try:
            d = json.loads(p.read_text())
        except (OSError, ValueError) as exc:  # unreadable, not UTF-8, not JSON
            raise ValueError(f"cannot read target model {p}: {exc}") from None
        if not isinstance(d, dict):
            raise ValueError(f"{p}: a target model is a JSON object, got {type(d).__name__}")
        try:
            return cls._from_json(d, p)
        except (KeyError, TypeError, ValueError) as exc:
            if str(exc).startswith(str(p)):
                raise
            raise ValueError(f"{p}: malformed target model ({type(exc).__name__}: {exc})") from None

    @classmethod
    def _from_json(cls, d: dict, p: Path) -> TargetModel:
        if d.get("schema") != SCHEMA:
            raise ValueError(f"{p}: schema is {d.get('schema')!r}, expected {SCHEMA!r}")
        if (d["h_bins"], d["s_bins"], d["v_min"]) != (H_BINS, S_BINS, V_MIN):
            raise ValueError(
                f"{p}: bins {d['h_bins']}x{d['s_bins']} v_min {d['v_min']} do not match this "
                f"code's {H_BINS}x{S_BINS} v_min {V_MIN}; learn the model again"
            )
        llr = np.asarray(d["llr"], np.float64)
        if not np.all(np.isfinite(llr)):
            raise ValueError(f"{p}: llr holds NaN or infinity; learn the model again")
        if llr.shape != (N_BINS,):
            raise ValueError(f"{p}: llr has {llr.size} bins, expected {N_BINS}")
        return cls(
            llr=llr,
            min_area_px=int(d["min_area_px"]),
            region_llr_min=float(d["region_llr_min"]),
            pixel_llr_min=float(d["pixel_llr_min"]),
            n_target_px=int(d["n_target_px"]),
            n_background_px=int(d["n_background_px"]),
            round_target=bool(d.get("round_target", False)),
            diameter_m=_optional_number(d, "diameter_m", p, positive=True),
            width_bias_px=_optional_number(d, "width_bias_px", p) or 0.0,
        )


def _optional_number(d: dict, key: str, p: Path, positive: bool = False) -> float | None:
    """d[key] as a float (a finite number, > 0 with `positive`), None when absent or null."""
    v = d.get(key)
    if v is None:
        return None
    if not is_finite_number(v) or (positive and v <= 0):
        want = "a positive number" if positive else "a finite number"
        raise ValueError(f"{p}: {key} must be {want} or null, got {v!r}; learn the model again")
    return float(v)


def _smooth_hs(p: np.ndarray) -> np.ndarray:
    """Blur a histogram with [1/4, 1/2, 1/4] along saturation (lighting and shading change
    saturation; hue, the discriminative part, is left sharp); the dark bin stays as it is."""
    hs = p[:DARK_BIN].reshape(H_BINS, S_BINS)
    padded = np.pad(hs, ((0, 0), (1, 1)), mode="edge")
    hs = 0.5 * hs + 0.25 * (padded[:, :-2] + padded[:, 2:])
    out = p.copy()
    out[:DARK_BIN] = hs.ravel()
    return out / out.sum()


def learn_target_model(
    examples: Iterable[tuple[np.ndarray, np.ndarray]],
    floor: float = 1e-4,
    erode_px: int = 1,
) -> TargetModel:
    """Learn from (HxWx3 uint8 RGB image, HxW bool target mask) pairs.

    The mask is eroded by `erode_px` for the target histogram and dilated by as much for
    the background one, so mixed edge pixels teach neither. The target's histogram is
    smoothed over neighbouring saturation bins (it generalises to slightly other
    lighting); `floor` is the probability floor of every bin of both classes.
    """
    h_t = np.zeros(N_BINS)
    h_b = np.zeros(N_BINS)
    shapes = []
    k = np.ones((2 * erode_px + 1, 2 * erode_px + 1), np.uint8)
    n = 0
    for rgb, mask in examples:
        if mask.shape != rgb.shape[:2]:
            raise ValueError(f"mask shape {mask.shape} does not match image {rgb.shape[:2]}")
        m = mask.astype(np.uint8)
        inner = cv2.erode(m, k) > 0 if erode_px else m > 0
        outer = cv2.dilate(m, k) > 0 if erode_px else m > 0
        bins = colour_bins(rgb)
        shapes.append(_silhouette_shape(mask))
        h_t += np.bincount(bins[inner], minlength=N_BINS)
        h_b += np.bincount(bins[~outer], minlength=N_BINS)
        n += 1
    if n == 0:
        raise ValueError("learn_target_model needs at least one (image, mask) example")
    if h_t.sum() == 0:
        raise ValueError("the example masks contain no target pixels; render the target in view")
    p_t = _smooth_hs(h_t / h_t.sum())
    p_b = h_b / max(h_b.sum(), 1.0)
    # a colour neither class showed gets ratio 1 (LLR 0, not target-like); `floor` keeps
    # the ratio finite where only one class showed it
    p_t = (p_t + floor) / (1.0 + floor * N_BINS)
    p_b = (p_b + floor) / (1.0 + floor * N_BINS)
    shapes = np.array([sh for sh in shapes if sh is not None])
    round_target = bool(
        len(shapes) >= 3
        and 0.8 <= np.median(shapes[:, 0]) <= 1.1  # pixelated discs: 0.85-1; squares 1.27
        and 0.85 <= np.median(shapes[:, 1]) <= 1.15
    )
    return TargetModel(
        llr=np.log(p_t / p_b),
        n_target_px=int(h_t.sum()),
        n_background_px=int(h_b.sum()),
        round_target=round_target,
    )


def _silhouette_shape(mask: np.ndarray) -> tuple[float, float] | None:
    """(area / inscribed-ellipse area of the bbox, height / width) of a mask's target, or
    None when it is small or cut by the image border."""
    ys, xs = np.nonzero(mask)
    if xs.size < 30:
        return None
    h, w = mask.shape
    x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
    if x0 == 0 or y0 == 0 or x1 == w - 1 or y1 == h - 1:
        return None
    bw, bh = x1 - x0 + 1, y1 - y0 + 1
    return xs.size / (np.pi / 4 * bw * bh), bh / bw
