"""The port of a vehicle client: what the client's parts need of it, and nothing more.

Owns :class:`ClientPort`, the :class:`typing.Protocol` that the exchanges
(:mod:`gcs.station.exchanges`), their queue (:mod:`gcs.station.exchangequeue`) and the
procedures (:mod:`gcs.station.procedures`) are written against: the link the requests go out
on, the vehicle's system id and component, its state and its latest warning. The client
(:class:`~gcs.station.mavclient.VehicleClient`) satisfies it, and so does any object with the
same six members, so the parts never import the client.

Owns too :class:`GroupPort`, what the waiting calls (:mod:`gcs.station.waiting`) need of the
group of clients they pump (:class:`~gcs.station.mavclient.ClientGroup`): its service.

It is the lowest module of the client's room: it imports only the link and the telemetry's
state, nothing of the client or of its parts.
"""

from __future__ import annotations

from typing import Protocol

from gcs.station.link import Link
from gcs.station.telemetry import VehicleState

__all__ = ["ClientPort", "GroupPort"]


class ClientPort(Protocol):
    """The members of a vehicle client an exchange uses (read-only: the parts only look)."""

    @property
    def link(self) -> Link:
        """The link to the vehicle; the exchanges send their requests on it."""

    @property
    def sysid(self) -> int | None:
        """The vehicle's system id, None before its first heartbeat (used in messages)."""

    @property
    def target_component(self) -> int:
        """The vehicle's component the requests are addressed to (the autopilot)."""

    @property
    def state(self) -> VehicleState:
        """The vehicle's state, from its telemetry (already updated with each message)."""

    def target_sysid(self) -> int:
        """The vehicle's system id; raises VehicleError before its first heartbeat."""

    def last_warning(self) -> str:
        """The latest STATUSTEXT of warning severity or worse ("" if none)."""


class GroupPort(Protocol):
    """What the waiting calls need of the group of clients one of them belongs to."""

    def service(self, busy: object | None = None) -> None:
        """Service every client of the group but ``busy`` (the one that waits)."""
