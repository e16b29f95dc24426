"""``coopnav sitl quadrotor|rover``: one simulated vehicle as an OS process on a MAVLink link.

A thin shell around :class:`~sitl.vehicle.SimVehicle`: it maps the wall clock to simulated time,
hands each received message to the vehicle, steps it to the present and sends what it says.
SIGINT and SIGTERM end it cleanly.
"""

from __future__ import annotations

import contextlib
import logging
import time
from dataclasses import dataclass

import numpy as np

from vehicles.clock import SimClock
from vehicles.mavlink import AUTOPILOT_COMPONENT, MavlinkEndpoint
from vehicles.scenario import VehicleKind, load_scenario
from vehicles.signals import StopFlag, freeze_heap
from fusion.bus import Bus, BusConfig
from fusion.schemas import pose_to_json, scan_to_json
from sitl.autopilot import AutopilotConfig
from sitl.vehicle import DEFAULT_DT_S, SimVehicle

log = logging.getLogger(__name__)

#: The shortest sleep of the main loop (wall seconds) when no input arrives.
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


def build_vehicle(opts: SitlOptions) -> SimVehicle:
    scenario = load_scenario(opts.scenario)
    spec = scenario.vehicle_of_kind(opts.kind)
    config = AutopilotConfig(sysid=opts.sysid, gcs_timeout_s=opts.gcs_timeout_s,
                             gcs_failsafe_rtl=opts.gcs_failsafe_rtl)
    seed = scenario.mission.seed if opts.seed is None else opts.seed
    rng = np.random.default_rng([seed, opts.sysid])
    return SimVehicle(spec, scenario, config, rng, opts.dt_s, sensing=opts.bus is not None)


def run_sitl(opts: SitlOptions) -> int:
    """Run one vehicle until SIGINT/SIGTERM; returns the exit status."""
    vehicle = build_vehicle(opts)
    freeze_heap()
    clock = SimClock(opts.speedup, opts.epoch_wall_s if opts.epoch_wall_s else time.time())
    with contextlib.ExitStack() as stack:
        link = stack.enter_context(MavlinkEndpoint(opts.mavlink, opts.sysid, AUTOPILOT_COMPONENT,
                                                   opts.signing_key))
        bus = stack.enter_context(Bus(opts.bus)) if opts.bus is not None else None
        stop = stack.enter_context(StopFlag())
        log.info("%s sysid %d on %s, speedup %g%s", vehicle.spec.name, opts.sysid, opts.mavlink,
                 opts.speedup, ", publishing on zenoh" if bus else "")
        next_truth_s = 0.0
        while not stop.requested:
            receive_commands(link, vehicle)
            step_to_present(link, vehicle, clock)
            publish_scans(bus, vehicle)
            next_truth_s = publish_truth(bus, vehicle, next_truth_s)
            wait_for_input_or_next_step(link, vehicle, clock)
        log.info("%s stopped at t=%.2f s, %d collisions", vehicle.spec.name, vehicle.t_s,
                 vehicle.autopilot.counters.collisions)
        if link.bad_data:
            reasons = ", ".join(f"{r}: {n}" for r, n in sorted(link.bad_reasons.items()))
            log.warning("%s ignored %d bad datagrams (%s)", vehicle.spec.name, link.bad_data,
                        reasons)
    return 0


def receive_commands(link: MavlinkEndpoint, vehicle: SimVehicle) -> None:
    for msg in link.poll():
        send_all(link, vehicle, vehicle.receive(msg))
    vehicle.autopilot.bad_input_count = link.bad_data


def step_to_present(link: MavlinkEndpoint, vehicle: SimVehicle, clock: SimClock) -> None:
    send_all(link, vehicle, vehicle.advance_to(clock.now()))


def publish_scans(bus: Bus | None, vehicle: SimVehicle) -> None:
    """Each new scan on ``coopnav/<vehicle>/obstacles``."""
    scans = vehicle.take_scans()
    if bus is None:
        return
    for scan in scans:
        bus.publish(f"coopnav/{vehicle.spec.name}/obstacles", scan_to_json(scan))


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


def wait_for_input_or_next_step(link: MavlinkEndpoint, vehicle: SimVehicle,
                                clock: SimClock) -> None:
    """Sleep until input arrives or the next step is due; at high speedups the steps due are
    taken in batches, at most every MIN_WAKE_WALL_S, so the loop does not spin per step."""
    next_step_s = vehicle.t_s + vehicle.dt_s
    link.readable(max(clock.wall_seconds(next_step_s - clock.now()), MIN_WAKE_WALL_S))
