"""The mission's start: the vehicles checked and readied, or a mission taken over.

:class:`MissionStart` is the part of the :class:`~gcs.station.manager.MissionManager` that
checks each vehicle is of the type its role needs, submits the UGV's HOLD and arming and the
UAV's take-off to its altitude, and says when they are done (or why the mission cannot start).
A restarted ground station skips it: the vehicles are under way already
(:mod:`gcs.station.recovery`).
"""

from __future__ import annotations

from typing import Callable

from vehicles.mavlink import mavlink

from gcs.station.exchanges import CommandRefused, Exchange, VehicleError
from gcs.station.mavclient import VehicleClient

__all__ = ["ARM_RETRY_S", "MissionError", "MissionStart", "expect_type"]

#: simulated seconds between a refused arming (or take-off) and the next try
ARM_RETRY_S = 1.0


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
    """The start's exchanges of ``ugv`` and ``uav`` (None: none) until they are done.

    A vehicle that refuses to arm (ArduPilot does until its pre-arm checks pass: ``Arm: Need
    Alt Estimate``, ``AHRS: waiting for home``) is asked again every ARM_RETRY_S until
    ``retry_until_s``; the failure past it names the vehicle's last reason."""

    def __init__(self, ugv: VehicleClient, uav: VehicleClient | None, uav_altitude_m: float,
                 retry_until_s: float = 0.0) -> None:
        self.ugv, self.uav, self.uav_altitude_m = ugv, uav, uav_altitude_m
        #: simulated time until which a refused arming is asked again
        self.retry_until_s = retry_until_s
        self._exchanges: list[Exchange] | None = None
        #: each exchange's vehicle and how to submit it again
        self._parts: list[tuple[VehicleClient, Callable[[], Exchange]]] = []
        self._again_at_s: dict[int, float] = {}
        #: the refusals asked again so far: (vehicle's client, the error)
        self.refusals: list[tuple[VehicleClient, VehicleError]] = []

    def begin(self) -> None:
        """Check the vehicle types; submit the UGV's HOLD and arming and the UAV's take-off."""
        expect_type(self.ugv, mavlink.MAV_TYPE_GROUND_ROVER, "ugv")
        if self.uav is not None:
            expect_type(self.uav, mavlink.MAV_TYPE_QUADROTOR, "uav")
        ugv, uav = self.ugv, self.uav
        self._parts = [(ugv, lambda: ugv.begin_mode("HOLD")), (ugv, ugv.begin_arm)]
        #: what each part has done when the vehicle shows it (a refusal of a request whose
        #: effect is there already, its first answer lost, is no failure)
        self._shown = [lambda s: s.mode == "HOLD", lambda s: s.armed]
        if uav is not None:
            self._parts.append((uav, lambda: uav.begin_take_off(self.uav_altitude_m)))
            self._shown.append(lambda s: s.armed and (s.relative_alt_m or 0.0)
                               > self.uav_altitude_m - 0.15)
        self._exchanges = [submit() for _, submit in self._parts]

    def skip(self) -> None:
        """A mission taken over: the UGV checked, nothing submitted."""
        expect_type(self.ugv, mavlink.MAV_TYPE_GROUND_ROVER, "ugv")
        self._exchanges = None

    @property
    def under_way(self) -> bool:
        """Whether the start's exchanges are still under way."""
        return self._exchanges is not None

    def finished(self, t_s: float = 0.0) -> bool:
        """Whether the start has ended now (True once, when its exchanges are all done); a
        refused arming is submitted again ARM_RETRY_S later, up to ``retry_until_s``.

        Raises:
            MissionError: one of them failed (and is not to be asked again).
        """
        if self._exchanges is None:
            return False
        for i, exchange in enumerate(self._exchanges):
            if exchange.error is None:
                continue
            client, submit = self._parts[i]
            if _refused(exchange.error) and self._shown[i](client.state):
                done = Exchange()
                done.succeed(t_s)
                self._exchanges[i] = done
                continue
            if not _refused(exchange.error) or t_s + ARM_RETRY_S > self.retry_until_s:
                said = client.last_warning()
                told = not said or said in str(exchange.error)
                raise MissionError(f"mission start: {exchange.error}"
                                   + ("" if told else f" (vehicle {client.sysid} said: {said})"))
            again = self._again_at_s.setdefault(i, t_s + ARM_RETRY_S)
            if t_s + 1e-9 >= again:
                self.refusals.append((client, exchange.error))
                del self._again_at_s[i]
                self._exchanges[i] = submit()
        if not all(e.ok for e in self._exchanges):
            return False
        self._exchanges = None
        return True


def _refused(error: VehicleError) -> bool:
    """A command the vehicle refused (not yet ready), rather than one it never answered."""
    return isinstance(error, CommandRefused)
