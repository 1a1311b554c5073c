"""ALIGN: the body turns on the spot by gamma, the target's azimuth from its long axis,
while the neck returns to 0: `control.aiming.turn_body` closes the loop on the pose
estimate (odometry), ramping the yaw rate within the base's limits until the estimated yaw
reaches the goal. Both eyes then look at the target's estimated position, and a look with
both eyes measures it afresh (a stereo fix restarts the range filter: the wheels may have
slipped, so the heading the pose estimate carries through the turn, and the target's world
position with it, are only as good as the odometry; the fix is in the turned body's frame);
the body turns the rest of the way until that measurement says it points at the target,
at most `align_attempts` looks."""

from __future__ import annotations

import math

import numpy as np

from control.aiming import azimuth_from_body, turn_body, world_to_robot
from control.mission.context import MissionContext
from control.mission.state_machine import Transition, back_to_search
from control.mission_log import AlignmentRecord


def _target_in_body(ctx: MissionContext) -> np.ndarray:
    """The target estimate's position (at its latest stamp) in the robot frame (m,
    REP-103) of the body's pose estimate now."""
    return world_to_robot(ctx.rig.pose(), ctx.target.position)


class Align:
    def run(self, ctx: MissionContext) -> Transition:
        cfg = ctx.cfg
        ctx.command({"neck_pan_rad": 0.0})
        gamma = dt = yaw_rate = 0.0
        stamp = None
        check_seq: dict[str, int] = {}
        stereo_range = None
        joints: dict[str, float] = {}
        for attempt in range(cfg.align_attempts):
            rest = azimuth_from_body(_target_in_body(ctx))
            if attempt == 0 or abs(rest) > cfg.align_tolerance_rad:
                rate, d = turn_body(ctx.rig, rest, cfg.turn_rate_rad_s)
                yaw_rate = rate if attempt == 0 else yaw_rate
                gamma, dt = gamma + rest, dt + d
            joints = ctx.aim_at_target()
            ctx.settle()
            frames, dets, up = ctx.look(restart_on_stereo=True)
            stamp = next(iter(frames.values())).stamp_s if frames else None
            check_seq = {s: f.seq for s, f in frames.items()}
            both = len([d for d in dets.values() if d.detected]) == 2
            stereo_range = ctx.range_m() if both and up is not None else None
            rest = azimuth_from_body(_target_in_body(ctx))
            if stereo_range is not None and abs(rest) <= cfg.align_tolerance_rad:
                break
        ctx.log.alignments.append(
            AlignmentRecord(
                gamma_rad=gamma,
                yaw_rate_rad_s=yaw_rate,
                turn_s=dt,
                joints=dict(joints, neck_pan_rad=0.0),
                check_stamp_s=stamp,
                stereo_range_m=stereo_range,
                position_robot_m=tuple(float(v) for v in _target_in_body(ctx)),
                check_seq=check_seq,
            )
        )
        note = f"body turned {math.degrees(gamma):+.1f} deg"
        if not any(d.detected for d in ctx.last_dets.values()):
            return back_to_search(ctx, "target not seen after the body turned", note)
        return Transition("ZOOM", "body points at the target, eyes on it", note)
