"""TRACK: a colour particle filter per eye; each frame the tracked centres give a
measurement of the target's world position (stereo when both eyes have it, else one
eye's ray), which the target estimate (`target_estimate.TargetEstimate`, its range filter)
fuses or rejects as an outlier. The eyes aim where the estimate predicts the target at the
next exposure. With `follow`, the body turns towards the target and keeps its ground range
(never nearer than `keep_min_range_m`), backing off as fast as `follow_max_speed_m_s`
allows; it holds its range while the estimate is unsure.

Each frame is four steps: observe (the trackers, or fresh detections), estimate (fuse the
measurement), act (the body follows, the eyes aim ahead), record (the TrackRecord); then
the loss watch.

A frame without an accepted measurement is *predicted*; an eye whose tracker is lost or
whose measurements the estimate keeps rejecting looks for the target afresh. Unseen for
longer than `lost_grace_s`, the target is lost: the body stops, the lenses go back to
short focus, and the robot searches again, starting where it was last seen.

Frames: robot and world REP-103 (x forward, y left, z up), metres; pixels OpenCV; rig
clock seconds."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from control.aiming import azimuth_from_body, predict_pose, world_to_robot
from control.mission.context import MissionContext
from control.mission.measurement import Measurement, eyes_origin_world
from control.mission.range_filter import FilterUpdate
from control.mission.state_machine import Transition, back_to_search
from control.mission.target_estimate import TargetEstimate
from control.mission.trackers import Sighting, Trackers
from control.mission_log import TrackRecord
from hw.interface import Frame
from hw.spec import SIDES


@dataclass(frozen=True)
class FrameEstimate:
    """The target estimate after one frame: the filter's update (None: predicted, no
    measurement), its position (world m) and range (m) from the eyes' midpoint
    (`origin_world_m`, world m), the range 1-sigma (m), and whether it is unsure."""

    update: FilterUpdate | None
    position_world_m: np.ndarray
    origin_world_m: np.ndarray
    range_m: float
    range_sigma_m: float
    unsure: bool

    @classmethod
    def of(
        cls, target: TargetEstimate, update: FilterUpdate | None, origin_world_m: np.ndarray
    ) -> FrameEstimate:
        """The estimate `target` holds after `update`, seen from `origin_world_m`."""
        return cls(
            update=update,
            position_world_m=target.position,
            origin_world_m=origin_world_m,
            range_m=float(np.linalg.norm(target.position - origin_world_m)),
            range_sigma_m=target.range_sigma(origin_world_m),
            unsure=target.unsure(origin_world_m),
        )

    @property
    def accepted(self) -> bool:
        return self.update is not None and self.update.accepted

    @property
    def rejected(self) -> bool:
        return self.update is not None and not self.update.accepted


class LossWatch:
    """How long the target has gone without an accepted measurement: unseen for longer
    than `grace_s` (rig s), it is lost."""

    def __init__(self, grace_s: float):
        self.grace_s = grace_s
        #: stamp (rig s) of the first frame since the last accepted measurement
        self.unseen_since_s: float | None = None

    def note(self, measured: bool, stamp_s: float) -> None:
        """Note a frame at `stamp_s` (rig s), `measured` when the estimate accepted its
        measurement."""
        if measured:
            self.unseen_since_s = None
        elif self.unseen_since_s is None:
            self.unseen_since_s = stamp_s

    def lost(self, stamp_s: float) -> bool:
        """True when the target has gone unmeasured for longer than `grace_s` at
        `stamp_s` (rig s)."""
        return self.unseen_since_s is not None and stamp_s - self.unseen_since_s > self.grace_s


class Track:
    """The TRACK behaviour: a `TrackingRun` each time the mission enters the phase."""

    def run(self, ctx: MissionContext) -> Transition:
        return TrackingRun(ctx).run()


class TrackingRun:
    """One stay in TRACK, from the detections ZOOM left (`ctx.last_dets`) to the frame
    count or the target's loss."""

    def __init__(self, ctx: MissionContext):
        self.ctx = ctx
        self.trackers = Trackers(ctx.perception)
        self.trackers.start(ctx.last_frames, ctx.last_dets)
        ctx.target.forget_velocity()  # tracking measures the motion frame by frame
        p0 = world_to_robot(ctx.rig.pose(), ctx.target.position)
        #: the ground range (m) the body keeps: where tracking began, never nearer than
        #: keep_min_range_m
        self.range_keep_m = max(math.hypot(p0[0], p0[1]), ctx.cfg.keep_min_range_m)
        self.loss = LossWatch(ctx.cfg.lost_grace_s)
        #: the body command (forward m/s, yaw rate rad/s left +)
        self.drive = (0.0, 0.0)

    def run(self) -> Transition:
        ctx = self.ctx
        while ctx.tracked < ctx.cfg.track_frames:
            frames = ctx.capture()
            if not frames:
                continue
            seen = self.observe(frames)
            est = self.estimate(seen)
            self.act(seen, est)
            self.record(seen, est)
            if self.lost(seen, est):
                return self.give_up(seen)
        ctx.rig.drive(0.0, 0.0)
        return Transition(None, f"tracked {ctx.tracked} frames", f"{ctx.tracked} frames")

    # -- observe ------------------------------------------------------------------------
    def observe(self, frames: dict[str, Frame]) -> Sighting:
        """The trackers' (or fresh detections') centres, noted on the telemetry, and one
        eye's own range where it alone sees the target."""
        seen = self.trackers.look(frames)
        for s, uv in seen.centres.items():
            self.ctx.note_pixel(frames[s], uv)
        seen.mono_range_m = self._mono_range(seen)
        return seen

    def _mono_range(self, seen: Sighting) -> float | None:
        """One eye measures and the estimate has no stereo fix since it (re)started: the
        range (m) from that eye's detection (its known size or the ground plane); None
        otherwise. With a stereo fix, the ray alone keeps the estimate's range. (One eye's
        ray at the filter's own range carries no range, and the filter's velocity along the
        ray then feeds on itself: a target half behind a box ran its range from 8 m to
        0.1 m in three frames.)"""
        if len(seen.centres) != 1 or self.ctx.target.ranged_by_stereo:
            return None
        s = next(iter(seen.centres))
        d = self.ctx.perception.detect(seen.frames[s])
        if d.detected and d.range_mono_m is not None and math.isfinite(d.range_mono_m):
            return float(d.range_mono_m)
        return None

    # -- estimate -----------------------------------------------------------------------
    def estimate(self, seen: Sighting) -> FrameEstimate:
        """Fuse this frame's measurement into the target estimate; the trackers restart
        when it keeps rejecting what they hold."""
        up = self._fuse(seen)
        self._restart_distrusted_trackers(up)
        return FrameEstimate.of(self.ctx.target, up, eyes_origin_world(seen.frames))

    def _fuse(self, seen: Sighting) -> FilterUpdate | None:
        """The measurement fused (None: no eye measured, the estimate only predicted),
        the estimate restarted on believable fresh detections it rejects."""
        ctx, target = self.ctx, self.ctx.target
        meas = ctx.measure(seen.frames, seen.centres, seen.bearings, seen.mono_range_m)
        up = target.fuse(meas, seen.stamp_s)
        if up is None:
            target.predict_to(seen.stamp_s)
        elif not up.accepted and seen.only_fresh:
            up = self._believe_fresh(seen, meas, up)
        return up

    def _restart_distrusted_trackers(self, up: FilterUpdate | None) -> None:
        """This frame's measurement rejected, one too many in a row (`keeps_rejecting`):
        the trackers hold something the estimate does not believe, and look afresh."""
        target = self.ctx.target
        if up is None or up.accepted or not target.keeps_rejecting():
            return
        self.trackers.restart()
        self.ctx.event(
            "outlier",
            f"{target.rejected_in_row} measurements in a row rejected "
            f"({up.distance_sigma:.1f} sigma): trackers restart",
        )

    def _believe_fresh(
        self, seen: Sighting, meas: Measurement, rejected: FilterUpdate
    ) -> FilterUpdate:
        """Fresh detections the estimate rejects: the target manoeuvred beyond what the
        motion model expects, and the detections are believed where they are believable
        (`TargetEstimate.restart_if_believable`). One eye's carries its own range only
        where that eye is the last one working and its detection gave a range: while the
        other eye works and sees nothing, the target is going behind something."""
        ctx = self.ctx
        own_range = seen.mono_range_m is not None and len(ctx.eyes.alive) == 1
        up = ctx.target.restart_if_believable(meas, seen.stamp_s, ctx.now(), own_range)
        if up is None:
            return rejected
        ctx.event(
            "filter_reset",
            f"fresh detection rejected at {rejected.distance_sigma:.1f} sigma: "
            "the filter restarts on it",
        )
        return up

    # -- act ----------------------------------------------------------------------------
    def act(self, seen: Sighting, est: FrameEstimate) -> None:
        """With `follow`, the body follows the target; the eyes aim where the estimate
        puts it at the next exposure."""
        if self.ctx.cfg.follow:
            self.follow(seen, est)
        self.aim_ahead()

    def follow(self, seen: Sighting, est: FrameEstimate) -> None:
        """Drive the body after the target (`follow_command`), holding the range while the
        estimate is unsure or predicted."""
        p_now = world_to_robot(seen.first.T_world_robot, est.position_world_m)
        hold = est.unsure or not est.accepted
        self.drive = follow_command(self.ctx, p_now, self.range_keep_m, hold)
        self.ctx.rig.drive(*self.drive)

    def aim_ahead(self) -> None:
        """Aim both eyes where the estimate predicts the target one frame period ahead,
        seen from where the body will be then."""
        ctx = self.ctx
        ahead = ctx.now() + ctx.period_s
        T_next = predict_pose(ctx.rig.pose(), self.drive[0], self.drive[1], ctx.period_s)
        p_next = world_to_robot(T_next, ctx.target.position_at(ahead))
        ctx.command(ctx.kin.aim_targets(p_next))

    # -- record -------------------------------------------------------------------------
    def record(self, seen: Sighting, est: FrameEstimate) -> None:
        """Count the frame and log its TrackRecord."""
        self.ctx.tracked += 1
        self.ctx.log.track.append(
            TrackRecord(
                stamp_s=seen.stamp_s,
                center_px=seen.centres,
                rho=seen.rho,
                lost={s: s not in seen.centres for s in SIDES},
                position_world_m=tuple(float(v) for v in est.position_world_m),
                range_m=est.range_m,
                drive=self.drive,
                seq={s: f.seq for s, f in seen.frames.items()},
                filter_px=seen.filter_px,
                predicted=not est.accepted,
                range_sigma_m=est.range_sigma_m,
                unsure=est.unsure,
                rejected=est.rejected,
            )
        )

    # -- loss ---------------------------------------------------------------------------
    def lost(self, seen: Sighting, est: FrameEstimate) -> bool:
        """Whether the target has now gone unmeasured for longer than `lost_grace_s`."""
        self.loss.note(est.accepted, seen.stamp_s)
        return self.loss.lost(seen.stamp_s)

    def give_up(self, seen: Sighting) -> Transition:
        """The target is lost: stop the body, lenses back to short focus, search again."""
        ctx = self.ctx
        ctx.rig.drive(0.0, 0.0)
        ctx.command({f"{s}_focal_mm": ctx.search_focal for s in SIDES})
        ctx.settle()
        why = f"target lost: not measured for {seen.stamp_s - self.loss.unseen_since_s:.2f} s"
        return back_to_search(ctx, why, f"{ctx.tracked} frames")


def follow_command(
    ctx: MissionContext, p_robot: np.ndarray, range_keep_m: float, hold: bool
) -> tuple[float, float]:
    """Body command (forward m/s, yaw rate rad/s left +) towards the target at robot-frame
    point `p_robot` (m): turn towards it, keep its ground range at `range_keep_m` (forward
    0 while `hold`; backing off whatever the heading when nearer than keep_min_range_m),
    within the config's and the base's limits."""
    cfg = ctx.cfg
    az = azimuth_from_body(p_robot)
    ymax = min(cfg.follow_max_yaw_rad_s, math.radians(ctx.spec.body.max_yaw_rate_deg_s))
    yaw = float(np.clip(-cfg.follow_yaw_gain * az, -ymax, ymax))
    if hold:
        return 0.0, yaw
    ground = math.hypot(p_robot[0], p_robot[1])
    err = ground - range_keep_m
    vmax = min(cfg.follow_max_speed_m_s, ctx.spec.body.max_forward_m_s)
    fwd = cfg.follow_range_gain * err * max(math.cos(az), 0.0)
    if ground < cfg.keep_min_range_m:  # too near: back off, whatever the heading
        fwd = min(fwd, -vmax)
    return float(np.clip(fwd, -vmax, vmax)), yaw
