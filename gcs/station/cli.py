"""The ``coopnav gcs`` subcommand: the ground-control mission planner process.

    coopnav gcs --scenario FILE|NAME --vehicle ugv=CONN [--vehicle uav=CONN] [--planner adp] ...
"""

from __future__ import annotations

import argparse
import logging

from vehicles.cliargs import (UsageError, clock_arguments, nonnegative, positive,
                              signing_arguments)
from vehicles.scenario import load_scenario
from fusion.bus.options import bus_config, has_endpoint, zenoh_arguments
from fusion.clock.options import lockstep, vehicle_time

log = logging.getLogger("coopnav")


def vehicle_connection(text: str) -> tuple[str, str]:
    name, sep, connection = text.partition("=")
    if not sep or not name or not connection:
        raise argparse.ArgumentTypeError(f"expected NAME=CONNECTION (e.g. "
                                         f"ugv=udpin:0.0.0.0:14550), got {text!r}")
    return name, connection


def vehicle_arguments(p: argparse.ArgumentParser, what: str) -> None:
    """``--vehicle NAME=CONNECTION``, repeatable; ``what`` ends its help."""
    p.add_argument("--vehicle", type=vehicle_connection, action="append", required=True,
                   metavar="NAME=CONNECTION",
                   help="a vehicle of the scenario and its pymavlink connection string, e.g. "
                        f"ugv=udpin:0.0.0.0:14551 (repeatable{what})")


def vehicles_of(args: argparse.Namespace) -> dict[str, str]:
    """The ``--vehicle`` options as name -> connection; each vehicle once."""
    vehicles = dict(args.vehicle)
    if len(vehicles) != len(args.vehicle):
        raise UsageError("--vehicle: each vehicle once")
    return vehicles


def planner_argument(p: argparse.ArgumentParser, default: str = "adp") -> None:
    p.add_argument("--planner", choices=["adp", "potential", "oracle"], default=default,
                   help=f"the UGV's planner ({default})")


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("gcs", help="the ground-control mission planner (MAVLink + zenoh)")
    p.add_argument("--scenario", required=True,
                   help="scenario file or built-in name: the arena, goals and known obstacles")
    vehicle_arguments(p, "; the rover is required")
    planner_argument(p)
    clock_arguments(p)
    p.add_argument("--rejoin", action="store_true",
                   help="on the lockstep clock: a ground station started again in a run; it "
                        "rejoins the clock and takes the mission over")
    p.add_argument("--linkproxy", action="store_true",
                   help="on the lockstep clock: the MAVLink links go through lockstep "
                        "coopnav linkproxy processes (take what they pass on)")
    p.add_argument("--connect-timeout", type=positive, default=60.0,
                   help="simulated seconds to wait for each vehicle's link and heartbeat: a "
                        "vehicle still starting is tried again until then (60)")
    p.add_argument("--ready-timeout", type=positive, default=120.0,
                   help="simulated seconds for every vehicle to be ready to fly (GPS fix, EKF, "
                        "home, pre-arm checks, its parameters set) and armed; a refused arming "
                        "is tried again until then (120)")
    p.add_argument("--tracking-margin", type=nonnegative, default=0.0, metavar="M",
                   help="metres of clearance the planner keeps beyond the rover's radius for "
                        "how closely it keeps to its path: 0 for coopnav's own SITL (default), "
                        "0.1 for ArduPilot's skid-steer rover (docs/ardupilot.md)")
    signing_arguments(p)
    zenoh_arguments(p)
    p.set_defaults(handler=_run_gcs, process=True)


def _run_gcs(args: argparse.Namespace) -> int:
    from gcs.station.node import GcsOptions, run_gcs
    from gcs.planner.kinds import PlannerKind

    load_scenario(args.scenario)
    vehicles = vehicles_of(args)
    if not has_endpoint(args):
        log.warning("gcs: no zenoh endpoint given: the fused map reaches it only from peers "
                    "that find it")
    return run_gcs(GcsOptions(args.scenario, vehicles, PlannerKind(args.planner),
                              bus_config(args), args.speedup, args.epoch, args.connect_timeout,
                              signing_key=args.signing_key, lockstep=lockstep(args),
                              linkproxy=args.linkproxy, rejoin=args.rejoin,
                              vehicle_time=vehicle_time(args),
                              ready_timeout_s=args.ready_timeout,
                              tracking_margin_m=args.tracking_margin))
