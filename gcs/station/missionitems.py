"""Mission items as the ground station uploads them.

Owns :class:`MissionItemSpec` (one item: MAV_CMD, MAV_FRAME and the MISSION_ITEM_INT fields,
with the usual items' constructors) and :func:`waypoints_from_enu` (a local path as NAV_WAYPOINT
items, converted with the scenario origin). Both are re-exported by
:mod:`gcs.station.mavclient`, where they were first defined.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

from vehicles.frames import enu_to_geodetic
from vehicles.mavlink import GLOBAL_FRAMES, mavlink
from vehicles.scenario import GeoOrigin

__all__ = ["MissionItemSpec", "waypoints_from_enu"]


@dataclass(frozen=True)
class MissionItemSpec:
    """One mission item as uploaded: MAV_CMD, MAV_FRAME and the MISSION_ITEM_INT fields.

    ``x``/``y`` are latitude/longitude degrees in the global frames and metres in the local ones.
    """

    command: int
    frame: int = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    autocontinue: int = 1

    @classmethod
    def waypoint(cls, lat_deg: float, lon_deg: float, alt_rel_m: float,
                 hold_s: float = 0.0, accept_radius_m: float = 0.0) -> "MissionItemSpec":
        return cls(mavlink.MAV_CMD_NAV_WAYPOINT, x=lat_deg, y=lon_deg, z=alt_rel_m,
                   params=(hold_s, accept_radius_m, 0.0, 0.0))

    @classmethod
    def takeoff(cls, alt_rel_m: float) -> "MissionItemSpec":
        return cls(mavlink.MAV_CMD_NAV_TAKEOFF, z=alt_rel_m)

    @classmethod
    def land(cls, lat_deg: float = 0.0, lon_deg: float = 0.0) -> "MissionItemSpec":
        return cls(mavlink.MAV_CMD_NAV_LAND, x=lat_deg, y=lon_deg)

    @classmethod
    def rtl(cls) -> "MissionItemSpec":
        return cls(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, frame=mavlink.MAV_FRAME_MISSION)

    def is_global(self) -> bool:
        return self.frame in GLOBAL_FRAMES

    def int_xy(self) -> tuple[int, int]:
        scale = 1e7 if self.is_global() else 1e4
        return int(round(self.x * scale)), int(round(self.y * scale))


def waypoints_from_enu(origin: GeoOrigin, points_enu_m: Iterable[Sequence[float]],
                       alt_rel_m: float = 0.0) -> list[MissionItemSpec]:
    """NAV_WAYPOINT items at local ENU points (x, y), converted with the scenario origin."""
    items = []
    for p in points_enu_m:
        lat, lon, _ = enu_to_geodetic(origin, float(p[0]), float(p[1]))
        items.append(MissionItemSpec.waypoint(lat, lon, alt_rel_m))
    return items
