"""SEARCH: scan for the target from where the body stands.

Two scans cover the whole circle: the first the ROI ahead (`roi_rad`), then the body
turns by `search_turn_rad` and the second covers what the first did not (the rest of the
circle plus an overlap at each side), so no band of azimuth is left unseen. The scan's
eye motion is the search mode's:

- negative: the eyes negatively correlated (`control.search_planner`, docs/models.md section 1);
- synchronous: both eyes on the same slot, as a person looks;
- fixed: the eyes fixed forward (neck and pans at 0, the plan's tilt), the body turning
  to each slot of the synchronous plan.

A failed eye leaves the other with the one-eyed plan. After a loss the search starts
where the target was last seen: the body first turns to that direction. Every
detection in every scan frame is logged; the decision (`perception.scan_decision`) picks
one, whose range comes from perception's monocular range (a measurement: the target's
known size, or the ground plane under it; `range_source` names which) or, only when
none exists, the configured default.
"""

from __future__ import annotations

import math

import numpy as np

from control.aiming import azimuth_from_body, turn_body, world_to_robot
from control.mission.context import MissionContext, yaw_of
from control.mission.measurement import point_on_ray
from control.mission.state_machine import Transition
from control.mission_log import DetectionRecord, ScanDetection, SearchRecord
from control.search_planner import ScanPlan, plan_search
from hw.kinematics import pixel_ray_robot
from hw.spec import SIDES
from hw.transforms import wrap_angle_rad
from perception.scan_decision import decide_scan

#: a joint that moves by more than this (rad) between waypoints counts a rotation
MOVE_RAD = 1e-4
#: obstacles seen farther than this (m) are not taken as blocking the view
SEEN_RANGE_M = 15.0


class Planner:
    """The scans' plans for a mission config, cached by (scan, eyes)."""

    def __init__(self, ctx: MissionContext):
        self.ctx = ctx
        self._cache: dict[tuple, ScanPlan] = {}

    def roi(self, scan: int) -> tuple[tuple[float, float], tuple[float, float]]:
        """((width, height), (centre az, el)) rad of scan 0 (ahead) or 1 (the rest)."""
        cfg = self.ctx.cfg
        w, h = cfg.roi_rad
        el = cfg.roi_centre_rad[1]
        if scan == 0:
            return (w, h), cfg.roi_centre_rad
        rest = min(2 * math.pi - w + 2 * cfg.overlap_rad, 2 * math.pi)
        # the first scan spanned [c0 - w/2, c0 + w/2]; after turning by the search turn
        # (right +) the rest of the circle is centred opposite c0, seen from the new heading
        centre = wrap_angle_rad(cfg.roi_centre_rad[0] + math.pi - cfg.search_turn_rad)
        return (rest, h), (centre, el)

    def plan(self, scan: int, eyes: tuple[str, ...]) -> ScanPlan:
        key = (scan, eyes)
        if key not in self._cache:
            ctx, cfg = self.ctx, self.ctx.cfg
            roi, centre = self.roi(scan)
            mode = "synchronous" if cfg.search_mode in ("synchronous", "fixed") else "negative"
            one = None
            if len(eyes) == 1 and cfg.search_mode == "negative":
                one = eyes[0]
            self._cache[key] = plan_search(
                ctx.spec,
                roi,
                cfg.overlap_rad,
                mode=mode,
                focal_mm=ctx.search_focal,
                resolution=ctx.rig.resolution,
                centre_rad=centre,
                one_eye=one,
            )
        return self._cache[key]


class Search:
    """The SEARCH behaviour."""

    def __init__(self, planner: Planner):
        self.planner = planner

    def run(self, ctx: MissionContext) -> Transition:
        cfg = ctx.cfg
        if ctx.search_started_s is None:
            ctx.search_started_s = ctx.now()
        pre_turn = 0.0
        if ctx.target.last_seen_m is not None:  # re-search: start where it was last seen
            az = azimuth_from_body(world_to_robot(ctx.rig.pose(), ctx.target.last_seen_m))
            ctx.command({"neck_pan_rad": 0.0})
            turn_body(ctx.rig, az, cfg.turn_rate_rad_s)
            pre_turn = az
        ref_yaw = yaw_of(ctx.rig.pose())
        k = 0
        redo = 0
        while k < cfg.max_searches:
            turn = pre_turn if k == 0 else 0.0
            if k > 0:
                ctx.command({"neck_pan_rad": 0.0})
                # the search turn from the first scan's heading (right +), whatever the
                # body turned during that scan (fixed mode)
                turn = cfg.search_turn_rad + wrap_angle_rad(yaw_of(ctx.rig.pose()) - ref_yaw)
                turn_body(ctx.rig, turn, cfg.turn_rate_rad_s)
            eyes = ctx.eyes.alive
            unusable = ctx.unusable_frames
            found = self._scan(ctx, k, eyes, turn)
            if found is not None:
                ctx.search_started_s = None
                return Transition("ALIGN", found, "found")
            if (ctx.eyes.alive != eyes or ctx.unusable_frames > unusable) and redo < 2:
                # images were lost (an eye failing): scan again, one-eyed if it failed
                redo += 1
                ctx.event("rescan", f"scan {k} again with the {'+'.join(ctx.eyes.alive)} eye(s)")
                continue
            k += 1
            if ctx.now() - ctx.search_started_s > cfg.search_budget_s:
                break
        spent = ctx.now() - ctx.search_started_s
        left_m = cfg.shift_budget_m - ctx.shift_m
        if spent <= cfg.search_budget_s and left_m >= min(cfg.shift_step_m, 0.5) > 0:
            x, y = ctx.rig.pose()[:2, 3]
            return Transition(
                "SHIFT", f"nothing found all round from ({x:.2f}, {y:.2f}) m", "not found"
            )
        n = len(ctx.log.searches)
        return Transition(
            None,
            f"no target found in {n} scan(s) from {len(ctx.log.vantages) + 1} vantage "
            f"point(s) within the budget ({spent:.1f} of {cfg.search_budget_s:g} s, "
            f"{ctx.shift_m:.1f} of {cfg.shift_budget_m:g} m)",
            "not found",
        )

    # -- one scan --------------------------------------------------------------------
    def _scan(self, ctx: MissionContext, k: int, eyes: tuple[str, ...], turn: float):
        cfg = ctx.cfg
        plan = self.planner.plan(k, eyes)
        t0 = ctx.now()
        start_yaw = yaw_of(ctx.rig.pose())
        q = ctx.rig.state().positions.as_dict()
        neck = eye = body = 0.0
        neck_moves = eye_moves = 0
        rotations = 1 if abs(turn) > 1e-9 else 0
        body += abs(turn)
        frames = []
        for wp in plan.waypoints:
            joints = dict(wp.joints)
            if cfg.search_mode == "fixed":
                az = wp.net_azimuth_rad("left")
                joints.update(neck_pan_rad=0.0, left_pan_rad=0.0, right_pan_rad=0.0)
                rel = wrap_angle_rad(yaw_of(ctx.rig.pose()) - (start_yaw - az))
                if abs(rel) > 1e-6:
                    ctx.command(joints)
                    turn_body(ctx.rig, rel, cfg.turn_rate_rad_s)
                    rotations += 1
                    body += abs(rel)
            dn = abs(joints["neck_pan_rad"] - q["neck_pan_rad"])
            neck += dn
            neck_moves += dn > MOVE_RAD
            for s in SIDES:
                de = [abs(joints[j] - q[j]) for j in (f"{s}_pan_rad", f"{s}_tilt_rad")]
                eye += sum(de)
                eye_moves += max(de) > MOVE_RAD
            q.update(joints)
            ctx.command(joints)
            ctx.settle()
            cams = tuple(c for c in wp.images if c in ctx.eyes.alive)
            shot = ctx.capture(cams)
            frames.extend(shot[c] for c in cams if c in shot)
        decision = decide_scan(frames, ctx.perception) if frames else None
        found = decision is not None and decision.found
        dets = decision.detections if decision else ()
        for i, (f, d) in enumerate(zip(frames, dets, strict=False)):
            self._remember_view(ctx, f, d)
            if d.detected:
                ctx.note_pixel(f, d.center_px)
                ctx.log.scan_detections.append(
                    ScanDetection(
                        f.camera,
                        f.stamp_s,
                        d.center_px,
                        d.bearing.azimuth_rad,
                        d.bearing.elevation_rad,
                        d.confidence,
                        found and i == decision.frame_index,
                        f.seq,
                    )
                )
        x, y = ctx.rig.pose()[:2, 3]
        ctx.log.searches.append(
            SearchRecord(
                t0,
                ctx.now(),
                turn,
                len(frames),
                found,
                tuple(f.stamp_s for f in frames),
                mode=cfg.search_mode,
                eyes=eyes,
                body_rotations=rotations,
                body_travel_rad=body,
                neck_travel_rad=neck,
                eye_travel_rad=eye,
                neck_rotations=neck_moves,
                eye_rotations=eye_moves,
                heading_rad=start_yaw,
                footprints=tuple(_footprint(f, plan.fov_rad) for f in frames),
                vantage_xy_m=(float(x), float(y)),
            )
        )
        if not found:
            return None
        f = frames[decision.frame_index]
        self._accept(ctx, f, decision.detections[decision.frame_index])
        n = len(ctx.log.searches)
        return (
            f"target found in scan {n} by the {f.camera} eye (confidence "
            f"{decision.confidence:.2f}, azimuth "
            f"{math.degrees(decision.bearing.azimuth_rad):+.1f} deg)"
        )

    def _remember_view(self, ctx: MissionContext, frame, det) -> None:
        """Salient points on the ground in this frame: objects that may hide the target
        (their world x, y), kept for choosing the next vantage point."""
        seen = ctx.seen_obstacles
        if not det.foci:
            return
        uv = np.array([[f.u, f.v] for f in det.foci], float)
        o, d = pixel_ray_robot(uv, frame.T_robot_cam, frame.intrinsics)
        gz = ctx.perception.ground_z_m
        for f, di in zip(det.foci, d, strict=False):
            if di[2] > -1e-3:
                continue
            t = (gz - o[2]) / di[2]
            p = o + t * di
            r = math.hypot(p[0], p[1])
            if 0.5 < r < SEEN_RANGE_M and f.saliency > 0.3:
                w = frame.T_world_robot @ np.r_[p, 1.0]
                seen.append((float(w[0]), float(w[1]), float(f.saliency)))

    def _accept(self, ctx: MissionContext, frame, det) -> None:
        """The target's first position from the chosen detection (ray + range): the
        target estimate restarts on it."""
        if det.range_mono_m is not None and math.isfinite(det.range_mono_m):
            rng, src = float(det.range_mono_m), f"monocular {det.range_source}"
        else:
            rng, src = ctx.cfg.default_range_m, "default"
        b = det.bearing
        p_robot = point_on_ray(frame, b, rng)
        ctx.log.detections.append(
            DetectionRecord(
                camera=frame.camera,
                stamp_s=frame.stamp_s,
                center_px=det.center_px,
                azimuth_rad=b.azimuth_rad,
                elevation_rad=b.elevation_rad,
                confidence=det.confidence,
                range_m=rng,
                range_source=src,
                position_robot_m=tuple(float(v) for v in p_robot),
                seq=frame.seq,
            )
        )
        meas = ctx.measure(
            {frame.camera: frame}, {frame.camera: det.center_px}, {frame.camera: b}, rng
        )
        ctx.target.fuse(meas, frame.stamp_s, reset=True)


def _footprint(frame, fov_rad) -> tuple[str, float, float, float, float]:
    """(camera, world azimuth rad left +, elevation rad, fov w, fov h) of an image."""
    axis = frame.T_world_robot[:3, :3] @ frame.T_robot_cam[:3, 2]
    az = math.atan2(float(axis[1]), float(axis[0]))
    el = math.asin(max(-1.0, min(1.0, float(axis[2]))))
    return frame.camera, az, el, float(fov_rad[0]), float(fov_rad[1])
