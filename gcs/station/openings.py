"""The openings the UGV is sent to confirm: the planner's test decisions, told as events.

Owns :class:`OpeningTracker`, the part of the :class:`~gcs.station.manager.MissionManager`
that follows the test decisions of the plans (:attr:`~gcs.planner.records.Plan.test`, made by
:mod:`gcs.planner.decisions`) from one replan to the next, and tells

- ``test``: a test decision, when a plan makes one about a gate other than the one before
  (the viewpoint, the features it measures, the gate, its width as measured and as needed);
- ``opening``: the opening confirmed, when the map opens the way to the goal through the gate
  under test (its width as the map then measures it);
- ``abandoned``: the opening given up, when the map still closes it but the planner tests
  another gate, or none (the features were measured and the width is short of the need), or
  when the way the map opens runs elsewhere.

Pure bookkeeping on the plans and the map: no I/O beyond the mission's recorder, which it
tells its events through its :class:`~gcs.station.missionrecords.EventLog` port; it knows
nothing of the manager.
"""

from __future__ import annotations

import math

import numpy as np
from shapely.geometry import LineString, Point

from gcs.planner.decisions import SAME_GATE_M, opening_width_m
from gcs.planner.records import Plan, PlannerSetup, TestDecision
from gcs.station.missionrecords import EventLog

__all__ = ["OpeningTracker"]


class OpeningTracker:
    """The gate under test, and the events of its tests, confirmation or abandonment."""

    def __init__(self, setup: PlannerSetup, recorder: EventLog) -> None:
        self.setup = setup
        self.recorder = recorder
        #: the test decision of the gate under test (None: no gate)
        self.gate: TestDecision | None = None
        #: the viewpoint last told (a new one about the same gate is a new test)
        self._viewpoint: tuple[float, float] | None = None
        self.tests = 0
        self.confirmed = 0
        self.abandoned = 0

    def follow(self, t_s: float, plan: Plan, goal: int, points_m: np.ndarray) -> None:
        """Tell what ``plan``, made for goal index ``goal`` on a map of features ``points_m``
        (N, 2), did about the gate under test."""
        gate, test = self.gate, plan.test
        if gate is not None and plan.reachable and self._through(plan, gate):
            self._end(t_s, "opening", "confirmed", gate, points_m, goal)
            self.confirmed += 1
            gate = None
        elif gate is not None and plan.reachable:
            self._end(t_s, "abandoned", "abandoned for another way", gate, points_m, goal)
            self.abandoned += 1
            gate = None
        elif gate is not None and (test is None or not self._same(gate, test)):
            self._end(t_s, "abandoned", "abandoned", gate, points_m, goal)
            self.abandoned += 1
            gate = None
        if test is not None:
            if gate is None or self._viewpoint is None or \
                    math.dist(self._viewpoint, test.viewpoint_xy_m) > SAME_GATE_M / 2:
                self._tell_test(t_s, test, goal)
            gate = test
        self.gate = gate

    def forget(self) -> None:
        """A new goal: the gate under test (if any) was for the last one."""
        self.gate = self._viewpoint = None

    @staticmethod
    def _through(plan: Plan, gate: TestDecision) -> bool:
        """Whether the plan's path runs through the gate."""
        path = plan.path_m if len(plan.path_m) > 1 else np.vstack([plan.path_m] * 2)
        return LineString(path).distance(Point(gate.gate_xy_m)) <= SAME_GATE_M / 2

    @staticmethod
    def _same(a: TestDecision, b: TestDecision) -> bool:
        return math.dist(a.gate_xy_m, b.gate_xy_m) <= SAME_GATE_M

    def _tell_test(self, t_s: float, test: TestDecision, goal: int) -> None:
        self.tests += 1
        self._viewpoint = test.viewpoint_xy_m
        (vx, vy), (gx, gy) = test.viewpoint_xy_m, test.gate_xy_m
        self.recorder.event(
            t_s, "test",
            f"test decision: ugv to ({vx:.2f}, {vy:.2f}) facing {math.degrees(test.yaw_rad):.0f} "
            f"deg to measure {len(test.covered)} of {len(test.blocking)} feature(s) closing the "
            f"opening at ({gx:.2f}, {gy:.2f}) toward goal {goal + 1}: measured width "
            f"{test.width_m:.2f} m, needed {test.needed_m:.2f} m, {test.info_nats:.1f} nats",
            goal=goal + 1, viewpoint_m=[vx, vy], yaw_deg=math.degrees(test.yaw_rad),
            gate_m=[gx, gy], blocking=len(test.blocking), covered=len(test.covered),
            width_m=test.width_m, needed_m=test.needed_m, info_nats=test.info_nats,
            value_s=test.value_s)

    def _end(self, t_s: float, kind: str, verdict: str, gate: TestDecision,
             points_m: np.ndarray, goal: int) -> None:
        width = opening_width_m(points_m, gate.closed_m, self.setup.size_m)
        gx, gy = gate.gate_xy_m
        self.recorder.event(
            t_s, kind, f"opening at ({gx:.2f}, {gy:.2f}) toward goal {goal + 1} {verdict}: "
                       f"measured width {width:.2f} m, needed {gate.needed_m:.2f} m",
            goal=goal + 1, gate_m=[gx, gy], width_m=width, needed_m=gate.needed_m)
