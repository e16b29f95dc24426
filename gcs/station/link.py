"""The ground station's side of a MAVLink link, in simulated time.

A link has ``send(msg)``, ``recv(timeout_s)`` (simulated seconds; None on timeout) and ``now()``.
:class:`EndpointLink` is the real one over any pymavlink connection string; the deterministic
harness provides one with the same methods that steps the simulation while it waits.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from typing import Protocol

from vehicles.clock import SimClock
from vehicles.mavlink import (GCS_COMPONENT, GCS_SYSID, MAVLinkMessage, MavlinkConnectionError,
                              MavlinkEndpoint)

log = logging.getLogger(__name__)

#: wall seconds between tries to open a link that could not be opened
OPEN_RETRY_WALL_S = 0.5


class Link(Protocol):
    def send(self, msg: MAVLinkMessage) -> bool | None:
        """Send ``msg``; False when it could not go anywhere yet (no peer)."""

    def recv(self, timeout_s: float) -> MAVLinkMessage | None: ...

    def now(self) -> float: ...


class EndpointLink:
    """A :class:`Link` over a pymavlink connection; time from a :class:`SimClock`."""

    def __init__(self, connection: str, clock: SimClock | None = None,
                 source_system: int = GCS_SYSID, source_component: int = GCS_COMPONENT,
                 signing_key: bytes | None = None) -> None:
        self.clock = clock or SimClock()
        self.endpoint = MavlinkEndpoint(connection, source_system, source_component, signing_key)
        self._pending: deque[MAVLinkMessage] = deque()

    def now(self) -> float:
        return self.clock.now()

    def send(self, msg: MAVLinkMessage) -> bool:
        """Send ``msg``; False when it could not go anywhere (see MavlinkEndpoint.send)."""
        return self.endpoint.send(msg)

    def recv(self, timeout_s: float) -> MAVLinkMessage | None:
        deadline = self.clock.now() + max(timeout_s, 0.0)
        while True:
            if self._pending:
                return self._pending.popleft()
            self._pending.extend(self.endpoint.poll())
            if self._pending:
                continue
            remaining = deadline - self.clock.now()
            if remaining <= 0:
                return None
            self.endpoint.readable(min(self.clock.wall_seconds(remaining), 0.05))

    @property
    def bad_data(self) -> int:
        return self.endpoint.bad_data

    def close(self) -> None:
        self.endpoint.close()

    def __enter__(self) -> "EndpointLink":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_link_retrying(name: str, connection: str, timeout_wall_s: float,
                       signing_key: bytes | None = None,
                       source_component: int = GCS_COMPONENT) -> EndpointLink:
    """The link to the vehicle ``name``, tried again while it cannot be opened (a vehicle that
    is still starting refuses its TCP connection) for up to ``timeout_wall_s``.

    Raises:
        MavlinkConnectionError: it could not be opened in time (the last reason).
    """
    deadline = time.monotonic() + timeout_wall_s
    told = False
    while True:
        try:
            return EndpointLink(connection, signing_key=signing_key,
                                source_component=source_component)
        except MavlinkConnectionError as exc:
            if time.monotonic() >= deadline:
                raise
            if not told:
                log.info("%s: %s; trying again until it can be reached", name, exc)
                told = True
            time.sleep(OPEN_RETRY_WALL_S)
