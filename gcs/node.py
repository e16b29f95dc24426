"""``coopnav gcs``: the ground-control mission planner as a process.

A thin shell around :class:`~gcs.manager.MissionManager` (the same object the deterministic
harness runs): MAVLink links to the vehicles from pymavlink connection strings, the fused map
from ``coopnav/map/obstacles`` over zenoh, and onto zenoh the mirror of every MAVLink message it
sends and receives (``coopnav/gcs/mavlink/<sysid>/<NAME>``), its plans (``coopnav/gcs/plan``),
the roadmap when it changes (``coopnav/gcs/roadmap``) and its events (``coopnav/gcs/events``).

The scenario gives the arena, the goals and the obstacles known beforehand, never the rest of
the truth (only the ``oracle`` planner, by definition, plans on the true obstacles). Losing a
vehicle's heartbeat is an event: the vehicle's own failsafe acts, the mission waits, and it
resumes (replan, upload, AUTO) when the heartbeat returns. SIGINT and SIGTERM end the mission
as a finished one does: UGV HOLD, UAV RTL.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Any, Mapping

from vehicles.clock import SimClock
from vehicles.mavlink import MAVLinkMessage
from vehicles.scenario import Scenario, VehicleKind, load_scenario
from vehicles.signals import StopFlag, StopRequested, freeze_heap
from fusion.bus import Bus, BusConfig, BusError, PayloadError
from fusion.schemas import (EVENTS_KEY, MAP_KEY, PLAN_KEY, ROADMAP_KEY, SchemaError,
                            map_from_json)

from gcs.link import EndpointLink
from gcs.manager import MapSnapshot, MissionError, MissionManager, MissionStatus
from gcs.mavclient import ClientGroup, VehicleClient, VehicleError
from gcs.messages import (event_to_json, mavlink_key, mavlink_to_json, plan_to_json,
                          roadmap_to_json)
from gcs.planner import (OraclePlanner, PlannerKind, PlannerSetup, PlanRequest, make_planner,
                         warm_up as warm_up_planner)

log = logging.getLogger(__name__)

#: simulated seconds between the mission manager's control periods (as in the harness)
CONTROL_PERIOD_S = 0.2
#: simulated seconds without a vehicle heartbeat after which its link counts as lost
LINK_LOSS_S = 3.0
#: the telemetry the ground station asks each vehicle for (Hz), as QGroundControl does: the
#: local position for the mission, the rest for the record and a map display
STREAM_RATES_HZ = {"LOCAL_POSITION_NED": 4.0, "GLOBAL_POSITION_INT": 2.0, "ATTITUDE": 1.0,
                   "VFR_HUD": 1.0, "GPS_RAW_INT": 1.0, "SYS_STATUS": 1.0}
#: a control period whose work takes longer than this (wall seconds) is logged
SLOW_STEP_WALL_S = 0.1
#: the roadmap is published when its free edges changed, at most this often (simulated s)
ROADMAP_PERIOD_S = 10.0


class GcsError(Exception):
    """The mission cannot be flown with what was given (one line)."""


@dataclass(frozen=True)
class GcsOptions:
    scenario: str
    #: vehicle name in the scenario ("uav", "ugv") -> pymavlink connection string
    vehicles: Mapping[str, str]
    planner: PlannerKind = PlannerKind.ADP
    bus: BusConfig | None = None
    speedup: float = 1.0
    epoch_wall_s: float | None = None
    #: simulated seconds to wait for each vehicle's first heartbeat
    connect_timeout_s: float = 60.0
    #: simulated seconds to wait for the UAV to land and disarm after the mission
    land_timeout_s: float = 60.0
    signing_key: bytes | None = None


class MirroredLink:
    """A :class:`~gcs.link.Link` that hands every message it sends or receives to ``mirror``
    (direction "out" or "in", the message, the sysid of its ``client``'s vehicle: None until
    the client has locked onto one)."""

    def __init__(self, link: EndpointLink, mirror) -> None:
        self.link = link
        self.mirror = mirror
        self.client: VehicleClient | None = None

    def _sysid(self) -> int | None:
        return self.client.sysid if self.client is not None else None

    def now(self) -> float:
        return self.link.now()

    def send(self, msg: MAVLinkMessage) -> None:
        self.link.send(msg)
        self.mirror("out", msg, self._sysid())

    def recv(self, timeout_s: float) -> MAVLinkMessage | None:
        msg = self.link.recv(timeout_s)
        if msg is not None:
            self.mirror("in", msg, self._sysid())
        return msg

    def close(self) -> None:
        self.link.close()


class Publisher:
    """What the ground station puts on the bus (nothing without a bus). A payload that cannot
    be published is counted and logged; the mission goes on."""

    def __init__(self, bus: Bus | None, clock: SimClock) -> None:
        self.bus = bus
        self.clock = clock
        self.failures = 0

    def put(self, key: str, payload: dict[str, Any]) -> None:
        if self.bus is None:
            return
        try:
            self.bus.publish(key, payload)
        except (PayloadError, BusError) as exc:
            self.failures += 1
            log.warning("not published on %s: %s", key, exc)

    def mirror_for(self, vehicle: str):
        def mirror(direction: str, msg: MAVLinkMessage, sysid: int | None) -> None:
            sysid = sysid or (msg.get_srcSystem() if direction == "in" else 0)
            self.put(mavlink_key(sysid, msg.get_type()),
                     mavlink_to_json(self.clock.now(), direction, vehicle, sysid, msg))
        return mirror


class MapInbox:
    """The latest fused map from the bus, as a :class:`MapSnapshot` whose version counts the
    maps received; a malformed one is dropped, counted and logged, the last good one kept."""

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
            self._snapshot = MapSnapshot(points, covariances, self._snapshot.version + 1)

    def snapshot(self) -> MapSnapshot:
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


def vehicle_names(scenario: Scenario, vehicles: Mapping[str, str]) -> tuple[str, str | None]:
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


def build_planner(kind: PlannerKind, scenario: Scenario, ugv: str):
    setup = PlannerSetup.from_scenario(scenario, ugv)
    if kind is PlannerKind.ORACLE:
        return setup, OraclePlanner.for_scenario(scenario)  # the truth, by definition
    return setup, make_planner(kind, setup)


class GroundStation:
    """The process's state: links, clients, the manager, the bus; one :meth:`step` per
    control period."""

    def __init__(self, opts: GcsOptions, scenario: Scenario, clock: SimClock,
                 bus: Bus | None, stack: contextlib.ExitStack) -> None:
        self.opts = opts
        self.clock = clock
        self.publisher = Publisher(bus, clock)
        self.inbox = MapInbox()
        if bus is not None:
            bus.subscribe(MAP_KEY, self.inbox.on_map)
        self.ugv_name, self.uav_name = vehicle_names(scenario, opts.vehicles)
        self.setup, self.planner = build_planner(opts.planner, scenario, self.ugv_name)
        self.group = ClientGroup()
        self.clients: dict[str, VehicleClient] = {}
        for name in [self.ugv_name] + ([self.uav_name] if self.uav_name else []):
            link = stack.enter_context(EndpointLink(opts.vehicles[name], clock,
                                                    signing_key=opts.signing_key))
            mirrored = MirroredLink(link, self.publisher.mirror_for(name))
            self.clients[name] = mirrored.client = VehicleClient(mirrored, group=self.group)
        uav_spec = scenario.vehicles[self.uav_name] if self.uav_name else None
        self.manager = MissionManager(
            self.setup, self.planner, scenario.world.origin, self.group,
            self.clients[self.ugv_name], self.clients.get(self.uav_name),
            (uav_spec.altitude_m or 2.0) if uav_spec else 2.0, scenario.mission.time_limit_s)
        self.watch = LinkWatch(self.clients)
        self._events_sent = 0
        self._plan_sent = None
        self._roadmap_sent_s = -math.inf
        self._roadmap_free = None

    # -- the recipe ---------------------------------------------------------------------------
    def connect(self) -> None:
        for name, client in self.clients.items():
            try:
                client.wait_heartbeat(self.opts.connect_timeout_s)
            except VehicleError:
                raise GcsError(f"{name}: no heartbeat on {self.opts.vehicles[name]} within "
                               f"{self.opts.connect_timeout_s:g} s") from None
            log.info("%s: sysid %d, %s", name, client.sysid, client.state.mode)
            self.request_streams(name, client)

    def request_streams(self, name: str, client: VehicleClient) -> None:
        for message, rate_hz in STREAM_RATES_HZ.items():
            try:
                client.set_message_interval(message, 1.0 / rate_hz)
            except VehicleError as exc:  # an older autopilot: its own rates then
                log.warning("%s: %s at %g Hz not set: %s", name, message, rate_hz, exc)

    def prepare(self, start_xy_m: tuple[float, float]) -> None:
        """Everything slow before the first heartbeat counts: the compiled kernels and the
        first plan on the prior map (which builds the roadmap), so that no plan during the
        mission stalls the MAVLink loop for long."""
        t0 = time.perf_counter()
        warm_up_planner()
        self.planner.plan(PlanRequest(start_xy_m, 0))
        log.info("planner %s ready in %.2f s", self.opts.planner.value, time.perf_counter() - t0)

    def start(self) -> None:
        self.manager.start()
        self.publish_news()

    def step(self) -> None:
        self.group.spin(CONTROL_PERIOD_S)
        t_s = self.clock.now()
        wall0 = time.perf_counter()
        self.follow_links(t_s)
        if self.ugv_name in self.watch.lost:
            self.manager.expire_if_late(t_s)  # the mission waits for it, up to its limit
        else:
            self.manager.tick(t_s, self.inbox.snapshot())
        wall1 = time.perf_counter()
        self.publish_news()
        wall2 = time.perf_counter()
        if wall2 - wall0 > SLOW_STEP_WALL_S:
            log.warning("t=%.1f s: a control period took %.0f ms wall (mission %.0f ms, "
                        "publishing %.0f ms)", t_s, (wall2 - wall0) * 1e3, (wall1 - wall0) * 1e3,
                        (wall2 - wall1) * 1e3)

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

    def publish_news(self) -> None:
        """New events, a new plan, and the roadmap if its free edges changed."""
        events = self.manager.record.events
        for event in events[self._events_sent:]:
            self.publisher.put(EVENTS_KEY, event_to_json(event))
        self._events_sent = len(events)
        plan = self.manager.plan
        if plan is not None and plan is not self._plan_sent:
            self._plan_sent = plan
            record = self.manager.record
            ms = record.replan_ms[-1] if record.replan_ms else (record.first_plan_ms or 0.0)
            self.publisher.put(PLAN_KEY, plan_to_json(
                self.clock.now(), self.opts.planner.value, self.manager.next_goal, plan, ms,
                self.inbox.snapshot().version))
            self.publish_roadmap()

    def publish_roadmap(self) -> None:
        roadmap = getattr(self.planner, "roadmap", None)
        t_s = self.clock.now()
        if roadmap is None or t_s - self._roadmap_sent_s < ROADMAP_PERIOD_S:
            return
        free = roadmap.edge_free
        if self._roadmap_free is not None and (self._roadmap_free == free).all():
            return
        self._roadmap_free = free.copy()
        self._roadmap_sent_s = t_s
        self.publisher.put(ROADMAP_KEY, roadmap_to_json(t_s, roadmap))

    def abandon(self, reason: str) -> None:
        """End the mission at once, without waiting for the landing: the rover holds, the
        copter returns (each as far as it can be reached)."""
        self.manager.abort(self.clock.now(), reason)
        self.publish_news()

    def finish(self, interrupted: bool) -> None:
        """End the mission if it still runs (UGV HOLD, UAV RTL)."""
        self.manager.abort(self.clock.now(), "interrupted" if interrupted else "stopped")
        self.publish_news()

    def wait_for_landing(self) -> None:
        """Wait for the UAV (if it can be reached) to land and disarm after its RTL."""
        uav = self.clients.get(self.uav_name) if self.uav_name else None
        if uav is not None and self.uav_name not in self.watch.lost:
            try:
                uav.wait_until(lambda s: not s.armed, self.opts.land_timeout_s, "landing")
                self.manager.note(self.clock.now(), "landed", f"{self.uav_name}: landed and "
                                  f"disarmed", vehicle=self.uav_name)
            except VehicleError as exc:
                self.manager.note(self.clock.now(), "vehicle", f"{self.uav_name}: {exc}")
        self.publish_news()


def run_gcs(opts: GcsOptions) -> int:
    """Fly the mission; 0 when every goal was reached, 1 when the mission failed."""
    scenario = load_scenario(opts.scenario)
    clock = SimClock(opts.speedup, opts.epoch_wall_s or time.time())
    with contextlib.ExitStack() as stack:
        bus = stack.enter_context(Bus(opts.bus)) if opts.bus is not None else None
        station = GroundStation(opts, scenario, clock, bus, stack)
        stop = stack.enter_context(StopFlag())
        station.prepare(scenario.vehicles[station.ugv_name].start_m)
        freeze_heap()
        try:
            with stop.interrupting():
                station.connect()
        except StopRequested:
            return 130  # nothing was commanded yet
        try:
            with stop.interrupting():
                station.start()
            while station.manager.running and not stop.requested:
                station.step()
        except StopRequested:
            pass
        except (VehicleError, MissionError) as exc:
            station.abandon(str(exc))
            raise GcsError(str(exc)) from None
        except BaseException:
            station.abandon("the ground station failed")  # the vehicles hold and come back
            raise
        station.finish(interrupted=stop.requested)
        if not stop.requested:
            try:
                with stop.interrupting():
                    station.wait_for_landing()
            except StopRequested:
                pass
        record = station.manager.record
        print(f"gcs: {record.reason}; {len(record.goals_reached)}/{len(scenario.goals)} goals"
              + (f" in {record.completion_time_s:.1f} s" if record.completion_time_s else ""),
              flush=True)
    return 0 if record.status is MissionStatus.SUCCEEDED else 1
