"""The ``coopnav bench`` subcommand and its benchmarks.

    coopnav bench sitl [--speedups 1,5,10,...] [--json FILE]
    coopnav bench fusion [--json FILE]
    coopnav bench planners [--planner adp,potential,oracle] [--scenarios paper,random:50]
                           [--seed S] [--jobs 2] [--json FILE]
    coopnav bench system [--speedup 1,10,50,max] [--planner adp] [--json FILE]
    coopnav bench targets [--scenarios targets,random:20] [--seed S] [--jobs 2] [--json FILE]
    coopnav bench faults [--faults NAMES] [--json FILE]
    coopnav bench soak [--sim-hours 2] [--json FILE]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from vehicles.cliargs import UsageError, count, positive, speedups
from vehicles.scenario import load_scenario
from gcs.station.cli import planner_argument


def add_commands(sub: argparse._SubParsersAction) -> None:
    _add_bench(sub)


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


def _run_bench(args: argparse.Namespace) -> int:
    from sitl.bench.fusion_sitl import bench_fusion, bench_sitl

    if args.bench == "planners":
        from sitl.bench.planners import BenchError, bench_planners

        try:
            return bench_planners(args.planner, args.scenarios, args.seed, args.jobs, args.json)
        except BenchError as exc:
            raise UsageError(str(exc)) from None
    if args.bench == "targets":
        from sitl.bench.planners import BenchError
        from sitl.bench.targets import bench_targets

        try:
            return bench_targets(args.scenarios, args.seed, args.jobs, args.json)
        except BenchError as exc:
            raise UsageError(str(exc)) from None
    if args.bench == "fusion":
        return bench_fusion(args.json)
    if args.bench == "faults":
        from sitl.bench.faults import bench_faults

        load_scenario(args.scenario)
        return bench_faults(args.faults, args.json, args.out, args.scenario)
    if args.bench == "soak":
        from sitl.bench.soak import run_command

        return run_command(args)
    if args.bench == "system":
        from gcs.planner.kinds import PlannerKind
        from sitl.bench.system import bench_system

        load_scenario(args.scenario)
        return bench_system(args.scenario, PlannerKind(args.planner), args.speedup, args.out,
                            args.json)
    return bench_sitl(args.scenario, args.speedups, args.json)
