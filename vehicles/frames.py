"""Frames and units at the MAVLink boundary (DESIGN section 2).

Local frame: ENU metres (x east, y north, z up), yaw counter-clockwise from east (REP-103).
MAVLink: NED metres for LOCAL_POSITION_NED, WGS-84 degrees (1e-7 as integers) for the global
messages. Geodetic <-> local uses ArduPilot's own flat-earth formulas (``Location::offset`` and
``Location::get_distance_NE``), so positions round-trip exactly the way a real ArduPilot vehicle
computes them and a mission converted here lands where ArduPilot would fly it.
"""

from __future__ import annotations

import math

from vehicles.scenario import GeoOrigin

#: ArduPilot LOCATION_SCALING_FACTOR: metres per 1e-7 degree of latitude.
LOCATION_SCALING_FACTOR_M = 0.011131884502145034
_M_PER_DEG = LOCATION_SCALING_FACTOR_M * 1e7


def clamp(value: float, low: float, high: float) -> float:
    """``min(max(value, low), high)``, exactly (NaN and signed zeros included), without the
    builtins' generic argument handling: the vehicle models clamp several times a step."""
    at_least = low if low > value else value
    return high if high < at_least else at_least


def wrap_pi(angle_rad: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def longitude_scale(lat_deg: float) -> float:
    """ArduPilot's longitude_scale: cos(latitude), bounded below by 0.01."""
    return max(math.cos(math.radians(lat_deg)), 0.01)


def enu_to_geodetic(origin: GeoOrigin, east_m: float, north_m: float,
                    up_m: float = 0.0) -> tuple[float, float, float]:
    """Local ENU -> (lat_deg, lon_deg, alt_amsl_m).

    ArduPilot ``Location::offset``: dlat = n / k, dlon = e / (k * cos(lat + dlat / 2)),
    with k the metres per degree of latitude.
    """
    dlat_deg = north_m / _M_PER_DEG
    dlon_deg = east_m / (_M_PER_DEG * longitude_scale(origin.lat_deg + dlat_deg / 2.0))
    return origin.lat_deg + dlat_deg, origin.lon_deg + dlon_deg, origin.alt_m + up_m


def geodetic_to_enu(origin: GeoOrigin, lat_deg: float, lon_deg: float,
                    alt_amsl_m: float | None = None) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_amsl_m) -> local ENU; the inverse of :func:`enu_to_geodetic`.

    ArduPilot ``Location::get_distance_NE``: n = k * dlat, e = k * dlon * cos((lat0 + lat) / 2).
    ``alt_amsl_m`` None gives up = 0.
    """
    dlat_deg = lat_deg - origin.lat_deg
    dlon_deg = (lon_deg - origin.lon_deg + 180.0) % 360.0 - 180.0
    north_m = dlat_deg * _M_PER_DEG
    east_m = dlon_deg * _M_PER_DEG * longitude_scale((origin.lat_deg + lat_deg) / 2.0)
    up_m = 0.0 if alt_amsl_m is None else alt_amsl_m - origin.alt_m
    return east_m, north_m, up_m


def enu_to_ned(east: float, north: float, up: float) -> tuple[float, float, float]:
    """A position or velocity vector ENU -> NED."""
    return north, east, -up


def ned_to_enu(north: float, east: float, down: float) -> tuple[float, float, float]:
    """A position or velocity vector NED -> ENU."""
    return east, north, -down


def yaw_enu_to_heading(yaw_rad: float) -> float:
    """ENU yaw (CCW from east) -> NED heading (CW from north) in [0, 2 pi)."""
    return (math.pi / 2.0 - yaw_rad) % (2.0 * math.pi)


def heading_to_yaw_enu(heading_rad: float) -> float:
    """NED heading (CW from north) -> ENU yaw (CCW from east) in [-pi, pi)."""
    return wrap_pi(math.pi / 2.0 - heading_rad)
