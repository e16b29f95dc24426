"""The ground station's MAVLink client for one vehicle.

Speaks to an ArduPilot vehicle (or coopnav's SITL, which behaves like one) the way a ground
station does: waits for the vehicle's heartbeat and locks onto its system id, sends its own GCS
heartbeat once a (simulated) second, sets modes by ArduPilot name, arms, takes off, uploads and
downloads missions with the mission protocol's timeouts and retries, and follows the telemetry
into a typed :class:`VehicleState`.

Two ways to use it, one implementation:

- **Never waiting** (the ground station's loop): the loop hands the client each message it
  received (:meth:`VehicleClient.accept`) and, once a period, the time
  (:meth:`VehicleClient.service`: heartbeat when due, the exchanges' timeouts); requests are
  :mod:`gcs.station.exchanges` submitted with the ``begin_*`` methods and looked at on later periods.
- **Waiting** (scripts, tests, ``coopnav demo``): ``set_mode``, ``upload_mission`` and the other
  plain methods submit the same exchange and pump the link (``recv``) until it ends, raising
  its error.

All times are simulated seconds of the clock in use.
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

from gcs.station.exchanges import (MAX_RETRIES, RESPONSE_TIMEOUT_S, Chain, Command, CommandRefused,
                           Exchange, ExchangeStatus, MessageWait, MissionDownload,
                           MissionRefused, MissionUpload, Request, StateWait, VehicleError,
                           VehicleTimeout)
from gcs.station.link import Link

__all__ = ["ClientGroup", "CommandRefused", "Exchange", "ExchangeStatus", "MissionItemSpec",
           "MissionRefused", "VehicleClient", "VehicleError", "VehicleState", "VehicleTimeout",
           "waypoints_from_enu"]


log = logging.getLogger(__name__)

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
        """Every client but ``busy``: what has arrived, the heartbeat, the exchanges."""
        for client in self.clients:
            if client is not busy:
                client.pump_once()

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
    """The mission manager's client of one vehicle over a :class:`~gcs.station.link.Link` (which it
    sends on; what it receives comes through :meth:`accept` or, waiting, from ``recv``)."""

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
        #: the latest time the client was given (simulated seconds)
        self.t_s = 0.0
        self._next_heartbeat_s = -math.inf
        self._state = VehicleState(sysid=sysid or 0)
        self._changes: dict[str, object] = {}  # not yet in _state; see state
        self._texts: deque[tuple[int, str]] = deque(maxlen=50)
        self._chunks: dict[int, list[str]] = {}
        self._listeners: list[Callable[[MAVLinkMessage], None]] = []
        #: the exchanges submitted, the running one first
        self._queue: deque[Exchange] = deque()

    # -- state --------------------------------------------------------------------------------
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

    def target_sysid(self) -> int:
        if self.sysid is None:
            raise VehicleError("no vehicle yet: wait for its heartbeat first")
        return self.sysid

    def last_warning(self) -> str:
        """The latest STATUSTEXT of warning severity or worse ("" if none)."""
        for sev, text in reversed(self._texts):
            if sev <= mavlink.MAV_SEVERITY_WARNING:
                return text
        return ""

    # -- the loop that never waits ------------------------------------------------------------
    def accept(self, msg: MAVLinkMessage, t_s: float) -> bool:
        """One message received at ``t_s``: locks onto the first vehicle heartbeat, updates the
        state and hands it to the running exchange; False for a message of another system."""
        self.t_s = t_s
        kind = msg.get_type()
        src = msg.get_srcSystem()
        if self.sysid is None:
            if kind != "HEARTBEAT" or msg.type == mavlink.MAV_TYPE_GCS:
                return False
            self.sysid = src
            self._change(sysid=src)
        if src != self.sysid:
            return False
        self._update(msg, kind, t_s)
        for fn in self._listeners:
            fn(msg)
        if self._queue:
            self._queue[0].on_message(self, msg, t_s)
            self._advance_queue(t_s)
        return True

    def service(self, t_s: float) -> None:
        """The period's housekeeping at ``t_s``: the GCS heartbeat when due, the running
        exchange's timeouts and retries, the next exchange started when one ends."""
        self.t_s = t_s
        self._heartbeat_if_due(t_s)
        if self._queue:
            self._queue[0].on_time(self, t_s)
            self._advance_queue(t_s)

    def submit(self, exchange: Exchange) -> Exchange:
        """Queue ``exchange``; it starts at once when nothing else runs (its first message goes
        out now). Returns it, to be looked at later."""
        self._queue.append(exchange)
        if len(self._queue) == 1:
            self._start_front(self.t_s)
        return exchange

    @property
    def busy(self) -> bool:
        """Whether an exchange runs or waits."""
        return bool(self._queue)

    def pending(self, kind: type[Exchange] | None = None, what: str | None = None) -> bool:
        """Whether a queued exchange of this class (and ``what``) has not ended."""
        return any((kind is None or isinstance(e, kind)) and (what is None or e.what == what)
                   for e in self._queue)

    def cancel(self, reason: str) -> None:
        """End every queued exchange, the running one too, as failed with ``reason``."""
        for exchange in self._queue:
            exchange.fail(self.t_s, VehicleError(f"{exchange.what} cancelled: {reason}"))
        self._queue.clear()

    def _start_front(self, t_s: float) -> None:
        while self._queue:
            front = self._queue[0]
            if front.status is ExchangeStatus.WAITING:
                try:
                    front.start(self, t_s)
                except VehicleError as exc:
                    front.fail(t_s, exc)
            if not front.finished:
                return
            self._queue.popleft()

    def _advance_queue(self, t_s: float) -> None:
        if self._queue and self._queue[0].finished:
            self._queue.popleft()
            self._start_front(t_s)

    def _heartbeat_if_due(self, t_s: float) -> None:
        if not self.send_heartbeats:
            return
        if t_s >= self._next_heartbeat_s:
            sent = self.link.send(mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                mavlink.MAV_STATE_ACTIVE, 3))
            if sent is not False:  # one that could not go out goes as soon as it can
                self._next_heartbeat_s = t_s + self.heartbeat_period_s

    # -- the exchanges ------------------------------------------------------------------------
    def begin_command(self, command: int, *params: float, must_accept: bool = True,
                      timeout_s: float = RESPONSE_TIMEOUT_S,
                      retries: int = MAX_RETRIES) -> Exchange:
        """COMMAND_LONG until its ACK (see :class:`~gcs.station.exchanges.Command`)."""
        return self.submit(Command(command, params, must_accept, timeout_s=timeout_s,
                                   retries=retries))

    def _mode_steps(self, name: str, timeout_s: float) -> list:
        def command(client: "VehicleClient") -> Exchange:
            number = mode_number(client.state.mav_type, name)
            if number is None:
                raise VehicleError(f"vehicle {client.target_sysid()}: no mode {name!r} for its "
                                   f"type")
            return Command(mavlink.MAV_CMD_DO_SET_MODE,
                           (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number))

        def shown(client: "VehicleClient") -> Exchange:
            number = mode_number(client.state.mav_type, name)
            return StateWait(lambda s: s.custom_mode == number, timeout_s, f"mode {name}")
        return [command, shown]

    def begin_mode(self, name: str, timeout_s: float = 3.0) -> Exchange:
        """Change to the ArduPilot mode ``name`` (e.g. "GUIDED"), until the heartbeat shows
        it; its ``what`` is ``"mode NAME"``."""
        return self.submit(Chain(f"mode {name}", self._mode_steps(name, timeout_s)))

    def _arm_steps(self, arm: bool, force: bool, timeout_s: float) -> list:
        return [Command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1 if arm else 0,
                                                               21196 if force else 0)),
                StateWait((lambda s: s.armed) if arm else (lambda s: not s.armed), timeout_s,
                          "armed heartbeat" if arm else "disarmed heartbeat")]

    def begin_arm(self, force: bool = False, timeout_s: float = 3.0) -> Exchange:
        return self.submit(Chain("arm", self._arm_steps(True, force, timeout_s)))

    def begin_disarm(self, force: bool = False, timeout_s: float = 3.0) -> Exchange:
        return self.submit(Chain("disarm", self._arm_steps(False, force, timeout_s)))

    @staticmethod
    def _takeoff_command(alt_m: float) -> Command:
        return Command(mavlink.MAV_CMD_NAV_TAKEOFF,
                       (0, 0, 0, math.nan, math.nan, math.nan, alt_m))

    def begin_take_off(self, alt_m: float, timeout_s: float = 30.0,
                       tolerance_m: float = 0.15) -> Exchange:
        """A copter's take-off as a ground station does it: GUIDED, arm, NAV_TAKEOFF, until
        the relative altitude is within ``tolerance_m`` of ``alt_m``."""
        return self.submit(Chain("take-off", [
            *self._mode_steps("GUIDED", 3.0), *self._arm_steps(True, False, 3.0),
            self._takeoff_command(alt_m),
            StateWait(lambda s: (s.relative_alt_m or 0.0) > alt_m - tolerance_m, timeout_s,
                      f"take-off to {alt_m:g} m")]))

    def begin_message_interval(self, message: str, interval_s: float) -> Exchange:
        """Stream ``message`` every ``interval_s`` (<= 0 stops it)."""
        mid = getattr(mavlink, f"MAVLINK_MSG_ID_{message}")
        return self.submit(Command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                   (mid, interval_s * 1e6 if interval_s > 0 else -1),
                                   what=f"{message} interval"))

    def _request_message_steps(self, message: str, timeout_s: float) -> list:
        mid = getattr(mavlink, f"MAVLINK_MSG_ID_{message}")
        return [Command(mavlink.MAV_CMD_REQUEST_MESSAGE, (mid,)),
                MessageWait(lambda m: m.get_type() == message, timeout_s,
                            f"{message} after request")]

    def begin_request_message(self, message: str,
                              timeout_s: float = RESPONSE_TIMEOUT_S) -> Exchange:
        """REQUEST_MESSAGE for one message; the result is the message."""
        return self.submit(Chain(f"request {message}",
                                 self._request_message_steps(message, timeout_s)))

    def begin_set_current(self, seq: int) -> Exchange:
        return self.submit(Command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, (seq,)))

    def upload_steps(self, items: Sequence[MissionItemSpec],
                     home: MissionItemSpec | None = None) -> list:
        """The steps of a mission upload: when neither ``home`` nor the vehicle's home is
        known, HOME_POSITION is asked for first (item 0 carries it, as QGroundControl sends
        it; without an answer item 0 goes empty)."""
        steps: list = []
        if home is None and self.state.home is None:
            steps.append(Chain("home", self._request_message_steps("HOME_POSITION",
                                                                   RESPONSE_TIMEOUT_S)))

        def upload(client: "VehicleClient") -> Exchange:
            h = home
            if h is None:
                g = client.state.home or (0.0, 0.0, 0.0)
                h = MissionItemSpec(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_INT, *g)
            return MissionUpload(items, h)
        return steps + [upload]

    def begin_upload(self, items: Sequence[MissionItemSpec],
                     home: MissionItemSpec | None = None) -> Exchange:
        """Upload ``items`` as items 1..n (see :class:`~gcs.station.exchanges.MissionUpload`)."""
        steps = self.upload_steps(items, home)
        return self.submit(Chain("mission upload", steps,
                                 tolerate=_home_unknown if len(steps) > 1 else None))

    def begin_fly_mission(self, items: Sequence[MissionItemSpec]) -> Exchange:
        """Fly ``items`` as a ground station starts a new mission: upload them, restart at
        item 1 (ArduPilot keeps the index it had before an upload) and, if the vehicle is not
        in it, AUTO; its ``what`` is ``"path upload"``."""
        steps = self.upload_steps(items)
        tolerate = _home_unknown if len(steps) > 1 else None
        steps.append(Command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, (1,)))
        steps.append(lambda c: None if c.state.mode == "AUTO" else
                     Chain("mode AUTO", c._mode_steps("AUTO", 3.0)))
        return self.submit(Chain("path upload", steps, tolerate=tolerate))

    def begin_download(self) -> Exchange:
        return self.submit(MissionDownload())

    def _request(self, make: Callable[["VehicleClient"], MAVLinkMessage],
                 predicate: Callable[[MAVLinkMessage], bool], what: str) -> Exchange:
        return self.submit(Request(make, predicate, what))

    # -- guided targets (MAVLink gives no answer to them) -------------------------------------
    def set_position_target_enu(self, x_m: float, y_m: float, z_m: float = 0.0) -> None:
        """SET_POSITION_TARGET_LOCAL_NED with a position (local ENU converted to NED); the
        vehicle must be in GUIDED."""
        n, e, d = enu_to_ned(x_m, y_m, z_m)
        self.link.send(mavlink.MAVLink_set_position_target_local_ned_message(
            self._boot_ms(), self.target_sysid(), self.target_component,
            mavlink.MAV_FRAME_LOCAL_NED, POSITION_ONLY_MASK, n, e, d, 0.0, 0.0, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0))

    def set_velocity_target_enu(self, vx_mps: float, vy_mps: float, vz_mps: float = 0.0) -> None:
        """SET_POSITION_TARGET_LOCAL_NED with a velocity (ENU converted to NED); the vehicle
        holds it for 3 s (ArduPilot's timeout) unless sent again."""
        vn, ve, vd = enu_to_ned(vx_mps, vy_mps, vz_mps)
        self.link.send(mavlink.MAVLink_set_position_target_local_ned_message(
            self._boot_ms(), self.target_sysid(), self.target_component,
            mavlink.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY_MASK, 0.0, 0.0, 0.0, vn, ve, vd, 0.0,
            0.0, 0.0, 0.0, 0.0))

    def _boot_ms(self) -> int:
        return int(self.t_s * 1000.0) & 0xFFFFFFFF

    def mission_item_message(self, seq: int, item: MissionItemSpec,
                             as_int: bool) -> MAVLinkMessage:
        p1, p2, p3, p4 = item.params
        if as_int:
            x, y = item.int_xy()
            return mavlink.MAVLink_mission_item_int_message(
                self.target_sysid(), self.target_component, seq, item.frame, item.command, 0,
                item.autocontinue, p1, p2, p3, p4, x, y, item.z, mavlink.MAV_MISSION_TYPE_MISSION)
        return mavlink.MAVLink_mission_item_message(
            self.target_sysid(), self.target_component, seq, item.frame, item.command, 0,
            item.autocontinue, p1, p2, p3, p4, item.x, item.y, item.z,
            mavlink.MAV_MISSION_TYPE_MISSION)

    # -- telemetry ----------------------------------------------------------------------------
    def _update(self, msg: MAVLinkMessage, kind: str, t_s: float) -> None:
        if kind == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS or msg.get_srcComponent() != self.target_component:
                return
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self._change(mav_type=msg.type, custom_mode=msg.custom_mode,
                         mode=mode_name(msg.type, msg.custom_mode), armed=armed,
                         system_status=msg.system_status, last_heartbeat_s=t_s)
        elif kind == "GLOBAL_POSITION_INT":
            self._change(lat_deg=msg.lat * 1e-7, lon_deg=msg.lon * 1e-7,
                         alt_amsl_m=msg.alt * 1e-3, relative_alt_m=msg.relative_alt * 1e-3,
                         heading_deg=None if msg.hdg == 65535 else msg.hdg / 100.0)
        elif kind == "LOCAL_POSITION_NED":
            self._change(pos_ned_m=(msg.x, msg.y, msg.z), pos_time_s=t_s,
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

    # -- waiting: pumping the link ------------------------------------------------------------
    def pump_once(self) -> None:
        """Take in what has already arrived and service the client, without waiting."""
        while (msg := self.link.recv(0.0)) is not None:
            self.accept(msg, self.link.now())
        self.service(self.link.now())

    def next_message(self, timeout_s: float) -> MAVLinkMessage | None:
        """The next message from the vehicle within ``timeout_s`` (every other client of the
        group serviced meanwhile), or None."""
        deadline = self.link.now() + timeout_s
        while True:
            self.service(self.link.now())
            if self.group is not None:
                self.group.service(busy=self)
            remaining = deadline - self.link.now()
            msg = self.link.recv(min(max(remaining, 0.0), _SLICE_S))
            if msg is not None:
                if self.accept(msg, self.link.now()):
                    return msg
                continue
            if remaining <= _EPS_S:
                return None

    def poll(self, timeout_s: float = 0.0) -> list[MAVLinkMessage]:
        """Every message from the vehicle that arrives within ``timeout_s`` (and any queued)."""
        out = []
        deadline = self.link.now() + timeout_s
        while True:
            msg = self.next_message(deadline - self.link.now())
            if msg is None:
                return out
            out.append(msg)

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

    def _wait(self, submit: Callable[[], Exchange]):
        """``submit()`` an exchange now (link time) and :meth:`complete` it."""
        self.t_s = self.link.now()
        return self.complete(submit())

    def complete(self, exchange: Exchange):
        """Pump until ``exchange`` ends; its result, or its error raised."""
        while not exchange.finished:
            self.next_message(_SLICE_S)
        if exchange.error is not None:
            raise exchange.error
        return exchange.result

    # -- waiting: the exchanges as plain calls ------------------------------------------------
    def command(self, command: int, *params: float, timeout_s: float = RESPONSE_TIMEOUT_S,
                retries: int = MAX_RETRIES) -> int:
        """COMMAND_LONG with the protocol's retries; returns the MAV_RESULT (VehicleTimeout
        when no COMMAND_ACK comes after every retry)."""
        return self._wait(lambda: self.begin_command(
            command, *params, must_accept=False, timeout_s=timeout_s, retries=retries))

    def command_ok(self, command: int, *params: float) -> None:
        """:meth:`command` that raises CommandRefused unless the vehicle accepted."""
        self._wait(lambda: self.begin_command(command, *params))

    def set_mode(self, name: str, timeout_s: float = 3.0) -> VehicleState:
        self._wait(lambda: self.begin_mode(name, timeout_s))
        return self.state

    def arm(self, force: bool = False, timeout_s: float = 3.0) -> VehicleState:
        self._wait(lambda: self.begin_arm(force, timeout_s))
        return self.state

    def disarm(self, force: bool = False, timeout_s: float = 3.0) -> VehicleState:
        self._wait(lambda: self.begin_disarm(force, timeout_s))
        return self.state

    def takeoff(self, alt_m: float) -> None:
        """NAV_TAKEOFF to ``alt_m`` above home (the vehicle must be armed in GUIDED)."""
        self._wait(lambda: self.submit(self._takeoff_command(alt_m)))

    def take_off_to(self, alt_m: float, timeout_s: float = 30.0,
                    tolerance_m: float = 0.15) -> VehicleState:
        self._wait(lambda: self.begin_take_off(alt_m, timeout_s, tolerance_m))
        return self.state

    def set_message_interval(self, message: str, interval_s: float) -> None:
        self._wait(lambda: self.begin_message_interval(message, interval_s))

    def request_message(self, message: str, timeout_s: float = RESPONSE_TIMEOUT_S) -> MAVLinkMessage:
        return self._wait(lambda: self.begin_request_message(message, timeout_s))

    def set_current(self, seq: int) -> None:
        self._wait(lambda: self.begin_set_current(seq))

    def upload_mission(self, items: Sequence[MissionItemSpec],
                       home: MissionItemSpec | None = None) -> None:
        self._wait(lambda: self.begin_upload(items, home))

    def download_mission(self) -> list[MAVLinkMessage]:
        return self._wait(lambda: self.begin_download())

    def clear_mission(self) -> None:
        ack = self._wait(lambda: self._request(
            lambda c: mavlink.MAVLink_mission_clear_all_message(c.target_sysid(),
                                                                c.target_component, 0),
            lambda m: m.get_type() == "MISSION_ACK", "MISSION_ACK"))
        if ack.type != mavlink.MAV_MISSION_ACCEPTED:
            raise MissionRefused(ack.type)

    def get_param(self, name: str) -> float:
        """PARAM_REQUEST_READ by name; returns the value (VehicleTimeout if unknown)."""
        return float(self._wait(lambda: self._request(
            lambda c: mavlink.MAVLink_param_request_read_message(
                c.target_sysid(), c.target_component, name.encode(), -1),
            lambda m: _param_is(m, name), f"parameter {name}")).param_value)

    def set_param(self, name: str, value: float) -> float:
        """PARAM_SET and wait for the PARAM_VALUE echo; raises VehicleError if the vehicle kept
        another value (read-only or out of range)."""
        now = float(self._wait(lambda: self._request(
            lambda c: mavlink.MAVLink_param_set_message(
                c.target_sysid(), c.target_component, name.encode(), value,
                mavlink.MAV_PARAM_TYPE_REAL32),
            lambda m: _param_is(m, name), f"parameter {name}")).param_value)
        if not math.isclose(now, value, rel_tol=1e-6, abs_tol=1e-6):
            raise VehicleError(f"vehicle {self.target_sysid()}: {name} stays {now:g} "
                               f"(asked {value:g})")
        return now

    def wait_reached(self, seqs: Iterable[int], timeout_s: float) -> VehicleState:
        """Wait until MISSION_ITEM_REACHED has come for every item of ``seqs``."""
        wanted = set(seqs)
        return self.wait_until(lambda s: wanted <= set(s.reached), timeout_s,
                               f"MISSION_ITEM_REACHED for {sorted(wanted)}")


def _home_unknown(index: int, error: VehicleError) -> bool:
    """An upload goes on without the vehicle's home (step 0 asks for it), item 0 empty."""
    return index == 0


def _param_is(msg: MAVLinkMessage, name: str) -> bool:
    if msg.get_type() != "PARAM_VALUE":
        return False
    pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode("ascii", "replace")
    return pid.rstrip("\x00") == name
