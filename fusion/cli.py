"""The ``coopnav fusion`` subcommand.

    coopnav fusion [--policy kalman|last] [--rate 1] --zenoh-listen|--zenoh-connect ENDPOINT ...
"""

from __future__ import annotations

import argparse

from vehicles.cliargs import clock_arguments, positive
from fusion.bus.options import bus_config, zenoh_arguments
from fusion.clock.options import lockstep, vehicle_time


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fusion", help="run the fusion node (zenoh)")
    p.add_argument("--policy", choices=["kalman", "last"], default="kalman",
                   help="kalman: filterpy fusion of every scan (default); last: the paper's "
                        "last-measurement-only rule")
    p.add_argument("--rate", type=positive, default=1.0,
                   help="map publications per simulated second at the most, when the map has "
                        "changed, and target track publications per simulated second once a "
                        "look for targets has come (1)")
    clock_arguments(p)
    p.add_argument("--rejoin", action="store_true",
                   help="on the lockstep clock: a node started again in a run; it rejoins the "
                        "clock and catches up on the scans it missed from the run's recorder")
    zenoh_arguments(p)
    p.set_defaults(handler=_run_fusion, process=True)


def _run_fusion(args: argparse.Namespace) -> int:
    from fusion.node import FusionOptions, run_fusion
    from fusion.mapping.policy import Policy

    return run_fusion(FusionOptions(policy=Policy(args.policy), rate_hz=args.rate,
                                    bus=bus_config(args), speedup=args.speedup,
                                    epoch_wall_s=args.epoch, lockstep=lockstep(args),
                                    rejoin=args.rejoin, vehicle_time=vehicle_time(args)))
