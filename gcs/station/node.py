"""``coopnav gcs``: the ground-control mission planner as a process.

A thin shell around :class:`~gcs.station.core.Station` (the same object the deterministic harness
runs), a round of its clock at a time: MAVLink links to the vehicles from pymavlink connection strings, the fused map
from ``coopnav/map/obstacles`` over zenoh, and onto zenoh the mirror of every MAVLink message it
sends and receives (``coopnav/gcs/mavlink/<sysid>/<NAME>``), its plans (``coopnav/gcs/plan``),
the roadmap when it changes (``coopnav/gcs/roadmap``) and its events (``coopnav/gcs/events``).

The scenario gives the arena, the goals and the obstacles known beforehand, never the rest of
the truth (only the ``oracle`` planner, by definition, plans on the true obstacles). Losing a
vehicle's heartbeat is an event: the vehicle's own failsafe acts, the mission waits, and it
resumes (replan, upload, AUTO) when the heartbeat returns. SIGINT and SIGTERM end the mission
as a finished one does: UGV HOLD, UAV RTL (sent once, not waited for).

On the lockstep clock of ``coopnav run`` (``--clock lockstep``) a round takes exactly the
messages the vehicles and the fusion node sent in earlier rounds; on the wall clock (the
default, for real vehicles and stock tools) a round is every WALL_STEP_S or when a message
arrives. Nothing in a round waits on a vehicle: every request is an exchange advanced round by
round.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping

from vehicles.clock import completion_text, round_start_s
from vehicles.mavlink import MAVLinkMessage, MavlinkConnectionError, any_readable
from vehicles.scenario import load_scenario
from vehicles.signals import StopFlag, freeze_heap, process_age_s
from fusion.bus.session import Bus, PayloadError
from fusion.bus.config import BusConfig, BusError
from fusion.clock.participant import LockstepClock, ParticipantClock
from fusion.clock.wall import VehicleTimeFeed, WallClock, vehicle_clock
from fusion.clock.protocol import mavlink_stream
from fusion.bus.history import fetch_history
from fusion.bus.schemas import EVENTS_KEY, MAP_KEY, PLAN_KEY, ROADMAP_KEY, TRACKS_KEY

from gcs.station.link import EndpointLink, open_link_retrying
from gcs.station.missionrecords import MissionStatus
from gcs.station.start import MissionError
from gcs.station.mavclient import VehicleClient
from gcs.station.exchanges import VehicleError
from gcs.station.messages import (event_to_json, mavlink_key, mavlink_to_json, plan_to_json,
                          roadmap_to_json)
from gcs.station.recovery import recovered_from
from gcs.planner.kinds import PlannerKind
from gcs.station.core import GcsError, Station, StationConfig, vehicle_names

log = logging.getLogger(__name__)

#: the participant's name on the lockstep clock
CLOCK_NAME = "gcs"
#: simulated seconds between steps on the wall clock when no message arrives
WALL_STEP_S = 0.05
#: a step whose work takes longer than this (wall seconds) is logged
SLOW_STEP_WALL_S = 0.1
#: the roadmap is published when its free edges changed, at most this often (simulated s)
ROADMAP_PERIOD_S = 10.0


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
    #: on the lockstep clock of a run (needs ``bus``), else on the wall clock
    lockstep: bool = False
    #: on the lockstep clock, the links go through ``coopnav linkproxy`` participants: count
    #: what they pass on (the ``.../proxied`` streams), not what the vehicles sent
    linkproxy: bool = False
    #: on the lockstep clock, a ground station restarted in a run: it rejoins the clock and
    #: takes the mission over (:mod:`gcs.station.recovery`)
    rejoin: bool = False
    #: on the vehicles' own time (``--clock vehicle``): the rover's, heard over MAVLink and put
    #: out on the bus for the processes that do not hear it
    vehicle_time: bool = False
    #: simulated seconds for every vehicle to be ready to fly and armed
    ready_timeout_s: float = 120.0
    #: the clearance the planner keeps beyond the rover's radius for its tracking (m)
    tracking_margin_m: float = 0.0


class MirroredLink:
    """A :class:`~gcs.station.link.Link` that hands every message it sends or receives to ``mirror``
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

    def send(self, msg: MAVLinkMessage) -> bool:
        sent = self.link.send(msg)
        if sent is not False:  # what never left is not mirrored as sent
            self.mirror("out", msg, self._sysid())
        return sent is not False

    def received(self, msg: MAVLinkMessage) -> None:
        """Mirror a message the ground station took from this link."""
        self.mirror("in", msg, self._sysid())

    def recv(self, timeout_s: float) -> MAVLinkMessage | None:
        msg = self.link.recv(timeout_s)
        if msg is not None:
            self.received(msg)
        return msg

    def close(self) -> None:
        self.link.close()


class Publisher:
    """What the ground station puts on the bus (nothing without a bus), stamped with
    ``now()`` (simulated seconds). A payload that cannot be published is counted and logged;
    the mission goes on."""

    def __init__(self, bus: Bus | None, now: Callable[[], float]) -> None:
        self.bus = bus
        self.now = now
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
                     mavlink_to_json(self.now(), direction, vehicle, sysid, msg))
        return mirror


class News:
    """What the station has to tell on the bus since the last time: new events, a new plan,
    and the roadmap when its free edges changed."""

    def __init__(self, station: Station, publisher: Publisher) -> None:
        self.station, self.publisher = station, publisher
        self._events_sent = 0
        self._plan_sent = None
        self._roadmap_sent_s = -math.inf
        self._roadmap_free = None

    def publish(self, t_s: float) -> None:
        manager = self.station.manager
        events = manager.record.events
        for event in events[self._events_sent:]:
            self.publisher.put(EVENTS_KEY, event_to_json(event))
        self._events_sent = len(events)
        plan = manager.plan
        if plan is not None and plan is not self._plan_sent:
            self._plan_sent = plan
            record = manager.record
            ms = record.replan_ms[-1] if record.replan_ms else (record.first_plan_ms or 0.0)
            self.publisher.put(PLAN_KEY, plan_to_json(
                t_s, self.station.planner_kind.value, manager.next_goal, plan, ms,
                self.station.maps.snapshot().version))
            self.publish_roadmap(t_s)

    def publish_roadmap(self, t_s: float) -> None:
        roadmap = getattr(self.station.planner, "roadmap", None)
        if roadmap is None or t_s - self._roadmap_sent_s < ROADMAP_PERIOD_S:
            return
        free = roadmap.edge_free
        if self._roadmap_free is not None and (self._roadmap_free == free).all():
            return
        self._roadmap_free = free.copy()
        self._roadmap_sent_s = t_s
        self.publisher.put(ROADMAP_KEY, roadmap_to_json(t_s, roadmap))


class GroundStation:
    """The process: links, the station, the bus and its clock; :meth:`round` once a round."""

    def __init__(self, opts: GcsOptions, stack: contextlib.ExitStack) -> None:
        self.opts = opts
        scenario = load_scenario(opts.scenario)
        vehicle_names(scenario, list(opts.vehicles))  # a wrong name before any socket opens
        self.bus = stack.enter_context(Bus(opts.bus)) if opts.bus is not None else None
        #: the simulated time of the round's work (stamps what is published)
        self.t_s = 0.0
        self.publisher = Publisher(self.bus, lambda: self.t_s)
        self.links: dict[str, MirroredLink] = {}
        for name, connection in opts.vehicles.items():
            link = stack.enter_context(open_link(name, connection, opts))
            self.links[name] = MirroredLink(link, self.publisher.mirror_for(name))
        self.station = Station(scenario, opts.planner, self.links,
                               StationConfig(opts.connect_timeout_s, opts.land_timeout_s,
                                             ready_timeout_s=opts.ready_timeout_s,
                                             tracking_margin_m=opts.tracking_margin_m))
        #: the vehicles' own time, on ``--clock vehicle`` (None: another clock)
        self.vehicle_time: VehicleTimeFeed | None = None
        self._opened_wall_s = time.monotonic()
        for name, client in self.station.clients.items():
            self.links[name].client = client
        self.news = News(self.station, self.publisher)
        self.clock = stack.enter_context(self._open_clock())
        self.clock.subscribe(MAP_KEY, self.station.maps.on_map)
        self.clock.subscribe(TRACKS_KEY, self.station.tracks.on_tracks)

    def _open_clock(self) -> ParticipantClock:
        if self.opts.lockstep:
            if self.bus is None:
                raise GcsError("the lockstep clock needs the zenoh bus (--zenoh-connect)")
            return LockstepClock(self.bus, CLOCK_NAME, self.opts.rejoin)
        endpoints = [link.link.endpoint for link in self.links.values()]
        wake = lambda timeout: any_readable(endpoints, timeout)  # noqa: E731
        if self.opts.vehicle_time:
            clock, self.vehicle_time = vehicle_clock(self.bus, self.opts.speedup, WALL_STEP_S,
                                                     wake, self.station.ugv_name)
            return clock
        return WallClock(self.bus, self.opts.speedup, self.opts.epoch_wall_s, WALL_STEP_S, wake)

    # -- the recipe of a round -----------------------------------------------------------------
    def round(self, stop: StopFlag) -> bool:
        """One round: its time, the vehicles' messages, the station's step, the news on the
        bus, the round done. False when a stop came while waiting."""
        before = self.clock.now_s
        t_s = self.clock.advance(lambda: stop.requested)
        if t_s is None:
            return False
        self.check_vehicle_time()
        if before is None and self.opts.rejoin:
            self.take_over()
        t_work = round_start_s(self.opts.lockstep, before, t_s)
        if t_work is not None:  # grant 0 only starts the world
            self.t_s = t_work
            inbound = self.take_messages(stop)
            if inbound is None:
                return False
            wall0 = time.perf_counter()
            self.station.step(t_work, inbound)
            self.news.publish(t_work)
            wall = time.perf_counter() - wall0
            if wall > SLOW_STEP_WALL_S:
                log.warning("t=%.1f s: a step took %.0f ms wall", t_work, wall * 1e3)
        self.clock.done(t_s, {mavlink_stream(n, "down"): link.link.endpoint.sent
                              for n, link in self.links.items()})
        return True

    def take_over(self) -> None:
        """A restarted ground station's first round: what its predecessor's MAVLink links
        carried is gone (counted as taken), and the mission is taken over from its events,
        which the run's recorder kept."""
        counts = self.clock.join_totals if isinstance(self.clock, LockstepClock) else None
        if counts is None:
            return
        for name, link in self.links.items():
            link.link.endpoint.skip_to(counts.get(mavlink_stream(name, "up",
                                                                 self.opts.linkproxy), 0))
        events = [obj for _, obj in fetch_history(self.bus, counts, lambda k: k == EVENTS_KEY)]
        self.station.recovered = recovered_from(events)
        log.info("rejoined at t=%.1f s: %d events of the ground station before, %d goals "
                 "reached", self.clock.now_s, len(events), len(self.station.recovered.goals))

    def take_messages(self, stop: StopFlag) -> dict[str, list[MAVLinkMessage]] | None:
        """Each vehicle's messages since the last round (on the lockstep clock exactly those
        it counted as sent in earlier rounds), mirrored onto the bus."""
        out = {}
        for name, link in self.links.items():
            total = self.clock.expected(mavlink_stream(name, "up", self.opts.linkproxy)) \
                if isinstance(self.clock, LockstepClock) else None
            msgs = link.link.endpoint.take(total, lambda: stop.requested)
            if msgs is None:
                return None
            for msg in msgs:
                link.received(msg)
                if self.vehicle_time is not None and hasattr(msg, "time_boot_ms"):
                    self.vehicle_time.hear(name, msg.time_boot_ms * 1e-3)
            out[name] = msgs
        return out

    def check_vehicle_time(self) -> None:
        """On the vehicles' own time, the rover must say its time within the connect timeout
        (the time stands still until it does)."""
        feed = self.vehicle_time
        if feed is None or feed.time.heard_s is not None:
            return
        waited_s = (time.monotonic() - self._opened_wall_s) * self.opts.speedup
        if waited_s > self.opts.connect_timeout_s:
            raise GcsError(f"{feed.vehicle}: no time heard (SYSTEM_TIME, time_boot_ms) within "
                           f"{self.opts.connect_timeout_s:g} s")

    def finish(self, reason: str) -> None:
        """End the mission now if it still runs (UGV HOLD, UAV RTL: sent at once) and tell."""
        if self.station.manager.running:
            self.station.abandon(reason)
        self.news.publish(self.station.t_s)


def open_link(name: str, connection: str, opts: GcsOptions) -> EndpointLink:
    """The link to the vehicle ``name``, tried again while it cannot be opened, up to the
    connect timeout (:func:`~gcs.station.link.open_link_retrying`).

    Raises:
        GcsError: it could not be opened in time.
    """
    speedup = opts.speedup if math.isfinite(opts.speedup) else 1.0
    try:
        return open_link_retrying(name, connection, opts.connect_timeout_s / speedup,
                                  opts.signing_key)
    except MavlinkConnectionError as exc:
        raise GcsError(f"{name}: {exc} (tried for {opts.connect_timeout_s:g} s)") from None


def run_gcs(opts: GcsOptions) -> int:
    """Fly the mission; 0 when every goal was reached, 1 when the mission failed, 130 when
    stopped by a signal (the vehicles told to hold and come back)."""
    with contextlib.ExitStack() as stack:
        gs = GroundStation(opts, stack)
        stop = stack.enter_context(StopFlag())
        log.info("planner %s ready in %.2f s", opts.planner.value, gs.station.prepare())
        freeze_heap()
        log.info("%s ready in %.2f s", "gcs", process_age_s())
        gs.clock.ready()
        interrupted = False
        try:
            while not gs.station.done and not interrupted:
                interrupted = not gs.round(stop)
        except (VehicleError, MissionError) as exc:
            gs.finish(str(exc))
            raise GcsError(str(exc)) from None
        except GcsError:
            raise
        except BaseException:
            gs.finish("the ground station failed")  # the vehicles hold and come back
            raise
        if interrupted:
            gs.finish("interrupted")
        record = gs.station.manager.record
        print(f"gcs: {record.reason}; {len(record.goals_reached)}/"
              f"{len(gs.station.scenario.goals)} goals"
              + (", completed " + completion_text(record.completion_time_s,
                                                      gs.station.manager.goals.start_s)
                 if record.completion_time_s is not None else ""), flush=True)
    if interrupted:
        return 130
    return 0 if record.status is MissionStatus.SUCCEEDED else 1
