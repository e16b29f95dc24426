"""The mission manager's per-period steps against stand-in vehicles and planner: when it uploads
the path, when it finds the UGV stalled, and where it leads the UAV."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from vehicles.mavlink import mavlink
from gcs.station.manager import MissionManager
from gcs.station.missionrecords import ManagerConfig, MapSnapshot, MissionStatus
from gcs.station.exchanges import Exchange, VehicleError
from gcs.planner.records import Plan, PlannerSetup, PlanRequest
from gcs.planner.roadmap import point_along, project_onto
from vehicles.scenario import GeoOrigin

SETUP = PlannerSetup((10.0, 10.0), 0.15, 0.5, ((9.0, 9.0),), 0.2)
ORIGIN = GeoOrigin(47.0, 8.0, 400.0)


def _ended(error: VehicleError | None = None) -> Exchange:
    """An exchange that has already ended (a stand-in vehicle answers at once)."""
    exchange = Exchange()
    if error is None:
        exchange.succeed(0.0)
    else:
        exchange.fail(0.0, error)
    return exchange


class FakeVehicle:
    """What the manager reads and calls of a VehicleClient; every exchange ends at once."""

    def __init__(self) -> None:
        self.pos_enu_m: tuple[float, float, float] | None = (1.0, 1.0, 0.0)
        self.pos_time_s: float | None = None  # when pos_enu_m arrived (None: now)
        self.state = SimpleNamespace(mode="HOLD")
        self.missions: list[list] = []
        self.targets: list[tuple[float, float, float]] = []
        self.failures = 0

    def begin_fly_mission(self, items) -> Exchange:
        if self.failures:
            self.failures -= 1
            return _ended(VehicleError("mission upload got no answer"))
        self.missions.append(list(items))
        self.current = 1
        self.state.mission_state = mavlink.MISSION_STATE_ACTIVE
        self.state.mode = "AUTO"
        return _ended()

    def begin_mode(self, name: str) -> Exchange:
        self.state.mode = name
        return _ended()

    def pending(self, kind=None, what=None) -> bool:
        return False

    def cancel(self, reason: str) -> None:
        pass

    def set_position_target_enu(self, x_m: float, y_m: float, z_m: float) -> None:
        self.targets.append((x_m, y_m, z_m))


class ListPlanner:
    """Answers each request with the next of ``paths``, the last one for ever after."""

    def __init__(self, *paths: list[tuple[float, float]]) -> None:
        self.paths = [np.array(p, dtype=float) for p in paths]
        self.requests: list[PlanRequest] = []

    def plan(self, request: PlanRequest) -> Plan:
        self.requests.append(request)
        path = self.paths[min(len(self.requests), len(self.paths)) - 1]
        return Plan(path, (len(path) - 1,), True)


def _manager(planner, uav: FakeVehicle | None = None, **config) -> tuple[MissionManager,
                                                                         FakeVehicle]:
    ugv = FakeVehicle()
    manager = MissionManager(SETUP, planner, ORIGIN, None, ugv, uav,
                             config=ManagerConfig(**config))
    return manager, ugv


def _map(version: int) -> MapSnapshot:
    return MapSnapshot(np.empty((0, 2)), np.empty((0, 2, 2)), version)


def test_a_path_is_uploaded_when_it_changes_and_again_after_a_failed_upload():
    path = [(1.0, 1.0), (5.0, 1.0), (9.0, 9.0)]
    nudged = [(1.0, 1.0), (5.0, 1.05), (9.0, 9.0)]  # within path_change_m of the uploaded one
    other = [(1.0, 1.0), (1.0, 5.0), (9.0, 9.0)]
    planner = ListPlanner(path, nudged, other)
    manager, ugv = _manager(planner)
    manager.tick(0.0, _map(0))
    assert len(ugv.missions) == 1 and ugv.state.mode == "AUTO"
    manager.tick(0.2, _map(0))  # the same plan
    manager.tick(1.2, _map(1))  # a new map: the nudged path, not worth an upload
    manager.tick(1.4, _map(1))
    assert len(planner.requests) == 2 and len(ugv.missions) == 1
    ugv.failures = 1
    manager.tick(2.4, _map(2))  # the other path: its upload fails ...
    assert len(planner.requests) == 3 and len(ugv.missions) == 1
    manager.tick(2.6, _map(2))  # ... is told the next period and tried again
    assert [e.text for e in manager.record.events] == ["ugv: mission upload got no answer"]
    assert len(planner.requests) == 3 and len(ugv.missions) == 2
    manager.tick(2.8, _map(2))
    assert len(ugv.missions) == 2
    assert manager.record.uploads == 2  # counted once the vehicle has taken it


def test_an_unreachable_goal_holds_the_ugv_and_the_next_path_is_uploaded_again():
    path = [(1.0, 1.0), (9.0, 9.0)]

    class Stuck(ListPlanner):
        def plan(self, request: PlanRequest) -> Plan:
            plan = super().plan(request)
            return plan if len(self.requests) != 2 else Plan(plan.path_m[:1], (), False)

    planner = Stuck(path)
    manager, ugv = _manager(planner)
    manager.tick(0.0, _map(0))
    manager.tick(1.0, _map(1))  # unreachable: HOLD
    assert ugv.state.mode == "HOLD" and len(ugv.missions) == 1
    manager.tick(2.0, _map(2))  # the same path as before, uploaded again
    assert ugv.state.mode == "AUTO" and len(ugv.missions) == 2


@pytest.mark.parametrize("offsets, stalled", [
    ([(0.0, 0.0)], True),  # still
    ([(0.0, 0.0), (0.15, 0.0)], True),  # rocking within 0.2 m
    ([(0.0, 0.0), (0.15, 0.15)], False),  # 0.21 m apart, less than 0.2 m along x and y
    ([(0.0, 0.0), (0.0, 0.25)], False),
])
def test_stall_is_moving_less_than_the_stall_distance_in_the_window(offsets, stalled):
    manager, ugv = _manager(ListPlanner([(1.0, 1.0), (9.0, 9.0)]), stall_window_s=10.0)
    t = 0.0
    while manager.running and t < 20.0:
        dx, dy = offsets[round(t / 0.2) % len(offsets)]
        ugv.pos_enu_m = (1.0 + dx, 1.0 + dy, 0.0)
        manager.tick(t, _map(0))
        t += 0.2
    assert (manager.record.status is MissionStatus.FAILED) is stalled
    if stalled:
        assert "stalled" in manager.record.reason and 10.0 <= manager.record.end_s < 10.5


def test_the_uav_is_led_along_the_ugv_path_and_a_ugv_off_it_replans():
    path = [(1.0, 1.0), (5.0, 1.0), (5.0, 5.0), (9.0, 9.0)]
    planner = ListPlanner(path)
    uav = FakeVehicle()
    manager, ugv = _manager(planner, uav, uav_lead_m=2.5)
    for k, xy in enumerate([(1.0, 1.0), (3.0, 1.1), (4.9, 1.2), (5.1, 3.0)]):
        ugv.pos_enu_m = (*xy, 0.0)
        manager.tick(0.5 * k, _map(0))
        p = np.array(path)
        x, y = point_along(p, project_onto(p, xy) + 2.5)
        assert uav.targets[-1] == (x, y, 2.0)
    assert manager.path.path_m.tolist() == [list(v) for v in path]
    assert len(planner.requests) == 1
    ugv.pos_enu_m = (3.0, 1.5, 0.0)  # 0.5 m off the path
    manager.tick(2.5, _map(0))
    assert len(planner.requests) == 2 and planner.requests[-1].ugv_xy_m == (3.0, 1.5)


def test_nothing_happens_before_the_first_position():
    manager, ugv = _manager(ListPlanner([(1.0, 1.0), (9.0, 9.0)]))
    ugv.pos_enu_m = None
    manager.tick(0.0, _map(0))
    assert manager.plan is None and manager.path is None


def test_a_goal_is_timed_where_the_track_crosses_into_its_tolerance():
    goal = SETUP.goals_m[0]
    tol = SETUP.goal_tolerance_m
    manager, ugv = _manager(ListPlanner([(1.0, 1.0), goal]))
    # samples 1 s apart along x towards the goal: 0.5 m outside, then 0.1 m inside its edge
    ugv.pos_enu_m, ugv.pos_time_s = (goal[0] - tol - 0.5, goal[1], 0.0), 10.0
    manager.tick(10.1, _map(0))
    ugv.pos_enu_m, ugv.pos_time_s = (goal[0] - tol + 0.1, goal[1], 0.0), 11.0
    manager.tick(11.1, _map(0))
    (index, t_s), = manager.record.goals_reached
    assert index == 0 and t_s == pytest.approx(10.0 + 0.5 / 0.6)
    event = next(e for e in manager.record.events if e.kind == "goal")
    assert event.data["goal"] == 1
    assert event.data["mission_time_s"] == pytest.approx(t_s)


def test_a_ugv_taken_out_of_auto_is_put_back_and_an_absent_uav_is_not_led():
    uav = FakeVehicle()
    manager, ugv = _manager(ListPlanner([(1.0, 1.0), (9.0, 9.0)]), uav)
    manager.tick(0.0, _map(0))
    assert ugv.state.mode == "AUTO" and len(uav.targets) == 1
    ugv.state.mode = "HOLD"  # its GCS failsafe, say
    manager.uav_available = False
    manager.tick(1.0, _map(0))
    assert ugv.state.mode == "AUTO" and len(ugv.missions) == 1
    assert manager.record.events[-1].text == "ugv: in HOLD, back to AUTO"
    assert len(uav.targets) == 1


def test_a_resumed_mission_uploads_again_and_a_late_one_expires_untouched():
    manager, ugv = _manager(ListPlanner([(1.0, 1.0), (9.0, 9.0)]))
    manager.time_limit_s = 30.0
    manager.tick(0.0, _map(0))
    manager.resume(5.0, "ugv link back")
    manager.tick(5.2, _map(0))
    assert len(ugv.missions) == 2 and manager.record.events[-1].kind != "end"
    manager.expire_if_late(20.0)
    assert manager.running
    manager.expire_if_late(31.0)
    assert not manager.running and "time limit 30 s passed" in manager.record.reason
    assert manager.record.events[-1].data["status"] == "failed"


def test_a_mission_complete_short_of_the_goal_is_replanned_once_a_period():
    planner = ListPlanner([(1.0, 1.0), (5.0, 5.0)])
    manager, ugv = _manager(planner)
    manager.tick(0.0, _map(0))
    ugv.state.mission_state = mavlink.MISSION_STATE_COMPLETE  # it stopped at (5, 5)
    ugv.pos_enu_m = (5.0, 5.0, 0.0)
    manager.tick(0.5, _map(0))  # within the replan period of the first plan
    assert len(planner.requests) == 1
    manager.tick(1.2, _map(0))
    assert len(planner.requests) == 2 and len(ugv.missions) == 2  # uploaded again, restarted
    assert any(e.text == "ugv: mission complete short of goal 1; replanning"
               for e in manager.record.events)
    assert ugv.current == 1 and ugv.state.mission_state == mavlink.MISSION_STATE_ACTIVE
    manager.tick(1.4, _map(0))
    manager.tick(2.4, _map(0))
    assert len(planner.requests) == 2


def test_the_mission_holds_the_next_waypoints_and_the_next_go_up_as_the_first_is_reached():
    path = [(1.0, 1.0), (2.0, 1.0), (3.0, 1.0), (4.0, 1.0), (5.0, 1.0), (9.0, 9.0)]
    on = [(2.0, 1.0), (3.0, 1.0), (4.0, 1.0), (5.0, 1.0), (9.0, 9.0)]  # from the first corner
    planner = ListPlanner(path, on)
    manager, ugv = _manager(planner, upload_waypoints=3)
    manager.tick(0.0, _map(0))
    assert len(ugv.missions[0]) == 3  # (2, 1), (3, 1), (4, 1) of the path's five
    manager.tick(0.2, _map(0))
    assert len(planner.requests) == 1  # nothing reached yet: no replan
    ugv.state.mission_seq = 2  # item 1 reached
    ugv.pos_enu_m = (2.0, 1.0, 0.0)
    manager.tick(0.4, _map(0))
    assert len(planner.requests) == 2 and len(ugv.missions) == 2
    first, second = ugv.missions
    assert len(second) == 3 and second[0] == first[1] and second[1] == first[2]  # (3, 1) on


def _wall_map(version: int, opening_m: float = 0.0) -> MapSnapshot:
    """Features every 0.05 m along x = 5 across the arena, but for an opening about y = 5."""
    y = np.linspace(0.0, 10.0, 201)
    y = y[np.abs(y - 5.0) >= opening_m / 2] if opening_m else y
    pts = np.column_stack([np.full(len(y), 5.0), y])
    return MapSnapshot(pts, np.tile(np.eye(2) * 0.05 ** 2, (len(pts), 1, 1)), version)


@pytest.mark.parametrize("opening_m, ends", [(0.0, True), (0.6, False)])
def test_a_goal_no_way_reaches_ends_the_mission_in_the_replan_that_sees_it(opening_m, ends):
    path = [(1.0, 1.0), (9.0, 9.0)]

    class Blocked(ListPlanner):  # no path once the wall is on the map
        def plan(self, request: PlanRequest) -> Plan:
            plan = super().plan(request)
            return plan if not len(request.map_points_m) else Plan(plan.path_m[:1], (), False)

    manager, ugv = _manager(Blocked(path))
    manager.tick(0.0, _map(0))
    assert manager.record.status is MissionStatus.RUNNING
    manager.tick(1.0, _wall_map(1, opening_m))  # the replan on the map with the wall
    if ends:
        assert manager.record.status is MissionStatus.FAILED and ugv.state.mode == "HOLD"
        assert manager.record.reason.startswith("goal 1 unreachable")
        assert [e.kind for e in manager.record.events][-1] == "end"
    else:  # an opening the rover fits through: it waits (and looks) on the blocked plan
        assert manager.record.status is MissionStatus.RUNNING and ugv.state.mode == "HOLD"


def test_waypoints_the_ugv_already_stands_on_are_not_uploaded():
    # a test's short approach: the first two waypoints within the autopilot's WP_RADIUS of the
    # UGV would complete the mission at once, and the same path replanned would for ever
    from gcs.station.missionitems import waypoints_from_enu
    path = [(1.0, 1.0), (1.05, 1.02), (1.02, 1.08), (1.3, 1.4), (9.0, 9.0)]
    manager, ugv = _manager(ListPlanner(path))
    manager.tick(0.0, _map(0))
    assert ugv.missions == [waypoints_from_enu(ORIGIN, np.array(path[3:5]), 0.0)]


def test_the_uav_is_led_on_to_path_it_has_not_seen():
    path = [(1.0, 1.0), (9.0, 1.0)]
    uav = FakeVehicle()
    ugv = FakeVehicle()
    manager = MissionManager(SETUP, ListPlanner(path), ORIGIN, None, ugv, uav,
                             config=ManagerConfig(uav_lead_m=2.0, uav_scout_m=6.0,
                                                  uav_seen_fraction=1.0),
                             uav_sensor_range_m=1.0)
    for k, x_uav in enumerate(np.arange(1.0, 3.01, 0.5)):
        uav.pos_enu_m = (x_uav, 1.0, 2.0)
        manager.tick(0.5 * k, _map(0))
    x, y, _ = uav.targets[-1]
    assert 3.9 < x < 4.5 and y == pytest.approx(1.0)  # just past what it has seen
    for k, x_uav in enumerate(np.arange(3.5, 7.01, 0.5), start=5):
        uav.pos_enu_m = (x_uav, 1.0, 2.0)
        manager.tick(0.5 * (k + 1), _map(0))
    # it has seen the path 6 m ahead of the UGV: led uav_lead_m ahead again
    assert uav.targets[-1] == pytest.approx((3.0, 1.0, 2.0))


def test_no_decision_is_taken_on_a_stale_position():
    path = [(1.0, 1.0), (9.0, 1.0)]
    uav, ugv = FakeVehicle(), FakeVehicle()
    planner = ListPlanner(path, path)
    manager = MissionManager(SETUP, planner, ORIGIN, None, ugv, uav,
                             config=ManagerConfig(stale_telemetry_s=2.0))
    ugv.pos_time_s = uav.pos_time_s = 0.0
    manager.tick(0.0, _map(0))
    assert len(planner.requests) == 1 and len(uav.targets) == 1
    # 2.5 s without a position of either: no replan on the new map, the UAV not led
    ugv.pos_enu_m = (3.0, 1.5, 0.0)  # as last heard, 0.5 m off the path
    manager.tick(2.5, _map(1))
    assert len(planner.requests) == 1 and len(uav.targets) == 1
    assert [e.text for e in manager.record.events][-1] == \
        "ugv: position stale; the mission waits"
    ugv.pos_time_s = uav.pos_time_s = 2.6  # fresh again: the mission goes on from there
    manager.tick(2.8, _map(1))
    assert len(planner.requests) == 2 and planner.requests[-1].ugv_xy_m == (3.0, 1.5)
    assert len(uav.targets) == 2
    assert [e.text for e in manager.record.events][-1] == \
        "ugv: position fresh again; the mission goes on"


class Told:
    """A recorder that only hears what it is told, in order: it has no record for a part to
    write into (its slots take nothing else)."""

    __slots__ = ("told",)

    def __init__(self) -> None:
        self.told: list[tuple] = []

    def event(self, t_s: float, kind: str, text: str, **data: object) -> None:
        self.told.append(("event", kind))

    def goals_taken_over(self, reached) -> None:
        self.told.append(("goals_taken_over", tuple(reached)))

    def goal_reached(self, goal: int, mission_time_s: float) -> None:
        self.told.append(("goal_reached", goal, mission_time_s))

    def stalled(self, at_m: tuple[float, float]) -> None:
        self.told.append(("stalled", at_m))

    def path_uploaded(self) -> None:
        self.told.append(("path_uploaded",))


def test_the_parts_tell_the_recorder_what_happened_and_never_write_the_record():
    from gcs.station.goals import GoalTracker
    from gcs.station.missionrecords import MissionRecord, MissionRecorder
    from gcs.station.ugvdriver import UgvDriver
    from gcs.station.watchedrequests import WatchedRequests

    # the goals: a goal reached (then its event), the stall, the goals of a mission taken over
    told = Told()
    goals = GoalTracker(SETUP, ManagerConfig(stall_window_s=2.0), told)
    goals.start_s = 1.0
    assert goals.mark(3.0, SETUP.goals_m[0], None)
    assert told.told == [("goal_reached", 0, 2.0), ("event", "goal")]
    goals = GoalTracker(SETUP, ManagerConfig(stall_window_s=2.0), told)
    reason = None
    for k in range(20):
        reason = reason or goals.end_reason(0.2 * k, (1.0, 1.0), 600.0)
    assert reason.startswith("stalled before goal 1") and told.told[-1] == ("stalled", (1.0, 1.0))
    goals.take_over(5.0, 1.0, ((0, 4.0),))
    assert told.told[-2:] == [("goals_taken_over", ((0, 4.0),)), ("event", "resume")]
    # the UGV's driver: an upload counted once the UGV has taken it
    told, ugv = Told(), FakeVehicle()
    driver = UgvDriver(ugv, ORIGIN, ManagerConfig(), WatchedRequests(told), told)
    plan = Plan(np.array([(1.0, 1.0), (9.0, 9.0)]), (1,), True)
    driver.drive(0.0, plan)
    assert told.told == [] and len(ugv.missions) == 1
    driver.drive(0.2, plan)
    assert told.told == [("path_uploaded",)]

    # the recorder is the record's one writer, and hands out no way to write it
    record = MissionRecord()
    recorder = MissionRecorder(record)
    assert not hasattr(recorder, "record")
    with pytest.raises(AttributeError):
        recorder.record = record
    recorder.goal_reached(0, 12.5)
    recorder.path_uploaded()
    assert record.goals_reached == [(0, 12.5)] and record.uploads == 1
    # a manager's parts hold its recorder (or a part of theirs), never its record
    manager, _ = _manager(ListPlanner([(1.0, 1.0), (9.0, 9.0)]), FakeVehicle())
    parts = (manager.goals, manager.driver, manager.openings, manager.search, manager.targets,
             manager.positions, manager.requests)
    assert all(value is not manager.record for part in parts for value in vars(part).values())
    assert manager.goals.recorder is manager.recorder and \
        manager.targets.recorder is manager.recorder
