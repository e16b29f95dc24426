"""The ``coopnav`` command line.

    coopnav sitl quadrotor|rover --scenario FILE|NAME --sysid N --mavlink CONN [--speedup K] ...
    coopnav demo [--scenario paper] [--speedup 10] [--out runs]
    coopnav bench sitl [--speedups 1,5,10,...] [--json FILE]
    coopnav bench fusion [--json FILE]
    coopnav bench planners [--planner adp,potential,oracle] [--scenarios paper,random:50]
                           [--seed S] [--jobs 2] [--json FILE]
    coopnav scenarios list | check FILE... | generate --count N [--seed S] --out DIR

A user error (bad argument, bad scenario, a connection that cannot open, a vehicle that refuses)
is one line on stderr and exit status 2; a mission that fails exits 1.
"""

from __future__ import annotations

import argparse
import logging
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
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") \
            from None
    if not values or any(v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected positive numbers, got {text!r}")
    return values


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
    p.add_argument("--speedup", type=_positive, default=1.0,
                   help="simulated seconds per wall second (default 1)")
    p.add_argument("--gcs-timeout", type=_positive, default=5.0,
                   help="simulated seconds without a GCS heartbeat before the failsafe (5)")
    p.add_argument("--gcs-failsafe", choices=["hold", "rtl"], default="hold",
                   help="quadrotor failsafe action: hold (LOITER, default) or rtl")
    p.add_argument("--epoch", type=float, default=None,
                   help="wall-clock time (Unix s) of simulated t=0; default: now")
    p.add_argument("--signing-key", type=_hex_key, default=None,
                   help="MAVLink 2 signing key (64 hex digits): refuse unsigned input")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: scenario's)")
    _zenoh_arguments(p)

    p = sub.add_parser("fusion", help="run the fusion node (zenoh)")
    p.add_argument("--policy", choices=["kalman", "last"], default="kalman",
                   help="kalman: filterpy fusion of every scan (default); last: the paper's "
                        "last-measurement-only rule")
    p.add_argument("--rate", type=_positive, default=2.0,
                   help="map publications per simulated second (2)")
    p.add_argument("--speedup", type=_positive, default=1.0,
                   help="simulated seconds per wall second (default 1)")
    p.add_argument("--epoch", type=float, default=None,
                   help="wall-clock time (Unix s) of simulated t=0; default: now")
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
    quiet = logging.INFO if command in ("sitl", "fusion") else logging.WARNING  # say what it is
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
        bus=_bus_config(args) if args.zenoh_connect or args.zenoh_listen else None))


def _run_fusion(args: argparse.Namespace) -> int:
    from fusion.node import FusionOptions, run_fusion
    from fusion.obstacle_map import Policy

    return run_fusion(FusionOptions(policy=Policy(args.policy), rate_hz=args.rate,
                                    bus=_bus_config(args), speedup=args.speedup,
                                    epoch_wall_s=args.epoch))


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


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _configure_logging(args.verbose, args.command)
    handlers = {"sitl": _run_sitl, "fusion": _run_fusion, "demo": _run_demo, "bench": _run_bench,
                "scenarios": _run_scenarios}
    try:
        return handlers[args.command](args)
    except (ScenarioError, MavlinkConnectionError, VehicleError, UsageError, BusError) as exc:
        print(f"coopnav: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
