"""The closed-loop mission: SEARCH -> ALIGN -> ZOOM -> TRACK (docs/models.md section 4), with
SHIFT (a new vantage point) when a search finds nothing and TRACK -> SEARCH when the
target is lost.

Driven only through `hw.interface.Rig` (capture, command, drive, now_s, pose, state,
wait, wait_settled) and its clock, so the same code drives the simulated, replayed or
hardware rig. One module per phase (search, vantage, align, zoom, track), a state machine
that moves between them and logs each transition with its rig time and reason
(state_machine), the shared state (context), the target estimate the behaviours share
(target_estimate) with its range filter (range_filter), the measurements that feed it
(measurement), the eyes' health (eyes) and the graded outcome (outcome).
"""

from __future__ import annotations

from control.mission.align import Align
from control.mission.config import SEARCH_MODES, MissionConfig
from control.mission.context import MissionContext
from control.mission.measurement import point_on_ray
from control.mission.outcome import grade
from control.mission.search import Planner, Search
from control.mission.state_machine import StateMachine
from control.mission.track import Track
from control.mission.vantage import Shift
from control.mission.zoom import Zoom
from control.mission_log import MissionLog
from hw.interface import Rig
from perception.pipeline import Perception

__all__ = ["SEARCH_MODES", "Mission", "MissionConfig", "point_on_ray"]


class Mission:
    """Run the mission on a rig. `run()` returns the MissionLog. The search plans are made
    here, so a ROI the rig cannot scan fails at construction (PlanError)."""

    def __init__(
        self, rig: Rig, config: MissionConfig | None = None, perception: Perception | None = None
    ):
        self.rig = rig
        self.cfg = config or MissionConfig()
        self.ctx = MissionContext(rig, self.cfg, perception)
        self.planner = Planner(self.ctx)
        for k in range(self.cfg.max_searches):
            self.planner.plan(k, self.ctx.eyes.alive)
        self.plan = self.planner.plan(0, self.ctx.eyes.alive)
        behaviours = {
            "SEARCH": Search(self.planner),
            "SHIFT": Shift(),
            "ALIGN": Align(),
            "ZOOM": Zoom(),
            "TRACK": Track(),
        }
        if self.cfg.search_only:
            behaviours = {k: behaviours[k] for k in ("SEARCH", "SHIFT")}
        self.machine = StateMachine(behaviours)

    @property
    def log(self) -> MissionLog:
        return self.ctx.log

    def run(self) -> MissionLog:
        try:
            last = self.machine.run(self.ctx)
        finally:
            self.rig.drive(0.0, 0.0)
        grade(self.ctx.log, self.cfg, self.ctx.tracked, last.reason)
        return self.ctx.log
