"""The autopilot's parameters: their values before a ground station sets any
(:func:`default_params`), and the ones the autopilot flies by, in force now (:class:`Tuning`,
which only reads the parameter server: a PARAM_SET takes effect at once).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from vehicles.scenario import VehicleSpec
from sitl.vehicle.params import ParamServer
from sitl.vehicle.autopilot.records import AutopilotConfig

#: the rover's WP_PIVOT_ANGLE before a ground station sets it (deg): its follower's own
DEFAULT_PIVOT_ANGLE_DEG = 40.0
#: the rover's PSC_POS_P before a ground station sets it (1/s): its follower's own gain
DEFAULT_POS_P = 1.0


def default_params(spec: VehicleSpec, config: AutopilotConfig) -> ParamServer:
    """The parameter server of a vehicle of ``spec`` configured by ``config``."""
    rtl_alt_m = config.rtl_alt_m or spec.altitude_m or 1.0
    yaw_rate_deg = math.degrees(spec.max_yaw_rate_radps or math.radians(90.0))
    return ParamServer(spec.kind, {
        "SYSID_THISMAV": config.sysid, "FS_GCS_TIMEOUT": config.gcs_timeout_s,
        "WPNAV_RADIUS": config.wp_radius_m * 100.0, "WP_RADIUS": config.wp_radius_m,
        "RTL_ALT": rtl_alt_m * 100.0, "DISARM_DELAY": config.disarm_delay_s,
        "WPNAV_SPEED": spec.max_speed_mps * 100.0, "WP_SPEED": spec.max_speed_mps,
        "CRUISE_SPEED": spec.max_speed_mps, "WP_PIVOT_ANGLE": DEFAULT_PIVOT_ANGLE_DEG,
        "WP_PIVOT_RATE": yaw_rate_deg, "PSC_POS_P": DEFAULT_POS_P})


@dataclass(frozen=True)
class Tuning:
    """The parameters in force of a copter or a rover, in SI units."""

    params: ParamServer
    is_copter: bool

    @property
    def gcs_timeout_s(self) -> float:
        return self.params["FS_GCS_TIMEOUT"]

    @property
    def wp_radius_m(self) -> float:
        return self.params["WPNAV_RADIUS"] / 100.0 if self.is_copter else self.params["WP_RADIUS"]

    @property
    def cruise_speed_mps(self) -> float:
        """The speed of AUTO and GUIDED (a DO_CHANGE_SPEED overrides it): Copter's
        WPNAV_SPEED; Rover's WP_SPEED, or CRUISE_SPEED where WP_SPEED is 0 (as on ArduPilot)."""
        if self.is_copter:
            return self.params["WPNAV_SPEED"] / 100.0
        return self.params["WP_SPEED"] or self.params["CRUISE_SPEED"]

    @property
    def pivot_angle_rad(self) -> float:
        """Rover: the heading error past which it turns in place (WP_PIVOT_ANGLE)."""
        return math.radians(self.params["WP_PIVOT_ANGLE"]) if not self.is_copter else math.pi

    @property
    def pivot_rate_radps(self) -> float:
        """Rover: the yaw rate it turns in place at, at the most (WP_PIVOT_RATE)."""
        return math.radians(self.params["WP_PIVOT_RATE"]) if not self.is_copter else math.inf

    @property
    def pos_p_per_s(self) -> float:
        """Rover: the position gain, m/s of speed per m from the target (PSC_POS_P)."""
        return self.params["PSC_POS_P"] if not self.is_copter else DEFAULT_POS_P

    @property
    def disarm_delay_s(self) -> float:
        return self.params["DISARM_DELAY"] if self.is_copter else 0.0

    @property
    def rtl_alt_m(self) -> float:
        return self.params["RTL_ALT"] / 100.0 if self.is_copter else 0.0
