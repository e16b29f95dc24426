"""MAVLink exchanges with one vehicle as state machines that never wait.

Owns :class:`Exchange` and its kinds (a command, a wait for a state or a message, a request, a
chain of steps, a mission upload and download), the errors they end with
(:class:`VehicleError` and its kinds), the protocol's timeouts and retries, and
:func:`mission_item_message` (a mission item as the vehicle is sent it).

An :class:`Exchange` is one transaction of a ground station with a vehicle: a command and its
COMMAND_ACK, a mode change until the heartbeat shows it, a take-off, a mission upload or
download (mavlink.io "Mission Protocol"), a parameter read. It sends its first message when the
client starts it, is handed every message the vehicle sends (:meth:`Exchange.on_message`) and
the time on every service of the client (:meth:`Exchange.on_time`), resends on the protocol's
timeouts and retries, and ends ``DONE`` (with a ``result``) or ``FAILED`` (with a
:class:`VehicleError`). Times are simulated seconds of the clock in use (the lockstep clock of
a run, or the wall clock), so the same exchange serves both: nothing here reads a clock or a
socket.

The client an exchange is started with is typed as the narrow
:class:`~gcs.station.clientport.ClientPort` (its link, ``sysid``, ``target_sysid()``,
``target_component``, ``state`` and ``last_warning()``), not as the whole
:class:`~gcs.station.mavclient.VehicleClient`, which this module does not import.

A client runs its exchanges one after another, as QGroundControl and MAVProxy queue their
commands (:mod:`gcs.station.exchangequeue`); a ground-station loop submits them and looks at
them again on later periods.
"""

from __future__ import annotations

import enum
import logging
import math
from typing import TYPE_CHECKING, Any, Callable, Sequence

from vehicles.mavlink import MAVLinkMessage, mavlink

if TYPE_CHECKING:
    from gcs.station.clientport import ClientPort
    from gcs.station.missionitems import MissionItemSpec
    from gcs.station.telemetry import VehicleState

log = logging.getLogger(__name__)

#: simulated seconds without an answer before a request is sent again (the mission protocol's
#: default, also used for commands)
RESPONSE_TIMEOUT_S = 1.5
MAX_RETRIES = 5
#: resends of a COMMAND_LONG before it fails: a link that loses 30% each way answers a try
#: half the time, so 10 resends leave about 1 command in 1,600 unanswered
COMMAND_RETRIES = 10
#: simulated seconds to wait for the heartbeat to show a change (a mode, arming): six
#: heartbeats at 1 Hz, all six lost on a link losing 30% about once in 1,400 waits
HEARTBEAT_WAIT_S = 6.0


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
        enum_ = mavlink.enums["MAV_MISSION_RESULT"]
        name = enum_[result].name if result in enum_ else str(result)
        super().__init__(f"mission refused: {name}{': ' + detail if detail else ''}")


class ExchangeStatus(enum.Enum):
    WAITING = "waiting"  # submitted, not yet started
    ACTIVE = "active"
    DONE = "done"
    FAILED = "failed"


class Exchange:
    """One transaction with a vehicle (see the module docstring). Subclasses implement
    :meth:`begin`, and :meth:`on_message` and :meth:`on_time` as they need."""

    what = "exchange"

    def __init__(self) -> None:
        self.status = ExchangeStatus.WAITING
        self.result: Any = None
        self.error: VehicleError | None = None
        self.started_s: float | None = None
        self.ended_s: float | None = None

    @property
    def finished(self) -> bool:
        return self.status in (ExchangeStatus.DONE, ExchangeStatus.FAILED)

    @property
    def ok(self) -> bool:
        return self.status is ExchangeStatus.DONE

    def start(self, client: "ClientPort", t_s: float) -> None:
        self.status = ExchangeStatus.ACTIVE
        self.started_s = t_s
        self.begin(client, t_s)

    def begin(self, client: "ClientPort", t_s: float) -> None:
        raise NotImplementedError

    def on_message(self, client: "ClientPort", msg: MAVLinkMessage, t_s: float) -> None:
        """A message from the vehicle (its state already updated with it)."""

    def on_time(self, client: "ClientPort", t_s: float) -> None:
        """The client's service at ``t_s``: timeouts and retries."""

    def succeed(self, t_s: float, result: Any = None) -> None:
        if not self.finished:
            self.status, self.result, self.ended_s = ExchangeStatus.DONE, result, t_s

    def fail(self, t_s: float, error: VehicleError) -> None:
        if not self.finished:
            self.status, self.error, self.ended_s = ExchangeStatus.FAILED, error, t_s

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.what}: {self.status.value}>"


class _Retrying(Exchange):
    """An exchange that resends its last request after RESPONSE_TIMEOUT_S without an answer,
    at most MAX_RETRIES times."""

    def __init__(self, timeout_s: float = RESPONSE_TIMEOUT_S, retries: int = MAX_RETRIES) -> None:
        super().__init__()
        self.timeout_s = timeout_s
        self.retries = retries
        self.attempt = 0
        self._deadline_s = math.inf

    def request(self, client: "ClientPort", msg: MAVLinkMessage, t_s: float) -> None:
        """Send ``msg`` now and expect an answer within the timeout."""
        client.link.send(msg)
        self._deadline_s = t_s + self.timeout_s

    def answered(self) -> None:
        self.attempt = 0

    def on_time(self, client: "ClientPort", t_s: float) -> None:
        if self.finished or t_s < self._deadline_s - 1e-9:
            return
        if self.attempt >= self.retries:
            self.fail(t_s, VehicleTimeout(f"vehicle {client.sysid}: no answer to {self.what} "
                                          f"after {self.retries + 1} tries"))
            return
        self.attempt += 1
        self.resend(client, t_s)

    def resend(self, client: "ClientPort", t_s: float) -> None:
        raise NotImplementedError


class Command(_Retrying):
    """COMMAND_LONG until its COMMAND_ACK (the confirmation field counts the resends). With
    ``must_accept`` anything but MAV_RESULT_ACCEPTED fails it with :class:`CommandRefused`;
    the result is the MAV_RESULT."""

    def __init__(self, command: int, params: Sequence[float] = (), must_accept: bool = True,
                 what: str | None = None, timeout_s: float = RESPONSE_TIMEOUT_S,
                 retries: int = COMMAND_RETRIES) -> None:
        super().__init__(timeout_s, retries)
        self.command = command
        self.params = list(params) + [0.0] * (7 - len(params))
        self.must_accept = must_accept
        enum_ = mavlink.enums["MAV_CMD"]
        self.what = what or (enum_[command].name if command in enum_ else f"command {command}")

    def begin(self, client: "ClientPort", t_s: float) -> None:
        self.resend(client, t_s)

    def resend(self, client: "ClientPort", t_s: float) -> None:
        self.request(client, mavlink.MAVLink_command_long_message(
            client.target_sysid(), client.target_component, self.command,
            min(self.attempt, 255), *self.params), t_s)

    def on_message(self, client: "ClientPort", msg: MAVLinkMessage, t_s: float) -> None:
        if msg.get_type() != "COMMAND_ACK" or msg.command != self.command or \
                msg.result == mavlink.MAV_RESULT_IN_PROGRESS:
            return
        result = int(msg.result)
        if self.must_accept and result != mavlink.MAV_RESULT_ACCEPTED:
            self.fail(t_s, CommandRefused(self.command, result, client.last_warning()))
        else:
            self.succeed(t_s, result)


class StateWait(Exchange):
    """Until ``condition(state)`` holds, at most ``timeout_s``; sends nothing."""

    def __init__(self, condition: Callable[["VehicleState"], bool], timeout_s: float,
                 what: str = "condition") -> None:
        super().__init__()
        self.condition = condition
        self.timeout_s = timeout_s
        self.what = what

    def begin(self, client: "ClientPort", t_s: float) -> None:
        self._deadline_s = t_s + self.timeout_s
        self.on_time(client, t_s)

    def on_message(self, client: "ClientPort", msg: MAVLinkMessage, t_s: float) -> None:
        if self.condition(client.state):
            self.succeed(t_s, client.state)

    def on_time(self, client: "ClientPort", t_s: float) -> None:
        if self.finished:
            return
        if self.condition(client.state):
            self.succeed(t_s, client.state)
        elif t_s >= self._deadline_s - 1e-9:
            self.fail(t_s, VehicleTimeout(f"vehicle {client.sysid}: no {self.what} within "
                                          f"{self.timeout_s:g} s"))


class MessageWait(Exchange):
    """The first message from the vehicle that satisfies ``predicate`` (the result), within
    ``timeout_s``."""

    def __init__(self, predicate: Callable[[MAVLinkMessage], bool], timeout_s: float,
                 what: str) -> None:
        super().__init__()
        self.predicate, self.timeout_s, self.what = predicate, timeout_s, what

    def begin(self, client: "ClientPort", t_s: float) -> None:
        self._deadline_s = t_s + self.timeout_s

    def on_message(self, client: "ClientPort", msg: MAVLinkMessage, t_s: float) -> None:
        if self.predicate(msg):
            self.succeed(t_s, msg)

    def on_time(self, client: "ClientPort", t_s: float) -> None:
        if not self.finished and t_s >= self._deadline_s - 1e-9:
            self.fail(t_s, VehicleTimeout(f"vehicle {client.sysid}: {self.what} not sent"))


class Request(_Retrying):
    """A request resent until an answer that satisfies ``predicate`` (the result) comes."""

    def __init__(self, message: Callable[["ClientPort"], MAVLinkMessage],
                 predicate: Callable[[MAVLinkMessage], bool], what: str) -> None:
        super().__init__()
        self.message, self.predicate, self.what = message, predicate, what

    def begin(self, client: "ClientPort", t_s: float) -> None:
        self.resend(client, t_s)

    def resend(self, client: "ClientPort", t_s: float) -> None:
        self.request(client, self.message(client), t_s)

    def on_message(self, client: "ClientPort", msg: MAVLinkMessage, t_s: float) -> None:
        if self.predicate(msg):
            self.succeed(t_s, msg)


class Chain(Exchange):
    """Exchanges one after another; fails with the first that fails. A step is an exchange,
    or a function of the client that makes the exchange when the step's turn comes (its
    arguments may depend on what the earlier steps learnt; None skips the step); the result is
    the last step's."""

    def __init__(self, what: str, steps: Sequence[Any],
                 tolerate: Callable[[int, VehicleError], bool] | None = None) -> None:
        super().__init__()
        self.what = what
        self.steps = list(steps)
        self.index = -1
        self.current: Exchange | None = None
        #: ``tolerate(index, error)``: a failed step that may be passed over (logged)
        self.tolerate = tolerate

    def begin(self, client: "ClientPort", t_s: float) -> None:
        self._next(client, t_s)

    def _next(self, client: "ClientPort", t_s: float) -> None:
        while True:
            current = self.current
            if current is not None and not current.finished:
                return
            if current is not None and not current.ok:
                assert current.error is not None
                if self.tolerate is None or not self.tolerate(self.index, current.error):
                    self.fail(t_s, current.error)
                    return
                log.warning("vehicle %s: %s (going on)", client.sysid, current.error)
            if current is not None:
                self.result = current.result
            self.index += 1
            if self.index >= len(self.steps):
                self.succeed(t_s, self.result)
                return
            step = self.steps[self.index]
            try:
                made = step if isinstance(step, Exchange) else step(client)
                self.current = made
                if made is not None:
                    made.start(client, t_s)
            except VehicleError as exc:
                self.fail(t_s, exc)
                return

    def on_message(self, client: "ClientPort", msg: MAVLinkMessage, t_s: float) -> None:
        if self.current is not None and not self.current.finished:
            self.current.on_message(client, msg, t_s)
        self._next(client, t_s)

    def on_time(self, client: "ClientPort", t_s: float) -> None:
        if self.current is not None and not self.current.finished:
            self.current.on_time(client, t_s)
        self._next(client, t_s)


def _is_mission(msg: MAVLinkMessage) -> bool:
    return getattr(msg, "mission_type", 0) == mavlink.MAV_MISSION_TYPE_MISSION


def mission_item_message(target_sysid: int, target_component: int, seq: int,
                         item: "MissionItemSpec", as_int: bool) -> MAVLinkMessage:
    """Item ``seq`` of a mission for the vehicle ``target_sysid``/``target_component``, as
    MISSION_ITEM_INT (``as_int``) or MISSION_ITEM."""
    p1, p2, p3, p4 = item.params
    if as_int:
        x, y = item.int_xy()
        return mavlink.MAVLink_mission_item_int_message(
            target_sysid, target_component, seq, item.frame, item.command, 0,
            item.autocontinue, p1, p2, p3, p4, x, y, item.z, mavlink.MAV_MISSION_TYPE_MISSION)
    return mavlink.MAVLink_mission_item_message(
        target_sysid, target_component, seq, item.frame, item.command, 0,
        item.autocontinue, p1, p2, p3, p4, item.x, item.y, item.z,
        mavlink.MAV_MISSION_TYPE_MISSION)


class MissionUpload(_Retrying):
    """Upload ``items`` as items 1..n after ``home`` as item 0 (as on ArduPilot).

    MISSION_COUNT, then each MISSION_REQUEST(_INT) answered with its item, until MISSION_ACK;
    a silence of RESPONSE_TIMEOUT_S resends the last message, at most MAX_RETRIES times. Fails
    with :class:`MissionRefused` (the vehicle's MAV_MISSION_RESULT) or :class:`VehicleTimeout`.
    """

    what = "mission upload"

    def __init__(self, items: Sequence["MissionItemSpec"], home: "MissionItemSpec") -> None:
        super().__init__()
        self.items = [home, *items]
        self._last: MAVLinkMessage | None = None
        self._sent_last_item = False

    def begin(self, client: "ClientPort", t_s: float) -> None:
        self._last = mavlink.MAVLink_mission_count_message(
            client.target_sysid(), client.target_component, len(self.items),
            mavlink.MAV_MISSION_TYPE_MISSION)
        self.request(client, self._last, t_s)

    def resend(self, client: "ClientPort", t_s: float) -> None:
        self.request(client, self._last, t_s)

    def on_message(self, client: "ClientPort", msg: MAVLinkMessage, t_s: float) -> None:
        kind = msg.get_type()
        if kind not in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK") or \
                not _is_mission(msg):
            return
        self.answered()
        if kind == "MISSION_ACK":
            if msg.type == mavlink.MAV_MISSION_ACCEPTED and self._sent_last_item:
                self.succeed(t_s)
            elif msg.type != mavlink.MAV_MISSION_ACCEPTED:
                self.fail(t_s, MissionRefused(msg.type, client.last_warning()))
            return  # an ACCEPTED before the last item answers an earlier transaction
        if not 0 <= msg.seq < len(self.items):
            self.fail(t_s, MissionRefused(mavlink.MAV_MISSION_INVALID_SEQUENCE,
                                          f"vehicle asked for item {msg.seq} of "
                                          f"{len(self.items)}"))
            return
        # MISSION_ITEM_INT whichever request asked (as the MAVLink mission protocol wants of a
        # ground station): MISSION_ITEM's float latitude is 0.4 m coarse here
        self._last = mission_item_message(client.target_sysid(), client.target_component,
                                          msg.seq, self.items[msg.seq], True)
        self.request(client, self._last, t_s)
        self._sent_last_item = msg.seq == len(self.items) - 1


class MissionDownload(_Retrying):
    """The vehicle's mission as MISSION_ITEM_INT messages, item 0 (home) first (the result)."""

    what = "mission download"

    def __init__(self) -> None:
        super().__init__()
        self.count: int | None = None
        self.items: list[MAVLinkMessage] = []

    def begin(self, client: "ClientPort", t_s: float) -> None:
        self.resend(client, t_s)

    def resend(self, client: "ClientPort", t_s: float) -> None:
        sysid, comp = client.target_sysid(), client.target_component
        if self.count is None:
            msg = mavlink.MAVLink_mission_request_list_message(sysid, comp, 0)
        else:
            msg = mavlink.MAVLink_mission_request_int_message(sysid, comp, len(self.items), 0)
        self.request(client, msg, t_s)

    def on_message(self, client: "ClientPort", msg: MAVLinkMessage, t_s: float) -> None:
        kind = msg.get_type()
        if self.count is None and kind == "MISSION_COUNT" and _is_mission(msg):
            self.count = int(msg.count)
        elif self.count is not None and kind == "MISSION_ITEM_INT" and \
                msg.seq == len(self.items):
            self.items.append(msg)
        else:
            return
        self.answered()
        if len(self.items) < self.count:
            self.resend(client, t_s)
            return
        client.link.send(mavlink.MAVLink_mission_ack_message(
            client.target_sysid(), client.target_component, mavlink.MAV_MISSION_ACCEPTED, 0))
        self.succeed(t_s, list(self.items))
