"""``coopnav sitl quadrotor|rover``: one simulated vehicle as an OS process on a MAVLink link.

A thin shell around :class:`~sitl.vehicle.SimVehicle`: it maps the wall clock to simulated time,
hands each received message to the vehicle, steps it to the present and sends what it says.
SIGINT and SIGTERM end it cleanly.
"""

from __future__ import annotations

import logging
import signal
import time
from dataclasses import dataclass

import numpy as np

from vehicles.clock import SimClock
from vehicles.mavlink import AUTOPILOT_COMPONENT, MavlinkEndpoint
from vehicles.scenario import VehicleKind, load_scenario
from sitl.autopilot import AutopilotConfig
from sitl.vehicle import DEFAULT_DT_S, SimVehicle

log = logging.getLogger(__name__)

#: The shortest sleep of the main loop (wall seconds) when no input arrives.
MIN_WAKE_WALL_S = 0.002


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


class StopFlag:
    """Set by SIGINT or SIGTERM; the previous handlers come back on exit."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: dict[int, object] = {}

    def _handler(self, signum: int, frame: object) -> None:
        self.requested = True

    def __enter__(self) -> "StopFlag":
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)


def build_vehicle(opts: SitlOptions) -> SimVehicle:
    scenario = load_scenario(opts.scenario)
    spec = scenario.vehicle_of_kind(opts.kind)
    config = AutopilotConfig(sysid=opts.sysid, gcs_timeout_s=opts.gcs_timeout_s,
                             gcs_failsafe_rtl=opts.gcs_failsafe_rtl)
    seed = scenario.mission.seed if opts.seed is None else opts.seed
    rng = np.random.default_rng([seed, opts.sysid])
    return SimVehicle(spec, scenario, config, rng, opts.dt_s)


def run_sitl(opts: SitlOptions) -> int:
    """Run one vehicle until SIGINT/SIGTERM; returns the exit status."""
    vehicle = build_vehicle(opts)
    clock = SimClock(opts.speedup, opts.epoch_wall_s if opts.epoch_wall_s else time.time())
    with MavlinkEndpoint(opts.mavlink, opts.sysid, AUTOPILOT_COMPONENT,
                         opts.signing_key) as link, StopFlag() as stop:
        log.info("%s sysid %d on %s, speedup %g", vehicle.spec.name, opts.sysid, opts.mavlink,
                 opts.speedup)
        while not stop.requested:
            receive_commands(link, vehicle)
            step_to_present(link, vehicle, clock)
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
