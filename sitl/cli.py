"""The ``coopnav`` command line's root: it assembles the subcommands each package's shell
defines.

    coopnav sitl ...       one simulated MAVLink vehicle          (sitl.vehicle.cli)
    coopnav fusion ...     the fusion node                        (fusion.cli)
    coopnav gcs ...        the ground-control mission planner     (gcs.station.cli)
    coopnav record ...     the MCAP recorder                      (gcs.log.cli)
    coopnav replay ...     measures, figure, tables, playback     (gcs.log.cli)
    coopnav sensors ...    simulated sensors of other vehicles    (sitl.sensors.cli)
    coopnav run | demo ...   a mission, every part a process    (sitl.run.cli)
    coopnav linkproxy ...  a MAVLink link with faults             (sitl.link.cli)
    coopnav bench ...      the benchmarks                         (sitl.bench.cli)
    coopnav scenarios ...  list, check, generate scenarios        (sitl.scenarios.cli)

A user error (bad argument, bad scenario, a connection that cannot open, a vehicle that refuses)
is one line on stderr and exit status 2; a mission that fails exits 1.
"""

from __future__ import annotations

import argparse
import logging
import sys
from typing import Sequence

from vehicles.cliargs import UsageError
from vehicles.mavlink import MavlinkConnectionError
from vehicles.scenario import ScenarioError
from fusion import cli as fusion_cli
from fusion.bus.config import BusError
from gcs.log import cli as log_cli
from gcs.station import cli as station_cli
from sitl.sensors import cli as sensors_cli
from sitl.bench import cli as bench_cli
from sitl.link import cli as link_cli
from sitl.run import cli as run_cli
from sitl.scenarios import cli as scenarios_cli
from sitl.vehicle import cli as vehicle_cli

#: Each package's shell, in the order its subcommands are listed.
SHELLS = (vehicle_cli, sensors_cli, fusion_cli, station_cli, log_cli, run_cli, link_cli,
          bench_cli, scenarios_cli)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="coopnav", description="Cooperative UAV-UGV navigation in software-in-the-loop.")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (-vv for debug)")
    parser.add_argument("--version", action="version", version=f"coopnav {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for shell in SHELLS:
        shell.add_commands(sub)
    return parser


def _version() -> str:
    """The installed coopnav's version ("unknown" when run from a tree not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("coopnav")
    except PackageNotFoundError:
        return "unknown"


def _configure_logging(verbosity: int, process: bool) -> None:
    # the processes say what they are; the commands a user runs by hand say only what matters
    quiet = logging.INFO if process else logging.WARNING
    level = quiet if verbosity == 0 else logging.INFO if verbosity == 1 else logging.DEBUG
    logging.basicConfig(level=level, format="%(asctime)s %(name)s %(levelname)s: %(message)s")


def _command_errors() -> tuple[type[Exception], ...]:
    """The one-line errors of the commands' own modules."""
    from gcs.log.mcaplog import LogError
    from gcs.planner.records import PlanError
    from gcs.station.core import GcsError
    from gcs.station.exchanges import VehicleError
    from gcs.station.signing import SigningError
    from sitl.sensors.process import SensorsError
    from sitl.run.ardupilot import ArdupilotError
    from sitl.run.options import RunError

    return (ArdupilotError, LogError, GcsError, PlanError, RunError, SensorsError,
            SigningError, VehicleError)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _configure_logging(args.verbose, args.process)
    try:
        return args.handler(args)
    except (ScenarioError, MavlinkConnectionError, UsageError, BusError,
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
