"""The autopilot parameters that make a vehicle fly the scenario: a table per autopilot kind.

A vehicle that coopnav did not start keeps its own tuning: ArduPilot Rover cruises at 2-3 m/s and
counts a waypoint reached 2 m away, Copter flies its missions at 10 m/s. Before the mission the
ground station reads each parameter of the vehicle's table, writes the scenario's value and reads
it back (PARAM_VALUE), and tells each as an event (:mod:`gcs.station.readiness` runs it). The
values come from the scenario's vehicle (its speed and yaw-rate limits, its altitude) and the
mission's goal tolerance; the names and units are ArduPilot 4.7's (``Rover/Parameters.cpp``,
``libraries/AR_WPNav``, ``libraries/AC_WPNav``). coopnav's own SITL vehicles answer the same
parameters with the same effect (:mod:`sitl.vehicle.params`).

Pure: no MAVLink here, only the table.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from vehicles.mavlink import mavlink
from vehicles.scenario import Scenario, VehicleKind, VehicleSpec

__all__ = ["AutopilotKind", "ParamSetting", "autopilot_kind", "param_settings"]

#: the waypoint radius asked of a rover at the most (m): ArduPilot's skid-steer rover passed
#: each waypoint of the paper's path within 0.12 m with it
ROVER_WP_RADIUS_M = 0.1
#: the heading error beyond which a skid-steer rover turns in place (deg): it keeps to the
#: planned path at corners instead of cutting them on an arc
ROVER_PIVOT_ANGLE_DEG = 30.0
#: the rover's position controller's gain (1/s: m/s of speed per m off the path): ArduPilot's
#: default leaves its skid-steer rover 0.16 m off a 3 m leg at 0.25 m/s (a steady heading bias
#: the gain is too low to take out at that speed); 2 brings it to 0.06 m, at the same speed
ROVER_POS_P = 2.0
#: the copter's waypoint radius (cm; ArduPilot's least is 5)
COPTER_WP_RADIUS_CM = 10.0


class AutopilotKind(enum.Enum):
    """The parameter tables the ground station knows, by the autopilot and the vehicle's
    role (HEARTBEAT.autopilot and the scenario's kind)."""

    ARDUROVER = "ArduPilot Rover"
    ARDUCOPTER = "ArduPilot Copter"


@dataclass(frozen=True)
class ParamSetting:
    """One parameter to set: its ArduPilot name, the value (ArduPilot's units) and why."""

    name: str
    value: float
    why: str


def autopilot_kind(autopilot: int, kind: VehicleKind) -> AutopilotKind | None:
    """The table of a vehicle whose HEARTBEAT says ``autopilot`` (MAV_AUTOPILOT) in the role
    ``kind``; None when the ground station has none for it."""
    if autopilot != mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return None
    return AutopilotKind.ARDUCOPTER if kind is VehicleKind.QUADROTOR else AutopilotKind.ARDUROVER


def param_settings(table: AutopilotKind, spec: VehicleSpec, scenario: Scenario
                   ) -> tuple[ParamSetting, ...]:
    """The settings of ``table`` for the scenario's vehicle ``spec``, in the order they are
    written."""
    if table is AutopilotKind.ARDUROVER:
        return _rover(spec, scenario)
    return _copter(spec)


def _rover(spec: VehicleSpec, scenario: Scenario) -> tuple[ParamSetting, ...]:
    speed = spec.max_speed_mps
    yaw_rate_deg = math.degrees(spec.max_yaw_rate_radps or math.radians(90.0))
    radius = min(ROVER_WP_RADIUS_M, 0.5 * scenario.mission.goal_tolerance_m)
    # CRUISE_SPEED and CRUISE_THROTTLE are left alone: they are the throttle's calibration (the
    # throttle that gives that speed), not a limit; set to the scenario's speed, the throttle's
    # feed-forward asks 12 times too much and the rover surges to 1.2 m/s at each leg's start
    return (
        ParamSetting("WP_SPEED", speed, "m/s: the scenario's speed limit, in AUTO and GUIDED"),
        ParamSetting("WP_RADIUS", radius, "m: a waypoint counts as reached this close (within "
                                          "half the goal tolerance)"),
        ParamSetting("WP_PIVOT_ANGLE", ROVER_PIVOT_ANGLE_DEG,
                     "deg: turn in place past this heading error, so corners of the planned "
                     "path are kept, not cut on an arc"),
        ParamSetting("WP_PIVOT_RATE", yaw_rate_deg, "deg/s: the scenario's yaw-rate limit, "
                                                    "turning in place"),
        ParamSetting("PSC_POS_P", ROVER_POS_P, "1/s: the position controller's gain, so the "
                                               "rover keeps to its legs at a walking pace"),
    )


def _copter(spec: VehicleSpec) -> tuple[ParamSetting, ...]:
    altitude_m = spec.altitude_m or 2.0
    return (
        ParamSetting("WPNAV_SPEED", spec.max_speed_mps * 100.0,
                     "cm/s: the scenario's speed limit, in AUTO and GUIDED"),
        ParamSetting("WPNAV_RADIUS", COPTER_WP_RADIUS_CM, "cm: a waypoint counts as reached "
                                                          "this close"),
        ParamSetting("RTL_ALT", max(altitude_m * 100.0, 30.0),
                     "cm: come back at the mission's altitude, not 15 m up"),
    )
