"""The ``coopnav`` command line.

    coopnav run [--scenario paper] [--planner adp|potential|oracle] [--speedup 10|max]
                [--hold-timeout 60] [--out runs]
                [--no-uav]
    coopnav sitl quadrotor|rover --scenario FILE|NAME --sysid N --mavlink CONN [--speedup K] ...
    coopnav fusion [--policy kalman|last] [--rate 2] --zenoh-listen|--zenoh-connect ENDPOINT ...
    coopnav gcs --scenario FILE|NAME --vehicle ugv=CONN [--vehicle uav=CONN] [--planner adp] ...
    coopnav record --out FILE.mcap [--scenario FILE|NAME] --zenoh-listen|--zenoh-connect ...
    coopnav replay LOG.mcap [--plot FILE.png [--at T]] [--csv DIR] [--publish --zenoh-...]
    coopnav demo [--scenario paper] [--speedup 10] [--out runs]
    coopnav bench sitl [--speedups 1,5,10,...] [--json FILE]
    coopnav bench fusion [--json FILE]
    coopnav bench planners [--planner adp,potential,oracle] [--scenarios paper,random:50]
                           [--seed S] [--jobs 2] [--json FILE]
    coopnav bench system [--speedup 1,10,50,max] [--planner adp] [--json FILE]
    coopnav scenarios list | check FILE... | generate --count N [--seed S] --out DIR

A user error (bad argument, bad scenario, a connection that cannot open, a vehicle that refuses)
is one line on stderr and exit status 2; a mission that fails exits 1.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from pathlib import Path
from typing import Sequence

from vehicles.mavlink import MavlinkConnectionError
from fusion.bus import BusError
from vehicles.scenario import ScenarioError, VehicleKind, builtin_scenarios, load_scenario

from gcs.mavclient import VehicleError

log = logging.getLogger("coopnav")


class UsageError(Exception):
    """A command-line value that is not what was expected."""


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def _sysid(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer 1..254, got {text!r}") from None
    if not 1 <= value <= 254:
        raise argparse.ArgumentTypeError(f"expected an integer 1..254, got {text!r}")
    return value


def _hex_key(text: str) -> bytes:
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise argparse.ArgumentTypeError("expected 64 hex digits (a 32-byte key)") from None
    if len(key) != 32:
        raise argparse.ArgumentTypeError(f"expected 64 hex digits (a 32-byte key), got {len(text)}")
    return key


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def _speedups(text: str) -> tuple[float, ...]:
    """Speedups separated by commas; "max" is as fast as the processes go."""
    try:
        values = tuple(math.inf if v.strip().lower() == "max" else float(v)
                       for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers (or max) separated by commas, got "
                                         f"{text!r}") from None
    if not values or any(v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected positive numbers, got {text!r}")
    return values


def _vehicle(text: str) -> tuple[str, str]:
    name, sep, connection = text.partition("=")
    if not sep or not name or not connection:
        raise argparse.ArgumentTypeError(f"expected NAME=CONNECTION (e.g. "
                                         f"ugv=udpin:0.0.0.0:14550), got {text!r}")
    return name, connection


def _planner_choice(p: argparse.ArgumentParser, default: str = "adp") -> None:
    p.add_argument("--planner", choices=["adp", "potential", "oracle"], default=default,
                   help=f"the UGV's planner ({default})")


def _speedup(text: str) -> float:
    """A speedup > 0, or "max" (as fast as every process of the run can go)."""
    return math.inf if text.strip().lower() == "max" else _positive(text)


def _clock_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--clock", choices=["wall", "lockstep"], default="wall",
                   help="wall: simulated time is the wall clock times --speedup from --epoch "
                        "(default, for real vehicles and stock tools); lockstep: a participant "
                        "of coopnav run's lockstep clock on zenoh (coopnav/clock/**)")
    p.add_argument("--speedup", type=_speedup, default=1.0,
                   help="on the wall clock, simulated seconds per wall second (default 1); on "
                        "the lockstep clock the run's (K or max), for the record")
    p.add_argument("--epoch", type=float, default=None,
                   help="on the wall clock, the wall time (Unix s) of simulated t=0; "
                        "default: now")


def _zenoh_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to listen on (repeatable)")
    p.add_argument("--zenoh-mode", choices=["peer", "client"], default="peer")


def _bus_config(args: argparse.Namespace):
    from fusion.bus import BusConfig

    return BusConfig(mode=args.zenoh_mode, connect=tuple(args.zenoh_connect),
                     listen=tuple(args.zenoh_listen))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="coopnav", description="Cooperative UAV-UGV navigation in software-in-the-loop.")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("sitl", help="run one simulated MAVLink vehicle")
    p.add_argument("vehicle", choices=[k.value for k in VehicleKind])
    p.add_argument("--scenario", required=True, help="scenario file or built-in name (paper)")
    p.add_argument("--sysid", type=_sysid, required=True, help="MAVLink system id")
    p.add_argument("--mavlink", required=True,
                   help="pymavlink connection string, e.g. udpout:127.0.0.1:14550")
    _clock_arguments(p)
    p.add_argument("--gcs-timeout", type=_positive, default=5.0,
                   help="simulated seconds without a GCS heartbeat before the failsafe (5)")
    p.add_argument("--gcs-failsafe", choices=["hold", "rtl"], default="hold",
                   help="quadrotor failsafe action: hold (LOITER, default) or rtl")
    p.add_argument("--signing-key", type=_hex_key, default=None,
                   help="MAVLink 2 signing key (64 hex digits): refuse unsigned input")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: scenario's)")
    _zenoh_arguments(p)

    p = sub.add_parser("fusion", help="run the fusion node (zenoh)")
    p.add_argument("--policy", choices=["kalman", "last"], default="kalman",
                   help="kalman: filterpy fusion of every scan (default); last: the paper's "
                        "last-measurement-only rule")
    p.add_argument("--rate", type=_positive, default=1.0,
                   help="map publications per simulated second at the most, when the map has "
                        "changed (1)")
    _clock_arguments(p)
    _zenoh_arguments(p)

    p = sub.add_parser("run", help="fly a mission with every part as its own process, record it "
                                   "and sum it up")
    p.add_argument("--scenario", default="paper", help="scenario file or built-in name (paper)")
    _planner_choice(p)
    p.add_argument("--speedup", type=_speedup, default=10.0,
                   help="simulated seconds per wall second at the most, or max: as fast as "
                        "every process can go (10); the run flies the same at any speedup")
    p.add_argument("--hold-timeout", type=_positive, default=60.0,
                   help="wall seconds a process may hold the world (stopped, stuck) before "
                        "the run fails naming it (60)")
    p.add_argument("--out", type=Path, default=Path("runs"), help="folder for the run (runs)")
    p.add_argument("--no-uav", action="store_true", help="the rover alone")

    p = sub.add_parser("gcs", help="the ground-control mission planner (MAVLink + zenoh)")
    p.add_argument("--scenario", required=True,
                   help="scenario file or built-in name: the arena, goals and known obstacles")
    p.add_argument("--vehicle", type=_vehicle, action="append", required=True,
                   metavar="NAME=CONNECTION",
                   help="a vehicle of the scenario and its pymavlink connection string, e.g. "
                        "ugv=udpin:0.0.0.0:14551 (repeatable; the rover is required)")
    _planner_choice(p)
    _clock_arguments(p)
    p.add_argument("--connect-timeout", type=_positive, default=60.0,
                   help="simulated seconds to wait for each vehicle's heartbeat (60)")
    p.add_argument("--signing-key", type=_hex_key, default=None,
                   help="MAVLink 2 signing key (64 hex digits)")
    _zenoh_arguments(p)

    p = sub.add_parser("record", help="record coopnav/** to an MCAP log")
    p.add_argument("--out", type=Path, required=True, help="the .mcap file to write")
    p.add_argument("--scenario", default=None,
                   help="scenario file or name, attached to the log (and drawn for Foxglove)")
    p.add_argument("--planner", default="", help="the planner, for the run's metadata")
    p.add_argument("--seed", type=int, default=None, help="the run's seed, for its metadata")
    _clock_arguments(p)
    _zenoh_arguments(p)

    p = sub.add_parser("replay", help="measures, figure and tables of a recorded run; or play "
                                      "it back onto zenoh")
    p.add_argument("log", type=Path, help="the .mcap log")
    p.add_argument("--plot", type=Path, default=None, help="draw the paper's figure to FILE.png")
    p.add_argument("--at", type=float, default=None, metavar="T",
                   help="simulated time of the figure (default: the end)")
    p.add_argument("--csv", type=Path, default=None, metavar="DIR",
                   help="write one CSV table per channel")
    p.add_argument("--publish", action="store_true",
                   help="play the bus messages back onto zenoh in simulated time")
    p.add_argument("--speedup", type=_positive, default=1.0,
                   help="playback speed for --publish (simulated seconds per wall second)")
    _zenoh_arguments(p)

    p = sub.add_parser("demo", help="fly the obstacle-free demonstration mission with both vehicles")
    p.add_argument("--scenario", default="paper")
    p.add_argument("--speedup", type=_positive, default=10.0)
    p.add_argument("--out", type=Path, default=Path("runs"), help="folder for the log and plot")

    p = sub.add_parser("bench", help="benchmarks")
    bench = p.add_subparsers(dest="bench", required=True, metavar="BENCH")
    b = bench.add_parser("sitl", help="highest speedup at which each SITL vehicle still flies "
                                      "the 4-waypoint mission the same, and its CPU share")
    b.add_argument("--speedups", type=_speedups, default=(1, 5, 10, 20, 50, 100, 200))
    b.add_argument("--scenario", default="paper")
    b.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    b = bench.add_parser("fusion", help="map error of kalman and last fusion against the "
                                        "Cramer-Rao figure, and fusion throughput")
    b.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    b = bench.add_parser("system", help="the multi-process mission on a scenario at each "
                                        "speedup (and max): success, goal times, real-time "
                                        "factor, the clock's cost")
    b.add_argument("--speedup", type=_speedups, default=(1, 10, 50, math.inf),
                   help="speedups separated by commas, max for as fast as the processes go "
                        "(1,10,50,max)")
    b.add_argument("--scenario", default="paper")
    _planner_choice(b)
    b.add_argument("--out", type=Path, default=Path("runs/bench-system"))
    b.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    b = bench.add_parser("planners", help="success, time against the oracle, collisions and "
                                          "replan latency of each planner on each scenario")
    b.add_argument("--planner", default="adp,potential,oracle",
                   help="planners separated by commas (default adp,potential,oracle)")
    b.add_argument("--scenarios", default="paper,random:50",
                   help="built-in names, scenario files, directories of them and random:N "
                        "(N generated scenarios), separated by commas (default paper,random:50)")
    b.add_argument("--seed", type=int, default=0, help="seed of the random:N scenarios (0)")
    b.add_argument("--jobs", type=_count, default=1, help="worker processes (1)")
    b.add_argument("--json", type=Path, default=None, help="also write the results as JSON")

    p = sub.add_parser("scenarios", help="list or check scenario files")
    sc = p.add_subparsers(dest="scenarios", required=True, metavar="ACTION")
    sc.add_parser("list", help="the built-in scenarios")
    c = sc.add_parser("check", help="check scenario files; one line per file")
    c.add_argument("files", nargs="+")
    g = sc.add_parser("generate", help="write random scenarios, each checked feasible with the "
                                       "oracle planner")
    g.add_argument("--count", type=_count, required=True, help="how many scenarios")
    g.add_argument("--seed", type=int, default=0, help="random seed (0); the same seed gives "
                                                       "the same scenarios")
    g.add_argument("--out", type=Path, required=True, help="folder to write them to")
    return parser


def _configure_logging(verbosity: int, command: str) -> None:
    # the processes say what they are; the commands a user runs by hand say only what matters
    quiet = logging.INFO if command in ("sitl", "fusion", "gcs", "record") else logging.WARNING
    level = quiet if verbosity == 0 else logging.INFO if verbosity == 1 else logging.DEBUG
    logging.basicConfig(level=level, format="%(asctime)s %(name)s %(levelname)s: %(message)s")


def _run_sitl(args: argparse.Namespace) -> int:
    from sitl.process import SitlOptions, run_sitl

    load_scenario(args.scenario)  # refuse a bad file before any socket opens
    return run_sitl(SitlOptions(
        kind=VehicleKind(args.vehicle), scenario=args.scenario, sysid=args.sysid,
        mavlink=args.mavlink, speedup=args.speedup, gcs_timeout_s=args.gcs_timeout,
        gcs_failsafe_rtl=args.gcs_failsafe == "rtl", epoch_wall_s=args.epoch,
        signing_key=args.signing_key, seed=args.seed,
        bus=_bus_config(args) if args.zenoh_connect or args.zenoh_listen else None,
        lockstep=_lockstep(args)))


def _lockstep(args: argparse.Namespace) -> bool:
    """``--clock lockstep``, which needs a zenoh endpoint."""
    if args.clock != "lockstep":
        if math.isinf(args.speedup):
            raise UsageError("--speedup max: only with --clock lockstep (the wall clock needs "
                             "a number)")
        return False
    if not (args.zenoh_connect or args.zenoh_listen):
        raise UsageError("--clock lockstep: give --zenoh-connect or --zenoh-listen (the clock "
                         "is on zenoh)")
    return True


def _run_fusion(args: argparse.Namespace) -> int:
    from fusion.node import FusionOptions, run_fusion
    from fusion.obstacle_map import Policy

    return run_fusion(FusionOptions(policy=Policy(args.policy), rate_hz=args.rate,
                                    bus=_bus_config(args), speedup=args.speedup,
                                    epoch_wall_s=args.epoch, lockstep=_lockstep(args)))


def _run_run(args: argparse.Namespace) -> int:
    from gcs.planner import PlannerKind
    from gcs.run import RunOptions, run_main

    load_scenario(args.scenario)  # refuse a bad file before any process starts
    return run_main(RunOptions(args.scenario, PlannerKind(args.planner), args.speedup, args.out,
                               with_uav=not args.no_uav, hold_timeout_s=args.hold_timeout))


def _run_gcs(args: argparse.Namespace) -> int:
    from gcs.node import GcsOptions, run_gcs
    from gcs.planner import PlannerKind

    load_scenario(args.scenario)
    vehicles = dict(args.vehicle)
    if len(vehicles) != len(args.vehicle):
        raise UsageError("--vehicle: each vehicle once")
    if not (args.zenoh_connect or args.zenoh_listen):
        log.warning("gcs: no zenoh endpoint given: the fused map reaches it only from peers "
                    "that find it")
    return run_gcs(GcsOptions(args.scenario, vehicles, PlannerKind(args.planner),
                              _bus_config(args), args.speedup, args.epoch, args.connect_timeout,
                              signing_key=args.signing_key, lockstep=_lockstep(args)))


def _run_record(args: argparse.Namespace) -> int:
    from gcs.record import RecordOptions, run_recorder

    if args.scenario:
        load_scenario(args.scenario)
    if args.out.suffix != ".mcap":
        raise UsageError(f"--out {args.out}: expected a file name ending in .mcap")
    return run_recorder(RecordOptions(args.out, _bus_config(args), args.speedup, args.epoch,
                                      args.scenario, args.planner, args.seed,
                                      lockstep=_lockstep(args)))


def _run_replay(args: argparse.Namespace) -> int:
    from gcs.replay import ReplayOptions, run_replay

    if args.at is not None and args.plot is None:
        raise UsageError("--at: only with --plot")
    if args.publish and not (args.zenoh_connect or args.zenoh_listen):
        raise UsageError("--publish: give --zenoh-connect or --zenoh-listen")
    return run_replay(ReplayOptions(args.log, args.plot, args.at, args.csv, args.publish,
                                    args.speedup, _bus_config(args) if args.publish else None))


def _run_demo(args: argparse.Namespace) -> int:
    from gcs.demo import run_demo

    return run_demo(args.scenario, args.speedup, args.out)


def _run_bench(args: argparse.Namespace) -> int:
    from sitl.bench import bench_fusion, bench_sitl

    if args.bench == "planners":
        from sitl.bench_planners import BenchError, bench_planners

        try:
            return bench_planners(args.planner, args.scenarios, args.seed, args.jobs, args.json)
        except BenchError as exc:
            raise UsageError(str(exc)) from None
    if args.bench == "fusion":
        return bench_fusion(args.json)
    if args.bench == "system":
        from gcs.planner import PlannerKind
        from sitl.bench_system import bench_system

        load_scenario(args.scenario)
        return bench_system(args.scenario, PlannerKind(args.planner), args.speedup, args.out,
                            args.json)
    return bench_sitl(args.scenario, args.speedups, args.json)


def _run_scenarios(args: argparse.Namespace) -> int:
    if args.scenarios == "list":
        for name in builtin_scenarios():
            s = load_scenario(name)
            print(f"{name}: {s.description}")
        return 0
    if args.scenarios == "generate":
        from gcs.scenariogen import GenerationError, write_scenarios

        try:
            paths = write_scenarios(args.count, args.seed, args.out)
        except (GenerationError, OSError) as exc:
            raise UsageError(f"scenarios generate: {exc}") from None
        for path in paths:
            print(path)
        return 0
    status = 0
    for f in args.files:
        try:
            s = load_scenario(f)
            print(f"{f}: ok ({len(s.obstacles)} obstacles, {len(s.goals)} goals, "
                  f"{len(s.vehicles)} vehicles)")
        except ScenarioError as exc:
            print(str(exc))
            status = 2
    return status


def _command_errors() -> tuple[type[Exception], ...]:
    """The one-line errors of the commands' own modules."""
    from gcs.mcaplog import LogError
    from gcs.node import GcsError
    from gcs.planner import PlanError
    from gcs.run import RunError

    return (LogError, GcsError, PlanError, RunError)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _configure_logging(args.verbose, args.command)
    handlers = {"run": _run_run, "sitl": _run_sitl, "fusion": _run_fusion, "gcs": _run_gcs,
                "record": _run_record, "replay": _run_replay, "demo": _run_demo,
                "bench": _run_bench, "scenarios": _run_scenarios}
    try:
        return handlers[args.command](args)
    except (ScenarioError, MavlinkConnectionError, VehicleError, UsageError, BusError,
            *_command_errors()) as exc:
        print(f"coopnav: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file or folder that cannot be written or read
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"coopnav: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
