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

This module owns the client itself (locking onto the vehicle, taking its messages in, the
period's service, the GCS heartbeat, the ``begin_*`` methods and the guided targets) and the
:class:`ClientGroup`; the client is made of parts kept beside it:

- :mod:`gcs.station.telemetry`: the vehicle's state followed from its telemetry
  (:class:`VehicleState`, the listeners, the latest warning);
- :mod:`gcs.station.exchanges`: the exchanges, their errors and the mission item messages;
- :mod:`gcs.station.exchangequeue`: the exchanges submitted, run one after another;
- :mod:`gcs.station.procedures`: the exchanges the ``begin_*`` methods submit;
- :mod:`gcs.station.waiting`: the waiting calls, the base of :class:`VehicleClient`;
- :mod:`gcs.station.missionitems`: :class:`MissionItemSpec` and :func:`waypoints_from_enu`.

This module is the root of that group: it imports the parts and none of them imports it. The
parts see the client only through the narrow ports of :mod:`gcs.station.clientport`
(:class:`~gcs.station.clientport.ClientPort`, which :class:`VehicleClient` satisfies, and
:class:`~gcs.station.clientport.GroupPort`, which :class:`ClientGroup` satisfies).

The names that moved are imported here too, so that they keep their address.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

from vehicles.frames import enu_to_ned
from vehicles.mavlink import POSITION_ONLY_MASK, VELOCITY_ONLY_MASK, MAVLinkMessage, mavlink
from vehicles.scenario import GeoOrigin

from gcs.station import procedures
from gcs.station.exchangequeue import ExchangeQueue
from gcs.station.exchanges import (HEARTBEAT_WAIT_S, MAX_RETRIES, RESPONSE_TIMEOUT_S, Command,
                                   CommandRefused, Exchange, ExchangeStatus, MissionDownload,
                                   MissionRefused, VehicleError, VehicleTimeout)
from gcs.station.link import Link
from gcs.station.missionitems import MissionItemSpec, waypoints_from_enu
from gcs.station.telemetry import VehicleState, VehicleTelemetry
from gcs.station.waiting import EPS_S, SLICE_S, WaitingCalls

__all__ = ["ClientGroup", "CommandRefused", "Exchange", "ExchangeStatus", "MissionItemSpec",
           "MissionRefused", "VehicleClient", "VehicleError", "VehicleState", "VehicleTimeout",
           "waypoints_from_enu"]

HEARTBEAT_PERIOD_S = 1.0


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

    def service(self, busy: object | None = None) -> None:
        """Every client but ``busy``: what has arrived, the heartbeat, the exchanges (the
        :class:`~gcs.station.clientport.GroupPort` of the waiting calls)."""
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
            if deadline - lead.now() <= EPS_S:
                return False
            lead.next_message(min(deadline - lead.now(), SLICE_S))
        return True


class VehicleClient(WaitingCalls):
    """The mission manager's client of one vehicle over a :class:`~gcs.station.link.Link` (which it
    sends on; what it receives comes through :meth:`accept` or, waiting, from ``recv``).

    Its parts: :attr:`telemetry` (the vehicle's state), :attr:`exchanges` (the queue of
    exchanges); the waiting calls come from :class:`~gcs.station.waiting.WaitingCalls`."""

    def __init__(self, link: Link, sysid: int | None = None,
                 heartbeat_period_s: float = HEARTBEAT_PERIOD_S,
                 send_heartbeat: bool = True, group: "ClientGroup | None" = None,
                 arena_origin: GeoOrigin | None = None) -> None:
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
        #: the vehicle's state, from its telemetry
        self.telemetry = VehicleTelemetry(sysid, self.target_component, arena_origin)
        #: the exchanges submitted, the running one first
        self.exchanges = ExchangeQueue(self)

    # -- state --------------------------------------------------------------------------------
    @property
    def state(self) -> VehicleState:
        return self.telemetry.state

    @property
    def pos_enu_m(self) -> tuple[float, float, float] | None:
        """``state.pos_enu_m`` without rebuilding the state: a ground-station loop reads the
        position every period, the rest of the state far less often."""
        return self.telemetry.pos_enu_m

    @property
    def pos_time_s(self) -> float | None:
        """``state.pos_time_s``, cheaply (as :attr:`pos_enu_m`)."""
        return self.telemetry.pos_time_s

    def add_listener(self, fn: Callable[[MAVLinkMessage], None]) -> None:
        """Call ``fn`` with every message received from the vehicle."""
        self.telemetry.add_listener(fn)

    def now(self) -> float:
        return self.link.now()

    def target_sysid(self) -> int:
        if self.sysid is None:
            raise VehicleError("no vehicle yet: wait for its heartbeat first")
        return self.sysid

    def last_warning(self) -> str:
        """The latest STATUSTEXT of warning severity or worse ("" if none)."""
        return self.telemetry.last_warning()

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
            self.telemetry.change(sysid=src)
        if src != self.sysid:
            return False
        self.telemetry.take(msg, kind, t_s)
        self.exchanges.on_message(msg, t_s)
        return True

    def service(self, t_s: float) -> None:
        """The period's housekeeping at ``t_s``: the GCS heartbeat when due, the running
        exchange's timeouts and retries, the next exchange started when one ends."""
        self.t_s = t_s
        self._heartbeat_if_due(t_s)
        self.exchanges.on_time(t_s)

    def submit(self, exchange: Exchange) -> Exchange:
        """Queue ``exchange``; it starts at once when nothing else runs (its first message goes
        out now). Returns it, to be looked at later."""
        return self.exchanges.submit(exchange, self.t_s)

    @property
    def busy(self) -> bool:
        """Whether an exchange runs or waits."""
        return bool(self.exchanges)

    def pending(self, kind: type[Exchange] | None = None, what: str | None = None) -> bool:
        """Whether a queued exchange of this class (and ``what``) has not ended."""
        return self.exchanges.pending(kind, what)

    def cancel(self, reason: str) -> None:
        """End every queued exchange, the running one too, as failed with ``reason``."""
        self.exchanges.cancel(reason, self.t_s)

    def _heartbeat_if_due(self, t_s: float) -> None:
        if not self.send_heartbeats:
            return
        if t_s >= self._next_heartbeat_s:
            sent = self.link.send(mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                mavlink.MAV_STATE_ACTIVE, 3))
            if sent is not False:  # one that could not go out goes as soon as it can
                self._next_heartbeat_s = t_s + self.heartbeat_period_s

    # -- the exchanges (built by gcs.station.procedures) --------------------------------------
    def begin_command(self, command: int, *params: float, must_accept: bool = True,
                      timeout_s: float = RESPONSE_TIMEOUT_S,
                      retries: int = MAX_RETRIES) -> Exchange:
        """COMMAND_LONG until its ACK (see :class:`~gcs.station.exchanges.Command`)."""
        return self.submit(Command(command, params, must_accept, timeout_s=timeout_s,
                                   retries=retries))

    def begin_mode(self, name: str, timeout_s: float = HEARTBEAT_WAIT_S) -> Exchange:
        """Change to the ArduPilot mode ``name`` (e.g. "GUIDED"), until the heartbeat shows
        it; its ``what`` is ``"mode NAME"``."""
        return self.submit(procedures.mode_change(name, timeout_s))

    def begin_arm(self, force: bool = False, timeout_s: float = HEARTBEAT_WAIT_S) -> Exchange:
        return self.submit(procedures.arming(True, force, timeout_s))

    def begin_disarm(self, force: bool = False, timeout_s: float = HEARTBEAT_WAIT_S) -> Exchange:
        return self.submit(procedures.arming(False, force, timeout_s))

    def begin_take_off(self, alt_m: float, timeout_s: float = 30.0,
                       tolerance_m: float = 0.15) -> Exchange:
        """A copter's take-off as a ground station does it: GUIDED, arm, NAV_TAKEOFF, until
        the relative altitude is within ``tolerance_m`` of ``alt_m``."""
        return self.submit(procedures.take_off(alt_m, timeout_s, tolerance_m))

    def begin_message_interval(self, message: str, interval_s: float) -> Exchange:
        """Stream ``message`` every ``interval_s`` (<= 0 stops it)."""
        return self.submit(procedures.message_interval(message, interval_s))

    def begin_request_message(self, message: str,
                              timeout_s: float = RESPONSE_TIMEOUT_S) -> Exchange:
        """REQUEST_MESSAGE for one message; the result is the message."""
        return self.submit(procedures.request_message(message, timeout_s))

    def begin_set_current(self, seq: int) -> Exchange:
        return self.submit(procedures.set_current(seq))

    def upload_steps(self, items: Sequence[MissionItemSpec],
                     home: MissionItemSpec | None = None) -> list:
        """The steps of a mission upload (see :func:`~gcs.station.procedures.upload_steps`)."""
        return procedures.upload_steps(items, home, self.state.home is not None)

    def begin_upload(self, items: Sequence[MissionItemSpec],
                     home: MissionItemSpec | None = None) -> Exchange:
        """Upload ``items`` as items 1..n (see :class:`~gcs.station.exchanges.MissionUpload`)."""
        return self.submit(procedures.mission_upload(items, home, self.state.home is not None))

    def begin_fly_mission(self, items: Sequence[MissionItemSpec]) -> Exchange:
        """Fly ``items`` as a ground station starts a new mission: upload them, restart at
        item 1 (ArduPilot keeps the index it had before an upload) and, if the vehicle is not
        in it, AUTO; its ``what`` is ``"path upload"``."""
        return self.submit(procedures.fly_mission(items, self.state.home is not None))

    def begin_download(self) -> Exchange:
        return self.submit(MissionDownload())

    # -- guided targets (MAVLink gives no answer to them) -------------------------------------
    def set_position_target_enu(self, x_m: float, y_m: float, z_m: float = 0.0) -> None:
        """SET_POSITION_TARGET_LOCAL_NED with a position in the arena's ENU frame, converted to
        the vehicle's local NED frame (which starts at its own origin); the vehicle must be in
        GUIDED."""
        ox, oy, oz = self.telemetry.origin_enu_m
        n, e, d = enu_to_ned(x_m - ox, y_m - oy, z_m - oz)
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
