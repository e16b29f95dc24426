"""The mission manager: what the ground station does with the planner and the two vehicles.

It talks to the vehicles only through :class:`~gcs.station.mavclient.VehicleClient` (MAVLink), and is
handed the fused map; the same object runs in the deterministic harness and in ``coopnav gcs``.
It never waits: every request to a vehicle is an exchange (:mod:`gcs.station.exchanges`) submitted to
its client and looked at again on later periods, a failed one an event. :meth:`start` submits
the start (UGV HOLD and armed, UAV taken off) and the mission starts on the period that finds
it done. One ``tick`` is a recipe of named steps:

1. follow the UGV's telemetry and mark the goals it reaches (within the goal tolerance);
2. end the mission when every goal is reached, the time limit passes, or the UGV has stalled;
3. replan when the fused map changed, the UGV left its path, reached a goal, or reports its
   mission complete (MISSION_CURRENT) short of the next goal;
4. drive the UGV: upload the path as a mission (re-uploaded when it changes) and fly it in AUTO,
   or, for a planner that steers by velocity, GUIDED velocity targets;
5. lead the UAV: a GUIDED position target ``uav_lead_m`` ahead of the UGV along its path (or
   on to the first point of it the UAV has not seen, :mod:`gcs.station.scout`), which the
   copter's position controller (the paper's proportional controller) flies at its own speed,
   so its coarse measurements arrive first.

This module owns the manager's value types (config, map snapshot, status, record, events),
the :class:`MissionRecorder` through which its parts write the record and tell their events,
and the manager itself: the start, the period's recipe, replanning, leading the UAV, and the
end. Its parts are kept beside it: the goals and the end's verdict in :mod:`gcs.station.goals`
(:class:`~gcs.station.goals.GoalTracker`), the UGV's mission horizon and modes in
:mod:`gcs.station.ugvdriver` (:class:`~gcs.station.ugvdriver.UgvDriver`), and the requests
whose failures become events in :mod:`gcs.station.watchedrequests`.
"""

from __future__ import annotations

import enum
import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from gcs.station.exchanges import Exchange
from gcs.station.goals import GoalTracker
from gcs.station.mavclient import ClientGroup, VehicleClient
from gcs.station.openings import OpeningTracker
from gcs.station.pursuit import TargetBook, TrackSnapshot
from gcs.station.scout import Coverage, Sweep, lawnmower, lead_point
from gcs.station.ugvdriver import UgvDriver
from gcs.station.watchedrequests import WatchedRequests
from gcs.planner.planners import Plan, Planner, PlannerSetup, PlanRequest
from gcs.planner.reach import goal_reachable
from gcs.planner.roadmap import Polyline
from vehicles.mavlink import mavlink
from vehicles.scenario import GeoOrigin

log = logging.getLogger(__name__)


class MissionStatus(enum.Enum):
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"


class SearchMode(enum.Enum):
    """How the team looks for targets: ``team`` (the UAV searches what is not covered and
    hands each target to the UGV, which the planner sends to the tracks worth pursuing) or
    ``lawnmower`` (the baseline: each vehicle sweeps a fixed pattern, the UGV once every goal
    is reached; no pursuit)."""

    TEAM = "team"
    LAWNMOWER = "lawnmower"


class MissionError(Exception):
    """The mission cannot start or go on (wrong vehicle type, a command refused)."""


@dataclass(frozen=True)
class ManagerConfig:
    #: replan on a changed map at most this often (simulated seconds)
    replan_period_s: float = 1.0
    #: the UGV this far off its path triggers a replan
    deviation_m: float = 0.3
    #: a new path is uploaded only when it leaves the uploaded one by more than this
    path_change_m: float = 0.1
    uav_lead_m: float = 2.0
    #: the UAV is led on to the first point of the path up to this far ahead of the UGV that
    #: its sensor has not covered (:mod:`gcs.station.scout`; 0: never beyond ``uav_lead_m``)
    uav_scout_m: float = 6.0
    #: the ground within this fraction of the UAV's sensor range counts as covered
    uav_seen_fraction: float = 0.6
    uav_target_period_s: float = 0.5
    search: SearchMode = SearchMode.TEAM
    #: the lawnmower's lanes apart (each vehicle's: this share of its sensor's range, twice)
    #: and how near a sweep point counts as reached
    sweep_share: float = 0.6
    sweep_reach_m: float = 0.3
    #: the UGV's mission holds the path's next ``upload_waypoints`` waypoints (0: all of
    #: them), so that an upload, a round trip of the mission protocol per item, is short; the
    #: next ones go up as it reaches the first
    upload_waypoints: int = 2
    #: the UGV's autopilot counts a waypoint reached within this (the SITL rover's WP_RADIUS):
    #: the leading waypoints of a path the UGV is already this close to are not uploaded
    waypoint_reached_m: float = 0.1
    #: the UGV is stalled when it moved less than ``stall_distance_m`` in ``stall_window_s``
    stall_window_s: float = 30.0
    stall_distance_m: float = 0.2


@dataclass(frozen=True, eq=False)
class MapSnapshot:
    """The fused map as the planner sees it: feature positions (N, 2), covariances (N, 2, 2),
    and a version that changes whenever the map does."""

    points_m: np.ndarray
    covariances_m2: np.ndarray
    version: int

    @classmethod
    def empty(cls) -> "MapSnapshot":
        return cls(np.empty((0, 2)), np.empty((0, 2, 2)), 0)


@dataclass(frozen=True)
class MissionEvent:
    """One thing that happened, at simulated time ``t_s``: its kind (start, goal, end,
    unreachable, vehicle, ...), a line of text, and what it is about (``data``, by kind)."""

    t_s: float
    kind: str
    text: str
    data: dict = field(default_factory=dict)


@dataclass
class MissionRecord:
    """What happened: the goals reached with their times, why it ended, the planning
    latencies (wall milliseconds), and the plans' roadmap sizes."""

    goals_reached: list[tuple[int, float]] = field(default_factory=list)
    status: MissionStatus = MissionStatus.RUNNING
    reason: str = ""
    end_s: float | None = None
    #: the first plan (which builds the roadmap) and every replan after it, wall milliseconds
    first_plan_ms: float | None = None
    replan_ms: list[float] = field(default_factory=list)
    roadmap_nodes: int = 0
    roadmap_edges: int = 0
    uploads: int = 0
    stalled_at_m: tuple[float, float] | None = None
    events: list[MissionEvent] = field(default_factory=list)

    @property
    def completion_time_s(self) -> float | None:
        if self.status is not MissionStatus.SUCCEEDED or not self.goals_reached:
            return None
        return self.goals_reached[-1][1]


class MissionRecorder:
    """The record of one mission as it is written: each event appended, and logged, as it
    happens; the manager's parts write to the record and tell their events through it."""

    def __init__(self, record: MissionRecord) -> None:
        self.record = record

    def event(self, t_s: float, kind: str, text: str, **data: object) -> None:
        self.record.events.append(MissionEvent(t_s, kind, text, data))
        log.info("%7.1f s  %s", t_s, text)


class MissionManager:
    """Runs one mission of ``setup`` with ``planner`` on the UGV (and the UAV, if given)."""

    def __init__(self, setup: PlannerSetup, planner: Planner, origin: GeoOrigin,
                 group: ClientGroup, ugv: VehicleClient, uav: VehicleClient | None = None,
                 uav_altitude_m: float = 2.0, time_limit_s: float = math.inf,
                 config: ManagerConfig | None = None,
                 uav_sensor_range_m: float | None = None, ugv_name: str = "ugv") -> None:
        self.setup = setup
        self.planner = planner
        self.origin = origin
        self.group = group
        self.ugv = ugv
        self.uav = uav
        self.uav_altitude_m = uav_altitude_m
        self.time_limit_s = time_limit_s
        self.config = config or ManagerConfig()
        self.record = MissionRecord()
        #: how the manager and its parts write the record: events appended and logged
        self.recorder = MissionRecorder(self.record)
        self.plan: Plan | None = None
        #: the plan whose path ``_path`` is
        self._path_of: Plan | None = None
        self._path: Polyline | None = None
        self._map_version = -1
        self._last_replan_s = -math.inf
        self._replan_now = True
        self._last_uav_s = -math.inf
        #: False while the UAV cannot be reached (its link lost): it is not led meanwhile
        self.uav_available = True
        #: the ground the UAV's sensor has covered (None: its range not given, no scouting)
        self.uav_coverage = None if uav is None or not uav_sensor_range_m else Coverage(
            setup.size_m, self.config.uav_seen_fraction * uav_sensor_range_m)
        #: the start's exchanges until the mission has started (None after)
        self._starting: list[Exchange] | None = None
        #: the end's mode changes (UGV HOLD, UAV RTL), once the mission has ended
        self.end_exchanges: list[tuple[str, Exchange]] = []
        #: the exchanges whose failures are told as events, and the guided targets
        self.requests = WatchedRequests(self.recorder)
        #: the goals reached, the mission's start time, and the end's verdict
        self.goals = GoalTracker(setup, self.config, self.recorder)
        #: the UGV's mission (the plan's next waypoints) and modes
        self.driver = UgvDriver(ugv, origin, self.config, self.requests, self.recorder)
        #: the openings the planner's test decisions send the UGV to confirm
        self.openings = OpeningTracker(setup, self.recorder)
        #: the targets' tracks, and those the UGV has measured
        reach = (setup.sensor.range_m if setup.sensor is not None else 1.0) + \
            (setup.target_motion.radius_m if setup.target_motion is not None else 0.0)
        self.targets = TargetBook(setup.n_targets, ugv_name, self.recorder, reach,
                                  motion=setup.target_motion)
        #: the lawnmower's fixed patterns, the UGV's and the UAV's (None: not sweeping)
        self.ugv_sweep = self.uav_sweep = None
        #: the ground the UGV's own sensor has covered, where it searches once its goals are
        #: reached when it has no UAV to search for it (None: not searching)
        self.ugv_coverage = None
        if uav is None and setup.n_targets and setup.sensor is not None and \
                self.config.search is SearchMode.TEAM:
            self.ugv_coverage = Coverage(setup.size_m,
                                         self.config.uav_seen_fraction * setup.sensor.range_m)
        if self.config.search is SearchMode.LAWNMOWER and setup.n_targets:
            share = self.config.sweep_share
            if setup.sensor is not None:
                self.ugv_sweep = Sweep(lawnmower(setup.size_m, 2 * share * setup.sensor.range_m,
                                                 setup.radius_m + 0.3))
            if uav is not None and uav_sensor_range_m:
                self.uav_sweep = Sweep(lawnmower(setup.size_m, 2 * share * uav_sensor_range_m,
                                                 share * uav_sensor_range_m))
        self._tracks_replanned = 0  # the tracks' version the last plan had

    @property
    def next_goal(self) -> int:
        """The goal the UGV makes for (an index of ``setup.goals_m``)."""
        return self.goals.next_goal

    # -- start ---------------------------------------------------------------------------------
    def start(self) -> None:
        """Check the vehicle types; submit the UGV's HOLD and arming and the UAV's take-off to
        its altitude. The mission starts on the first :meth:`tick` that finds them done."""
        self._expect_type(self.ugv, mavlink.MAV_TYPE_GROUND_ROVER, "ugv")
        if self.uav is not None:
            self._expect_type(self.uav, mavlink.MAV_TYPE_QUADROTOR, "uav")
        self._starting = [self.ugv.begin_mode("HOLD"), self.ugv.begin_arm()]
        if self.uav is not None:
            self._starting.append(self.uav.begin_take_off(self.uav_altitude_m))

    @property
    def starting(self) -> bool:
        """Whether the start's exchanges are still under way."""
        return self._starting is not None

    def _started(self, t_s: float) -> bool:
        """Whether the mission has started (at ``t_s`` when the start has just ended)."""
        if self._starting is None:
            return True
        for exchange in self._starting:
            if exchange.error is not None:
                raise MissionError(f"mission start: {exchange.error}")
        if not all(e.ok for e in self._starting):
            return False
        self._starting = None
        self.goals.start_s = t_s
        self.recorder.event(t_s, "start", "mission started")
        return True

    @staticmethod
    def _expect_type(client: VehicleClient, mav_type: int, role: str) -> None:
        got = client.state.mav_type
        if got != mav_type:
            want = mavlink.enums["MAV_TYPE"][mav_type].name
            have = mavlink.enums["MAV_TYPE"][got].name if got in mavlink.enums["MAV_TYPE"] \
                else str(got)
            raise MissionError(f"{role}: vehicle {client.sysid} is {have}, expected {want}")

    def note(self, t_s: float, kind: str, text: str, **data: object) -> None:
        """Add an event of the ground station's own (a link lost or back, a landing)."""
        self.recorder.event(t_s, kind, text, **data)

    def abort(self, t_s: float, reason: str) -> None:
        """End the mission now as failed (UGV HOLD, UAV RTL)."""
        if self.running:
            self._finish(t_s, MissionStatus.FAILED, reason)

    def expire_if_late(self, t_s: float) -> None:
        """End the mission as failed once the time limit has passed, even while it is not
        ticked (the UGV out of reach)."""
        if self.running:
            late = self.goals.time_limit_passed(t_s, self.time_limit_s)
            if late is not None:
                self._finish(t_s, MissionStatus.FAILED, late)

    def resume(self, t_s: float, reason: str) -> None:
        """Take the mission up again after the UGV was out of reach (its link lost, its own
        failsafe holding it): replan, upload the path again and put it back in AUTO; the
        stall watch starts afresh."""
        self.driver.forget()
        self._replan_now = True
        self.goals.forget_track()
        self.recorder.event(t_s, "resume", f"mission resumed: {reason}")

    # -- the loop ------------------------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self.record.status is MissionStatus.RUNNING

    @property
    def path(self) -> Polyline | None:
        """The current plan's path as a :class:`~gcs.planner.roadmap.Polyline`, set out once per plan:
        the UGV and the UAV are measured along it every period, and it changes only on replans.
        """
        plan = self.plan
        if plan is None:
            return None
        if plan is not self._path_of:
            self._path, self._path_of = Polyline(plan.path_m), plan
        return self._path

    def tick(self, t_s: float, snapshot: MapSnapshot,
             tracks: TrackSnapshot | None = None) -> None:
        """One control period of the mission (see the module docstring)."""
        if not self._started(t_s):
            return
        self.requests.report_failures(t_s)
        ugv_xy = self._ugv_xy()
        if ugv_xy is None:
            return
        if self.goals.mark(t_s, ugv_xy, self.ugv.pos_time_s):
            self._replan_now = True  # the next leg starts now
            self.openings.forget()
        if tracks is not None:
            self.targets.follow(t_s, tracks, ugv_xy)
        if self.ugv_coverage is not None:
            self.ugv_coverage.see(ugv_xy)
        reason = self.goals.end_reason(t_s, ugv_xy, self.time_limit_s, self.targets.done,
                                       waiting=self._waiting())
        if reason is not None:
            self._finish(t_s, MissionStatus.SUCCEEDED if self.goals.all_reached and
                         self.targets.done else MissionStatus.FAILED, reason)
            return
        if self._needs_replan(t_s, ugv_xy, snapshot):
            unreachable = self._replan(t_s, ugv_xy, snapshot)
            if unreachable is not None:
                self._finish(t_s, MissionStatus.FAILED, unreachable)
                return
        self.driver.drive(t_s, self.plan)
        self._lead_uav(t_s, ugv_xy)

    def _ugv_xy(self) -> tuple[float, float] | None:
        p = self.ugv.pos_enu_m
        return None if p is None else (p[0], p[1])

    # -- replanning ----------------------------------------------------------------------------
    def _needs_replan(self, t_s: float, ugv_xy: tuple[float, float],
                      snapshot: MapSnapshot) -> bool:
        if self.plan is None or self._replan_now:
            return True
        if self.plan.velocity_enu_mps is not None:
            return True  # a velocity planner steers every period
        if snapshot.version != self._map_version and \
                t_s - self._last_replan_s >= self.config.replan_period_s:
            return True
        if self._tracks_moved() and t_s - self._last_replan_s >= self.config.replan_period_s:
            return True
        if self.driver.finished_short(t_s, self._last_replan_s, self.next_goal) or \
                self.driver.horizon_passed():
            return True
        path = self.path
        off = math.dist(path.point_at(path.project(ugv_xy)), ugv_xy)
        return off > self.config.deviation_m

    def _replan(self, t_s: float, ugv_xy: tuple[float, float], snapshot: MapSnapshot
                ) -> str | None:
        """Plan again on ``snapshot``; returns why the mission has to end when the next goal
        is out of reach on even the optimistic map (:mod:`gcs.planner.reach`), else None."""
        sweep = self.ugv_sweep
        if sweep is not None and self.goals.all_reached:
            sweep.follow(ugv_xy, self.config.sweep_reach_m)
        request = PlanRequest(ugv_xy, self.next_goal, snapshot.points_m,
                              snapshot.covariances_m2,
                              self.targets.estimates(t_s) if sweep is None else (),
                              self._search_point(ugv_xy))
        self._tracks_replanned = self.targets.snapshot.version
        t0 = time.perf_counter()
        plan = self.planner.plan(request)
        elapsed_ms = (time.perf_counter() - t0) * 1000.0
        if self.record.first_plan_ms is None:
            self.record.first_plan_ms = elapsed_ms
        else:
            self.record.replan_ms.append(elapsed_ms)
        self.record.roadmap_nodes = max(self.record.roadmap_nodes, plan.roadmap_nodes)
        self.record.roadmap_edges = max(self.record.roadmap_edges, plan.roadmap_edges)
        if not plan.reachable and (self.plan is None or self.plan.reachable):
            self.recorder.event(t_s, "unreachable",
                                f"goal {self.next_goal + 1} unreachable on the map")
        if plan.pursuit is not None and (self.plan is None or self.plan.pursuit != plan.pursuit):
            self.recorder.event(t_s, "pursuit", f"ugv: pursuing target track {plan.pursuit}",
                                track=plan.pursuit)
        self.openings.follow(t_s, plan, self.next_goal, snapshot.points_m)
        self.plan = plan
        self._map_version = snapshot.version
        self._last_replan_s = t_s
        self._replan_now = False
        if request.sweep_xy_m is not None and not plan.reachable:
            # a search point the UGV cannot reach: on to the next
            if sweep is not None:
                sweep.skip()
            if self.ugv_coverage is not None:
                self.ugv_coverage.see(request.sweep_xy_m)
            self._replan_now = True
        if plan.reachable or self.goals.all_reached or goal_reachable(self.setup, request):
            return None
        return (f"goal {self.next_goal + 1} unreachable: the map closes every way to it, even "
                f"with each obstacle inflated by the rover's radius alone")

    def _search_point(self, ugv_xy: tuple[float, float]) -> tuple[float, float] | None:
        """Where the UGV searches once every goal is reached: the lawnmower's next point, or,
        alone, the nearest ground its own sensor has not covered (None: no search)."""
        if not self.goals.all_reached:
            return None
        if self.ugv_sweep is not None:
            return self.ugv_sweep.current
        if self.ugv_coverage is not None and not self.targets.all_found:
            return self.ugv_coverage.nearest_uncovered(ugv_xy)
        return None

    def _tracks_moved(self) -> bool:
        """Whether tracks came since the last plan while one is pursued or still to be
        measured by the UGV (the pursuit follows the target)."""
        book = self.targets
        if book.snapshot.version == self._tracks_replanned:
            return False
        return (self.plan is not None and self.plan.pursuit is not None) or \
            any(t.track_id not in book.measured for t in book.snapshot.tracks)

    def _waiting(self) -> bool:
        """Whether the UGV holds on purpose: every goal reached, targets still to be
        measured and none to pursue or search for (the UAV searches meanwhile); no stall
        then."""
        return self.goals.all_reached and not self.targets.done and \
            (self.plan is None or (self.plan.pursuit is None and len(self.plan.path_m) < 2))

    # -- leading the UAV ----------------------------------------------------------------------
    def _lead_uav(self, t_s: float, ugv_xy: tuple[float, float]) -> None:
        if self.uav is None or self.plan is None or not self.uav_available or \
                t_s - self._last_uav_s < self.config.uav_target_period_s:
            return
        position = self.uav.pos_enu_m
        if self.uav_coverage is not None and position is not None:
            self.uav_coverage.see((position[0], position[1]))
        x, y = self._uav_point(t_s, ugv_xy, position)
        self.requests.ensure_mode("uav", self.uav, "GUIDED")
        self.requests.send("uav", t_s,
                           lambda: self.uav.set_position_target_enu(x, y, self.uav_altitude_m))
        self._last_uav_s = t_s

    def _uav_point(self, t_s: float, ugv_xy: tuple[float, float],
                   uav_enu_m: tuple[float, float, float] | None) -> tuple[float, float]:
        """Where the UAV goes: ahead of the UGV on its path, on to unseen ground of it
        (:func:`~gcs.station.scout.lead_point`); with targets to find, over the target the UGV
        pursues (the hand-off: its track kept fresh until the UGV has measured it), else, while
        the team knows fewer targets than it has to find and the path ahead is seen, to the
        nearest ground not yet covered (the search)."""
        path, coverage, config = self.path, self.uav_coverage, self.config
        if self.uav_sweep is not None and uav_enu_m is not None:
            self.uav_sweep.follow((uav_enu_m[0], uav_enu_m[1]), config.sweep_reach_m)
            return self.uav_sweep.current
        if self.targets.done or coverage is None or uav_enu_m is None:
            return lead_point(path, ugv_xy, coverage, config.uav_lead_m, config.uav_scout_m)
        pursued = self.plan.pursuit if self.plan is not None else None
        if pursued is not None:
            over = self.targets.position_of(pursued, t_s)
            if over is not None:
                return over
        lead = lead_point(path, ugv_xy, coverage, config.uav_lead_m, config.uav_scout_m)
        if not coverage.is_covered(np.array([lead]))[0] or self.targets.all_found:
            return lead  # the UGV's way ahead is unseen: scouting it comes first
        search = coverage.nearest_uncovered((uav_enu_m[0], uav_enu_m[1]))
        return lead if search is None else search

    # -- the end -------------------------------------------------------------------------------
    def _finish(self, t_s: float, status: MissionStatus, reason: str) -> None:
        record = self.record
        record.status = status
        record.reason = reason
        record.end_s = t_s - self.goals.start_s
        self.recorder.event(t_s, "end", reason, status=status.value,
                            goals_reached=len(record.goals_reached), goals=len(self.setup.goals_m),
                            completion_time_s=record.completion_time_s,
                            stalled_at_m=list(record.stalled_at_m) if record.stalled_at_m
                            else None)
        # each vehicle on its own: a rover out of reach must not keep the copter in the air;
        # what was still to be sent to them is dropped for it
        self.requests.report_failures(t_s)
        for role, client, mode in (("ugv", self.ugv, "HOLD"), ("uav", self.uav, "RTL")):
            if client is None:
                continue
            client.cancel("the mission ended")
            self.end_exchanges.append((role, client.begin_mode(mode)))

    def end_settled(self, t_s: float) -> bool:
        """Whether the end's mode changes have ended; each failed one is told as an event."""
        if any(not e.finished for _, e in self.end_exchanges):
            return False
        for role, exchange in self.end_exchanges:
            if exchange.error is not None:
                self.recorder.event(t_s, "vehicle", f"{role}: {exchange.error}")
        self.end_exchanges = []
        return True
