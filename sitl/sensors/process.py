"""``coopnav sensors``: the simulated sensors of vehicles that coopnav does not simulate.

For each vehicle it follows (ArduPilot's own SITL, or a real vehicle whose sensors are
simulated), it opens a MAVLink connection of its own, asks for the streams it needs through the
ground station's client (:class:`~gcs.station.mavclient.VehicleClient`, sending no GCS heartbeat:
it is not a ground station, and must not keep a vehicle's GCS failsafe quiet), and puts on the bus
what a coopnav SITL vehicle puts there: its obstacle scans on ``coopnav/<vehicle>/obstacles``,
its looks for targets on ``coopnav/<vehicle>/targets`` (same sensor models, same random streams:
:mod:`sitl.vehicle.sensing`, seeded by the mission's seed and the vehicle's system id), its
true pose on ``coopnav/truth/<vehicle>/pose`` (with the pose's source), the targets' truth, and a
collision on ``coopnav/truth/<vehicle>/collision`` when its disk meets a true obstacle.

Each round of its clock is a recipe: the vehicles' messages taken in, the clients serviced, the
readings due made and put on the bus. On ``--clock vehicle`` the time is the rover's own, as it
says it over MAVLink (and it is put out on ``coopnav/clock/vehicle`` for the others).
"""

from __future__ import annotations

import contextlib
import logging
import math
from dataclasses import dataclass
from typing import Mapping

from vehicles.mavlink import MAVLinkMessage, MavlinkConnectionError, any_readable, mavlink
from vehicles.geometry import ObstacleField
from vehicles.scenario import Scenario, VehicleKind, load_scenario
from vehicles.signals import StopFlag, process_age_s
from fusion.bus.session import Bus, PayloadError
from fusion.bus.config import BusConfig, BusError
from fusion.clock.participant import ParticipantClock
from fusion.clock.wall import VehicleTimeFeed, WallClock, vehicle_clock
from fusion.bus.schemas import TRUTH_TARGETS_KEY
from fusion.bus.codecs import (detections_key, detections_to_json, pose_to_json, scan_to_json,
                               truth_targets_to_json)
from gcs.station.link import EndpointLink, open_link_retrying
from gcs.station.mavclient import VehicleClient
from sitl.sensors.follow import FollowedVehicle, PoseSource, TimedPose
from sitl.vehicle.sensing import ContactWatch, Sensing, detect_rng, vehicle_rng
from sitl.vehicle.targets import TargetTruth

log = logging.getLogger(__name__)

#: the streams asked of each vehicle (Hz): its pose often enough for scans at 5 Hz
STREAM_RATES_HZ = {"SIMSTATE": 20.0, "GLOBAL_POSITION_INT": 20.0, "ATTITUDE": 20.0,
                   "SYSTEM_TIME": 10.0}
#: simulated seconds between true poses on the bus
TRUTH_PERIOD_S = 0.1
#: simulated seconds between the rounds when nothing arrives
ROUND_PERIOD_S = 0.02
#: simulated seconds between asking again for streams that have not come
STREAMS_AGAIN_S = 5.0
#: a pose older than this (simulated s) is not sensed from
POSE_STALE_S = 1.0


class SensorsError(Exception):
    """The sensors cannot follow what was given (one line)."""


@dataclass(frozen=True)
class SensorsOptions:
    scenario: str
    #: vehicle name in the scenario -> pymavlink connection string
    vehicles: Mapping[str, str]
    bus: BusConfig
    seed: int | None = None
    speedup: float = 1.0
    epoch_wall_s: float | None = None
    #: on the vehicles' own time (``--clock vehicle``), else the wall clock
    vehicle_time: bool = False
    signing_key: bytes | None = None
    #: simulated seconds to wait for each vehicle's link to open
    connect_timeout_s: float = 60.0


class SensedVehicle:
    """One vehicle followed: its client, its pose, its sensors (made once its heartbeat gives
    its system id, which seeds them) and its contacts with the true obstacles."""

    def __init__(self, name: str, client: VehicleClient, scenario: Scenario, seed: int) -> None:
        self.name, self.client, self.scenario, self.seed = name, client, scenario, seed
        self.spec = scenario.vehicles[name]
        self.follow = FollowedVehicle(name, scenario.world.origin,
                                      ground=self.spec.kind is VehicleKind.ROVER)
        self.sensing: Sensing | None = None
        self.targets: TargetTruth | None = None
        self.contacts = ContactWatch(ObstacleField(scenario.obstacles), self.spec.radius_m)
        self._streams_asked_s = -math.inf
        self._source: PoseSource | None = None
        self.next_truth_s = 0.0
        self.next_targets_s = 0.0

    def take(self, msg: MAVLinkMessage, t_s: float) -> None:
        """One message: the client's, then the pose's."""
        if not self.client.accept(msg, t_s):
            return
        pose = self.follow.take(msg, t_s)
        if pose is not None and pose.source is not self._source:
            self._source = pose.source
            log.info("%s: the pose taken for the truth is %s", self.name, pose.source.value)

    def service(self, t_s: float) -> None:
        """The client's exchanges; the sensors made at the first heartbeat; the streams asked
        for (again while no pose comes)."""
        self.client.service(t_s)
        sysid = self.client.sysid
        if sysid is None:
            return
        if self.sensing is None:
            self.targets = TargetTruth.of(self.scenario, self.seed)
            self.sensing = Sensing(self.spec, self.scenario, vehicle_rng(self.seed, sysid),
                                   self.targets, detect_rng(self.seed, sysid))
            log.info("%s: sysid %d followed; its sensors seeded (%d, %d)", self.name, sysid,
                     self.seed, sysid)
        fresh = self.follow.pose is not None and t_s - self.follow.pose.t_s < POSE_STALE_S
        if not fresh and t_s - self._streams_asked_s >= STREAMS_AGAIN_S:
            self._streams_asked_s = t_s
            for message, rate_hz in STREAM_RATES_HZ.items():
                self.client.begin_message_interval(message, 1.0 / rate_hz)

    def pose_now(self, t_s: float) -> TimedPose | None:
        pose = self.follow.pose
        return pose if pose is not None and t_s - pose.t_s < POSE_STALE_S else None


class SensorsNode:
    """The process: a link and a :class:`SensedVehicle` per vehicle, the bus, the clock."""

    def __init__(self, opts: SensorsOptions, stack: contextlib.ExitStack) -> None:
        self.opts = opts
        self.scenario = load_scenario(opts.scenario)
        for name in opts.vehicles:
            if name not in self.scenario.vehicles:
                raise SensorsError(f"--vehicle {name}: the scenario has no vehicle {name!r} "
                                   f"(it has {', '.join(self.scenario.vehicles)})")
        seed = self.scenario.mission.seed if opts.seed is None else opts.seed
        self.bus = stack.enter_context(Bus(opts.bus))
        self.vehicles: dict[str, SensedVehicle] = {}
        self.links: dict[str, EndpointLink] = {}
        for name, connection in opts.vehicles.items():
            link = stack.enter_context(self._open(name, connection))
            self.links[name] = link
            client = VehicleClient(link, send_heartbeat=False,
                                   arena_origin=self.scenario.world.origin)
            self.vehicles[name] = SensedVehicle(name, client, self.scenario, seed)
        self.rover = next((n for n in opts.vehicles
                           if self.scenario.vehicles[n].kind is VehicleKind.ROVER),
                          next(iter(opts.vehicles)))
        self.feed: VehicleTimeFeed | None = None
        self.clock = stack.enter_context(self._open_clock())
        self.failures = 0

    def _open(self, name: str, connection: str) -> EndpointLink:
        try:
            return open_link_retrying(name, connection,
                                      self.opts.connect_timeout_s / self.opts.speedup,
                                      self.opts.signing_key,
                                      mavlink.MAV_COMP_ID_ONBOARD_COMPUTER)
        except MavlinkConnectionError as exc:
            raise SensorsError(f"{name}: {exc}") from None

    def _open_clock(self) -> ParticipantClock:
        endpoints = [link.endpoint for link in self.links.values()]

        def wake(timeout_s: float) -> bool:
            return any_readable(endpoints, timeout_s)
        if self.opts.vehicle_time:
            clock, self.feed = vehicle_clock(self.bus, self.opts.speedup, ROUND_PERIOD_S, wake,
                                             self.rover)
            return clock
        return WallClock(None, self.opts.speedup, self.opts.epoch_wall_s, ROUND_PERIOD_S, wake)

    # -- the recipe of a round -----------------------------------------------------------------
    def round(self, stop: StopFlag) -> bool:
        t_s = self.clock.advance(lambda: stop.requested)
        if t_s is None:
            return False
        # on the vehicles' own time, a round before their time was first heard is at no time
        # of theirs (t = 0): the vehicles are served (asked for their streams), but nothing is
        # sensed or put out stamped with it
        timeless = self.feed is not None and self.feed.time.heard_s is None
        self.take_messages(t_s)
        for vehicle in self.vehicles.values():
            vehicle.service(t_s)
            if not timeless:
                self.sense(vehicle, t_s)
                self.publish_truth(vehicle, t_s)
        self.clock.done(t_s)
        return True

    def take_messages(self, t_s: float) -> None:
        for name, link in self.links.items():
            for msg in link.endpoint.take():
                if self.feed is not None and hasattr(msg, "time_boot_ms"):
                    self.feed.hear(name, msg.time_boot_ms * 1e-3)
                self.vehicles[name].take(msg, t_s)

    def sense(self, vehicle: SensedVehicle, t_s: float) -> None:
        """The readings due at ``t_s`` from the vehicle's pose, on the bus."""
        sensing, timed = vehicle.sensing, vehicle.pose_now(t_s)
        if sensing is None or timed is None or not sensing.due(t_s):
            return
        sensing.sense(t_s, timed.pose)
        for scan in sensing.take_scans():
            self.put(f"coopnav/{vehicle.name}/obstacles", scan_to_json(scan))
        for look in sensing.take_target_scans():
            self.put(detections_key(vehicle.name), detections_to_json(look))

    def publish_truth(self, vehicle: SensedVehicle, t_s: float) -> None:
        """The pose taken for the truth (once a TRUTH_PERIOD_S), a collision when the disk
        meets a true obstacle, and (from the rover) the targets' truth."""
        timed = vehicle.pose_now(t_s)
        if timed is None:
            return
        x, y, z, yaw = timed.pose
        if vehicle.spec.kind is VehicleKind.ROVER:
            contact = vehicle.contacts.update(t_s, x, y)
            if contact is not None:
                log.warning("%s t=%.2f s: collision at (%.2f, %.2f) with obstacle %s",
                            vehicle.name, t_s, *contact.pos_m, contact.obstacles)
                self.put(f"coopnav/truth/{vehicle.name}/collision", {
                    "vehicle": vehicle.name, "stamp_s": t_s, "x_m": contact.pos_m[0],
                    "y_m": contact.pos_m[1], "obstacles": list(contact.obstacles)})
        if t_s >= vehicle.next_truth_s:
            vehicle.next_truth_s = max(vehicle.next_truth_s + TRUTH_PERIOD_S, t_s)
            self.put(f"coopnav/truth/{vehicle.name}/pose",
                     pose_to_json(vehicle.name, t_s, timed.pose,
                                  len(vehicle.contacts.contacts), timed.source.name.lower()))
        truth = vehicle.targets
        if truth is not None and vehicle.name == self.rover and t_s >= vehicle.next_targets_s:
            vehicle.next_targets_s = max(vehicle.next_targets_s + TRUTH_PERIOD_S, t_s)
            positions, velocities = truth.state_at(t_s)
            self.put(TRUTH_TARGETS_KEY, truth_targets_to_json(t_s, positions, velocities,
                                                              truth.radii_m))

    def put(self, key: str, payload: dict) -> None:
        try:
            self.bus.publish(key, payload)
        except (PayloadError, BusError) as exc:
            self.failures += 1
            log.warning("not published on %s: %s", key, exc)


def run_sensors(opts: SensorsOptions) -> int:
    """Follow the vehicles until SIGINT/SIGTERM; returns the exit status."""
    with contextlib.ExitStack() as stack:
        node = SensorsNode(opts, stack)
        stop = stack.enter_context(StopFlag())
        log.info("sensors of %s ready in %.2f s", ", ".join(node.vehicles), process_age_s())
        node.clock.ready()
        while not stop.requested and node.round(stop):
            pass
        for vehicle in node.vehicles.values():
            log.info("%s: %d scans, %d collisions", vehicle.name,
                     vehicle.sensing.scan_seq if vehicle.sensing else 0,
                     len(vehicle.contacts.contacts))
    return 0
