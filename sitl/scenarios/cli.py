"""The ``coopnav scenarios`` subcommand: the built-in scenarios, checks of scenario files, and
generated ones (:mod:`sitl.scenarios.generator`).

    coopnav scenarios list | check FILE...
    coopnav scenarios generate --count N [--seed S] [--family mixed|passage|targets] --out DIR
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vehicles.cliargs import UsageError, count
from vehicles.scenario import ScenarioError, builtin_scenarios, load_scenario


def add_commands(sub: argparse._SubParsersAction) -> None:
    _add_scenarios(sub)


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


def _run_scenarios(args: argparse.Namespace) -> int:
    if args.scenarios == "list":
        for name in builtin_scenarios():
            s = load_scenario(name)
            print(f"{name}: {s.description}")
        return 0
    if args.scenarios == "generate":
        from sitl.scenarios.generator import GenerationError, write_scenarios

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
