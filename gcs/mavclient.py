"""The ground station's MAVLink client for one vehicle.

Speaks to an ArduPilot vehicle (or coopnav's SITL, which behaves like one) the way a ground
station does: waits for the vehicle's heartbeat and locks onto its system id, sends its own GCS
heartbeat once a (simulated) second, sets modes by ArduPilot name, arms, takes off, uploads and
downloads missions with the mission protocol's timeouts and retries, and follows the telemetry
into a typed :class:`VehicleState`.

Single-threaded: every call pumps the link (receives, updates the state, sends the heartbeat when
it is due), and a ground-station loop calls :meth:`VehicleClient.poll` between other work.
All times are simulated seconds of the link's clock.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Callable, Iterable, Sequence

from vehicles.frames import enu_to_geodetic, enu_to_ned, ned_to_enu
from vehicles.mavlink import (GLOBAL_FRAMES, POSITION_ONLY_MASK, VELOCITY_ONLY_MASK, MAVLinkMessage,
                              mavlink, mode_name, mode_number)
from vehicles.scenario import GeoOrigin

from gcs.link import Link


log = logging.getLogger(__name__)

RESPONSE_TIMEOUT_S = 1.5
MAX_RETRIES = 5
HEARTBEAT_PERIOD_S = 1.0
_EPS_S = 1e-6
_SLICE_S = 0.05


class ClientGroup:
    """The clients of one ground station: while any of them waits, the others keep sending
    their heartbeats and following their telemetry, as a ground station does for every
    vehicle it is connected to."""

    def __init__(self) -> None:
        self.clients: list["VehicleClient"] = []

    @classmethod
    def connect(cls, links: "dict[str, Link]", timeout_s: float = 10.0
                ) -> "tuple[ClientGroup, dict[str, VehicleClient]]":
        """One client per named link, in one group, each past its vehicle's first heartbeat."""
        group = cls()
        clients = {name: VehicleClient(link, group=group) for name, link in links.items()}
        for client in clients.values():
            client.wait_heartbeat(timeout_s)
        return group, clients

    def service(self, busy: "VehicleClient | None" = None) -> None:
        for client in self.clients:
            if client is not busy:
                client.service()

    def wait_until(self, condition: Callable[[], bool], timeout_s: float,
                   what: str = "condition") -> None:
        """Pump every client until ``condition()`` holds; raises VehicleTimeout."""
        if not self._pump(timeout_s, condition):
            raise VehicleTimeout(f"no {what} within {timeout_s:g} s")

    def spin(self, duration_s: float) -> None:
        """Pump every client for ``duration_s`` (heartbeats out, telemetry in)."""
        self._pump(duration_s, lambda: False)

    def _pump(self, timeout_s: float, condition: Callable[[], bool]) -> bool:
        """Pump every client until ``condition()`` holds (True) or ``timeout_s`` has passed."""
        lead = self.clients[0]
        deadline = lead.now() + timeout_s
        while not condition():
            if deadline - lead.now() <= _EPS_S:
                return False
            lead.next_message(min(deadline - lead.now(), _SLICE_S))
        return True


class VehicleError(Exception):
    """A vehicle did not do what was asked; the message says what and why."""


class VehicleTimeout(VehicleError):
    pass


class CommandRefused(VehicleError):
    def __init__(self, command: int, result: int, detail: str = "") -> None:
        self.command = command
        self.result = result
        name = mavlink.enums["MAV_CMD"][command].name if command in mavlink.enums["MAV_CMD"] \
            else str(command)
        res = mavlink.enums["MAV_RESULT"][result].name if result in mavlink.enums["MAV_RESULT"] \
            else str(result)
        super().__init__(f"{name} refused: {res}{': ' + detail if detail else ''}")


class MissionRefused(VehicleError):
    def __init__(self, result: int, detail: str = "") -> None:
        self.result = result
        enum = mavlink.enums["MAV_MISSION_RESULT"]
        name = enum[result].name if result in enum else str(result)
        super().__init__(f"mission refused: {name}{': ' + detail if detail else ''}")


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


class VehicleClient:
    """The mission manager's client of one vehicle over a :class:`~gcs.link.Link`."""

    def __init__(self, link: Link, sysid: int | None = None,
                 heartbeat_period_s: float = HEARTBEAT_PERIOD_S,
                 send_heartbeat: bool = True, group: "ClientGroup | None" = None) -> None:
        self.link = link
        self.group = group
        if group is not None:
            group.clients.append(self)
        self.sysid = sysid
        self.target_component = mavlink.MAV_COMP_ID_AUTOPILOT1
        self.heartbeat_period_s = heartbeat_period_s
        self.send_heartbeats = send_heartbeat
        self._next_heartbeat_s = -math.inf
        self._state = VehicleState(sysid=sysid or 0)
        self._changes: dict[str, object] = {}  # not yet in _state; see state
        self._texts: deque[tuple[int, str]] = deque(maxlen=50)
        self._chunks: dict[int, list[str]] = {}
        self._listeners: list[Callable[[MAVLinkMessage], None]] = []

    # -- pumping ----------------------------------------------------------------------------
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

    def add_listener(self, fn: Callable[[MAVLinkMessage], None]) -> None:
        """Call ``fn`` with every message received from the vehicle."""
        self._listeners.append(fn)

    def now(self) -> float:
        return self.link.now()

    def poll(self, timeout_s: float = 0.0) -> list[MAVLinkMessage]:
        """Every message from the vehicle that arrives within ``timeout_s`` (and any queued)."""
        out = []
        deadline = self.link.now() + timeout_s
        while True:
            msg = self.next_message(deadline - self.link.now())
            if msg is None:
                return out
            out.append(msg)

    def next_message(self, timeout_s: float) -> MAVLinkMessage | None:
        """The next message from the vehicle within ``timeout_s``, or None."""
        deadline = self.link.now() + timeout_s
        while True:
            self._heartbeat_if_due()
            if self.group is not None:
                self.group.service(busy=self)
            remaining = deadline - self.link.now()
            msg = self.link.recv(min(max(remaining, 0.0), _SLICE_S))
            if msg is not None:
                if self._accept(msg):
                    return msg
                continue
            if remaining <= _EPS_S:
                return None

    def service(self) -> None:
        """Send the heartbeat if due and take in what has already arrived, without waiting."""
        self._heartbeat_if_due()
        while (msg := self.link.recv(0.0)) is not None:
            self._accept(msg)

    def _heartbeat_if_due(self) -> None:
        if not self.send_heartbeats:
            return
        t = self.link.now()
        if t >= self._next_heartbeat_s:
            self._next_heartbeat_s = t + self.heartbeat_period_s
            self.link.send(mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                mavlink.MAV_STATE_ACTIVE, 3))

    def _accept(self, msg: MAVLinkMessage) -> bool:
        kind = msg.get_type()
        src = msg.get_srcSystem()
        if self.sysid is None:
            if kind != "HEARTBEAT" or msg.type == mavlink.MAV_TYPE_GCS:
                return False
            self.sysid = src
            self._change(sysid=src)
        if src != self.sysid:
            return False
        self._update(msg, kind)
        for fn in self._listeners:
            fn(msg)
        return True

    def _update(self, msg: MAVLinkMessage, kind: str) -> None:
        if kind == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS or msg.get_srcComponent() != self.target_component:
                return
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self._change(mav_type=msg.type, custom_mode=msg.custom_mode,
                         mode=mode_name(msg.type, msg.custom_mode), armed=armed,
                         system_status=msg.system_status, last_heartbeat_s=self.link.now())
        elif kind == "GLOBAL_POSITION_INT":
            self._change(lat_deg=msg.lat * 1e-7, lon_deg=msg.lon * 1e-7,
                         alt_amsl_m=msg.alt * 1e-3, relative_alt_m=msg.relative_alt * 1e-3,
                         heading_deg=None if msg.hdg == 65535 else msg.hdg / 100.0)
        elif kind == "LOCAL_POSITION_NED":
            self._change(pos_ned_m=(msg.x, msg.y, msg.z), pos_time_s=self.link.now(),
                         vel_ned_mps=(msg.vx, msg.vy, msg.vz))
        elif kind == "MISSION_CURRENT":
            self._change(mission_seq=msg.seq, mission_total=msg.total,
                         mission_state=msg.mission_state)
        elif kind == "MISSION_ITEM_REACHED":
            reached = self._changes.get("reached", self._state.reached)
            self._change(reached=reached + (msg.seq,))
        elif kind == "HOME_POSITION":
            self._change(home=(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3))
        elif kind == "SYS_STATUS":
            self._change(errors_comm=msg.errors_comm)
        elif kind == "STATUSTEXT":
            text = self._statustext(msg)
            if text is not None:
                self._texts.append((msg.severity, text))
                self._change(statustexts=tuple(self._texts))
                log.info("vehicle %d: %s", self.sysid, text)

    def _change(self, **fields: object) -> None:
        """Record new values for :attr:`state`; the frozen state is rebuilt when next read, as
        most telemetry is superseded before anybody reads it."""
        self._changes.update(fields)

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

    def wait_for(self, predicate: Callable[[MAVLinkMessage], bool],
                 timeout_s: float) -> MAVLinkMessage | None:
        """The first message from the vehicle that satisfies ``predicate``, or None."""
        deadline = self.link.now() + timeout_s
        while True:
            msg = self.next_message(deadline - self.link.now())
            if msg is None:
                return None
            if predicate(msg):
                return msg

    def wait_until(self, condition: Callable[[VehicleState], bool], timeout_s: float,
                   what: str = "condition") -> VehicleState:
        """Pump until ``condition(state)`` holds; raises VehicleTimeout."""
        deadline = self.link.now() + timeout_s
        while not condition(self.state):
            remaining = deadline - self.link.now()
            if remaining <= _EPS_S:
                raise VehicleTimeout(f"vehicle {self.sysid}: no {what} within {timeout_s:g} s")
            self.next_message(remaining)
        return self.state

    def wait_heartbeat(self, timeout_s: float = 10.0) -> VehicleState:
        """Wait for the vehicle's heartbeat (locking onto the first vehicle if sysid is None)."""
        return self.wait_until(lambda s: s.last_heartbeat_s is not None, timeout_s, "heartbeat")

    # -- commands -----------------------------------------------------------------------------
    def command(self, command: int, *params: float, timeout_s: float = RESPONSE_TIMEOUT_S,
                retries: int = MAX_RETRIES) -> int:
        """COMMAND_LONG with the protocol's retries (confirmation counts up); returns the result.

        Raises VehicleTimeout when no COMMAND_ACK comes after every retry.
        """
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(retries + 1):
            self.link.send(mavlink.MAVLink_command_long_message(
                self._sysid(), self.target_component, command, min(attempt, 255), *p))
            ack = self.wait_for(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command
                                and m.result != mavlink.MAV_RESULT_IN_PROGRESS, timeout_s)
            if ack is not None:
                return int(ack.result)
        raise VehicleTimeout(f"vehicle {self._sysid()}: no COMMAND_ACK for command {command}")

    def command_ok(self, command: int, *params: float, detail: str = "") -> None:
        """:meth:`command` that raises CommandRefused unless the vehicle accepted."""
        result = self.command(command, *params)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise CommandRefused(command, result, detail or self._last_warning())

    def _last_warning(self) -> str:
        for sev, text in reversed(self._texts):
            if sev <= mavlink.MAV_SEVERITY_WARNING:
                return text
        return ""

    def _sysid(self) -> int:
        if self.sysid is None:
            raise VehicleError("no vehicle yet: call wait_heartbeat() first")
        return self.sysid

    def set_mode(self, name: str, timeout_s: float = 3.0) -> VehicleState:
        """Change to the ArduPilot mode ``name`` (e.g. "GUIDED") and wait until it shows."""
        number = mode_number(self.state.mav_type, name)
        if number is None:
            raise VehicleError(f"vehicle {self._sysid()}: no mode {name!r} for its type")
        self.command_ok(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                        number)
        return self.wait_until(lambda s: s.custom_mode == number, timeout_s, f"mode {name}")

    def arm(self, force: bool = False, timeout_s: float = 3.0) -> VehicleState:
        self.command_ok(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196 if force else 0)
        return self.wait_until(lambda s: s.armed, timeout_s, "armed heartbeat")

    def disarm(self, force: bool = False, timeout_s: float = 3.0) -> VehicleState:
        self.command_ok(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196 if force else 0)
        return self.wait_until(lambda s: not s.armed, timeout_s, "disarmed heartbeat")

    def takeoff(self, alt_m: float) -> None:
        """NAV_TAKEOFF to ``alt_m`` above home (the vehicle must be armed in GUIDED)."""
        self.command_ok(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, alt_m)

    def take_off_to(self, alt_m: float, timeout_s: float = 30.0,
                    tolerance_m: float = 0.15) -> VehicleState:
        """A copter's take-off as a ground station does it: GUIDED, arm, NAV_TAKEOFF, and wait
        until the relative altitude is within ``tolerance_m`` of ``alt_m``."""
        self.set_mode("GUIDED")
        self.arm()
        self.takeoff(alt_m)
        return self.wait_until(lambda s: (s.relative_alt_m or 0.0) > alt_m - tolerance_m,
                               timeout_s, f"take-off to {alt_m:g} m")

    def set_message_interval(self, message: str, interval_s: float) -> None:
        """Stream ``message`` every ``interval_s`` (<= 0 stops it)."""
        mid = getattr(mavlink, f"MAVLINK_MSG_ID_{message}")
        self.command_ok(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mid,
                        interval_s * 1e6 if interval_s > 0 else -1)

    def request_message(self, message: str, timeout_s: float = RESPONSE_TIMEOUT_S) -> MAVLinkMessage:
        """REQUEST_MESSAGE for one message; returns it."""
        mid = getattr(mavlink, f"MAVLINK_MSG_ID_{message}")
        self.command_ok(mavlink.MAV_CMD_REQUEST_MESSAGE, mid)
        msg = self.wait_for(lambda m: m.get_type() == message, timeout_s)
        if msg is None:
            raise VehicleTimeout(f"vehicle {self._sysid()}: {message} not sent after request")
        return msg

    def set_current(self, seq: int) -> None:
        self.command_ok(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, seq)

    # -- guided targets -----------------------------------------------------------------------
    def set_position_target_enu(self, x_m: float, y_m: float, z_m: float = 0.0) -> None:
        """SET_POSITION_TARGET_LOCAL_NED with a position (local ENU converted to NED); the
        vehicle must be in GUIDED. MAVLink gives no answer to it."""
        n, e, d = enu_to_ned(x_m, y_m, z_m)
        self.link.send(mavlink.MAVLink_set_position_target_local_ned_message(
            self._boot_ms(), self._sysid(), self.target_component, mavlink.MAV_FRAME_LOCAL_NED,
            POSITION_ONLY_MASK, n, e, d, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))

    def set_velocity_target_enu(self, vx_mps: float, vy_mps: float, vz_mps: float = 0.0) -> None:
        """SET_POSITION_TARGET_LOCAL_NED with a velocity (ENU converted to NED); the vehicle
        holds it for 3 s (ArduPilot's timeout) unless sent again."""
        vn, ve, vd = enu_to_ned(vx_mps, vy_mps, vz_mps)
        self.link.send(mavlink.MAVLink_set_position_target_local_ned_message(
            self._boot_ms(), self._sysid(), self.target_component, mavlink.MAV_FRAME_LOCAL_NED,
            VELOCITY_ONLY_MASK, 0.0, 0.0, 0.0, vn, ve, vd, 0.0, 0.0, 0.0, 0.0, 0.0))

    def _boot_ms(self) -> int:
        return int(self.link.now() * 1000.0) & 0xFFFFFFFF

    # -- parameters ---------------------------------------------------------------------------
    def get_param(self, name: str) -> float:
        """PARAM_REQUEST_READ by name; returns the value (VehicleTimeout if unknown)."""
        req = mavlink.MAVLink_param_request_read_message(self._sysid(), self.target_component,
                                                         name.encode(), -1)
        return float(self._request(req, lambda m: _param_is(m, name), f"parameter {name}")
                     .param_value)

    def set_param(self, name: str, value: float) -> float:
        """PARAM_SET and wait for the PARAM_VALUE echo; raises VehicleError if the vehicle kept
        another value (read-only or out of range)."""
        req = mavlink.MAVLink_param_set_message(self._sysid(), self.target_component,
                                                name.encode(), value,
                                                mavlink.MAV_PARAM_TYPE_REAL32)
        now = float(self._request(req, lambda m: _param_is(m, name), f"parameter {name}")
                    .param_value)
        if not math.isclose(now, value, rel_tol=1e-6, abs_tol=1e-6):
            raise VehicleError(f"vehicle {self._sysid()}: {name} stays {now:g} (asked {value:g})")
        return now

    # -- missions -----------------------------------------------------------------------------
    def _mission_item(self, seq: int, item: MissionItemSpec, as_int: bool) -> MAVLinkMessage:
        p1, p2, p3, p4 = item.params
        if as_int:
            x, y = item.int_xy()
            return mavlink.MAVLink_mission_item_int_message(
                self._sysid(), self.target_component, seq, item.frame, item.command, 0,
                item.autocontinue, p1, p2, p3, p4, x, y, item.z, mavlink.MAV_MISSION_TYPE_MISSION)
        return mavlink.MAVLink_mission_item_message(
            self._sysid(), self.target_component, seq, item.frame, item.command, 0,
            item.autocontinue, p1, p2, p3, p4, item.x, item.y, item.z,
            mavlink.MAV_MISSION_TYPE_MISSION)

    def upload_mission(self, items: Sequence[MissionItemSpec],
                       home: MissionItemSpec | None = None) -> None:
        """Upload ``items`` as items 1..n (item 0 is home, as on ArduPilot).

        Follows the mission protocol: MISSION_COUNT, then each MISSION_REQUEST(_INT) answered,
        until MISSION_ACK. A silence of 1.5 s resends the last message, at most 5 times.
        Raises MissionRefused with the vehicle's MAV_MISSION_RESULT, or VehicleTimeout.
        """
        if home is None:
            if self.state.home is None:  # item 0 carries the vehicle's own home, as QGC sends it
                try:
                    self.request_message("HOME_POSITION")
                except VehicleError:
                    log.warning("vehicle %d: no HOME_POSITION; item 0 sent empty", self._sysid())
            h = self.state.home or (0.0, 0.0, 0.0)
            home = MissionItemSpec(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_INT, *h)
        all_items = [home, *items]
        sysid = self._sysid()
        last: MAVLinkMessage = mavlink.MAVLink_mission_count_message(
            sysid, self.target_component, len(all_items), mavlink.MAV_MISSION_TYPE_MISSION)
        self.link.send(last)
        retries = 0
        sent_last_item = False
        while True:
            msg = self.wait_for(lambda m: m.get_type() in (
                "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")
                and getattr(m, "mission_type", 0) == 0, RESPONSE_TIMEOUT_S)
            if msg is None:
                if retries >= MAX_RETRIES:
                    raise VehicleTimeout(f"vehicle {sysid}: mission upload got no answer")
                retries += 1
                self.link.send(last)
                continue
            retries = 0
            if msg.get_type() == "MISSION_ACK":
                if msg.type == mavlink.MAV_MISSION_ACCEPTED and sent_last_item:
                    return
                if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                    continue  # an ACK of an earlier transaction
                raise MissionRefused(msg.type, self._last_warning())
            if not 0 <= msg.seq < len(all_items):
                raise MissionRefused(mavlink.MAV_MISSION_INVALID_SEQUENCE,
                                     f"vehicle asked for item {msg.seq} of {len(all_items)}")
            last = self._mission_item(msg.seq, all_items[msg.seq],
                                      msg.get_type() == "MISSION_REQUEST_INT")
            self.link.send(last)
            sent_last_item = msg.seq == len(all_items) - 1

    def download_mission(self) -> list[MAVLinkMessage]:
        """The vehicle's mission as MISSION_ITEM_INT messages, item 0 (home) first."""
        sysid = self._sysid()
        req = mavlink.MAVLink_mission_request_list_message(sysid, self.target_component, 0)
        count_msg = self._request(req, lambda m: m.get_type() == "MISSION_COUNT"
                                  and getattr(m, "mission_type", 0) == 0, "MISSION_COUNT")
        items = []
        for seq in range(count_msg.count):
            req = mavlink.MAVLink_mission_request_int_message(sysid, self.target_component, seq, 0)
            items.append(self._request(req, lambda m, s=seq: m.get_type() == "MISSION_ITEM_INT"
                                       and m.seq == s, f"MISSION_ITEM_INT {seq}"))
        self.link.send(mavlink.MAVLink_mission_ack_message(sysid, self.target_component,
                                                           mavlink.MAV_MISSION_ACCEPTED, 0))
        return items

    def clear_mission(self) -> None:
        sysid = self._sysid()
        req = mavlink.MAVLink_mission_clear_all_message(sysid, self.target_component, 0)
        ack = self._request(req, lambda m: m.get_type() == "MISSION_ACK", "MISSION_ACK")
        if ack.type != mavlink.MAV_MISSION_ACCEPTED:
            raise MissionRefused(ack.type)

    def _request(self, msg: MAVLinkMessage, predicate: Callable[[MAVLinkMessage], bool],
                 what: str) -> MAVLinkMessage:
        for _ in range(MAX_RETRIES + 1):
            self.link.send(msg)
            answer = self.wait_for(predicate, RESPONSE_TIMEOUT_S)
            if answer is not None:
                return answer
        raise VehicleTimeout(f"vehicle {self._sysid()}: no {what}")

    def wait_reached(self, seqs: Iterable[int], timeout_s: float) -> VehicleState:
        """Wait until MISSION_ITEM_REACHED has come for every item of ``seqs``."""
        wanted = set(seqs)
        return self.wait_until(lambda s: wanted <= set(s.reached), timeout_s,
                               f"MISSION_ITEM_REACHED for {sorted(wanted)}")


def _param_is(msg: MAVLinkMessage, name: str) -> bool:
    if msg.get_type() != "PARAM_VALUE":
        return False
    pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode("ascii", "replace")
    return pid.rstrip("\x00") == name
