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
5. lead the UAV: a GUIDED position target ``uav_lead_m`` ahead of the UGV along its path, which
   the copter's position controller (the paper's proportional controller) flies at its own
   speed, so its coarse measurements arrive first.
"""

from __future__ import annotations

import enum
import logging
import math
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from gcs.station.exchanges import Exchange
from gcs.station.mavclient import ClientGroup, VehicleClient, VehicleError, waypoints_from_enu
from gcs.planner.planners import Plan, Planner, PlannerSetup, PlanRequest
from gcs.planner.roadmap import Polyline
from vehicles.mavlink import mavlink
from vehicles.geometry import disk_entry_time
from vehicles.scenario import GeoOrigin

log = logging.getLogger(__name__)


class MissionStatus(enum.Enum):
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"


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
    uav_target_period_s: float = 0.5
    #: the UGV's mission holds the path's next ``upload_waypoints`` waypoints (0: all of
    #: them), so that an upload, a round trip of the mission protocol per item, is short; the
    #: next ones go up as it reaches the first
    upload_waypoints: int = 2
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


class MissionManager:
    """Runs one mission of ``setup`` with ``planner`` on the UGV (and the UAV, if given)."""

    def __init__(self, setup: PlannerSetup, planner: Planner, origin: GeoOrigin,
                 group: ClientGroup, ugv: VehicleClient, uav: VehicleClient | None = None,
                 uav_altitude_m: float = 2.0, time_limit_s: float = math.inf,
                 config: ManagerConfig | None = None) -> None:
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
        self.plan: Plan | None = None
        #: the plan whose path ``_path`` is
        self._path_of: Plan | None = None
        self._path: Polyline | None = None
        self.next_goal = 0
        self._uploaded: np.ndarray | None = None
        #: the plan whose waypoints were last found the same as ``_uploaded`` (or uploaded):
        #: neither changes until the next replan, and neither would the comparison
        self._settled: Plan | None = None
        self._map_version = -1
        self._last_replan_s = -math.inf
        self._replan_now = True
        self._last_uav_s = -math.inf
        self._trail: deque[tuple[float, float, float]] = deque()
        self._start_s = 0.0
        #: False while the UAV cannot be reached (its link lost): it is not led meanwhile
        self.uav_available = True
        #: the UGV's position sample of the last period and when it arrived
        self._last_sample: tuple[tuple[float, float], float] | None = None
        #: the start's exchanges until the mission has started (None after)
        self._starting: list[Exchange] | None = None
        #: the path upload in flight: its exchange, waypoints and plan
        self._upload: tuple[Exchange, np.ndarray, Plan] | None = None
        #: exchanges whose failure is to be told as an event: (role, exchange)
        self._watched: list[tuple[str, Exchange]] = []
        #: the end's mode changes (UGV HOLD, UAV RTL), once the mission has ended
        self.end_exchanges: list[tuple[str, Exchange]] = []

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
        self._start_s = t_s
        self._event(t_s, "start", "mission started")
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
        self._event(t_s, kind, text, **data)

    def abort(self, t_s: float, reason: str) -> None:
        """End the mission now as failed (UGV HOLD, UAV RTL)."""
        if self.running:
            self._finish(t_s, MissionStatus.FAILED, reason)

    def expire_if_late(self, t_s: float) -> None:
        """End the mission as failed once the time limit has passed, even while it is not
        ticked (the UGV out of reach)."""
        if self.running and t_s - self._start_s > self.time_limit_s:
            self._finish(t_s, MissionStatus.FAILED, f"time limit {self.time_limit_s:g} s passed "
                                                     f"before goal {self.next_goal + 1}")

    def resume(self, t_s: float, reason: str) -> None:
        """Take the mission up again after the UGV was out of reach (its link lost, its own
        failsafe holding it): replan, upload the path again and put it back in AUTO; the
        stall watch starts afresh."""
        self._uploaded = self._settled = None
        self._upload = None
        self._replan_now = True
        self._trail.clear()
        self._last_sample = None
        self._event(t_s, "resume", f"mission resumed: {reason}")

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

    def tick(self, t_s: float, snapshot: MapSnapshot) -> None:
        """One control period of the mission (see the module docstring)."""
        if not self._started(t_s):
            return
        self._report_failures(t_s)
        ugv_xy = self._ugv_xy()
        if ugv_xy is None:
            return
        self._mark_goals(t_s, ugv_xy)
        if self._check_end(t_s, ugv_xy):
            return
        if self._needs_replan(t_s, ugv_xy, snapshot):
            self._replan(t_s, ugv_xy, snapshot)
        self._drive_ugv(t_s)
        self._lead_uav(t_s, ugv_xy)

    def _ugv_xy(self) -> tuple[float, float] | None:
        p = self.ugv.pos_enu_m
        return None if p is None else (p[0], p[1])

    def _mark_goals(self, t_s: float, ugv_xy: tuple[float, float]) -> None:
        """Mark the goals the UGV has reached: each at the time its track, straight between
        the last two position samples, crossed into the goal's tolerance."""
        sample_t = self.ugv.pos_time_s
        sample_t = t_s if sample_t is None else sample_t
        last, self._last_sample = self._last_sample, (ugv_xy, sample_t)
        reached_t = -math.inf
        while self.next_goal < len(self.setup.goals_m):
            gx, gy = self.setup.goals_m[self.next_goal]
            if math.hypot(ugv_xy[0] - gx, ugv_xy[1] - gy) > self.setup.goal_tolerance_m:
                return
            crossed = sample_t if last is None else disk_entry_time(
                last[0], last[1], ugv_xy, sample_t, (gx, gy), self.setup.goal_tolerance_m)
            reached_t = max(crossed, reached_t)
            self.record.goals_reached.append((self.next_goal, reached_t - self._start_s))
            self._event(t_s, "goal", f"goal {self.next_goal + 1} reached at "
                                     f"({ugv_xy[0]:.2f}, {ugv_xy[1]:.2f})",
                        goal=self.next_goal + 1, mission_time_s=reached_t - self._start_s,
                        x_m=ugv_xy[0], y_m=ugv_xy[1])
            self.next_goal += 1
            self._replan_now = True  # the next leg starts now

    def _check_end(self, t_s: float, ugv_xy: tuple[float, float]) -> bool:
        if self.next_goal >= len(self.setup.goals_m):
            self._finish(t_s, MissionStatus.SUCCEEDED, "all goals reached")
            return True
        if t_s - self._start_s > self.time_limit_s:
            self._finish(t_s, MissionStatus.FAILED, f"time limit {self.time_limit_s:g} s passed "
                                                     f"before goal {self.next_goal + 1}")
            return True
        self._trail.append((t_s, *ugv_xy))
        window = self.config.stall_window_s
        while self._trail and self._trail[0][0] < t_s - window:
            self._trail.popleft()
        if t_s - self._start_s >= window and len(self._trail) > 1:
            if self._trail_within(self.config.stall_distance_m):
                self.record.stalled_at_m = ugv_xy
                between = (f"between goal {self.next_goal} and goal {self.next_goal + 1}"
                           if self.next_goal else "before goal 1")
                self._finish(t_s, MissionStatus.FAILED,
                             f"stalled {between} at ({ugv_xy[0]:.2f}, {ugv_xy[1]:.2f})")
                return True
        return False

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

    def _needs_replan(self, t_s: float, ugv_xy: tuple[float, float],
                      snapshot: MapSnapshot) -> bool:
        if self.plan is None or self._replan_now:
            return True
        if self.plan.velocity_enu_mps is not None:
            return True  # a velocity planner steers every period
        if snapshot.version != self._map_version and \
                t_s - self._last_replan_s >= self.config.replan_period_s:
            return True
        if self._finished_short(t_s) or self._horizon_passed():
            return True
        path = self.path
        off = math.dist(path.point_at(path.project(ugv_xy)), ugv_xy)
        return off > self.config.deviation_m

    def _finished_short(self, t_s: float) -> bool:
        """Whether the UGV reports its uploaded mission complete (MISSION_CURRENT) while goals
        remain: its path ended short of the goal, so it is replanned (once a replan period)."""
        if self._uploaded is None or t_s - self._last_replan_s < self.config.replan_period_s:
            return False
        if getattr(self.ugv.state, "mission_state", 0) != mavlink.MISSION_STATE_COMPLETE:
            return False
        self._event(t_s, "mission", f"ugv: mission complete short of goal {self.next_goal + 1}; "
                                    f"replanning")
        self._uploaded = self._settled = None  # the new path goes up even if it looks the same
        return True

    def _replan(self, t_s: float, ugv_xy: tuple[float, float], snapshot: MapSnapshot) -> None:
        request = PlanRequest(ugv_xy, self.next_goal, snapshot.points_m,
                              snapshot.covariances_m2)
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
            self._event(t_s, "unreachable", f"goal {self.next_goal + 1} unreachable on the map")
        self.plan = plan
        self._map_version = snapshot.version
        self._last_replan_s = t_s
        self._replan_now = False

    def _drive_ugv(self, t_s: float) -> None:
        plan = self.plan
        if plan is None or not self._upload_settled():
            return  # one upload at a time; the plan is compared again once it has ended
        if plan.velocity_enu_mps is not None:
            self._ensure_mode("ugv", self.ugv, "GUIDED")
            self._send("ugv", t_s, lambda: self.ugv.set_velocity_target_enu(*plan.velocity_enu_mps))
            return
        if not plan.reachable and len(plan.path_m) < 2:
            self._ensure_mode("ugv", self.ugv, "HOLD")
            self._uploaded = self._settled = None
            return
        if plan is self._settled:
            self._keep_auto(t_s)
            return
        waypoints = self._horizon(plan)
        if self._path_changed(waypoints):
            # uploaded, restarted from its first waypoint (ArduPilot keeps the item it had
            # before an upload), and flown in AUTO
            exchange = self.ugv.begin_fly_mission(waypoints_from_enu(self.origin, waypoints, 0.0))
            self._upload = (exchange, waypoints, plan)
            self._watched.append(("ugv", exchange))
        else:
            self._settled = plan

    def _upload_settled(self) -> bool:
        """Whether no path upload is under way; one that has just succeeded is now the
        uploaded path."""
        if self._upload is None:
            return True
        exchange, waypoints, uploaded_plan = self._upload
        if not exchange.finished:
            return False
        self._upload = None
        if exchange.ok:
            self._uploaded, self._settled = waypoints, uploaded_plan
            self.record.uploads += 1
        return True

    def _keep_auto(self, t_s: float) -> None:
        """Put the UGV back in AUTO if something else (its GCS failsafe, a pilot) took it out
        while it has a path to fly, as a ground station does when it is back in charge."""
        mode = self.ugv.state.mode
        if self._uploaded is not None and mode != "AUTO" and \
                not self.ugv.pending(what="mode AUTO"):
            self._event(t_s, "vehicle", f"ugv: in {mode or 'an unknown mode'}, back to AUTO")
            self._ensure_mode("ugv", self.ugv, "AUTO")

    def _ensure_mode(self, role: str, client: VehicleClient, name: str) -> None:
        """Ask for mode ``name`` unless the vehicle is in it or a change to it is under way."""
        if client.state.mode != name and not client.pending(what=f"mode {name}"):
            self._watched.append((role, client.begin_mode(name)))

    def _send(self, role: str, t_s: float, send) -> None:
        """A message that has no answer (a guided target); a failure to send is an event."""
        try:
            send()
        except VehicleError as e:
            self._event(t_s, "vehicle", f"{role}: {e}")

    def _report_failures(self, t_s: float) -> None:
        """Each watched exchange that failed since the last period, as a "vehicle" event."""
        if not self._watched:
            return
        still = []
        for role, exchange in self._watched:
            if not exchange.finished:
                still.append((role, exchange))
            elif exchange.error is not None:
                self._event(t_s, "vehicle", f"{role}: {exchange.error}")
        self._watched = still

    def _horizon(self, plan: Plan) -> np.ndarray:
        """The waypoints of ``plan`` that go up: its next ``upload_waypoints`` (or all)."""
        k = self.config.upload_waypoints
        return plan.path_m[1:1 + k] if k > 0 else plan.path_m[1:]

    def _horizon_passed(self) -> bool:
        """Whether the UGV has reached the first waypoint of a mission that holds only part of
        its path (MISSION_CURRENT past item 1): the next waypoints are to go up."""
        k = self.config.upload_waypoints
        plan = self._settled
        if k <= 0 or plan is None or self._upload is not None or self._uploaded is None or \
                len(plan.path_m) - 1 <= k:
            return False
        return getattr(self.ugv.state, "mission_seq", 0) >= 2

    def _path_changed(self, waypoints: np.ndarray) -> bool:
        old = self._uploaded
        if old is None or len(old) != len(waypoints):
            return True
        return bool(np.max(np.hypot(*(old - waypoints).T)) > self.config.path_change_m)

    def _lead_uav(self, t_s: float, ugv_xy: tuple[float, float]) -> None:
        if self.uav is None or self.plan is None or not self.uav_available or \
                t_s - self._last_uav_s < self.config.uav_target_period_s:
            return
        path = self.path
        x, y = path.point_at(path.project(ugv_xy) + self.config.uav_lead_m)
        self._ensure_mode("uav", self.uav, "GUIDED")
        self._send("uav", t_s, lambda: self.uav.set_position_target_enu(x, y, self.uav_altitude_m))
        self._last_uav_s = t_s

    # -- the end -------------------------------------------------------------------------------
    def _finish(self, t_s: float, status: MissionStatus, reason: str) -> None:
        self.record.status = status
        self.record.reason = reason
        self.record.end_s = t_s - self._start_s
        record = self.record
        self._event(t_s, "end", reason, status=status.value,
                    goals_reached=len(record.goals_reached), goals=len(self.setup.goals_m),
                    completion_time_s=record.completion_time_s,
                    stalled_at_m=list(record.stalled_at_m) if record.stalled_at_m else None)
        # each vehicle on its own: a rover out of reach must not keep the copter in the air;
        # what was still to be sent to them is dropped for it
        self._report_failures(t_s)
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
                self._event(t_s, "vehicle", f"{role}: {exchange.error}")
        self.end_exchanges = []
        return True

    def _event(self, t_s: float, kind: str, text: str, **data: object) -> None:
        self.record.events.append(MissionEvent(t_s, kind, text, data))
        log.info("%7.1f s  %s", t_s, text)
