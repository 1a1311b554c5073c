"""TRACK: a colour particle filter per eye; each frame the tracked centres give a
measurement of the target's world position (stereo when both eyes have it, else one
eye's ray), which the range filter (`range_filter.RangeFilter`) fuses or rejects as an
outlier. The eyes aim where the filter predicts the target at the next exposure. With
`follow`, the body turns towards the target and keeps its ground range (never nearer
than `keep_min_range_m`), backing off as fast as `follow_max_speed_m_s` allows; it holds
its range while the filter is unsure.

A frame without an accepted measurement is *predicted*; an eye whose tracker is lost or
whose measurements the filter keeps rejecting looks for the target afresh. Unseen for
longer than `lost_grace_s`, the target is lost: the body stops, the lenses go back to
short focus, and the robot searches again, starting where it was last seen."""

from __future__ import annotations

import math

import numpy as np

from control.aiming import azimuth_from_body, predict_pose, world_to_robot
from control.mission.context import MissionContext
from control.mission.measurement import eyes_origin_world
from control.mission.state_machine import Transition, back_to_search
from control.mission_log import TrackRecord
from hw.spec import SIDES


class Track:
    def run(self, ctx: MissionContext) -> Transition:
        cfg = ctx.cfg
        live: set[str] = set()
        for s, d in ctx.last_dets.items():
            if d.detected:
                ctx.perception.start_tracking(ctx.last_frames[s], d.center_px, d.bbox_px)
                live.add(s)
        ctx.target.forget_velocity()  # tracking measures the motion frame by frame
        p0 = world_to_robot(ctx.rig.pose(), ctx.target.position)
        range_keep = max(math.hypot(p0[0], p0[1]), cfg.keep_min_range_m)
        drive = (0.0, 0.0)
        unseen_since: float | None = None
        while ctx.tracked < cfg.track_frames:
            frames = ctx.capture()
            if not frames:
                continue
            centres: dict[str, tuple[float, float]] = {}
            fresh: set[str] = set()  # eyes whose centre is a fresh detection this frame
            filt: dict[str, tuple[float, float]] = {}  # the particle filters' own estimates
            bearings = {}
            rho: dict[str, float] = {}
            for s in SIDES:
                if s not in frames:
                    live.discard(s)
                    continue
                if s in live:
                    r = ctx.perception.track(frames[s])
                    rho[s] = r.state.rho
                    if not r.lost:
                        centres[s], bearings[s] = r.center_px, r.bearing
                        filt[s] = r.state.center_px
                        continue
                    live.discard(s)
                d = ctx.perception.detect(frames[s])  # no live tracker: look afresh
                if d.detected:
                    ctx.perception.start_tracking(frames[s], d.center_px, d.bbox_px)
                    live.add(s)
                    centres[s], bearings[s] = d.center_px, d.bearing
                    fresh.add(s)
            f0 = frames[next(iter(frames))]
            stamp = f0.stamp_s
            for s, uv in centres.items():
                ctx.note_pixel(frames[s], uv)
            mono = None
            if len(centres) == 1 and not ctx.target.ranged_by_stereo:
                # one eye measures and the filter has no stereo fix since it (re)started:
                # the range from that eye's detection (its known size or the ground
                # plane); with a stereo fix, the ray alone keeps the filter's range. (One
                # eye's ray at the filter's own range carries no range, and the filter's
                # velocity along the ray then feeds on itself: a target half behind a box
                # ran its range from 8 m to 0.1 m in three frames.)
                s = next(iter(centres))
                d = ctx.perception.detect(frames[s])
                if d.detected and d.range_mono_m is not None and math.isfinite(d.range_mono_m):
                    mono = float(d.range_mono_m)
            meas = ctx.measure(frames, centres, bearings, mono) if centres else None
            up = ctx.target.fuse(meas, stamp) if meas is not None else None
            if up is None:
                ctx.target.predict_to(stamp)
            elif (
                not up.accepted
                and fresh
                and fresh == set(centres)
                and ctx.target.could_have_reached(meas.point_world_m, ctx.now())
                and (meas.kind == "stereo" or (mono is not None and len(ctx.eyes.alive) == 1))
            ):
                # fresh detections the filter still rejects: the target manoeuvred beyond
                # what the motion model expects; the detections are believed. One eye's only
                # where that eye is the last one working and its detection carries its own
                # range: one eye's ray at the filter's own range holds no range, and a filter
                # restarted on it, thin across that ray, fuses the next ray from the same eye
                # into a point near the eye itself; while the other eye works and sees
                # nothing, the target is going behind something
                ctx.event(
                    "filter_reset",
                    f"fresh detection rejected at {up.distance_sigma:.1f} sigma: "
                    "the filter restarts on it",
                )
                up = ctx.target.fuse(meas, stamp, reset=True)
            accepted = up is not None and up.accepted
            rejected = up is not None and not up.accepted
            if rejected and ctx.target.keeps_rejecting():
                live.clear()  # the trackers hold something the filter does not believe
                ctx.event(
                    "outlier",
                    f"{ctx.target.rejected_in_row} measurements in a row rejected "
                    f"({up.distance_sigma:.1f} sigma): trackers restart",
                )
            if accepted:
                unseen_since = None
            elif unseen_since is None:
                unseen_since = stamp
            origin = eyes_origin_world(frames)
            unsure = ctx.target.unsure(origin)  # one eye's monocular range is never sure
            range_m = float(np.linalg.norm(ctx.target.position - origin))
            p_now = world_to_robot(f0.T_world_robot, ctx.target.position)
            if cfg.follow:
                drive = self._follow(ctx, p_now, range_keep, hold=unsure or not accepted)
                ctx.rig.drive(*drive)
            ahead = ctx.now() + ctx.period_s
            T_next = predict_pose(ctx.rig.pose(), drive[0], drive[1], ctx.period_s)
            p_next = world_to_robot(T_next, ctx.target.position_at(ahead))
            ctx.command(ctx.kin.aim_targets(p_next))
            ctx.tracked += 1
            ctx.log.track.append(
                TrackRecord(
                    stamp_s=stamp,
                    center_px=centres,
                    rho=rho,
                    lost={s: s not in centres for s in SIDES},
                    position_world_m=tuple(float(v) for v in ctx.target.position),
                    range_m=range_m,
                    drive=drive,
                    seq={s: f.seq for s, f in frames.items()},
                    filter_px=filt,
                    predicted=not accepted,
                    range_sigma_m=ctx.target.range_sigma(origin),
                    unsure=unsure,
                    rejected=rejected,
                )
            )
            if unseen_since is not None and stamp - unseen_since > cfg.lost_grace_s:
                ctx.rig.drive(0.0, 0.0)
                ctx.command({f"{s}_focal_mm": ctx.search_focal for s in SIDES})
                ctx.settle()
                why = f"target lost: not measured for {stamp - unseen_since:.2f} s"
                return back_to_search(ctx, why, f"{ctx.tracked} frames")
        ctx.rig.drive(0.0, 0.0)
        return Transition(None, f"tracked {ctx.tracked} frames", f"{ctx.tracked} frames")

    @staticmethod
    def _follow(ctx: MissionContext, p_robot, range_keep: float, hold: bool):
        """Body command (forward m/s, yaw rate rad/s left +): turn towards the target,
        keep its ground range (forward 0 while `hold`), within the base's limits."""
        cfg = ctx.cfg
        az = azimuth_from_body(p_robot)
        ymax = min(cfg.follow_max_yaw_rad_s, math.radians(ctx.spec.body.max_yaw_rate_deg_s))
        yaw = float(np.clip(-cfg.follow_yaw_gain * az, -ymax, ymax))
        if hold:
            return 0.0, yaw
        ground = math.hypot(p_robot[0], p_robot[1])
        err = ground - range_keep
        vmax = min(cfg.follow_max_speed_m_s, ctx.spec.body.max_forward_m_s)
        fwd = cfg.follow_range_gain * err * max(math.cos(az), 0.0)
        if ground < cfg.keep_min_range_m:  # too near: back off, whatever the heading
            fwd = min(fwd, -vmax)
        return float(np.clip(fwd, -vmax, vmax)), yaw
