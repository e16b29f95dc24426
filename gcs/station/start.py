"""The mission's start: the vehicles checked and readied, or a mission taken over.

:class:`MissionStart` is the part of the :class:`~gcs.station.manager.MissionManager` that
checks each vehicle is of the type its role needs, submits the UGV's HOLD and arming and the
UAV's take-off to its altitude, and says when they are done (or why the mission cannot start).
A restarted ground station skips it: the vehicles are under way already
(:mod:`gcs.station.recovery`).
"""

from __future__ import annotations

from vehicles.mavlink import mavlink

from gcs.station.exchanges import Exchange
from gcs.station.mavclient import VehicleClient

__all__ = ["MissionError", "MissionStart", "expect_type"]


class MissionError(Exception):
    """The mission cannot start or go on (wrong vehicle type, a command refused)."""


def expect_type(client: VehicleClient, mav_type: int, role: str) -> None:
    """Raise MissionError unless the vehicle of ``client`` is of ``mav_type`` (MAV_TYPE)."""
    got = client.state.mav_type
    if got != mav_type:
        want = mavlink.enums["MAV_TYPE"][mav_type].name
        have = mavlink.enums["MAV_TYPE"][got].name if got in mavlink.enums["MAV_TYPE"] \
            else str(got)
        raise MissionError(f"{role}: vehicle {client.sysid} is {have}, expected {want}")


class MissionStart:
    """The start's exchanges of ``ugv`` and ``uav`` (None: none) until they are done."""

    def __init__(self, ugv: VehicleClient, uav: VehicleClient | None, uav_altitude_m: float
                 ) -> None:
        self.ugv, self.uav, self.uav_altitude_m = ugv, uav, uav_altitude_m
        self._exchanges: list[Exchange] | None = None

    def begin(self) -> None:
        """Check the vehicle types; submit the UGV's HOLD and arming and the UAV's take-off."""
        expect_type(self.ugv, mavlink.MAV_TYPE_GROUND_ROVER, "ugv")
        if self.uav is not None:
            expect_type(self.uav, mavlink.MAV_TYPE_QUADROTOR, "uav")
        self._exchanges = [self.ugv.begin_mode("HOLD"), self.ugv.begin_arm()]
        if self.uav is not None:
            self._exchanges.append(self.uav.begin_take_off(self.uav_altitude_m))

    def skip(self) -> None:
        """A mission taken over: the UGV checked, nothing submitted."""
        expect_type(self.ugv, mavlink.MAV_TYPE_GROUND_ROVER, "ugv")
        self._exchanges = None

    @property
    def under_way(self) -> bool:
        """Whether the start's exchanges are still under way."""
        return self._exchanges is not None

    def finished(self) -> bool:
        """Whether the start has ended now (True once, when its exchanges are all done).

        Raises:
            MissionError: one of them failed.
        """
        if self._exchanges is None:
            return False
        for exchange in self._exchanges:
            if exchange.error is not None:
                raise MissionError(f"mission start: {exchange.error}")
        if not all(e.ok for e in self._exchanges):
            return False
        self._exchanges = None
        return True
