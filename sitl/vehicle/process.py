"""``coopnav sitl quadrotor|rover``: one simulated vehicle as an OS process on a MAVLink link.

A thin shell around :class:`~sitl.vehicle.simvehicle.SimVehicle`. Each round of its clock is a recipe:
take the messages the ground station sent at the round's start (on the lockstep clock of
``coopnav run``, exactly those sent in earlier rounds), step the vehicle to the round's end,
put its scans, looks for targets and true pose (the rover also the targets' truth) on the bus,
and say the round is done. On the wall clock
(``--clock wall``, the default) a round is now: the vehicle steps to the present, then takes
what has arrived; the next round comes at the next physics step or when a message arrives. SIGINT and SIGTERM end it
cleanly.
"""

from __future__ import annotations

import contextlib
import logging
from dataclasses import dataclass

from vehicles.clock import round_start_s
from vehicles.mavlink import AUTOPILOT_COMPONENT, MavlinkEndpoint
from vehicles.scenario import VehicleKind, load_scenario
from vehicles.signals import StopFlag, freeze_heap, process_age_s
from fusion.bus.session import Bus
from fusion.bus.config import BusConfig
from fusion.clock.participant import LockstepClock, ParticipantClock
from fusion.clock.wall import WallClock
from fusion.clock.protocol import mavlink_stream
from fusion.bus.schemas import TRUTH_TARGETS_KEY
from fusion.bus.codecs import (detections_key, detections_to_json, pose_to_json, scan_to_json,
                               truth_targets_to_json)
from sitl.vehicle.autopilot import AutopilotConfig
from sitl.vehicle.simvehicle import DEFAULT_DT_S, SimVehicle, detect_rng, vehicle_rng
from sitl.vehicle.targets import TargetTruth

log = logging.getLogger(__name__)

#: The shortest wall time between rounds on the wall clock when no input arrives.
MIN_WAKE_WALL_S = 0.002
#: simulated seconds between true poses on ``coopnav/truth/<vehicle>/pose``
TRUTH_PERIOD_S = 0.1


@dataclass(frozen=True)
class SitlOptions:
    kind: VehicleKind
    scenario: str
    sysid: int
    mavlink: str
    speedup: float = 1.0
    gcs_timeout_s: float = 5.0
    gcs_failsafe_rtl: bool = False
    epoch_wall_s: float | None = None
    signing_key: bytes | None = None
    dt_s: float = DEFAULT_DT_S
    seed: int | None = None
    bus: BusConfig | None = None  # zenoh: publish scans and truth when given
    #: on the lockstep clock of a run (needs ``bus``), else on the wall clock
    lockstep: bool = False
    #: on the lockstep clock, the link goes through a ``coopnav linkproxy`` participant: count
    #: what it passes on (``mavlink/<vehicle>/down/proxied``), not what the ground station sent
    linkproxy: bool = False
    #: the local frame starts at the vehicle's start (ArduPilot's EKF origin), not the arena's
    #: corner
    origin_at_start: bool = False


def build_vehicle(opts: SitlOptions) -> SimVehicle:
    scenario = load_scenario(opts.scenario)
    spec = scenario.vehicle_of_kind(opts.kind)
    config = AutopilotConfig(sysid=opts.sysid, gcs_timeout_s=opts.gcs_timeout_s,
                             gcs_failsafe_rtl=opts.gcs_failsafe_rtl,
                             origin_at_start=opts.origin_at_start)
    seed = scenario.mission.seed if opts.seed is None else opts.seed
    return SimVehicle(spec, scenario, config, vehicle_rng(seed, opts.sysid), opts.dt_s,
                      sensing=opts.bus is not None, targets=TargetTruth.of(scenario, seed),
                      detect_rng=detect_rng(seed, opts.sysid))


def run_sitl(opts: SitlOptions) -> int:
    """Run one vehicle until SIGINT/SIGTERM; returns the exit status."""
    vehicle = build_vehicle(opts)
    name = vehicle.spec.name
    with contextlib.ExitStack() as stack:
        link = stack.enter_context(MavlinkEndpoint(opts.mavlink, opts.sysid, AUTOPILOT_COMPONENT,
                                                   opts.signing_key))
        bus = stack.enter_context(Bus(opts.bus)) if opts.bus is not None else None
        clock = stack.enter_context(open_clock(opts, bus, link, name))
        stop = stack.enter_context(StopFlag())
        freeze_heap()
        log.info("%s sysid %d on %s, %s%s", name, opts.sysid, opts.mavlink,
                 "lockstep" if opts.lockstep else f"speedup {opts.speedup:g}",
                 ", publishing on zenoh" if bus else "")
        log.info("%s ready in %.2f s", name, process_age_s())
        down, up = mavlink_stream(name, "down", opts.linkproxy), mavlink_stream(name, "up")
        if isinstance(clock, LockstepClock):  # a ground station that ended: its last words
            clock.on_trim = lambda totals: _trim(link, totals, down)
        clock.ready()
        next_truth_s = next_targets_s = 0.0
        while not stop.requested:
            before = clock.now_s
            t_s = clock.advance(lambda: stop.requested)
            if t_s is None:
                break
            # the messages are taken at the round's start: on the lockstep clock the last
            # grant, where the vehicle is; on the wall clock now (a vehicle that was slow to
            # start has to catch up with the world first)
            step_to(link, vehicle, round_start_s(opts.lockstep, before, t_s) or 0.0)
            if not receive_commands(link, vehicle, clock, down, stop):
                break
            step_to(link, vehicle, t_s)
            publish_scans(bus, vehicle)
            next_truth_s = publish_truth(bus, vehicle, next_truth_s)
            next_targets_s = publish_target_truth(bus, vehicle, next_targets_s)
            clock.done(t_s, {up: link.sent})
        log.info("%s stopped at t=%.2f s, %d collisions", name, vehicle.t_s,
                 vehicle.autopilot.counters.collisions)
        if link.bad_data:
            reasons = ", ".join(f"{r}: {n}" for r, n in sorted(link.bad_reasons.items()))
            log.warning("%s ignored %d bad datagrams (%s)", name, link.bad_data, reasons)
        if link.peers is not None and link.peers.foreign:
            log.warning("%s dropped %d datagrams of senders other than its peer",
                        name, link.peers.foreign)
    return 0


def _trim(link: MavlinkEndpoint, totals: dict[str, int], stream: str) -> None:
    if stream in totals:
        dropped = link.trim_to(totals[stream])
        log.info("the ground station ended: %d messages of its last round dropped", dropped)


def open_clock(opts: SitlOptions, bus: Bus | None, link: MavlinkEndpoint,
               name: str) -> ParticipantClock:
    """The lockstep clock of a run, or the wall clock with a round per physics step (at least
    MIN_WAKE_WALL_S apart at high speedups) that ends early when a message arrives."""
    if opts.lockstep:
        if bus is None:
            raise ValueError("the lockstep clock needs the zenoh bus")
        return LockstepClock(bus, name)
    return WallClock(None, opts.speedup, opts.epoch_wall_s,
                     max(opts.dt_s, MIN_WAKE_WALL_S * opts.speedup), link.readable)


def receive_commands(link: MavlinkEndpoint, vehicle: SimVehicle, clock: ParticipantClock,
                     stream: str, stop: StopFlag) -> bool:
    """Hand the vehicle what the ground station sent (on the lockstep clock, exactly what it
    counted as sent); False if a stop came while waiting for it."""
    total = clock.expected(stream) if isinstance(clock, LockstepClock) else None
    msgs = link.take(total, lambda: stop.requested)
    if msgs is None:
        return False
    for msg in msgs:
        send_all(link, vehicle, vehicle.receive(msg))
    vehicle.autopilot.bad_input_count = link.bad_data
    return True


def step_to(link: MavlinkEndpoint, vehicle: SimVehicle, t_s: float) -> None:
    send_all(link, vehicle, vehicle.advance_to(t_s))


def publish_scans(bus: Bus | None, vehicle: SimVehicle) -> None:
    """Each new scan on ``coopnav/<vehicle>/obstacles``, and each look for targets on
    ``coopnav/<vehicle>/targets``."""
    scans, looks = vehicle.take_scans(), vehicle.take_target_scans()
    if bus is None:
        return
    for scan in scans:
        bus.publish(f"coopnav/{vehicle.spec.name}/obstacles", scan_to_json(scan))
    for look in looks:
        bus.publish(detections_key(vehicle.spec.name), detections_to_json(look))


def publish_target_truth(bus: Bus | None, vehicle: SimVehicle, due_s: float) -> float:
    """The targets' true states on ``coopnav/truth/targets`` once a TRUTH_PERIOD_S, from the
    rover (the one vehicle every mission has; the UAV computes the same truth for its sensor
    but does not repeat it); returns when the next one is due."""
    truth = vehicle.targets
    if bus is None or truth is None or vehicle.is_copter or vehicle.t_s < due_s:
        return due_s
    positions, velocities = truth.state_at(vehicle.t_s)
    bus.publish(TRUTH_TARGETS_KEY, truth_targets_to_json(vehicle.t_s, positions, velocities,
                                                         truth.radii_m))
    return max(due_s + TRUTH_PERIOD_S, vehicle.t_s)


def publish_truth(bus: Bus | None, vehicle: SimVehicle, due_s: float) -> float:
    """The true pose and collision count on ``coopnav/truth/<vehicle>/pose`` once a
    TRUTH_PERIOD_S (for the record only); returns when the next one is due."""
    if bus is None or vehicle.t_s < due_s:
        return due_s
    nav = vehicle.nav()
    x, y, z = nav.pos_enu_m
    bus.publish(f"coopnav/truth/{vehicle.spec.name}/pose",
                pose_to_json(vehicle.spec.name, vehicle.t_s, (x, y, z, nav.yaw_rad),
                             len(vehicle.collisions)))
    return max(due_s + TRUTH_PERIOD_S, vehicle.t_s)


def send_all(link: MavlinkEndpoint, vehicle: SimVehicle, msgs: list) -> None:
    """Send what the vehicle says; its STATUSTEXT events also go to the log."""
    for msg in msgs:
        link.send(msg)
        if msg.get_type() == "STATUSTEXT":
            log.info("%s t=%.2f s: %s", vehicle.spec.name, vehicle.t_s,
                     msg.text.decode("utf-8", "replace") if isinstance(msg.text, bytes) else msg.text)
