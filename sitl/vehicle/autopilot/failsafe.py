"""The GCS failsafe of the autopilot, as ArduPilot's: once a ground station has been heard, no GCS
HEARTBEAT for ``FS_GCS_TIMEOUT`` seconds triggers it (STATUSTEXT CRITICAL "GCS Failsafe"). A
disarmed vehicle only says so; a copter on the ground disarms, one in the air goes to LOITER (or
RTL with ``gcs_failsafe_rtl``); a rover goes to HOLD. The next GCS HEARTBEAT clears it.

:class:`GcsFailsafe` owns the time of the last GCS HEARTBEAT and the triggered flag; it reads the
flight state through a :class:`FlightView` and acts through the core's ``disarm`` and
``set_mode``. Every time is simulated seconds.
"""

from __future__ import annotations

from vehicles.mavlink import CopterMode, MAVLinkMessage, RoverMode, mavlink
from sitl.vehicle.autopilot.flight_state import Disarm, FlightView, SetMode
from sitl.vehicle.autopilot.records import NavState, _Counters, note_statustext, statustext
from sitl.vehicle.autopilot.tuning import Tuning


class GcsFailsafe:
    """Watches the GCS heartbeats of one autopilot and acts when they stop.

    Its ports: ``flight`` and ``tuning`` (read only), ``disarm`` and ``set_mode`` (the core's),
    ``counters`` (where it counts the failsafes)."""

    def __init__(self, flight: FlightView, tuning: Tuning, is_copter: bool, failsafe_rtl: bool,
                 counters: _Counters, *, disarm: Disarm, set_mode: SetMode) -> None:
        self.flight = flight
        self.tuning = tuning
        self.is_copter = is_copter
        #: a copter in the air goes to RTL (else LOITER)
        self.failsafe_rtl = failsafe_rtl
        self.counters = counters
        self._disarm = disarm
        self._set_mode = set_mode
        self.last_heartbeat_s: float | None = None
        self._triggered = False

    def triggered(self) -> bool:
        """The failsafe has triggered and not yet cleared."""
        return self._triggered

    def on_heartbeat(self, msg: MAVLinkMessage, t_s: float) -> list[MAVLinkMessage]:
        if msg.type != mavlink.MAV_TYPE_GCS:
            return []
        self.last_heartbeat_s = t_s
        if self._triggered:
            self._triggered = False
            return statustext(mavlink.MAV_SEVERITY_INFO, "GCS Failsafe Cleared")
        return []

    def update(self, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """After a physics step: trigger the failsafe if the GCS has timed out, and react."""
        last = self.last_heartbeat_s
        if self._triggered or last is None or t_s - last <= self.tuning.gcs_timeout_s:
            return []
        self._triggered = True
        self.counters.failsafes += 1
        out = statustext(mavlink.MAV_SEVERITY_CRITICAL, "GCS Failsafe")
        if not self.flight.armed:
            return out
        if self.is_copter:
            if nav.on_ground:
                return out + self._disarm("Disarming motors")
            mode = CopterMode.RTL if self.failsafe_rtl else CopterMode.LOITER
        else:
            mode = RoverMode.HOLD
        ok, note = self._set_mode(mode, t_s, nav)
        return out + note_statustext(note, ok)
