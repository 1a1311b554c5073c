"""The target's size in the target model: what lets one eye range a ball it knows.

A ball of diameter D whose outline is seen under the half-angle a has its centre
D / (2 sin a) from the optical centre (`perception.bearing.size_range`). The robot knows D
as the size of the target it is built to find; learning records it in the model
(`TargetModel.diameter_m`). The half-angle comes from the detected region's width, which
falls short of the true angular diameter: the rim pixels mix with the background and the
limb darkens, so fewer of them pass the colour model. `learn_width_bias` measures that
shortfall (px) on learning frames whose range is known (rendered, or a ball placed at
measured distances), and the pipeline adds it back (`TargetModel.width_bias_px`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable

import numpy as np

from hw.interface import Frame
from perception.bearing import angular_radius
from perception.pipeline import Perception, apparent_width_px
from perception.target_model import TargetModel

#: fewest whole detections `learn_width_bias` needs
MIN_SIZE_SAMPLES = 5


@dataclasses.dataclass(frozen=True)
class SizeSample:
    """One learning frame with the true range (m) from its camera's optical centre to the
    target's centre and the target's true diameter (m)."""

    frame: Frame
    range_m: float
    diameter_m: float


def width_shortfall_px(
    model: TargetModel, samples: Iterable[SizeSample]
) -> tuple[float | None, int]:
    """(median of true angular diameter minus detected width, in px, or None with fewer
    than MIN_SIZE_SAMPLES whole detections; the number of detections it used).

    Each sample's frame is searched with `model` (its own bias left out); a detection that
    is not cut by the image border gives its width w and half-angle a; the true
    half-angle asin(R / range) needs the width w tan(a_true) / tan(a)."""
    base = dataclasses.replace(model, width_bias_px=0.0, diameter_m=None)
    perception = Perception(model=base)
    short = []
    for s in samples:
        if not (s.range_m > 0.5 * s.diameter_m > 0):
            continue
        det = perception.detect(s.frame)
        if not det.detected or det.truncated:
            continue
        w = apparent_width_px(det.bbox_px, base.round_target)
        a = angular_radius(det.center_px, w, s.frame.T_robot_cam, s.frame.intrinsics)
        a_true = math.asin(0.5 * s.diameter_m / s.range_m)
        short.append(w * math.tan(a_true) / math.tan(a) - w)
    if len(short) < MIN_SIZE_SAMPLES:
        return None, len(short)
    return float(np.median(short)), len(short)


def with_size(
    model: TargetModel, diameter_m: float, samples: Iterable[SizeSample] = ()
) -> tuple[TargetModel, int]:
    """`model` with the target's diameter and, from `samples`, its width bias (0 when
    too few samples give one); also the number of detections the bias came from."""
    if not (math.isfinite(diameter_m) and diameter_m > 0):
        raise ValueError(f"diameter_m must be a positive finite number (m), got {diameter_m!r}")
    bias, n = width_shortfall_px(model, samples)
    out = dataclasses.replace(
        model, diameter_m=float(diameter_m), width_bias_px=0.0 if bias is None else bias
    )
    return out, (n if bias is not None else 0)
