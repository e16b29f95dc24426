"""ArduPilot's own SITL binaries as a kind of vehicle: finding them, and their command lines.

A folder of ArduPilot SITL holds ``bin/arducopter``, ``bin/ardurover`` and ``params/`` with
ArduPilot's default parameter files (``copter.parm``, ``rover.parm``, ``rover-skid.parm``), as
docs/ardupilot.md builds it. :func:`ardupilot_argv` is the command line of one vehicle of the
scenario: home at the vehicle's start (ArduPilot's EKF origin and home are where it gets its
first fix), the UGV as the skid-steer rover (``--model rover-skid``: it turns in place, as the
scenario's unicycle does), every port chosen free, its MAVLink on UDP to the ground station
(SERIAL0) and to ``coopnav sensors`` (SERIAL1). The physics is ArduPilot's own (``--model +``,
``rover-skid``); the kind of physics is a field of :class:`ArdupilotVehicle`, so that another
(coopnav's models through ArduPilot's JSON interface) can take its place.
"""

from __future__ import annotations

import math
import os
import socket
from dataclasses import dataclass
from pathlib import Path

from vehicles.frames import enu_to_geodetic, yaw_enu_to_heading
from vehicles.scenario import Scenario, VehicleKind, VehicleSpec
from sitl.run.launcher import free_port

__all__ = ["ARDUPILOT_ENV", "ArdupilotDir", "ArdupilotError", "ArdupilotVehicle",
           "ardupilot_argv", "find_ardupilot"]

#: the environment variable naming the folder of ArduPilot's SITL
ARDUPILOT_ENV = "COOPNAV_ARDUPILOT"
#: ArduPilot's SITL models of the scenario's vehicle kinds, and their default parameter files
MODELS = {VehicleKind.QUADROTOR: ("+", ("copter.parm",)),
          VehicleKind.ROVER: ("rover-skid", ("rover.parm", "rover-skid.parm"))}
BINARIES = {VehicleKind.QUADROTOR: "arducopter", VehicleKind.ROVER: "ardurover"}


class ArdupilotError(Exception):
    """ArduPilot's SITL cannot be found or started (one line)."""


@dataclass(frozen=True)
class ArdupilotDir:
    """A folder of ArduPilot's SITL: ``bin/`` and ``params/``."""

    root: Path

    def binary(self, kind: VehicleKind) -> Path:
        return self.root / "bin" / BINARIES[kind]

    def defaults(self, kind: VehicleKind) -> list[Path]:
        return [self.root / "params" / name for name in MODELS[kind][1]]


def find_ardupilot(given: Path | None) -> ArdupilotDir:
    """The folder ``given`` (or ``$COOPNAV_ARDUPILOT``), checked to hold the binaries and the
    parameter files.

    Raises:
        ArdupilotError: none given, or something missing.
    """
    if given is None:
        env = os.environ.get(ARDUPILOT_ENV)
        if not env:
            raise ArdupilotError(f"--autopilot ardupilot: give --ardupilot DIR or set "
                                 f"{ARDUPILOT_ENV} (a folder with ArduPilot's SITL: bin/ and "
                                 "params/, see docs/ardupilot.md)")
        given = Path(env)
    folder = ArdupilotDir(Path(given).resolve())
    for kind in MODELS:
        binary = folder.binary(kind)
        if not binary.is_file() or not os.access(binary, os.X_OK):
            raise ArdupilotError(f"ArduPilot SITL: {binary} is missing or not executable "
                                 "(see docs/ardupilot.md for building it)")
        for path in folder.defaults(kind):
            if not path.is_file():
                raise ArdupilotError(f"ArduPilot SITL: {path} is missing (ArduPilot's default "
                                     "parameters, Tools/autotest/default_params/)")
    return folder


def home_of(scenario: Scenario, spec: VehicleSpec) -> str:
    """``--home LAT,LON,ALT,HEADING`` of the vehicle: its start in the scenario."""
    x, y = spec.start_m
    lat, lon, alt = enu_to_geodetic(scenario.world.origin, x, y, 0.0)
    heading = math.degrees(yaw_enu_to_heading(spec.start_yaw_rad))
    return f"{lat:.9f},{lon:.9f},{alt:.3f},{heading:.1f}"


def free_base_port() -> int:
    """A base port P with P..P+3 free on TCP and UDP (ArduPilot listens on P+2, P+3 for its
    SERIAL1, SERIAL2 unless told otherwise, and derives other ports from P)."""
    for _ in range(200):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", 0))
            base = s.getsockname()[1]
        if base + 3 > 65535:
            continue
        if all(_free(base + i, kind) for i in range(4)
               for kind in (socket.SOCK_STREAM, socket.SOCK_DGRAM)):
            return base
    raise ArdupilotError("no four free ports in a row for ArduPilot's base port")


def _free(port: int, kind: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


@dataclass(frozen=True)
class ArdupilotVehicle:
    """One ArduPilot SITL vehicle of a run."""

    name: str
    kind: VehicleKind
    sysid: int
    #: the UDP ports its MAVLink goes to: the ground station's and ``coopnav sensors``'s
    gcs_port: int
    sensors_port: int
    workdir: Path
    #: ArduPilot's physics: its own model of the kind (another kind of physics goes here)
    physics: str = "builtin"


def ardupilot_argv(folder: ArdupilotDir, vehicle: ArdupilotVehicle, scenario: Scenario,
                   speedup: float) -> list[str]:
    """The command line of ``vehicle`` at ``--speedup speedup`` (run it in its workdir)."""
    spec = scenario.vehicles[vehicle.name]
    model, _ = MODELS[vehicle.kind]
    return [str(folder.binary(vehicle.kind)), "--model", model, "--speedup", f"{speedup:g}",
            "--defaults", ",".join(str(p) for p in folder.defaults(vehicle.kind)),
            "--base-port", str(free_base_port()), "-I0",
            "--rc-in-port", str(free_port()), "--sim-port-in", str(free_port()),
            "--sim-port-out", str(free_port()),
            "--home", home_of(scenario, spec), "-w", "--sysid", str(vehicle.sysid),
            # SERIAL0, ArduPilot's first MAVLink channel, takes unsigned input even once it
            # signs (a USB port on a board): it goes to the ground station, whose port only
            # its socket (connected to it) can reach; SERIAL2's TCP listener is closed
            "--serial0", f"udpclient:127.0.0.1:{vehicle.gcs_port}",
            "--serial1", f"udpclient:127.0.0.1:{vehicle.sensors_port}", "--serial2", "none"]
