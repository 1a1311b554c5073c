"""Faults injected between a rig and the mission, for `chameleon mission --fail-eye
SIDE@T` on any rig (simulated, replayed, hardware): from mission time T (s, the rig's
clock as the mission reads it) on, camera SIDE delivers black frames (a dead sensor or a
cut video line), as a real camera that fails does."""

from __future__ import annotations

import dataclasses

import numpy as np

from evaluation.errors import InputError
from hw.interface import Frame, Rig, RigWrapper
from hw.spec import SIDES


def parse_fail_eye(text: str | None) -> tuple[str, float] | None:
    """'left@12.5' -> ('left', 12.5); None stays None; else a InputError naming the flag."""
    if text is None:
        return None
    side, _, t = text.partition("@")
    try:
        t_s = float(t)
    except ValueError:
        t_s = float("nan")
    if side not in SIDES or not (0 <= t_s < float("inf")):
        raise InputError(f"--fail-eye takes SIDE@SECONDS with SIDE left or right, got {text!r}")
    return side, t_s


class BlackEye(RigWrapper):
    """Camera `side` returns all-black images from rig time `from_s` on (the stamps of
    the rig it wraps)."""

    def __init__(self, rig: Rig, side: str, from_s: float):
        super().__init__(rig)
        self.side, self.from_s = side, from_s

    def frame(self, camera: str, timeout_s: float = 1.0) -> Frame:
        f = self.inner.frame(camera, timeout_s)
        if camera == self.side and f.stamp_s >= self.from_s:
            f = dataclasses.replace(f, image=np.zeros_like(f.image))
        return f
