"""The system-level subcommands: ``run``, ``demo``, ``bench`` and ``scenarios``.

    coopnav run [--scenario paper] [--planner adp|potential|oracle] [--speedup 10|max]
                [--hold-timeout 60] [--out runs] [--no-uav] [--secure]
                [--mavlink-loss P] [--mavlink-dup P] [--mavlink-reorder P] [--mavlink-delay MS]
                [--mavlink-corrupt P] [--mavlink-seed N]
    coopnav linkproxy --listen CONN --to CONN [--loss P] [--dup P] [--reorder P] [--delay MS]
                      [--corrupt P] [--seed N] [--clock lockstep --name N --streams UP,DOWN ...]
    coopnav demo [--scenario paper] [--speedup 10] [--out runs]
    coopnav bench sitl [--speedups 1,5,10,...] [--json FILE]
    coopnav bench fusion [--json FILE]
    coopnav bench planners [--planner adp,potential,oracle] [--scenarios paper,random:50]
                           [--seed S] [--jobs 2] [--json FILE]
    coopnav bench system [--speedup 1,10,50,max] [--planner adp] [--json FILE]
    coopnav bench targets [--scenarios targets,random:20] [--seed S] [--jobs 2] [--json FILE]
    coopnav bench faults [--faults NAMES] [--json FILE]
    coopnav bench soak [--sim-hours 2] [--json FILE]
    coopnav scenarios list | check FILE...
    coopnav scenarios generate --count N [--seed S] [--family mixed|passage|targets] --out DIR
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from vehicles.cliargs import (UsageError, count, milliseconds, positive, probability, speedup,
                              speedups)
from vehicles.scenario import ScenarioError, builtin_scenarios, load_scenario
from fusion.cli import bus_config, lockstep, zenoh_arguments
from gcs.station.cli import planner_argument


def add_commands(sub: argparse._SubParsersAction) -> None:
    _add_run(sub)
    _add_linkproxy(sub)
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
    _add_bench(sub)
    _add_scenarios(sub)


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
    _fault_arguments(p, "--mavlink-", "a lockstep coopnav linkproxy in front of each vehicle, "
                                      "with these faults each way: ")
    p.set_defaults(handler=_run_run, process=False)


def _fault_arguments(p: argparse.ArgumentParser, prefix: str, what: str) -> None:
    """The faults of a link: ``PREFIXloss`` and the others (``what`` heads their help)."""
    p.add_argument(f"{prefix}loss", type=probability, default=0.0, metavar="P",
                   help=f"{what}the probability that a datagram is lost (0)")
    p.add_argument(f"{prefix}dup", type=probability, default=0.0, metavar="P",
                   help="the probability that a datagram arrives twice (0)")
    p.add_argument(f"{prefix}reorder", type=probability, default=0.0, metavar="P",
                   help="the probability that a datagram is held back 250 ms, so that later "
                        "ones overtake it (0)")
    p.add_argument(f"{prefix}delay", type=milliseconds, default=0.0, metavar="MS",
                   help="latency added to every datagram, in (simulated) milliseconds (0)")
    p.add_argument(f"{prefix}corrupt", type=probability, default=0.0, metavar="P",
                   help="the probability that a bit of a datagram is flipped (0)")
    p.add_argument(f"{prefix}seed", type=int, default=0, metavar="N",
                   help="seed of the faults' draws (0): the same seed, the same faults")


def _faults(args: argparse.Namespace, prefix: str):
    from sitl.system.linkfaults import LinkFaults

    get = lambda name: getattr(args, f"{prefix}{name}")  # noqa: E731
    return LinkFaults(loss=get("loss"), dup=get("dup"), reorder=get("reorder"),
                      delay_s=get("delay") / 1000.0, corrupt=get("corrupt"))


def _add_linkproxy(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("linkproxy", help="a MAVLink datagram proxy with loss, duplication, "
                                         "reordering, delay and corruption")
    p.add_argument("--listen", required=True, metavar="CONN",
                   help="one side: a pymavlink UDP connection string, e.g. "
                        "udpin:127.0.0.1:14560 (listen, answer the last sender)")
    p.add_argument("--to", required=True, metavar="CONN",
                   help="the other side, e.g. udpout:127.0.0.1:14550 (send there)")
    _fault_arguments(p, "--", "each way: ")
    p.add_argument("--clock", choices=["wall", "lockstep"], default="wall",
                   help="wall: delays in wall time (default); lockstep: a participant of "
                        "coopnav run's lockstep clock, delays in simulated time")
    p.add_argument("--name", default="linkproxy",
                   help="on the lockstep clock, the participant's name (linkproxy)")
    p.add_argument("--streams", default=None, metavar="UP,DOWN",
                   help="on the lockstep clock, the streams the --listen side and the --to "
                        "side send on, e.g. mavlink/ugv/up,mavlink/ugv/down; the proxy passes "
                        "them on as UP/proxied and DOWN/proxied")
    zenoh_arguments(p)
    p.set_defaults(handler=_run_linkproxy, process=True, speedup=1.0)


def _run_linkproxy(args: argparse.Namespace) -> int:
    from sitl.system.linkproxy import LinkProxyError, ProxyOptions, run_linkproxy

    on_lockstep = lockstep(args)
    streams = ("", "")
    if on_lockstep:
        parts = tuple(args.streams.split(",")) if args.streams else ()
        if len(parts) != 2 or not all(parts):
            raise UsageError("linkproxy --clock lockstep: give --streams UP,DOWN (two stream "
                             "names separated by a comma)")
        streams = parts
    try:
        return run_linkproxy(ProxyOptions(args.listen, args.to, _faults(args, ""), args.seed,
                                          on_lockstep, args.name, streams,
                                          bus_config(args) if on_lockstep else None))
    except LinkProxyError as exc:
        raise UsageError(str(exc)) from None


def _add_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmarks")
    p.set_defaults(handler=_run_bench, process=False)
    bench = p.add_subparsers(dest="bench", required=True, metavar="BENCH")
    b = bench.add_parser("sitl", help="highest speedup at which each SITL vehicle still flies "
                                      "the 4-waypoint mission the same, and its CPU share")
    b.add_argument("--speedups", type=speedups, default=(1, 5, 10, 20, 50, 100, 200))
    b.add_argument("--scenario", default="paper")
    b.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    b = bench.add_parser("fusion", help="map error of kalman and last fusion against the "
                                        "Cramer-Rao figure, and fusion throughput")
    b.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    b = bench.add_parser("system", help="the multi-process mission on a scenario at each "
                                        "speedup (and max): success, goal times, real-time "
                                        "factor, the clock's cost")
    b.add_argument("--speedup", type=speedups, default=(1, 10, 50, math.inf),
                   help="speedups separated by commas, max for as fast as the processes go "
                        "(1,10,50,max)")
    b.add_argument("--scenario", default="paper")
    planner_argument(b)
    b.add_argument("--out", type=Path, default=Path("runs/bench-system"))
    b.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    b = bench.add_parser("planners", help="success, time against the oracle, collisions and "
                                          "replan latency of each planner on each scenario")
    b.add_argument("--planner", default="adp,potential,oracle",
                   help="planners separated by commas (default adp,potential,oracle)")
    b.add_argument("--scenarios", default="paper,random:50",
                   help="built-in names, scenario files, directories of them, random:N (N "
                        "generated scenarios of the mixed family) and passage:N (N with a wall "
                        "across the arena and one opening), separated by commas (default "
                        "paper,random:50); a scenario the oracle finds no path through is "
                        "skipped, one line after the table")
    b.add_argument("--seed", type=int, default=0,
                   help="seed of the random:N and passage:N scenarios (0)")
    b.add_argument("--jobs", type=count, default=1, help="worker processes (1)")
    b.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    b = bench.add_parser("faults", help="the paper mission under each fault (lossy links, "
                                        "killed processes, forged input, an intruder): "
                                        "expected outcome, outcome, what was lost, recovery")
    b.add_argument("--faults", default=None, metavar="NAMES",
                   help="only the faults whose names contain one of these, separated by "
                        "commas (e.g. loss,killed); default: all")
    b.add_argument("--scenario", default="paper",
                   help="scenario file or built-in name the cases fly (paper; the cases' "
                        "disturbances come at its goals 1 to 3)")
    b.add_argument("--out", type=Path, default=Path("runs/bench-faults"))
    b.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    b = bench.add_parser("soak", help="repeated missions at --speedup max for hours of "
                                      "simulated time: memory, descriptors and threads")
    b.add_argument("--sim-hours", type=positive, default=2.0,
                   help="simulated hours of missions in all (2)")
    b.add_argument("--scenario", default="paper")
    b.add_argument("--out", type=Path, default=Path("runs/soak"))
    b.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    b = bench.add_parser("targets", help="the team's search, tracking and pursuit of targets "
                                         "against the UGV alone and a lawnmower sweep")
    b.add_argument("--scenarios", default="targets,random:20",
                   help="as for bench planners (also targets:N, N generated scenarios with "
                        "targets); a scenario without targets is given two moving and one "
                        "stationary (default targets,random:20)")
    b.add_argument("--seed", type=int, default=0,
                   help="seed of the generated scenarios and of the targets given (0)")
    b.add_argument("--jobs", type=count, default=1, help="worker processes (1)")
    b.add_argument("--json", type=Path, default=None, help="also write the results as JSON")


def _add_scenarios(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("scenarios", help="list or check scenario files")
    p.set_defaults(handler=_run_scenarios, process=False)
    sc = p.add_subparsers(dest="scenarios", required=True, metavar="ACTION")
    sc.add_parser("list", help="the built-in scenarios")
    c = sc.add_parser("check", help="check scenario files; one line per file")
    c.add_argument("files", nargs="+")
    g = sc.add_parser("generate", help="write random scenarios, each checked feasible with the "
                                       "oracle planner")
    g.add_argument("--count", type=count, required=True, help="how many scenarios")
    g.add_argument("--seed", type=int, default=0, help="random seed (0); the same seed gives "
                                                       "the same scenarios")
    g.add_argument("--family", choices=["mixed", "passage", "targets"],  # scenariogen.Family
                   default="mixed",
                   help="mixed: rectangles, circles, traps and short walls with a gap; passage: "
                        "a wall across the arena with one opening and goals on both sides; "
                        "targets: mixed with two moving targets and one stationary (mixed)")
    g.add_argument("--out", type=Path, required=True, help="folder to write them to")


def _run_run(args: argparse.Namespace) -> int:
    from gcs.planner.kinds import PlannerKind
    from sitl.system.run import RunOptions, run_main

    load_scenario(args.scenario)  # refuse a bad file before any process starts
    return run_main(RunOptions(args.scenario, PlannerKind(args.planner), args.speedup, args.out,
                               with_uav=not args.no_uav, hold_timeout_s=args.hold_timeout,
                               link_faults=_faults(args, "mavlink_"),
                               link_seed=args.mavlink_seed, secure=args.secure,
                               autopilot=args.autopilot, ardupilot_dir=args.ardupilot))


def _run_demo(args: argparse.Namespace) -> int:
    from sitl.system.demo import run_demo

    return run_demo(args.scenario, args.speedup, args.out)


def _run_bench(args: argparse.Namespace) -> int:
    from sitl.system.bench import bench_fusion, bench_sitl

    if args.bench == "planners":
        from sitl.system.bench_planners import BenchError, bench_planners

        try:
            return bench_planners(args.planner, args.scenarios, args.seed, args.jobs, args.json)
        except BenchError as exc:
            raise UsageError(str(exc)) from None
    if args.bench == "targets":
        from sitl.system.bench_planners import BenchError
        from sitl.system.bench_targets import bench_targets

        try:
            return bench_targets(args.scenarios, args.seed, args.jobs, args.json)
        except BenchError as exc:
            raise UsageError(str(exc)) from None
    if args.bench == "fusion":
        return bench_fusion(args.json)
    if args.bench == "faults":
        from sitl.system.bench_faults import bench_faults

        load_scenario(args.scenario)
        return bench_faults(args.faults, args.json, args.out, args.scenario)
    if args.bench == "soak":
        from sitl.system.soak import run_command

        return run_command(args)
    if args.bench == "system":
        from gcs.planner.kinds import PlannerKind
        from sitl.system.bench_system import bench_system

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
        from sitl.system.scenariogen import GenerationError, write_scenarios

        try:
            paths = write_scenarios(args.count, args.seed, args.out, family=args.family)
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
