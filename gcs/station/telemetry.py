"""What the ground station knows of one vehicle, followed from its telemetry.

Owns :class:`VehicleState` (the typed, frozen picture of the vehicle: mode, arming, position,
mission progress, status texts) and :class:`VehicleTelemetry`, which a
:class:`~gcs.station.mavclient.VehicleClient` hands every message of its vehicle: it records
what each message changes, rebuilds the frozen state only when someone reads it, reassembles
chunked STATUSTEXTs, keeps the latest warning, and calls the listeners with every message. A
message whose values the state cannot hold (a NaN or infinite position: MAVLink floats can
carry them) changes nothing; it is counted in :attr:`VehicleTelemetry.rejected` and logged.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Callable

from vehicles.frames import ned_to_enu
from vehicles.mavlink import MAVLinkMessage, mavlink, mode_name

__all__ = ["VehicleState", "VehicleTelemetry"]

#: the client's logger: a vehicle's status texts are logged as the client's
log = logging.getLogger("gcs.station.mavclient")


@dataclass(frozen=True)
class VehicleState:
    """What the ground station knows of a vehicle, from its telemetry."""

    sysid: int
    mav_type: int = 0
    custom_mode: int = 0
    mode: str = ""
    armed: bool = False
    system_status: int = 0
    last_heartbeat_s: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_amsl_m: float | None = None
    relative_alt_m: float | None = None
    heading_deg: float | None = None
    pos_ned_m: tuple[float, float, float] | None = None
    #: when ``pos_ned_m`` arrived (link time, simulated seconds)
    pos_time_s: float | None = None
    vel_ned_mps: tuple[float, float, float] | None = None
    home: tuple[float, float, float] | None = None
    mission_seq: int = 0
    mission_total: int = 0
    mission_state: int = 0
    reached: tuple[int, ...] = ()
    errors_comm: int = 0
    statustexts: tuple[tuple[int, str], ...] = ()

    @property
    def pos_enu_m(self) -> tuple[float, float, float] | None:
        return None if self.pos_ned_m is None else ned_to_enu(*self.pos_ned_m)


class VehicleTelemetry:
    """The state of one vehicle as its messages tell it (see the module docstring); the
    client hands it only the messages of its vehicle, after locking onto it."""

    def __init__(self, sysid: int | None, autopilot_component: int) -> None:
        #: the component whose heartbeat is the vehicle's (another one's says nothing of it)
        self.autopilot_component = autopilot_component
        self._state = VehicleState(sysid=sysid or 0)
        self._changes: dict[str, object] = {}  # not yet in _state; see state
        self._texts: deque[tuple[int, str]] = deque(maxlen=50)
        self._chunks: dict[int, list[str]] = {}
        self._listeners: list[Callable[[MAVLinkMessage], None]] = []
        #: messages whose values the state could not take (see the module docstring)
        self.rejected = 0

    # -- reading ------------------------------------------------------------------------------
    @property
    def state(self) -> VehicleState:
        if self._changes:
            self._state = replace(self._state, **self._changes)
            self._changes = {}
        return self._state

    @property
    def pos_enu_m(self) -> tuple[float, float, float] | None:
        """``state.pos_enu_m`` without rebuilding the state: a ground-station loop reads the
        position every period, the rest of the state far less often."""
        ned = self._changes.get("pos_ned_m", self._state.pos_ned_m)
        return None if ned is None else ned_to_enu(*ned)

    @property
    def pos_time_s(self) -> float | None:
        """``state.pos_time_s``, cheaply (as :attr:`pos_enu_m`)."""
        return self._changes.get("pos_time_s", self._state.pos_time_s)

    def last_warning(self) -> str:
        """The latest STATUSTEXT of warning severity or worse ("" if none)."""
        for sev, text in reversed(self._texts):
            if sev <= mavlink.MAV_SEVERITY_WARNING:
                return text
        return ""

    def add_listener(self, fn: Callable[[MAVLinkMessage], None]) -> None:
        """Call ``fn`` with every message received from the vehicle."""
        self._listeners.append(fn)

    # -- taking messages in -------------------------------------------------------------------
    def take(self, msg: MAVLinkMessage, kind: str, t_s: float) -> None:
        """One message of the vehicle (of type ``kind``) at ``t_s``: the state updated with
        it, then every listener called."""
        self._update(msg, kind, t_s)
        for fn in self._listeners:
            fn(msg)

    def change(self, **fields: object) -> None:
        """Record new values for :attr:`state`; the frozen state is rebuilt when next read, as
        most telemetry is superseded before anybody reads it."""
        self._changes.update(fields)

    def _update(self, msg: MAVLinkMessage, kind: str, t_s: float) -> None:
        if kind == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS or \
                    msg.get_srcComponent() != self.autopilot_component:
                return
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.change(mav_type=msg.type, custom_mode=msg.custom_mode,
                        mode=mode_name(msg.type, msg.custom_mode), armed=armed,
                        system_status=msg.system_status, last_heartbeat_s=t_s)
        elif kind == "GLOBAL_POSITION_INT":
            self.change(lat_deg=msg.lat * 1e-7, lon_deg=msg.lon * 1e-7,
                        alt_amsl_m=msg.alt * 1e-3, relative_alt_m=msg.relative_alt * 1e-3,
                        heading_deg=None if msg.hdg == 65535 else msg.hdg / 100.0)
        elif kind == "LOCAL_POSITION_NED":
            pos, vel = (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)
            if not all(math.isfinite(v) for v in (*pos, *vel)):  # the last good one stays
                self._reject(msg, kind, f"position {pos} or velocity {vel} not finite")
                return
            self.change(pos_ned_m=pos, pos_time_s=t_s, vel_ned_mps=vel)
        elif kind == "MISSION_CURRENT":
            self.change(mission_seq=msg.seq, mission_total=msg.total,
                        mission_state=msg.mission_state)
        elif kind == "MISSION_ITEM_REACHED":
            reached = self._changes.get("reached", self._state.reached)
            self.change(reached=reached + (msg.seq,))
        elif kind == "HOME_POSITION":
            self.change(home=(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3))
        elif kind == "SYS_STATUS":
            self.change(errors_comm=msg.errors_comm)
        elif kind == "STATUSTEXT":
            text = self._statustext(msg)
            if text is not None:
                self._texts.append((msg.severity, text))
                self.change(statustexts=tuple(self._texts))
                log.info("vehicle %d: %s", msg.get_srcSystem(), text)

    def _reject(self, msg: MAVLinkMessage, kind: str, why: str) -> None:
        """Count and log a message the state does not take."""
        self.rejected += 1
        log.warning("vehicle %d: %s dropped: %s", msg.get_srcSystem(), kind, why)

    def _statustext(self, msg: MAVLinkMessage) -> str | None:
        """The text of a STATUSTEXT, reassembling chunked ones (id != 0); None until complete."""
        raw = msg.text if isinstance(msg.text, str) else msg.text.decode("utf-8", "replace")
        text = raw.rstrip("\x00")
        ident = getattr(msg, "id", 0)
        if not ident:
            return text
        parts = self._chunks.setdefault(ident, [])
        parts.append(text)
        if len(raw.encode("utf-8")) >= 50 and len(parts) < 20:
            return None
        return "".join(self._chunks.pop(ident))
