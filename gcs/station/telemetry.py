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

from vehicles.frames import geodetic_to_enu, ned_to_enu
from vehicles.mavlink import MAVLinkMessage, mavlink, mode_name
from vehicles.scenario import GeoOrigin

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
    #: the status texts heard in all (``statustexts`` keeps the latest 50)
    statustext_count: int = 0
    #: HEARTBEAT.autopilot (MAV_AUTOPILOT)
    autopilot: int = 0
    #: GPS_RAW_INT.fix_type (GPS_FIX_TYPE; None: no GPS_RAW_INT yet)
    gps_fix_type: int | None = None
    #: EKF_STATUS_REPORT.flags (EKF_STATUS_FLAGS; None: no report yet)
    ekf_flags: int | None = None
    #: the pre-arm checks pass (SYS_STATUS, MAV_SYS_STATUS_PREARM_CHECK); None: not reported
    prearm_ok: bool | None = None
    #: the vehicle's EKF origin, the origin of its local frame (GPS_GLOBAL_ORIGIN: lat, lon
    #: degrees, altitude m AMSL); None: not heard yet
    origin: tuple[float, float, float] | None = None
    #: where that origin lies in the arena's ENU frame (m), when the arena is known
    origin_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def pos_enu_m(self) -> tuple[float, float, float] | None:
        """The position in the arena's ENU frame: the local NED position moved by the
        vehicle's origin (an ArduPilot's local frame starts where it got its first fix)."""
        return None if self.pos_ned_m is None else local_to_arena(self.pos_ned_m,
                                                                  self.origin_enu_m)


def local_to_arena(pos_ned_m: tuple[float, float, float],
                   origin_enu_m: tuple[float, float, float]) -> tuple[float, float, float]:
    """A vehicle's local NED position (m) as ENU in the arena's frame, its local origin at
    ``origin_enu_m``."""
    e, n, u = ned_to_enu(*pos_ned_m)
    return e + origin_enu_m[0], n + origin_enu_m[1], u + origin_enu_m[2]


class VehicleTelemetry:
    """The state of one vehicle as its messages tell it (see the module docstring); the
    client hands it only the messages of its vehicle, after locking onto it."""

    def __init__(self, sysid: int | None, autopilot_component: int,
                 arena_origin: GeoOrigin | None = None) -> None:
        #: the component whose heartbeat is the vehicle's (another one's says nothing of it)
        self.autopilot_component = autopilot_component
        #: the geodetic point of the arena's (0, 0): the vehicle's local positions are moved
        #: from its own origin to it (None: the vehicle's local frame is the arena's)
        self.arena_origin = arena_origin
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
        return None if ned is None else local_to_arena(
            ned, self._changes.get("origin_enu_m", self._state.origin_enu_m))

    @property
    def origin_enu_m(self) -> tuple[float, float, float]:
        """``state.origin_enu_m``, cheaply (as :attr:`pos_enu_m`)."""
        return self._changes.get("origin_enu_m", self._state.origin_enu_m)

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
            self.change(mav_type=msg.type, autopilot=msg.autopilot, custom_mode=msg.custom_mode,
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
            bit = mavlink.MAV_SYS_STATUS_PREARM_CHECK
            prearm = bool(msg.onboard_control_sensors_health & bit) \
                if msg.onboard_control_sensors_present & bit else None
            self.change(errors_comm=msg.errors_comm, prearm_ok=prearm)
        elif kind == "GPS_RAW_INT":
            self.change(gps_fix_type=msg.fix_type)
        elif kind == "EKF_STATUS_REPORT":
            self.change(ekf_flags=msg.flags)
        elif kind == "GPS_GLOBAL_ORIGIN":
            origin = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
            if not (abs(origin[0]) <= 90.0 and abs(origin[1]) <= 180.0):
                self._reject(msg, kind, f"origin {origin} is not on the Earth")
                return
            offset = (0.0, 0.0, 0.0) if self.arena_origin is None else \
                geodetic_to_enu(self.arena_origin, *origin)
            self.change(origin=origin, origin_enu_m=offset)
        elif kind == "STATUSTEXT":
            text = self._statustext(msg)
            if text is not None:
                self._texts.append((msg.severity, text))
                count = self._changes.get("statustext_count", self._state.statustext_count)
                self.change(statustexts=tuple(self._texts), statustext_count=count + 1)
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
