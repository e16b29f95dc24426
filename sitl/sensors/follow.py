"""What ``coopnav sensors`` knows of one vehicle it follows: its pose, from its own reports.

:class:`FollowedVehicle` takes the messages of one vehicle (through the ground station's
:class:`~gcs.station.mavclient.VehicleClient`, which asks for the streams) and keeps the pose to
simulate its sensors from: ArduPilot SITL's own simulator truth (SIMSTATE) where the vehicle sends
it, else the vehicle's position reports (GLOBAL_POSITION_INT, and ATTITUDE for the yaw). Both
are global (latitude and longitude), so the pose lands in the arena's frame wherever the
vehicle's own origin is. Pure: messages in, a pose out.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from vehicles.frames import geodetic_to_enu, heading_to_yaw_enu
from vehicles.mavlink import MAVLinkMessage
from vehicles.scenario import GeoOrigin

__all__ = ["FollowedVehicle", "PoseSource", "TimedPose"]

#: simulated seconds after the last SIMSTATE when the position reports take over
SIMSTATE_STALE_S = 1.0


class PoseSource(enum.Enum):
    """Where the pose taken for the truth comes from."""

    SIMSTATE = "simulator truth (SIMSTATE)"
    REPORTS = "the vehicle's own position reports (GLOBAL_POSITION_INT, ATTITUDE)"


@dataclass(frozen=True)
class TimedPose:
    """(x, y, z, yaw_rad) in the arena's ENU frame, heard at ``t_s``, from ``source``."""

    t_s: float
    pose: tuple[float, float, float, float]
    source: PoseSource


class FollowedVehicle:
    """The pose of one vehicle from its messages (see the module docstring); ``arena`` is the
    scenario's geodetic origin."""

    def __init__(self, name: str, arena: GeoOrigin, ground: bool = False) -> None:
        self.name, self.arena = name, arena
        #: a ground vehicle's height is 0 whatever it reports (ArduRover SITL's relative
        #: altitude is its home's altitude above the sea: its home is set at 0 m)
        self.ground = ground
        self.pose: TimedPose | None = None
        self._simstate_s = -math.inf
        self._yaw_rad: float | None = None
        self._alt_m = 0.0
        #: messages whose values were not a pose (NaN, off the Earth), dropped
        self.rejected = 0

    def take(self, msg: MAVLinkMessage, t_s: float) -> TimedPose | None:
        """One message of the vehicle heard at ``t_s``; the new pose, if it made one."""
        kind = msg.get_type()
        if kind == "SIMSTATE":
            return self._from_simstate(msg, t_s)
        if kind == "ATTITUDE":
            if math.isfinite(msg.yaw):
                self._yaw_rad = heading_to_yaw_enu(msg.yaw)
            return None
        if kind == "GLOBAL_POSITION_INT":
            self._alt_m = 0.0 if self.ground else msg.relative_alt * 1e-3
            if t_s - self._simstate_s <= SIMSTATE_STALE_S:
                return None
            yaw = self._yaw_rad if self._yaw_rad is not None else (
                heading_to_yaw_enu(math.radians(msg.hdg / 100.0)) if msg.hdg != 65535 else 0.0)
            return self._set(t_s, msg.lat * 1e-7, msg.lon * 1e-7, yaw, PoseSource.REPORTS)
        return None

    def _from_simstate(self, msg: MAVLinkMessage, t_s: float) -> TimedPose | None:
        if not math.isfinite(msg.yaw):
            self.rejected += 1
            return None
        pose = self._set(t_s, msg.lat * 1e-7, msg.lng * 1e-7, heading_to_yaw_enu(msg.yaw),
                         PoseSource.SIMSTATE)
        if pose is not None:
            self._simstate_s = t_s
        return pose

    def _set(self, t_s: float, lat_deg: float, lon_deg: float, yaw_rad: float,
             source: PoseSource) -> TimedPose | None:
        if not (abs(lat_deg) <= 90.0 and abs(lon_deg) <= 180.0) or (lat_deg, lon_deg) == (0, 0):
            self.rejected += 1  # no fix yet (0, 0), or nonsense
            return None
        x, y, _ = geodetic_to_enu(self.arena, lat_deg, lon_deg)
        self.pose = TimedPose(t_s, (x, y, self._alt_m, math.atan2(math.sin(yaw_rad),
                                                                 math.cos(yaw_rad))), source)
        return self.pose
