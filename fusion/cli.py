"""The ``coopnav fusion`` subcommand, and the zenoh options every process on the bus shares.

    coopnav fusion [--policy kalman|last] [--rate 1] --zenoh-listen|--zenoh-connect ENDPOINT ...
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from vehicles.cliargs import UsageError, clock_arguments, positive
from fusion.bus import BusConfig


def zenoh_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to listen on (repeatable)")
    p.add_argument("--zenoh-mode", choices=["peer", "client"], default="peer")
    p.add_argument("--zenoh-credentials", type=Path, default=None, metavar="FILE",
                   help="zenoh user-password authentication: present the user and password in "
                        "FILE (one line user:password, mode 0600) and accept only them "
                        "(docs/security.md)")
    p.add_argument("--zenoh-config", type=Path, default=None, metavar="FILE",
                   help="a zenoh configuration file (JSON5, JSON or YAML: routers, TLS, access "
                        "control); the --zenoh-* options apply only where it does not set a "
                        "key itself")


def has_endpoint(args: argparse.Namespace) -> bool:
    """Whether ``--zenoh-connect``, ``--zenoh-listen`` or ``--zenoh-config`` (whose file may
    name the endpoints, e.g. a router's) was given."""
    return bool(args.zenoh_connect or args.zenoh_listen or args.zenoh_config is not None)


def bus_config(args: argparse.Namespace) -> BusConfig:
    """The :class:`BusConfig` of the zenoh options (:func:`zenoh_arguments`).

    Raises:
        BusError: a file given is missing, unreadable, invalid or (credentials) not owner-only.
    """
    return BusConfig(mode=args.zenoh_mode, connect=tuple(args.zenoh_connect),
                     listen=tuple(args.zenoh_listen), credentials=args.zenoh_credentials,
                     zenoh_config=args.zenoh_config)


def lockstep(args: argparse.Namespace) -> bool:
    """``--clock lockstep``, which needs a zenoh endpoint."""
    if args.clock != "lockstep":
        if math.isinf(args.speedup):
            raise UsageError(f"--speedup max: only with --clock lockstep (the {args.clock} "
                             "clock needs a number)")
        return False
    if not has_endpoint(args):
        raise UsageError("--clock lockstep: give --zenoh-connect, --zenoh-listen or "
                         "--zenoh-config (the clock is on zenoh)")
    return True


def vehicle_time(args: argparse.Namespace) -> bool:
    """``--clock vehicle``: simulated time is the vehicles' own."""
    lockstep(args)  # the checks of the speedup
    return args.clock == "vehicle"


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
    from fusion.obstacle_map import Policy

    return run_fusion(FusionOptions(policy=Policy(args.policy), rate_hz=args.rate,
                                    bus=bus_config(args), speedup=args.speedup,
                                    epoch_wall_s=args.epoch, lockstep=lockstep(args),
                                    rejoin=args.rejoin, vehicle_time=vehicle_time(args)))
