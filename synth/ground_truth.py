"""Ground truth of simulated frames: what the simulator knows and the rig does not.

`hw` knows nothing of this: a simulated rig keeps each frame's truth aside, keyed by
(camera, seq), and evaluation code asks the simulator for it (`SimRig.truth(frame)`);
perception and control only ever see `hw.interface.Frame`s.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from hw.interface import Frame, JointState
from hw.optics import Intrinsics


@dataclass(frozen=True)
class TargetTruth:
    """What the simulator knows about the target in one camera's image (never for perception).

    `center_px` is the projection of the target's centre (OpenCV pixels; None when the
    centre is behind the camera), `bbox_px`
    (x0, y0, x1, y1) bounds its visible pixels (inclusive), `bearing_rad` (azimuth right +,
    elevation up +) is from the camera's optical centre in the robot's axes, `range_m` from
    the optical centre to the target centre. In a scene without a target (`present`
    False, see `absent()`) nothing is visible and the bearing and range are None: there is
    no position to give.
    """

    visible: bool
    center_px: tuple[float, float] | None
    bbox_px: tuple[int, int, int, int] | None
    azimuth_rad: float | None
    elevation_rad: float | None
    range_m: float | None
    visible_fraction: float = 1.0
    #: False in a scene without a target
    present: bool = True

    @classmethod
    def absent(cls) -> TargetTruth:
        """The truth of any view of a scene that has no target."""
        return cls(False, None, None, None, None, None, 0.0, present=False)


@dataclass(frozen=True)
class FrameTruth:
    """The truth of one simulated frame, as the renderer drew it (at mid-exposure).

    `T_world_robot` is the true pose (vibration included), `T_world_cam` the true camera
    pose, `joints` the true joint state and `intrinsics` the true camera model the renderer
    used; `target` the target in this image, `target_position_world_m` its true centre (m;
    None in a scene without a target, whose `target` is `TargetTruth.absent()`).
    `mask`, `depth_m` and `instance_ids` (HxW uint16: the `MeshPart.object_index` of the
    surface each output pixel sees, 0 for the sky; see synth.backend.RenderOutput) only
    when asked for (TruthRequest); all three on the output frame's pixel grid, through the
    lens and the exposure as the image was drawn.
    """

    T_world_robot: np.ndarray
    T_world_cam: np.ndarray
    target: TargetTruth
    target_position_world_m: tuple[float, float, float] | None
    mask: np.ndarray | None = None
    depth_m: np.ndarray | None = None
    joints: JointState | None = None
    intrinsics: Intrinsics | None = None
    T_robot_cam: np.ndarray | None = None
    instance_ids: np.ndarray | None = None
    #: HxWx3 float32 unit surface normals in the camera's optical frame (zeros: none),
    #: on the output pixel grid like depth (TruthRequest.normals)
    normals_cam: np.ndarray | None = None

    def light(self) -> FrameTruth:
        """The same truth without the mask, depth, instance and normal images."""
        return replace(self, mask=None, depth_m=None, instance_ids=None, normals_cam=None)


@dataclass(frozen=True)
class TruthRequest:
    """What ground truth the simulator should compute for each frame. Closed loops ask for
    the cheap part only (`target`); masks, depth and instance ids cost read-backs and
    warps (and with pyrender a mask a source render at twice the resolution)."""

    target: bool = True
    mask: bool = False
    depth: bool = False
    instances: bool = False
    normals: bool = False

    @property
    def any(self) -> bool:
        return self.target or self.mask or self.depth or self.instances or self.normals


def frame_key(frame_or_key: Frame | tuple[str, int]) -> tuple[str, int]:
    """(camera, seq) of a frame, or the key itself."""
    if isinstance(frame_or_key, Frame):
        return frame_or_key.key
    camera, seq = frame_or_key
    return str(camera), int(seq)


#: the predicates of the `keep_truth` blocks in force (innermost last)
_KEEP: contextvars.ContextVar[tuple[Callable[[tuple[str, int]], bool], ...]] = (
    contextvars.ContextVar("truth_keep", default=())
)


@contextlib.contextmanager
def keep_truth(predicate: Callable[[tuple[str, int]], bool]):
    """While the block runs, every TruthStore keeps (pins) the frames `predicate((camera,
    seq))` says scoring needs, instead of evicting them when full: e.g. the frames a
    mission log names for its detection and alignment, asked as each frame comes up for
    eviction, so frames named after they were stored are still there. Whichever rig owns
    the store (simulated, replayed, emulated)."""
    token = _KEEP.set(_KEEP.get() + (predicate,))
    try:
        yield
    finally:
        _KEEP.reset(token)


class TruthStore:
    """Frame truth by (camera, seq), bounded: at most `max_frames` entries (the oldest go),
    and masks and depth images kept only for the newest `max_images` of them; plus the
    pinned frames, which are never evicted (kept without their images): those given to
    `pin`, and those a `keep_truth` predicate in force names when they come up for
    eviction. `missing` counts the frames asked for (`get`) that had no truth."""

    def __init__(self, max_frames: int = 20000, max_images: int = 16):
        self.max_frames = max_frames
        self.max_images = max_images
        self._store: OrderedDict[tuple[str, int], FrameTruth] = OrderedDict()
        self._with_images: list[tuple[str, int]] = []
        self._pinned: dict[tuple[str, int], FrameTruth] = {}
        self._pins: set[tuple[str, int]] = set()
        #: frames evicted, and distinct frames asked for that had no truth
        self.evicted = 0
        self._missed: set[tuple[str, int]] = set()

    def put(self, key: tuple[str, int], truth: FrameTruth) -> None:
        self._store[key] = truth
        images = (truth.mask, truth.depth_m, truth.instance_ids, truth.normals_cam)
        if any(a is not None for a in images):
            self._with_images.append(key)
            while len(self._with_images) > self.max_images:
                old = self._with_images.pop(0)
                if old in self._store:
                    self._store[old] = self._store[old].light()
        while len(self._store) > self.max_frames:
            old, t = self._store.popitem(last=False)
            keep = _KEEP.get()
            if old in self._pins or any(k(old) for k in keep):
                self._pinned[old] = t.light()
            else:
                self.evicted += 1

    def pin(self, frame_or_key: Frame | tuple[str, int]) -> None:
        """Never evict this frame's truth (stored now or later)."""
        key = frame_key(frame_or_key)
        self._pins.add(key)

    def get(self, frame_or_key: Frame | tuple[str, int]) -> FrameTruth:
        key = frame_key(frame_or_key)
        t = self._store.get(key)
        if t is None:
            t = self._pinned.get(key)
        if t is None:
            self._missed.add(key)
            raise KeyError(
                f"no truth for frame {key} (kept: the newest {self.max_frames} frames, "
                f"with truth requested, and the pinned ones; {self.evicted} evicted)"
            )
        return t

    @property
    def missing(self) -> int:
        """How many distinct frames were asked for (`get`) and had no truth."""
        return len(self._missed)

    def __contains__(self, frame_or_key) -> bool:
        key = frame_key(frame_or_key)
        return key in self._store or key in self._pinned

    def __len__(self) -> int:
        return len(self._store) + len(self._pinned)
