"""gcs.station.goals: the end of a mission with targets, and the stall watch around a wait."""

from __future__ import annotations

from gcs.planner.records import PlannerSetup
from gcs.planner.targets import TargetMotion
from gcs.station.goals import GoalTracker
from gcs.station.missionrecords import ManagerConfig, MissionRecord, MissionRecorder

SETUP = PlannerSetup((10.0, 10.0), 0.15, 0.25, ((1.0, 1.0),), 0.2, n_targets=2,
                     target_motion=TargetMotion(0.08, 10.0, 0.15))


def tracker():
    goals = GoalTracker(SETUP, ManagerConfig(stall_window_s=30.0), MissionRecorder(
        MissionRecord()))
    goals.mark(0.0, (1.0, 1.0), None)  # the only goal, reached at once
    assert goals.all_reached
    return goals


def test_every_goal_reached_ends_the_mission_only_with_every_target_measured():
    goals = tracker()
    assert goals.end_reason(1.0, (1.0, 1.0), 600.0, targets_done=False, waiting=True) is None
    assert goals.end_reason(2.0, (1.0, 1.0), 600.0, targets_done=True) == \
        "all goals reached and every target measured"
    assert "targets still to measure" in goals.end_reason(601.0, (1.0, 1.0), 600.0,
                                                          targets_done=False)


def test_a_wait_for_a_target_is_no_stall_and_the_watch_starts_afresh_after_it():
    goals = tracker()
    t = 0.0
    while t < 60.0:  # holding on purpose for a minute
        assert goals.end_reason(t, (1.0, 1.0), 600.0, False, waiting=True) is None
        t += 0.2
    while t < 60.0 + 29.0:  # a pursuit that does not move yet: not a stall before 30 s of it
        assert goals.end_reason(t, (1.0, 1.0), 600.0, False) is None, t
        t += 0.2
    reason = None
    while reason is None and t < 100.0:
        reason = goals.end_reason(t, (1.0, 1.0), 600.0, False)
        t += 0.2
    assert reason is not None and reason.startswith("stalled after the last goal")
