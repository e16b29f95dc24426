"""The ``coopnav sensors`` subcommand.

    coopnav sensors --scenario S --vehicle NAME=CONNECTION [--vehicle ...] [--seed N]
                    [--clock wall|vehicle] [--speedup K] [zenoh options]
"""

from __future__ import annotations

import argparse

from vehicles.cliargs import UsageError, clock_arguments, positive, signing_arguments
from vehicles.scenario import load_scenario
from fusion.bus.options import bus_config, zenoh_arguments
from fusion.clock.options import vehicle_time
from gcs.station.cli import vehicle_arguments, vehicles_of


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sensors", help="the simulated sensors of vehicles coopnav does not "
                                       "simulate (ArduPilot SITL, real vehicles)")
    p.add_argument("--scenario", required=True,
                   help="scenario file or built-in name: the true obstacles and targets, the "
                        "vehicles' sensors")
    vehicle_arguments(p, "; a connection of its own, not the ground station's")
    p.add_argument("--seed", type=int, default=None,
                   help="the sensors' random seed (default: the scenario's)")
    p.add_argument("--connect-timeout", type=positive, default=60.0,
                   help="simulated seconds to keep trying a link that cannot be opened (60)")
    clock_arguments(p)
    signing_arguments(p)
    zenoh_arguments(p)
    p.set_defaults(handler=_run_sensors, process=True)


def _run_sensors(args: argparse.Namespace) -> int:
    from sitl.sensors.process import SensorsOptions, run_sensors

    load_scenario(args.scenario)
    vehicles = vehicles_of(args)
    if args.clock == "lockstep":
        raise UsageError("--clock lockstep: coopnav sensors follows vehicles on their own "
                         "clock (use --clock vehicle or wall)")
    return run_sensors(SensorsOptions(args.scenario, vehicles, bus_config(args), args.seed,
                                      args.speedup, args.epoch, vehicle_time(args),
                                      args.signing_key, args.connect_timeout))
