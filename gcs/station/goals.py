"""The mission's goal and end bookkeeping.

Owns :class:`GoalTracker`, the part of the :class:`~gcs.station.manager.MissionManager` that
follows the UGV's positions to mark the goals it reaches (each timed where its track crossed
into the goal's tolerance) and says when the mission is over: every goal reached, the time
limit passed, or the UGV stalled (moved less than the stall distance in the stall window). It
tells the goals (each also as an event) and the stall to the mission's recorder, through its
:class:`~gcs.station.missionrecords.GoalLog` port, never writing the record; the manager ends
the mission on its verdict. It knows nothing of the manager.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from gcs.planner.records import PlannerSetup
from gcs.station.missionrecords import GoalLog, ManagerConfig
from vehicles.clock import reached_by_s
from vehicles.geometry import disk_entry_time

__all__ = ["GoalTracker"]


class GoalTracker:
    """Which goals the UGV has reached, and whether the mission has to end (see the module
    docstring); it tells them to the mission's ``recorder``."""

    def __init__(self, setup: PlannerSetup, config: ManagerConfig, recorder: GoalLog) -> None:
        self.setup = setup
        self.config = config
        self.recorder = recorder
        #: the goal the UGV makes for (an index of ``setup.goals_m``)
        self.next_goal = 0
        #: when the mission started (simulated seconds): the mission's times count from it
        self.start_s = 0.0
        #: the UGV's (time, x, y) of the stall window's periods
        self._trail: deque[tuple[float, float, float]] = deque()
        #: the UGV's position sample of the last period and when it arrived
        self._last_sample: tuple[tuple[float, float], float] | None = None

    def take_over(self, t_s: float, start_s: float,
                  reached: tuple[tuple[int, float], ...]) -> None:
        """A mission taken over from a ground station before this one (it restarted): it
        started at ``start_s`` and had reached the goals ``reached`` ((index, mission time s),
        in order); told as an event."""
        self.start_s = start_s
        self.recorder.goals_taken_over(reached)
        self.next_goal = len(reached)
        self.recorder.event(t_s, "resume", f"mission resumed: taken over at goal "
                                           f"{self.next_goal + 1} of {len(self.setup.goals_m)} "
                                           f"({len(reached)} reached before)")

    def forget_track(self) -> None:
        """Start the stall watch and the goals' crossing afresh (the UGV was out of reach)."""
        self._trail.clear()
        self._last_sample = None

    def mark(self, t_s: float, ugv_xy: tuple[float, float], sample_t: float | None) -> bool:
        """Mark the goals the UGV has reached: each at the time its track, straight between
        the last two position samples, crossed into the goal's tolerance. ``sample_t`` is when
        ``ugv_xy`` arrived (None: now). Whether a goal was reached (the next leg starts now)."""
        sample_t = t_s if sample_t is None else sample_t
        last, self._last_sample = self._last_sample, (ugv_xy, sample_t)
        reached_t = -math.inf
        reached = False
        while self.next_goal < len(self.setup.goals_m):
            gx, gy = self.setup.goals_m[self.next_goal]
            if math.hypot(ugv_xy[0] - gx, ugv_xy[1] - gy) > self.setup.goal_tolerance_m:
                return reached
            crossed = sample_t if last is None else disk_entry_time(
                last[0], last[1], ugv_xy, sample_t, (gx, gy), self.setup.goal_tolerance_m)
            reached_t = max(crossed, reached_t)
            self.recorder.goal_reached(self.next_goal, reached_t - self.start_s)
            self.recorder.event(t_s, "goal", f"goal {self.next_goal + 1} reached at "
                                             f"t = {reached_by_s(reached_t):.1f} s, at "
                                             f"({ugv_xy[0]:.2f}, {ugv_xy[1]:.2f})",
                                goal=self.next_goal + 1, reached_t_s=reached_t,
                                mission_time_s=reached_t - self.start_s,
                                x_m=ugv_xy[0], y_m=ugv_xy[1])
            self.next_goal += 1
            reached = True
        return reached

    def time_limit_passed(self, t_s: float, time_limit_s: float) -> str | None:
        """Why the mission ends at ``t_s`` if it is past ``time_limit_s``, else None."""
        if t_s - self.start_s > time_limit_s:
            if self.all_reached:
                return f"time limit {time_limit_s:g} s passed with targets still to measure"
            return f"time limit {time_limit_s:g} s passed before goal {self.next_goal + 1}"
        return None

    @property
    def all_reached(self) -> bool:
        """Whether the UGV has reached every goal (the mission has succeeded)."""
        return self.next_goal >= len(self.setup.goals_m)

    def end_reason(self, t_s: float, ugv_xy: tuple[float, float], time_limit_s: float,
                   targets_done: bool = True, waiting: bool = False) -> str | None:
        """Why the mission ends at ``t_s`` (every goal reached, which :attr:`all_reached` tells,
        and, with targets, each measured by the UGV, ``targets_done``; or it fails: the time
        limit passed, the UGV stalled, its place then told to the recorder), or None while
        it goes on; the UGV's position joins the stall window, unless it holds on purpose
        (``waiting``: for a target to be found)."""
        if self.all_reached and targets_done:
            return "all goals reached" if self.setup.n_targets == 0 else \
                "all goals reached and every target measured"
        late = self.time_limit_passed(t_s, time_limit_s)
        if late is not None:
            return late
        if waiting:
            self._trail.clear()
            return None
        self._trail.append((t_s, *ugv_xy))
        window = self.config.stall_window_s
        while self._trail and self._trail[0][0] < t_s - window:
            self._trail.popleft()
        # a verdict only on a trail about as long as the window (not one begun after a wait)
        if t_s - self.start_s >= window and t_s - self._trail[0][0] >= window - 0.5 and \
                len(self._trail) > 1:
            if self._trail_within(self.config.stall_distance_m):
                self.recorder.stalled(ugv_xy)
                between = ("after the last goal" if self.all_reached else
                           f"between goal {self.next_goal} and goal {self.next_goal + 1}"
                           if self.next_goal else "before goal 1")
                return f"stalled {between} at ({ugv_xy[0]:.2f}, {ugv_xy[1]:.2f})"
        return None

    def _trail_within(self, distance_m: float) -> bool:
        """Whether every point of the trail is less than ``distance_m`` from its last one."""
        _, x, y = self._trail[-1]
        # a moving UGV has points further than that along x or y alone (the oldest, mostly),
        # and the distance is never less than either: no need to measure the whole trail
        for _, px, py in self._trail:
            if abs(px - x) >= distance_m or abs(py - y) >= distance_m:
                return False
        xy = np.array([p[1:] for p in self._trail])
        return float(np.max(np.hypot(*(xy - xy[-1]).T))) < distance_m
