"""The ``coopnav run`` and ``coopnav demo`` subcommands.

    coopnav run [--scenario paper] [--planner adp|potential|oracle] [--speedup 10|max]
                [--hold-timeout 60] [--out runs] [--no-uav] [--secure]
                [--mavlink-loss P] [--mavlink-dup P] [--mavlink-reorder P] [--mavlink-delay MS]
                [--mavlink-corrupt P] [--mavlink-seed N]
    coopnav demo [--scenario paper] [--speedup 10] [--out runs]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vehicles.cliargs import positive, speedup
from vehicles.scenario import load_scenario
from gcs.station.cli import planner_argument
from sitl.link.cli import fault_arguments, faults_of


def add_commands(sub: argparse._SubParsersAction) -> None:
    _add_run(sub)
    p = sub.add_parser("demo", help="fly the obstacle-free demonstration mission with both vehicles",
                       description="Start both SITL vehicles on free loopback ports and fly them "
                       "as a ground station would: upload a short obstacle-free route to each, "
                       "arm, take the quadrotor off, fly both in AUTO, land the quadrotor (RTL) "
                       "and hold the rover. Writes the telemetry received and a figure of both "
                       "tracks over the route's waypoints (docs/demo.md).")
    p.add_argument("--scenario", default="paper",
                   help="scenario file or built-in name whose arena and vehicles fly (paper); "
                        "the demo's own waypoints, not the scenario's goals")
    p.add_argument("--speedup", type=positive, default=10.0,
                   help="simulated seconds per wall second of both vehicles (10)")
    p.add_argument("--out", type=Path, default=Path("runs"),
                   help="folder for the demo's telemetry.jsonl and tracks.png (runs)")
    p.set_defaults(handler=_run_demo, process=False)


def _add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="fly a mission with every part as its own process, record it "
                                   "and sum it up")
    p.add_argument("--scenario", default="paper", help="scenario file or built-in name (paper)")
    planner_argument(p)
    p.add_argument("--speedup", type=speedup, default=10.0,
                   help="simulated seconds per wall second at the most, or max: as fast as "
                        "every process can go (10); the run flies the same at any speedup")
    p.add_argument("--hold-timeout", type=positive, default=60.0,
                   help="wall seconds a process may hold the world (stopped, stuck) before "
                        "the run fails naming it (60)")
    p.add_argument("--out", type=Path, default=Path("runs"), help="folder for the run (runs)")
    p.add_argument("--no-uav", action="store_true", help="the rover alone")
    p.add_argument("--secure", action="store_true",
                   help="MAVLink 2 signing on every vehicle link and zenoh user-password "
                        "authentication on every session, with a key and credentials made for "
                        "the run (owner-only files in the run's folder, removed at its end)")
    p.add_argument("--autopilot", choices=["coopnav", "ardupilot"], default="coopnav",
                   help="the vehicles: coopnav's own SITL on the lockstep clock (default), or "
                        "ArduPilot's own Copter and Rover SITL with coopnav sensors, every "
                        "process on the vehicles' clock (docs/ardupilot.md)")
    p.add_argument("--ardupilot", type=Path, default=None, metavar="DIR",
                   help="with --autopilot ardupilot: the folder of ArduPilot's SITL (bin/ and "
                        "params/; default: $COOPNAV_ARDUPILOT)")
    fault_arguments(p, "--mavlink-", "a lockstep coopnav linkproxy in front of each vehicle, "
                                      "with these faults each way: ")
    p.set_defaults(handler=_run_run, process=False)


def _run_run(args: argparse.Namespace) -> int:
    from gcs.planner.kinds import PlannerKind
    from sitl.run.options import RunOptions
    from sitl.run.main import run_main

    load_scenario(args.scenario)  # refuse a bad file before any process starts
    return run_main(RunOptions(args.scenario, PlannerKind(args.planner), args.speedup, args.out,
                               with_uav=not args.no_uav, hold_timeout_s=args.hold_timeout,
                               link_faults=faults_of(args, "mavlink_"),
                               link_seed=args.mavlink_seed, secure=args.secure,
                               autopilot=args.autopilot, ardupilot_dir=args.ardupilot))


def _run_demo(args: argparse.Namespace) -> int:
    from sitl.run.demo import run_demo

    return run_demo(args.scenario, args.speedup, args.out)
