"""What a process's ``--clock`` and ``--speedup`` options (:func:`vehicles.cliargs.clock_arguments`)
ask of its clock: the lockstep clock (which needs a zenoh endpoint) or the vehicles' own time."""

from __future__ import annotations

import argparse
import math

from vehicles.cliargs import UsageError
from fusion.bus.options import has_endpoint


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
