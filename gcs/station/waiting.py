"""The waiting (blocking) calls of a vehicle client, over its never-waiting ones.

Owns :class:`WaitingCalls`, the base of :class:`~gcs.station.mavclient.VehicleClient` that
scripts, tests, ``coopnav demo`` and the benchmarks use: ``set_mode``, ``upload_mission`` and
the other plain methods submit the same exchange as the ``begin_*`` methods and pump the link
(``recv``) until it ends, raising its error; ``wait_for``/``wait_until`` pump until a message or
a state comes. It is written only in terms of what the client offers without waiting (its
``link``, ``accept``, ``service``, ``submit``, ``begin_*`` and ``state``), and pumping one
client services the other clients of its group, which it holds as the narrow
:class:`~gcs.station.clientport.GroupPort` (the group,
:class:`~gcs.station.mavclient.ClientGroup`, lives with the client, which imports this module,
not the other way round).

All times are simulated seconds of the clock in use.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable, Iterable, Sequence

from vehicles.mavlink import MAVLinkMessage, mavlink

from gcs.station import procedures
from gcs.station.exchanges import (HEARTBEAT_WAIT_S, MAX_RETRIES, RESPONSE_TIMEOUT_S, Exchange,
                                   MissionRefused,
                                   VehicleError, VehicleTimeout)

if TYPE_CHECKING:
    from gcs.station.clientport import GroupPort
    from gcs.station.link import Link
    from gcs.station.missionitems import MissionItemSpec
    from gcs.station.telemetry import VehicleState

__all__ = ["EPS_S", "SLICE_S", "WaitingCalls"]

#: what is left of a wait below which it is over (simulated seconds)
EPS_S = 1e-6
#: the longest one ``recv`` of a waiting call blocks, so that the group is serviced meanwhile
SLICE_S = 0.05


class WaitingCalls:
    """The blocking API of a vehicle client (see the module docstring); the subclass gives
    the link, the state and the never-waiting methods."""

    link: "Link"
    group: "GroupPort | None"
    sysid: int | None
    t_s: float
    state: "VehicleState"

    # -- pumping the link ---------------------------------------------------------------------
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
            msg = self.link.recv(min(max(remaining, 0.0), SLICE_S))
            if msg is not None:
                if self.accept(msg, self.link.now()):
                    return msg
                continue
            if remaining <= EPS_S:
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

    def wait_until(self, condition: Callable[["VehicleState"], bool], timeout_s: float,
                   what: str = "condition") -> "VehicleState":
        """Pump until ``condition(state)`` holds; raises VehicleTimeout."""
        deadline = self.link.now() + timeout_s
        while not condition(self.state):
            remaining = deadline - self.link.now()
            if remaining <= EPS_S:
                raise VehicleTimeout(f"vehicle {self.sysid}: no {what} within {timeout_s:g} s")
            self.next_message(remaining)
        return self.state

    def wait_heartbeat(self, timeout_s: float = 10.0) -> "VehicleState":
        """Wait for the vehicle's heartbeat (locking onto the first vehicle if sysid is None)."""
        return self.wait_until(lambda s: s.last_heartbeat_s is not None, timeout_s, "heartbeat")

    def _wait(self, submit: Callable[[], Exchange]):
        """``submit()`` an exchange now (link time) and :meth:`complete` it."""
        self.t_s = self.link.now()
        return self.complete(submit())

    def complete(self, exchange: Exchange):
        """Pump until ``exchange`` ends; its result, or its error raised."""
        while not exchange.finished:
            self.next_message(SLICE_S)
        if exchange.error is not None:
            raise exchange.error
        return exchange.result

    # -- the exchanges as plain calls ---------------------------------------------------------
    def command(self, command: int, *params: float, timeout_s: float = RESPONSE_TIMEOUT_S,
                retries: int = MAX_RETRIES) -> int:
        """COMMAND_LONG with the protocol's retries; returns the MAV_RESULT (VehicleTimeout
        when no COMMAND_ACK comes after every retry)."""
        return self._wait(lambda: self.begin_command(
            command, *params, must_accept=False, timeout_s=timeout_s, retries=retries))

    def command_ok(self, command: int, *params: float) -> None:
        """:meth:`command` that raises CommandRefused unless the vehicle accepted."""
        self._wait(lambda: self.begin_command(command, *params))

    def set_mode(self, name: str, timeout_s: float = HEARTBEAT_WAIT_S) -> "VehicleState":
        self._wait(lambda: self.begin_mode(name, timeout_s))
        return self.state

    def arm(self, force: bool = False, timeout_s: float = HEARTBEAT_WAIT_S) -> "VehicleState":
        self._wait(lambda: self.begin_arm(force, timeout_s))
        return self.state

    def disarm(self, force: bool = False, timeout_s: float = HEARTBEAT_WAIT_S) -> "VehicleState":
        self._wait(lambda: self.begin_disarm(force, timeout_s))
        return self.state

    def takeoff(self, alt_m: float) -> None:
        """NAV_TAKEOFF to ``alt_m`` above home (the vehicle must be armed in GUIDED)."""
        self._wait(lambda: self.submit(procedures.takeoff_command(alt_m)))

    def take_off_to(self, alt_m: float, timeout_s: float = 30.0,
                    tolerance_m: float = 0.15) -> "VehicleState":
        self._wait(lambda: self.begin_take_off(alt_m, timeout_s, tolerance_m))
        return self.state

    def set_message_interval(self, message: str, interval_s: float) -> None:
        self._wait(lambda: self.begin_message_interval(message, interval_s))

    def request_message(self, message: str, timeout_s: float = RESPONSE_TIMEOUT_S) -> MAVLinkMessage:
        return self._wait(lambda: self.begin_request_message(message, timeout_s))

    def set_current(self, seq: int) -> None:
        self._wait(lambda: self.begin_set_current(seq))

    def upload_mission(self, items: Sequence["MissionItemSpec"],
                       home: "MissionItemSpec | None" = None) -> None:
        self._wait(lambda: self.begin_upload(items, home))

    def download_mission(self) -> list[MAVLinkMessage]:
        return self._wait(lambda: self.begin_download())

    def clear_mission(self) -> None:
        ack = self._wait(lambda: self.submit(procedures.mission_clear()))
        if ack.type != mavlink.MAV_MISSION_ACCEPTED:
            raise MissionRefused(ack.type)

    def get_param(self, name: str) -> float:
        """PARAM_REQUEST_READ by name; returns the value (VehicleTimeout if unknown)."""
        return float(self._wait(lambda: self.submit(procedures.param_read(name))).param_value)

    def set_param(self, name: str, value: float) -> float:
        """PARAM_SET and wait for the PARAM_VALUE echo; raises VehicleError if the vehicle kept
        another value (read-only or out of range)."""
        now = float(self._wait(lambda: self.submit(procedures.param_write(name, value)))
                    .param_value)
        if not math.isclose(now, value, rel_tol=1e-6, abs_tol=1e-6):
            raise VehicleError(f"vehicle {self.target_sysid()}: {name} stays {now:g} "
                               f"(asked {value:g})")
        return now

    def wait_reached(self, seqs: Iterable[int], timeout_s: float) -> "VehicleState":
        """Wait until MISSION_ITEM_REACHED has come for every item of ``seqs``."""
        wanted = set(seqs)
        return self.wait_until(lambda s: wanted <= set(s.reached), timeout_s,
                               f"MISSION_ITEM_REACHED for {sorted(wanted)}")
