"""The ``coopnav record`` and ``coopnav replay`` subcommands.

    coopnav record --out FILE.mcap [--scenario FILE|NAME] --zenoh-listen|--zenoh-connect ...
    coopnav replay LOG.mcap [LOG.mcap ...] [--plot FILE.png [--at T]] [--csv DIR] [--publish --zenoh-...]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vehicles.cliargs import UsageError, clock_arguments, positive
from vehicles.scenario import load_scenario
from fusion.bus.options import bus_config, has_endpoint, zenoh_arguments
from fusion.clock.options import lockstep, vehicle_time


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record coopnav/** to an MCAP log")
    p.add_argument("--out", type=Path, required=True, help="the .mcap file to write")
    p.add_argument("--scenario", default=None,
                   help="scenario file or name, attached to the log (and drawn for Foxglove)")
    p.add_argument("--planner", default="", help="the planner, for the run's metadata")
    p.add_argument("--seed", type=int, default=None, help="the run's seed, for its metadata")
    clock_arguments(p)
    zenoh_arguments(p)
    p.set_defaults(handler=_run_record, process=True)

    p = sub.add_parser("replay", help="measures, figure and tables of a recorded run; or play "
                                      "it back onto zenoh")
    p.add_argument("log", type=Path, nargs="+",
                   help="the .mcap log; several (runs/*/run.mcap) are read in turn, each "
                        "one's figure and tables named after its run's folder")
    p.add_argument("--plot", type=Path, default=None, help="draw the paper's figure to FILE.png")
    p.add_argument("--at", type=float, default=None, metavar="T",
                   help="simulated time of the figure (default: the end)")
    p.add_argument("--csv", type=Path, default=None, metavar="DIR",
                   help="write one CSV table per channel")
    p.add_argument("--publish", action="store_true",
                   help="play the bus messages back onto zenoh in simulated time")
    p.add_argument("--speedup", type=positive, default=1.0,
                   help="playback speed for --publish (simulated seconds per wall second)")
    zenoh_arguments(p)
    p.set_defaults(handler=_run_replay, process=False)


def _run_record(args: argparse.Namespace) -> int:
    from gcs.log.record import RecordOptions, run_recorder

    if args.scenario:
        load_scenario(args.scenario)
    if args.out.suffix != ".mcap":
        raise UsageError(f"--out {args.out}: expected a file name ending in .mcap")
    return run_recorder(RecordOptions(args.out, bus_config(args), args.speedup, args.epoch,
                                      args.scenario, args.planner, args.seed,
                                      lockstep=lockstep(args),
                                      vehicle_time=vehicle_time(args)))


def _run_replay(args: argparse.Namespace) -> int:
    from gcs.log.replay import ReplayOptions, run_replay

    if args.at is not None and args.plot is None:
        raise UsageError("--at: only with --plot")
    if args.publish and not has_endpoint(args):
        raise UsageError("--publish: give --zenoh-connect or --zenoh-listen")
    logs: list[Path] = args.log
    if args.publish and len(logs) > 1:
        raise UsageError(f"--publish: one log at a time ({len(logs)} given)")
    if len(logs) == 1:
        return run_replay(ReplayOptions(logs[0], args.plot, args.at, args.csv, args.publish,
                                        args.speedup, bus_config(args) if args.publish else None))
    code = 0
    for i, log in enumerate(logs):
        # each run's own figure and tables: F-<run folder>.png, DIR/<run folder>/
        name = log.resolve().parent.name
        plot = args.plot.with_name(f"{args.plot.stem}-{name}{args.plot.suffix}") \
            if args.plot is not None else None
        print(f"{'' if i == 0 else chr(10)}== {log}")
        code = max(code, run_replay(ReplayOptions(log, plot, args.at,
                                                  args.csv / name if args.csv else None)))
    return code
