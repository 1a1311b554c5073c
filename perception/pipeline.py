"""The per-frame perception pipeline on `hw.interface.Frame` objects.

Search frame (the paper's recognition stage):

1. bottom-up attention: the Itti-Koch saliency map and Cheng's HC saliency (computed at
   most 320 px wide: it is a global colour statistic), each scaled to [0, 1], averaged on
   the Itti map's grid;
2. winner-take-all with inhibition of return ranks the attention foci;
3. the pre-learned target model marks target-coloured pixel regions; the first focus
   (in rank order) with an accepted region within its focus radius names the target. No
   accepted region near any focus: no target;
4. SLIC superpixels around that region refine its extent and centre (a region that
   keeps fewer than the model's minimum pixels is no target: the next focus is tried);
   for a round target the centre is that of the circle the visible part of its outline
   lies on (a box, a ripple, a rock or the image border hiding part of it leaves the rest
   of the outline inside that circle: `perception.round_target.arc_circle`);
5. bearing from (u, v), `frame.T_robot_cam` and `frame.intrinsics`; monocular range
   (`perception.mono_range`; `range_source` says which): from the angle the target's
   apparent width subtends where the model knows its diameter (``"known size"``, the
   width corrected by the model's learned `width_bias_px`), else from the ground under the
   target (``"ground plane"``: it rests on the level plane, gravity's normal from the roll
   and pitch of `frame.T_world_robot`, through the wheels' contact, one wheel radius below
   the robot frame; the fallback when the model has no size). No map: the pose's position
   and yaw are not used.

Stereo: both eyes' detections triangulate to a robot-frame point and a range from the
midpoint of the two optical centres. Tracking: a colour particle filter per camera,
started from a detection; each frame's centre is the filter's estimate refined by the
centroid of the target model's pixels in the filter's window (the histogram likelihood
is flat within a pixel or two of the optimum), and the bearing follows from it.

Perception reads `frame.image`, `frame.intrinsics`, `frame.T_robot_cam`, `frame.joints`
and the attitude in `frame.T_world_robot` only: never `frame.truth`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from hw.interface import Frame
from hw.kinematics import bearing_to_point
from hw.spec import RigSpec
from perception.attention import Focus, winner_take_all
from perception.bearing import Bearing, pixel_bearing, stereo_point, up_in_robot
from perception.hc_saliency import hc_saliency
from perception.itti_saliency import itti_saliency
from perception.mono_range import mono_range
from perception.round_target import arc_circle, cut_disc_centre, outline_points
from perception.superpixels import RefinedRegion, refine_region
from perception.target_model import TargetModel
from perception.tracker import ColourParticleFilter, TrackerConfig, TrackState

HC_MAX_WIDTH = 320
#: a silhouette is a ball's when its outline runs unbroken along the fitted circle for
#: this share of the circumference (used where the model is not known to be round).
#: Measured on 400 rendered images of the default randomisation (seed 5, realistic rig,
#: 640x480, distractors then still allowed the target's colour), learned model: balls of
#: at least 60 px 0.16 and up, boxes and cylinders at most 0.125; on another 400 (seed
#: 777) balls 0.148 and up, boxes and cylinders 0.106 but one 231 px fragment
DISC_ARC_MIN = 0.14


@dataclass(frozen=True)
class Detection:
    """What one search frame shows: the target (or not), where, and how sure."""

    camera: str
    detected: bool
    confidence: float
    center_px: tuple[float, float] | None = None
    bbox_px: tuple[int, int, int, int] | None = None
    bearing: Bearing | None = None
    range_mono_m: float | None = None
    #: what gave `range_mono_m`: "known size", "ground plane" (None: no range)
    range_source: str | None = None
    #: the region touches the image border: part of the target may be outside the image
    truncated: bool = False
    #: rank of the attention focus that found the target (None: not found)
    focus_rank: int | None = None
    foci: tuple[Focus, ...] = field(default=(), compare=False)

    def to_json(self) -> dict:
        """perception.json form: degrees at the edge; null fields when nothing was found."""
        found = self.detected
        return {
            "detected": found,
            "center_px": [self.center_px[0], self.center_px[1]] if found else None,
            "bearing_deg": self.bearing.to_json() if found else None,
            "confidence": self.confidence,
            "bbox_px": list(self.bbox_px) if found else None,
            "truncated": self.truncated,
            "range_mono_m": self.range_mono_m,
            "range_source": self.range_source,
            "focus_rank": self.focus_rank,
            "foci_px": [[f.u, f.v, f.saliency] for f in self.foci],
        }


@dataclass(frozen=True)
class StereoResult:
    """Triangulated target: robot-frame position (m) and range from the eyes' midpoint (m)."""

    position_robot_m: tuple[float, float, float]
    range_m: float
    bearing: Bearing

    def to_json(self) -> dict:
        return {
            "range_m": self.range_m,
            "position_robot_m": list(self.position_robot_m),
            "bearing_deg": self.bearing.to_json(),
        }


@dataclass(frozen=True)
class TrackResult:
    """One tracking frame: centre (u, v) px, bearing, match quality, lost flag."""

    camera: str
    center_px: tuple[float, float]
    bearing: Bearing
    state: TrackState

    @property
    def lost(self) -> bool:
        return self.state.lost


class Perception:
    """Search, recognise, measure and track the target in rig frames."""

    def __init__(
        self,
        model: TargetModel | None = None,
        n_foci: int = 6,
        seed: int = 0,
        tracker_config: TrackerConfig | None = None,
        spec: RigSpec | None = None,
    ):
        self.model = model if model is not None else TargetModel.load()
        #: the wheels' contact in the robot frame: the robot frame sits on the drive axle
        self.ground_z_m = -(spec or RigSpec()).geometry.wheel_radius_m
        self.n_foci = n_foci
        self.seed = seed
        self.tracker_config = tracker_config
        self._trackers: dict[str, ColourParticleFilter] = {}

    # -- attention ------------------------------------------------------------------
    def saliency(self, rgb: np.ndarray) -> np.ndarray:
        """Bottom-up saliency (Itti-Koch + HC averaged) on the Itti map grid, in [0, 1]."""
        s_itti = itti_saliency(rgb)
        small = rgb
        if rgb.shape[1] > HC_MAX_WIDTH:
            f = HC_MAX_WIDTH / rgb.shape[1]
            small = cv2.resize(rgb, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
        s_hc = cv2.resize(hc_saliency(small), s_itti.shape[::-1], interpolation=cv2.INTER_AREA)
        return (s_itti + s_hc) * np.float32(0.5)

    def foci(self, rgb: np.ndarray) -> list[Focus]:
        return winner_take_all(self.saliency(rgb), rgb.shape[:2], n_foci=self.n_foci)

    # -- search -----------------------------------------------------------------------
    def detect(self, frame: Frame) -> Detection:
        """Look for the target in one search frame."""
        rgb = _check_image(frame.image)
        foci = self.foci(rgb)
        llr = self.model.pixel_llr(rgb)
        labels, regions = self.model.regions(llr)
        accepted = [r for r in regions if self.model.accepts(r)]
        radius = rgb.shape[1] / 12.0
        for f in foci:
            near = [r for r in accepted if _box_distance(r.bbox, f.u, f.v) <= radius]
            if not near:
                continue
            best = max(near, key=self.model.confidence)
            ref = refine_region(rgb, llr > self.model.pixel_llr_min, best.bbox)
            if ref is None or ref.area_px < self.model.min_area_px:
                continue  # target-coloured pixels that no superpixel of the target holds
            x0, y0, x1, y1 = best.bbox
            outline = outline_points(labels[y0 : y1 + 1, x0 : x1 + 1] == best.label) + (x0, y0)
            center = self._centre(ref, outline, best.bbox, (rgb.shape[1], rgb.shape[0]))
            bearing = pixel_bearing(center, frame.T_robot_cam, frame.intrinsics)
            rng, src = self._mono_range(frame, center, ref.bbox)
            x0, y0, x1, y1 = ref.bbox
            h, w = rgb.shape[:2]
            return Detection(
                camera=frame.camera,
                detected=True,
                truncated=x0 <= 0 or y0 <= 0 or x1 >= w - 1 or y1 >= h - 1,
                confidence=self.model.confidence(best),
                center_px=center,
                bbox_px=ref.bbox,
                bearing=bearing,
                range_mono_m=rng,
                range_source=src,
                focus_rank=f.rank,
                foci=tuple(foci),
            )
        return Detection(camera=frame.camera, detected=False, confidence=0.0, foci=tuple(foci))

    def _mono_range(
        self, frame: Frame, center: tuple[float, float], bbox: tuple[int, int, int, int]
    ) -> tuple[float | None, str | None]:
        """(range from the optical centre to the target's centre (m), its source) of one
        eye's detection (`perception.mono_range`: the target's known size where the model
        has it, else the level ground plane)."""
        width = apparent_width_px(bbox, self.model.round_target) + self.model.width_bias_px
        return mono_range(
            center,
            width,
            frame.T_robot_cam,
            frame.intrinsics,
            self.ground_z_m,
            up_in_robot(frame.T_world_robot),
            self.model.diameter_m,
        )

    def _centre(
        self,
        ref: RefinedRegion,
        outline: np.ndarray,
        raw_bbox: tuple[int, int, int, int],
        image_size: tuple[int, int],
    ) -> tuple[float, float]:
        """The region's centroid, or, for a round target, the centre of the circle its
        visible outline lies on (`outline`: the target-coloured pixels' own outline, which
        keeps the thin bands and edge pixels superpixels drop): a box's edge or corner, a
        ripple, a rock or the image border hiding part of it leaves that outline inside the
        circle. Where that outline (bbox `raw_bbox`) reaches well beyond the refined region,
        it may hold a reddish neighbour touching the target that the superpixels cut away:
        the refined region's outline is fitted too, and the circle a larger share of its
        own outline lies on wins (a dropped band of the ball keeps the first, a merged
        neighbour's straight edges lose it). Failing a circle, the centre of the disc a
        straight cut's uncut extent implies.

        A model not known to be round (learned from boxes, cylinders and balls) takes the
        circle only where this silhouette's outline runs along it for `DISC_ARC_MIN` of
        its circumference: a ball's rim does, a box's or a cylinder's outline meets such
        a circle only at its corners. Else the region's centroid. Under about 20 px
        across, a pixelated box's corner can run as far along a circle as a ball's rim
        (either centre is then within a few pixels of the other)."""
        if not self.model.round_target:
            arc = arc_circle(outline, image_size)
            if arc is not None and arc.arc_fraction >= DISC_ARC_MIN:
                return arc.center_px
            return ref.center_px
        arc = arc_circle(outline, image_size)
        x0, y0, x1, y1 = ref.bbox
        pad = max(2.0, 0.2 * max(x1 - x0 + 1, y1 - y0 + 1))
        r0, q0, r1, q1 = raw_bbox
        if r0 < x0 - pad or q0 < y0 - pad or r1 > x1 + pad or q1 > y1 + pad:
            # the target-coloured pixels reach well beyond the refined region: a band of
            # the ball the superpixels dropped, or a reddish neighbour touching it. The
            # ball's circle is the one more of its outline lies on
            alt = arc_circle(ref.outline_px, image_size)
            if alt is not None and (arc is None or alt.support > arc.support):
                arc = alt
        if arc is not None:
            return arc.center_px
        c = cut_disc_centre(ref.bbox, ref.outline_px)
        return ref.center_px if c is None else c

    # -- stereo -----------------------------------------------------------------------
    def stereo(
        self, left: Frame, det_left: Detection, right: Frame, det_right: Detection
    ) -> StereoResult | None:
        """Triangulate when both eyes see the target; None otherwise."""
        if not (det_left.detected and det_right.detected):
            return None
        return self.stereo_from_px(left, det_left.center_px, right, det_right.center_px)

    @staticmethod
    def stereo_from_px(
        left: Frame, uv_left: tuple[float, float], right: Frame, uv_right: tuple[float, float]
    ) -> StereoResult | None:
        P = stereo_point(
            uv_left,
            uv_right,
            left.T_robot_cam,
            right.T_robot_cam,
            left.intrinsics,
            right.intrinsics,
        )
        mid = 0.5 * (left.T_robot_cam[:3, 3] + right.T_robot_cam[:3, 3])
        d = P - mid
        # in front of both cameras?
        for fr in (left, right):
            if (P - fr.T_robot_cam[:3, 3]) @ fr.T_robot_cam[:3, 2] <= 0:
                return None
        az, el = bearing_to_point(P, mid)
        return StereoResult(
            position_robot_m=(float(P[0]), float(P[1]), float(P[2])),
            range_m=float(np.linalg.norm(d)),
            bearing=Bearing(az, el),
        )

    # -- tracking ---------------------------------------------------------------------
    def start_tracking(self, frame: Frame, center_px: tuple[float, float], bbox_px) -> None:
        """Start (or restart) the particle filter of `frame.camera` on a detected target."""
        x0, y0, x1, y1 = bbox_px
        half = (max(3.0, 0.5 * (x1 - x0 + 1) + 1.0), max(3.0, 0.5 * (y1 - y0 + 1) + 1.0))
        seed = self.seed + (0 if frame.camera == "left" else 1)
        self._trackers[frame.camera] = ColourParticleFilter(
            _check_image(frame.image), center_px, half, seed=seed, config=self.tracker_config
        )

    def track(self, frame: Frame) -> TrackResult:
        """One tracking step for `frame.camera` (start_tracking first)."""
        pf = self._trackers.get(frame.camera)
        if pf is None:
            raise RuntimeError(
                f"no tracker for camera {frame.camera!r}; call start_tracking() with a detection"
            )
        rgb = _check_image(frame.image)
        st = pf.step(rgb)
        center = st.center_px
        if not st.lost:
            center = self._refine_track(rgb, st) or center
        return TrackResult(
            camera=frame.camera,
            center_px=center,
            bearing=pixel_bearing(center, frame.T_robot_cam, frame.intrinsics),
            state=st,
        )

    def _refine_track(self, rgb: np.ndarray, st: TrackState) -> tuple[float, float] | None:
        """Centroid of the target model's pixels in the tracker's window (1.5x), or None
        when too few of them are there. The histogram likelihood is flat within a pixel
        or two of the optimum; the colour centroid is not. (Not the circle of a round
        target's outline, as in `detect`: while the eyes move, blur shortens the ball
        across the motion and that fit would read it as cut on one side.)"""
        h, w = rgb.shape[:2]
        u, v = st.center_px
        hx, hy = 1.5 * st.half_size_px[0], 1.5 * st.half_size_px[1]
        x0, x1 = max(0, int(u - hx)), min(w, int(u + hx) + 2)
        y0, y1 = max(0, int(v - hy)), min(h, int(v + hy) + 2)
        if x1 - x0 < 2 or y1 - y0 < 2:
            return None
        like = self.model.pixel_llr(np.ascontiguousarray(rgb[y0:y1, x0:x1]))
        ys, xs = np.nonzero(like > self.model.pixel_llr_min)
        if xs.size < self.model.min_area_px:
            return None
        return float(xs.mean()) + x0, float(ys.mean()) + y0


def apparent_width_px(bbox: tuple[int, int, int, int], round_target: bool) -> float:
    """A detected region's width (px) across its bbox; for a round target the larger of
    width and height (a cut ball keeps its diameter along the cut)."""
    x0, y0, x1, y1 = bbox
    width = float(x1 - x0 + 1)
    return max(width, float(y1 - y0 + 1)) if round_target else width


def _box_distance(bbox: tuple[int, int, int, int], u: float, v: float) -> float:
    x0, y0, x1, y1 = bbox
    dx = max(x0 - u, 0.0, u - x1)
    dy = max(y0 - v, 0.0, v - y1)
    return math.hypot(dx, dy)


def _check_image(img: np.ndarray) -> np.ndarray:
    if not (isinstance(img, np.ndarray) and img.ndim == 3 and img.shape[2] == 3):
        raise ValueError(f"frame.image must be HxWx3 uint8 RGB, got {getattr(img, 'shape', img)}")
    if img.dtype != np.uint8:
        raise ValueError(f"frame.image must be uint8 RGB, got dtype {img.dtype}")
    return img
