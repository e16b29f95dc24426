"""gcs.station.openings: the test decisions of the plans told as test, opening and abandoned
events."""

from __future__ import annotations

import numpy as np

from gcs.planner.records import Plan, PlannerSetup, TestDecision
from gcs.station.missionrecords import MissionRecord, MissionRecorder
from gcs.station.openings import OpeningTracker

SETUP = PlannerSetup((10.0, 10.0), 0.15, 0.25, ((8.0, 5.0),), 0.2)
#: a wall along x = 5 with features either side of an opening 0.6 m wide about y = 5
WALL = np.array([(5.0, y) for y in np.r_[np.arange(3.0, 4.71, 0.1), np.arange(5.3, 7.01, 0.1)]])


def decision(gate_y: float = 5.0) -> TestDecision:
    closed = np.array([(4.8, gate_y), (5.0, gate_y), (5.2, gate_y)])
    return TestDecision((4.5, gate_y), 0.0, (5.0, gate_y), np.array([0, 1]), np.array([0]),
                        3.0, 2.0, 88.0, closed, 0.6, 0.7)


def plan(reachable: bool, test: TestDecision | None = None, through_y: float = 5.0) -> Plan:
    path = np.array([(3.0, 5.0), (5.0, through_y), (8.0, 5.0)]) if reachable else \
        np.array([(3.0, 5.0), (4.5, 5.0), (4.7, 5.0)])
    return Plan(path, (2,) if reachable else (), reachable, test=test)


def tracker() -> tuple[OpeningTracker, MissionRecord]:
    record = MissionRecord()
    return OpeningTracker(SETUP, MissionRecorder(record)), record


def kinds(record: MissionRecord) -> list[str]:
    return [e.kind for e in record.events]


def test_a_test_then_the_way_through_its_gate_is_a_confirmed_opening_with_its_width():
    t, record = tracker()
    test = decision()
    t.follow(1.0, plan(False, test), 0, WALL)
    t.follow(2.0, plan(False, test), 0, WALL)  # the same test: told once
    t.follow(3.0, plan(True), 0, WALL)
    assert kinds(record) == ["test", "opening"]
    told = record.events[0]
    assert told.data["viewpoint_m"] == [4.5, 5.0] and told.data["gate_m"] == [5.0, 5.0]
    assert "goal 1" in told.text
    confirmed = record.events[1]
    assert "confirmed" in confirmed.text
    assert abs(confirmed.data["width_m"] - 0.6) < 1e-9  # (5, 4.7) to (5, 5.3)
    assert (t.tests, t.confirmed, t.abandoned) == (1, 1, 0)


def test_another_gate_or_no_test_while_closed_abandons_the_opening():
    t, record = tracker()
    t.follow(1.0, plan(False, decision(5.0)), 0, WALL)
    t.follow(2.0, plan(False, decision(8.0)), 0, WALL)  # elsewhere: the first abandoned
    t.follow(3.0, plan(False, None), 0, WALL)           # nothing left to look at
    assert kinds(record) == ["test", "abandoned", "test", "abandoned"]
    assert "measured width" in record.events[1].text
    assert (t.tests, t.confirmed, t.abandoned) == (2, 0, 2)


def test_a_way_elsewhere_abandons_the_gate_and_a_new_goal_forgets_it():
    t, record = tracker()
    t.follow(1.0, plan(False, decision(5.0)), 0, WALL)
    t.follow(2.0, plan(True, through_y=8.5), 0, WALL)
    assert kinds(record) == ["test", "abandoned"]
    assert "another way" in record.events[1].text
    t.follow(3.0, plan(False, decision(5.0)), 0, WALL)
    t.forget()
    t.follow(4.0, plan(True), 1, WALL)  # reached the goal meanwhile: nothing to tell
    assert kinds(record) == ["test", "abandoned", "test"]
