"""The GCS failsafe of the autopilot, as ArduPilot's: once a ground station has been heard, no GCS
HEARTBEAT for ``FS_GCS_TIMEOUT`` seconds triggers it (STATUSTEXT CRITICAL "GCS Failsafe"). A
disarmed vehicle only says so; a copter on the ground disarms, one in the air goes to LOITER (or
RTL with ``gcs_failsafe_rtl``); a rover goes to HOLD. The next GCS HEARTBEAT clears it.

:class:`GcsFailsafe` owns the time of the last GCS HEARTBEAT and the triggered flag. Every time is
simulated seconds.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from vehicles.mavlink import CopterMode, MAVLinkMessage, RoverMode, mavlink
from sitl.vehicle.autopilot.records import NavState, note_statustext, statustext

if TYPE_CHECKING:
    from sitl.vehicle.autopilot.core import Autopilot


class GcsFailsafe:
    """Watches the GCS heartbeats of one autopilot and acts when they stop."""

    def __init__(self, autopilot: Autopilot) -> None:
        self.ap = autopilot
        self.last_heartbeat_s: float | None = None
        self.triggered = False

    def on_heartbeat(self, msg: MAVLinkMessage, t_s: float) -> list[MAVLinkMessage]:
        if msg.type != mavlink.MAV_TYPE_GCS:
            return []
        self.last_heartbeat_s = t_s
        if self.triggered:
            self.triggered = False
            return statustext(mavlink.MAV_SEVERITY_INFO, "GCS Failsafe Cleared")
        return []

    def update(self, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """After a physics step: trigger the failsafe if the GCS has timed out, and react."""
        last = self.last_heartbeat_s
        ap = self.ap
        if self.triggered or last is None or t_s - last <= ap.gcs_timeout_s:
            return []
        self.triggered = True
        ap.counters.failsafes += 1
        out = statustext(mavlink.MAV_SEVERITY_CRITICAL, "GCS Failsafe")
        if not ap.armed:
            return out
        if ap.is_copter:
            if nav.on_ground:
                return out + ap.commands.disarm("Disarming motors")
            mode = CopterMode.RTL if ap.config.gcs_failsafe_rtl else CopterMode.LOITER
        else:
            mode = RoverMode.HOLD
        ok, note = ap.commands.set_mode(mode, t_s, nav)
        return out + note_statustext(note, ok)
