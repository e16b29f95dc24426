"""The ``coopnav sitl`` subcommand: one simulated MAVLink vehicle.

    coopnav sitl quadrotor|rover --scenario FILE|NAME --sysid N --mavlink CONN [--speedup K] ...
"""

from __future__ import annotations

import argparse

from vehicles.cliargs import UsageError, clock_arguments, positive, signing_arguments, sysid
from vehicles.scenario import VehicleKind, load_scenario
from fusion.bus.options import bus_config, has_endpoint, zenoh_arguments
from fusion.clock.options import lockstep


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sitl", help="run one simulated MAVLink vehicle")
    p.add_argument("vehicle", choices=[k.value for k in VehicleKind])
    p.add_argument("--scenario", required=True, help="scenario file or built-in name (paper)")
    p.add_argument("--sysid", type=sysid, required=True, help="MAVLink system id")
    p.add_argument("--mavlink", required=True,
                   help="pymavlink connection string, e.g. udpout:127.0.0.1:14550")
    clock_arguments(p)
    p.add_argument("--gcs-timeout", type=positive, default=5.0,
                   help="simulated seconds without a GCS heartbeat before the failsafe (5)")
    p.add_argument("--gcs-failsafe", choices=["hold", "rtl"], default="hold",
                   help="quadrotor failsafe action: hold (LOITER, default) or rtl")
    signing_arguments(p)
    p.add_argument("--seed", type=int, default=None, help="random seed (default: scenario's)")
    p.add_argument("--origin-at-start", action="store_true",
                   help="the local frame (LOCAL_POSITION_NED, GPS_GLOBAL_ORIGIN, local GUIDED "
                        "targets) starts at the vehicle's start, as ArduPilot's EKF origin "
                        "does where it got its first fix (default: the arena's corner)")
    p.add_argument("--linkproxy", action="store_true",
                   help="on the lockstep clock: the MAVLink link goes through a lockstep "
                        "coopnav linkproxy (take what it passes on)")
    zenoh_arguments(p)
    p.set_defaults(handler=_run_sitl, process=True)


def _run_sitl(args: argparse.Namespace) -> int:
    from sitl.vehicle.process import SitlOptions, run_sitl

    load_scenario(args.scenario)  # refuse a bad file before any socket opens
    if args.clock == "vehicle":
        raise UsageError("--clock vehicle: a simulated vehicle keeps the time itself (use "
                         "--clock wall or lockstep)")
    return run_sitl(SitlOptions(
        kind=VehicleKind(args.vehicle), scenario=args.scenario, sysid=args.sysid,
        mavlink=args.mavlink, speedup=args.speedup, gcs_timeout_s=args.gcs_timeout,
        gcs_failsafe_rtl=args.gcs_failsafe == "rtl", epoch_wall_s=args.epoch,
        signing_key=args.signing_key, seed=args.seed,
        bus=bus_config(args) if has_endpoint(args) else None,
        lockstep=lockstep(args), linkproxy=args.linkproxy,
        origin_at_start=args.origin_at_start))
