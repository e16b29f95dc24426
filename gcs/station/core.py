"""The ground station's core: clients of the vehicles, the planner and the mission manager,
stepped on whatever clock is in use.

:class:`Station` is what ``coopnav gcs`` runs between its sockets and the bus, and what the
deterministic harness runs between its in-memory links: one :meth:`Station.step` takes the
messages each vehicle sent since the last step, services the clients (heartbeats, the
exchanges' retries) and, once a control period, ticks the mission. It never waits, so the same
step serves the lockstep clock of ``coopnav run`` and the wall clock of real vehicles. Its
phases: connecting (each vehicle's first heartbeat), running (the mission's start, then its
periods), ending (the UGV's HOLD and the UAV's RTL under way), landing (the UAV back on the
ground and disarmed), done.
"""

from __future__ import annotations

import enum
import logging
import math
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

import numpy as np

from vehicles.mavlink import MAVLinkMessage, mavlink
from vehicles.scenario import Scenario, VehicleKind
from fusion.bus.schemas import SchemaError
from fusion.bus.codecs import map_from_json, tracks_from_json

from gcs.station.exchanges import Exchange, StateWait
from gcs.station.link import Link
from gcs.station.manager import MissionManager
from gcs.station.mavclient import ClientGroup, VehicleClient
from gcs.station.missionrecords import ManagerConfig, MapSnapshot, TrackSnapshot
from gcs.station.readiness import Preparation
from gcs.station.recovery import Recovered
from gcs.planner.planners import OraclePlanner, make_planner, warm_up as warm_up_planner
from gcs.planner.records import PlannerSetup, PlanRequest
from gcs.planner.kinds import PlannerKind

log = logging.getLogger(__name__)

#: simulated seconds between the mission manager's control periods
CONTROL_PERIOD_S = 0.2
#: simulated seconds without a vehicle heartbeat after which its link counts as lost (as the
#: vehicles' own GCS failsafe, ArduPilot's FS_GCS_TIMEOUT default: five heartbeats at 1 Hz)
LINK_LOSS_S = 5.0
#: the telemetry the ground station asks each vehicle for (Hz), as QGroundControl does: the
#: local position for the mission, the global one as often (so the log's global track holds
#: every position the mission acted on), the rest for the record, the readiness and the
#: vehicle's clock
STREAM_RATES_HZ = {"LOCAL_POSITION_NED": 4.0, "GLOBAL_POSITION_INT": 4.0, "ATTITUDE": 1.0,
                   "VFR_HUD": 1.0, "GPS_RAW_INT": 1.0, "SYS_STATUS": 1.0,
                   "EKF_STATUS_REPORT": 1.0, "SYSTEM_TIME": 1.0}


class GcsError(Exception):
    """The mission cannot be flown with what was given (one line)."""


class Phase(enum.Enum):
    CONNECTING = "connecting"
    PREPARING = "preparing"
    RUNNING = "running"
    ENDING = "ending"
    LANDING = "landing"
    DONE = "done"


@dataclass(frozen=True)
class StationConfig:
    #: simulated seconds to wait for each vehicle's first heartbeat
    connect_timeout_s: float = 60.0
    #: simulated seconds to wait for the UAV to land and disarm after the mission
    land_timeout_s: float = 60.0
    control_period_s: float = CONTROL_PERIOD_S
    stream_rates_hz: Mapping[str, float] = field(default_factory=lambda: dict(STREAM_RATES_HZ))
    manager: ManagerConfig | None = None
    #: simulated seconds the UGV may be silent (its link lost) before the mission gives up on
    #: it: failed, the UAV brought back and landed
    ugv_gone_s: float = 30.0
    #: simulated seconds from the first heartbeats for every vehicle to be ready to fly (GPS
    #: fix, EKF, home, pre-arm checks, parameters) and armed
    ready_timeout_s: float = 120.0
    #: the clearance the planner keeps beyond the rover's radius for its path tracking (m;
    #: ArduPilot's skid-steer rover strays up to 0.06 m from a leg, with the table's gain)
    tracking_margin_m: float = 0.0


class MapInbox:
    """The latest fused map from the bus, as a :class:`MapSnapshot` whose version counts the
    different maps received (a map the same as the last, put out again for late subscribers,
    keeps it); a malformed one is dropped, counted and logged, the last good one kept."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._snapshot = MapSnapshot.empty()
        self.malformed = 0

    def on_map(self, key: str, obj: dict[str, Any]) -> None:
        try:
            _, points, covariances = map_from_json(obj)
        except SchemaError as exc:
            with self._lock:
                self.malformed += 1
            log.warning("dropped a map on %s: %s", key, exc)
            return
        with self._lock:
            last = self._snapshot
            if np.array_equal(points, last.points_m) and \
                    np.array_equal(covariances, last.covariances_m2) and last.version:
                return
            self._snapshot = MapSnapshot(points, covariances, last.version + 1)

    def snapshot(self) -> MapSnapshot:
        with self._lock:
            return self._snapshot


class TrackInbox:
    """The latest fused target tracks from the bus, as a :class:`TrackSnapshot` whose version
    counts the tracks messages received; a malformed one is dropped, counted and logged, the
    last good one kept."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._snapshot = TrackSnapshot.empty()
        self.malformed = 0

    def on_tracks(self, key: str, obj: dict[str, Any]) -> None:
        try:
            stamp_s, tracks = tracks_from_json(obj)
        except SchemaError as exc:
            with self._lock:
                self.malformed += 1
            log.warning("dropped tracks on %s: %s", key, exc)
            return
        with self._lock:
            self._snapshot = TrackSnapshot(stamp_s, tracks, self._snapshot.version + 1)

    def snapshot(self) -> TrackSnapshot:
        with self._lock:
            return self._snapshot


class LinkWatch:
    """Each vehicle's link, up or lost (no heartbeat for LINK_LOSS_S), with the changes as
    events."""

    def __init__(self, clients: Mapping[str, VehicleClient]) -> None:
        self.clients = clients
        self.lost: set[str] = set()

    def update(self, t_s: float) -> list[tuple[str, bool]]:
        """The (vehicle, now lost) changes since the last call."""
        changes = []
        for name, client in self.clients.items():
            last = client.state.last_heartbeat_s
            lost = last is None or t_s - last > LINK_LOSS_S
            if lost != (name in self.lost):
                (self.lost.add if lost else self.lost.discard)(name)
                changes.append((name, lost))
        return changes


def vehicle_names(scenario: Scenario, vehicles: Sequence[str]) -> tuple[str, str | None]:
    """The names of the UGV (required) and the UAV (None when not given) among ``vehicles``,
    checked against the scenario."""
    for name in vehicles:
        if name not in scenario.vehicles:
            raise GcsError(f"--vehicle {name}: the scenario has no vehicle {name!r} (it has "
                           f"{', '.join(scenario.vehicles)})")
    ugv = scenario.vehicle_of_kind(VehicleKind.ROVER).name
    uav = scenario.vehicle_of_kind(VehicleKind.QUADROTOR).name
    if ugv not in vehicles:
        raise GcsError(f"--vehicle {ugv}=CONNECTION is required (the rover)")
    return ugv, uav if uav in vehicles else None


def build_planner(kind: PlannerKind, scenario: Scenario, ugv: str,
                  tracking_margin_m: float = 0.0):
    """The planner of ``kind`` for the rover ``ugv``, which it plans for as a disk
    ``tracking_margin_m`` wider than the scenario's (a vehicle that keeps less closely to its
    path than coopnav's own)."""
    setup = PlannerSetup.from_scenario(scenario, ugv)
    if tracking_margin_m:
        setup = replace(setup, radius_m=setup.radius_m + tracking_margin_m)
    if kind is PlannerKind.ORACLE:  # the truth, by definition
        return setup, OraclePlanner(setup, scenario.obstacles, scenario.vehicles[ugv].start_m)
    return setup, make_planner(kind, setup)


class Station:
    """The ground station of one mission over ``links`` (vehicle name -> link to send on)."""

    def __init__(self, scenario: Scenario, planner: PlannerKind, links: Mapping[str, Link],
                 config: StationConfig | None = None) -> None:
        self.scenario = scenario
        self.planner_kind = planner
        self.config = config or StationConfig()
        self.ugv_name, self.uav_name = vehicle_names(scenario, list(links))
        self.setup, self.planner = build_planner(planner, scenario, self.ugv_name,
                                                 self.config.tracking_margin_m)
        self.maps = MapInbox()
        self.tracks = TrackInbox()
        self.group = ClientGroup()
        #: the clients in a fixed order (the UGV first): their messages are taken in it
        self.clients: dict[str, VehicleClient] = {}
        for name in [self.ugv_name] + ([self.uav_name] if self.uav_name else []):
            self.clients[name] = VehicleClient(links[name], group=self.group,
                                               arena_origin=scenario.world.origin)
        uav_spec = scenario.vehicles[self.uav_name] if self.uav_name else None
        self.manager = MissionManager(
            self.setup, self.planner, scenario.world.origin, self.group,
            self.clients[self.ugv_name], self.clients.get(self.uav_name),
            (uav_spec.altitude_m or 2.0) if uav_spec else 2.0, scenario.mission.time_limit_s,
            self.config.manager, uav_spec.sensor.range_m if uav_spec else None, self.ugv_name)
        self.watch = LinkWatch(self.clients)
        self.phase = Phase.CONNECTING
        self.t_s = 0.0
        self._next_tick_s = 0.0
        self._streams: list[tuple[str, Exchange]] = []
        self._landing: Exchange | None = None
        #: a restarted ground station's take-over (:mod:`gcs.station.recovery`): set before
        #: the first step, it replaces the mission's start, and nothing is planned before the
        #: first fused map comes (the UGV goes on with the mission it has); and the vehicles'
        #: missions it downloads to see what they were doing
        self.recovered: Recovered | None = None
        self._downloads: list[tuple[str, Exchange]] = []
        self._connecting_from_s: float | None = None
        #: each vehicle made ready for the mission, and until when it may take (simulated s)
        self.preparations: dict[str, Preparation] = {}
        self.ready_deadline_s = math.inf

    # -- before the clock starts ---------------------------------------------------------------
    def prepare(self) -> float:
        """Everything slow before the mission: the compiled kernels and the first plan on the
        prior map (which builds the roadmap), so that no plan during the mission takes long.
        Returns the wall seconds it took."""
        t0 = time.perf_counter()
        warm_up_planner()
        self.planner.plan(PlanRequest(self.scenario.vehicles[self.ugv_name].start_m, 0))
        return time.perf_counter() - t0

    # -- one step ------------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.phase is Phase.DONE

    def step(self, t_s: float, inbound: Mapping[str, Sequence[MAVLinkMessage]]) -> None:
        """Everything due at ``t_s``: ``inbound`` (vehicle name -> the messages it sent since
        the last step, in order) taken in, the clients serviced, the phase's work done.

        Raises GcsError (no heartbeat in time) and MissionError (the mission cannot start).
        """
        self.t_s = t_s
        for name, client in self.clients.items():
            for msg in inbound.get(name, ()):
                client.accept(msg, t_s)
        for client in self.clients.values():
            client.service(t_s)
        if self.phase is Phase.CONNECTING:
            self._connect(t_s)
        if self.phase is Phase.PREPARING and t_s >= self._next_tick_s - 1e-9:
            self._next_tick_s += self.config.control_period_s
            self._prepare(t_s)
        if self.phase is Phase.RUNNING and t_s >= self._next_tick_s - 1e-9:
            self._next_tick_s += self.config.control_period_s
            self._period(t_s)
        if self.phase is Phase.ENDING and self.manager.end_settled(t_s):
            self._land(t_s)
        if self.phase is Phase.LANDING and self._landing is not None and \
                self._landing.finished:
            uav = self.uav_name
            if self._landing.ok:
                self.manager.note(t_s, "landed", f"{uav}: landed and disarmed", vehicle=uav)
            else:
                self.manager.note(t_s, "vehicle", f"{uav}: {self._landing.error}")
            self.phase = Phase.DONE

    def _connect(self, t_s: float) -> None:
        if self._connecting_from_s is None:
            self._connecting_from_s = t_s  # a restarted one connects later than t = 0
        for name, client in self.clients.items():
            if client.state.last_heartbeat_s is None:
                if t_s - self._connecting_from_s >= self.config.connect_timeout_s:
                    raise GcsError(f"{name}: no heartbeat within "
                                   f"{self.config.connect_timeout_s:g} s")
                return
        for name, client in self.clients.items():
            log.info("%s: sysid %d, %s", name, client.sysid, client.state.mode)
            for message, rate_hz in self.config.stream_rates_hz.items():
                self._streams.append((name, client.begin_message_interval(message,
                                                                          1.0 / rate_hz)))
            self.preparations[name] = Preparation(
                name, client, self.scenario.vehicles[name], self.scenario, self.manager.note,
                only_frames=self.recovered is not None)
        self.ready_deadline_s = t_s + self.config.ready_timeout_s
        self.phase = Phase.PREPARING
        self._next_tick_s = t_s

    def _prepare(self, t_s: float) -> None:
        """Each vehicle readied (:mod:`gcs.station.readiness`); the mission started once all
        are, or the preparation failed past the ready timeout."""
        self._warn_streams()
        ready = [p.step(t_s) for p in self.preparations.values()]
        if not all(ready):
            if t_s > self.ready_deadline_s:
                late = [p for p in self.preparations.values() if p.missing()]
                p = late[0] if late else next(iter(self.preparations.values()))
                said = p.client.last_warning()
                raise GcsError(f"{p.name}: not ready within {self.config.ready_timeout_s:g} s: "
                               f"waiting for {', '.join(p.missing()) or 'its checks'}"
                               + (f" (it said: {said})" if said else ""))
            return
        if self.recovered is None:
            self.manager.starter.retry_until_s = self.ready_deadline_s
            self.manager.start()
        else:
            self.manager.take_over(t_s, self.recovered)
            self._downloads = [(n, c.begin_download()) for n, c in self.clients.items()]
        self.phase = Phase.RUNNING
        self._next_tick_s = t_s

    def _tell_downloads(self, t_s: float) -> None:
        """Each vehicle's mission as a restarted ground station found it, told once it is in."""
        for name, exchange in [d for d in self._downloads if d[1].finished]:
            state = self.clients[name].state
            text = (f"{name}: mission of {len(exchange.result) - 1} items downloaded, at item "
                    f"{state.mission_seq}" if exchange.ok else
                    f"{name}: mission not downloaded: {exchange.error}")
            self.manager.note(t_s, "vehicle" if not exchange.ok else "mission", text,
                              vehicle=name)
        self._downloads = [d for d in self._downloads if not d[1].finished]

    def _period(self, t_s: float) -> None:
        self._warn_streams()
        for preparation in self.preparations.values():  # the vehicles' warnings, as events
            preparation.tell_texts(t_s, mavlink.MAV_SEVERITY_WARNING)
        self._tell_downloads(t_s)
        self.follow_links(t_s)
        if self.recovered is not None and self.planner.map_policy is not None and \
                self.maps.snapshot().version == 0:
            self.manager.expire_if_late(t_s)  # a mission taken over waits for the fused map
        elif self.ugv_name in self.watch.lost:
            silent_s = t_s - (self.clients[self.ugv_name].state.last_heartbeat_s or 0.0)
            if silent_s > self.config.ugv_gone_s:
                self.manager.abort(t_s, f"{self.ugv_name}: no heartbeat for "
                                        f"{self.config.ugv_gone_s:g} s; the mission cannot go "
                                        "on without it")
            self.manager.expire_if_late(t_s)  # the mission waits for it, up to its limit
        else:
            self.manager.tick(t_s, self.maps.snapshot(), self.tracks.snapshot())
        if not self.manager.running:
            self.phase = Phase.ENDING

    def _warn_streams(self) -> None:
        """An older autopilot that refuses a stream rate keeps its own; said once, in a line."""
        for name, exchange in [s for s in self._streams if s[1].finished]:
            if exchange.error is not None:
                log.warning("%s: %s not set: %s", name, exchange.what, exchange.error)
        self._streams = [s for s in self._streams if not s[1].finished]

    def follow_links(self, t_s: float) -> None:
        for name, lost in self.watch.update(t_s):
            if lost:
                self.manager.note(t_s, "link_lost", f"{name}: no heartbeat for "
                                  f"{LINK_LOSS_S:g} s; its failsafe acts", vehicle=name)
            else:
                self.manager.note(t_s, "link_regained", f"{name}: heartbeat back", vehicle=name)
                if name == self.ugv_name and self.manager.running:
                    self.manager.resume(t_s, f"{name} link back")
        self.manager.uav_available = self.uav_name not in self.watch.lost

    def _land(self, t_s: float) -> None:
        """Wait for the UAV (if it can be reached) to land and disarm after its RTL."""
        uav = self.clients.get(self.uav_name) if self.uav_name else None
        if uav is None or self.uav_name in self.watch.lost:
            self.phase = Phase.DONE
            return
        self._landing = uav.submit(StateWait(lambda s: not s.armed, self.config.land_timeout_s,
                                             "landing"))
        self.phase = Phase.LANDING

    # -- ending early --------------------------------------------------------------------------
    def abandon(self, reason: str) -> None:
        """End the mission now (UGV HOLD, UAV RTL: their first requests go out at once),
        without waiting for the vehicles."""
        self.manager.abort(self.t_s, reason)
        self.phase = Phase.DONE
