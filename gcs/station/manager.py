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

This module owns the manager itself: the start, the period's recipe, replanning, leading the
UAV, and the end. It is the root of its group: it imports its parts and no part imports it.
Their shared records (config, map and track snapshots, status, events, the record) and the
:class:`~gcs.station.missionrecords.MissionRecorder`, the record's one writer, are in
:mod:`gcs.station.missionrecords`, below them all; the manager and its parts tell the recorder
what happened, and the manager reads the record. The parts are kept beside it, each handed the
recorder's port of what it tells (and the config), never the manager: the goals and the end's
verdict in :mod:`gcs.station.goals` (:class:`~gcs.station.goals.GoalTracker`), the UGV's
mission horizon and modes in :mod:`gcs.station.ugvdriver`
(:class:`~gcs.station.ugvdriver.UgvDriver`), the requests whose failures become events in
:mod:`gcs.station.watchedrequests`, the openings under test in :mod:`gcs.station.openings`,
the freshness of the vehicles' positions in :mod:`gcs.station.freshness`, and the targets
(their tracks, the search for them and the copter's hand-off) in :mod:`gcs.station.pursuit`.
"""

from __future__ import annotations

import math
import time

from gcs.station.exchanges import Exchange
from gcs.station.freshness import PositionWatch
from gcs.station.goals import GoalTracker
from gcs.station.mavclient import ClientGroup, VehicleClient
from gcs.station.missionrecords import (ManagerConfig, MapSnapshot, MissionRecord,
                                        MissionRecorder, MissionStatus, TrackSnapshot)
from gcs.station.openings import OpeningTracker
from gcs.station.pursuit import TargetSearch
from gcs.station.recovery import Recovered
from gcs.station.scout import Coverage
from gcs.station.start import MissionStart
from gcs.station.ugvdriver import UgvDriver
from gcs.station.watchedrequests import WatchedRequests
from gcs.planner.planners import Planner
from gcs.planner.records import Plan, PlannerSetup, PlanRequest
from gcs.planner.reach import goal_reachable
from gcs.planner.roadmap import Polyline
from vehicles.scenario import GeoOrigin

__all__ = ["MissionManager"]


class MissionManager:
    """Runs one mission of ``setup`` with ``planner`` on the UGV (and the UAV, if given)."""

    def __init__(self, setup: PlannerSetup, planner: Planner, origin: GeoOrigin,
                 group: ClientGroup, ugv: VehicleClient, uav: VehicleClient | None = None,
                 uav_altitude_m: float = 2.0, time_limit_s: float = math.inf,
                 config: ManagerConfig | None = None,
                 uav_sensor_range_m: float | None = None, ugv_name: str = "ugv") -> None:
        self.setup, self.planner, self.origin, self.group = setup, planner, origin, group
        self.ugv, self.uav, self.uav_altitude_m = ugv, uav, uav_altitude_m
        self.time_limit_s = time_limit_s
        self.config = config or ManagerConfig()
        #: what happened, read here and by the station; written only by ``recorder``
        self.record = MissionRecord()
        #: what the manager and its parts tell what happened: it writes the record
        self.recorder = MissionRecorder(self.record)
        #: whether the vehicles' positions are fresh enough to act on
        self.positions = PositionWatch(self.config.stale_telemetry_s, self.recorder)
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
        #: the start's exchanges until the mission has started
        self.starter = MissionStart(ugv, uav, uav_altitude_m)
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
        #: the targets: their tracks, the search for them and the fixed patterns
        self.search = TargetSearch(setup, self.config, self.recorder, ugv_name, uav is not None,
                                   uav_sensor_range_m)
        self.targets = self.search.book
        self._tracks_replanned = 0  # the tracks' version the last plan had

    @property
    def next_goal(self) -> int:
        """The goal the UGV makes for (an index of ``setup.goals_m``)."""
        return self.goals.next_goal

    # -- start ---------------------------------------------------------------------------------
    def start(self) -> None:
        """Check the vehicle types; submit the UGV's HOLD and arming and the UAV's take-off to
        its altitude. The mission starts on the first :meth:`tick` that finds them done."""
        self.starter.begin()

    def take_over(self, t_s: float, recovered: Recovered) -> None:
        """Take over the mission of the ground station before this one (it restarted), as
        ``recovered`` tells it: nothing started again, the next :meth:`tick` replans from where
        the UGV is (a mission that had not started starts as usual)."""
        if recovered.start_s is None:
            return self.start()
        self.starter.skip()
        self.goals.take_over(t_s, recovered.start_s, recovered.goals)
        self.driver.forget()
        self._replan_now = True

    @property
    def starting(self) -> bool:
        """Whether the start's exchanges are still under way."""
        return self.starter.under_way

    def _started(self, t_s: float) -> bool:
        """Whether the mission has started (at ``t_s`` when the start has just ended)."""
        if not self.starter.under_way:
            return True
        if not self.starter.finished(t_s):
            return False
        self.goals.start_s = t_s
        self.recorder.event(t_s, "start", "mission started")
        return True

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
        ugv_xy = self.positions.ugv_xy(t_s, self.ugv)
        if ugv_xy is None:
            return
        if self.goals.mark(t_s, ugv_xy, self.ugv.pos_time_s):
            self._replan_now = True  # the next leg starts now
            self.openings.forget()
        self.search.follow(t_s, tracks, ugv_xy)
        reason = self.goals.end_reason(t_s, ugv_xy, self.time_limit_s, self.targets.done,
                                       self.search.waiting(self.goals.all_reached, self.plan))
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
        if self.search.tracks_moved(self.plan, self._tracks_replanned) and \
                t_s - self._last_replan_s >= self.config.replan_period_s:
            return True
        short_of = f"goal {self.next_goal + 1}" if not self.goals.all_reached else \
            "the target" if self.plan.pursuit is not None else "the search point"
        if self.driver.finished_short(t_s, self._last_replan_s, short_of) or \
                self.driver.horizon_passed():
            return True
        path = self.path
        off = math.dist(path.point_at(path.project(ugv_xy)), ugv_xy)
        return off > self.config.deviation_m

    def _replan(self, t_s: float, ugv_xy: tuple[float, float], snapshot: MapSnapshot
                ) -> str | None:
        """Plan again on ``snapshot``; returns why the mission has to end when the next goal
        is out of reach on even the optimistic map (:mod:`gcs.planner.reach`), else None."""
        request = PlanRequest(ugv_xy, self.next_goal, snapshot.points_m,
                              snapshot.covariances_m2, self.search.tracks_for_plan(t_s),
                              self.search.search_point(self.goals.all_reached, ugv_xy))
        self._tracks_replanned = self.targets.snapshot.version
        t0 = time.perf_counter()
        plan = self.planner.plan(request)
        elapsed_ms = (time.perf_counter() - t0) * 1000.0
        self.recorder.planned(elapsed_ms, plan.roadmap_nodes, plan.roadmap_edges)
        if not plan.reachable and (self.plan is None or self.plan.reachable):
            self.recorder.event(t_s, "unreachable",
                                f"goal {self.next_goal + 1} unreachable on the map")
        self.search.note_plan(t_s, self.plan, plan)
        self.openings.follow(t_s, plan, self.next_goal, snapshot.points_m)
        self.plan = plan
        self._map_version = snapshot.version
        self._last_replan_s = t_s
        self._replan_now = False
        if request.sweep_xy_m is not None and not plan.reachable:
            self.search.unreachable(request.sweep_xy_m)  # on to the next search point
            self._replan_now = True
        if plan.reachable or self.goals.all_reached or goal_reachable(self.setup, request):
            return None
        return (f"goal {self.next_goal + 1} unreachable: the map closes every way to it, even "
                f"with each obstacle inflated by the rover's radius alone")

    # -- leading the UAV ----------------------------------------------------------------------
    def _lead_uav(self, t_s: float, ugv_xy: tuple[float, float]) -> None:
        if self.uav is None or self.plan is None or not self.uav_available or \
                t_s - self._last_uav_s < self.config.uav_target_period_s:
            return
        position = self.uav.pos_enu_m
        if not self.positions.fresh(t_s, self.uav.pos_time_s):
            return  # where the UAV was is no base for where it should go
        if self.uav_coverage is not None and position is not None:
            self.uav_coverage.see((position[0], position[1]))
        x, y = self.search.uav_point(t_s, self.plan, self.path, ugv_xy, position,
                                     self.uav_coverage)
        self.requests.ensure_mode("uav", self.uav, "GUIDED")
        self.requests.send("uav", t_s,
                           lambda: self.uav.set_position_target_enu(x, y, self.uav_altitude_m))
        self._last_uav_s = t_s

    # -- the end -------------------------------------------------------------------------------
    def _finish(self, t_s: float, status: MissionStatus, reason: str) -> None:
        self.recorder.ended(status, reason, t_s - self.goals.start_s)
        record = self.record
        self.recorder.event(t_s, "end", reason, status=status.value,
                            goals_reached=len(record.goals_reached), goals=len(self.setup.goals_m),
                            completion_time_s=record.completion_time_s,
                            start_s=self.goals.start_s,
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
