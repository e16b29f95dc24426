"""The queue of exchanges a client runs with its vehicle, one after another.

Owns :class:`ExchangeQueue`: the :mod:`gcs.station.exchanges` submitted to one client, the
running one first, as QGroundControl and MAVProxy queue their commands. It starts the next
exchange as soon as the one before ends, hands the running one each message of the vehicle and
each service's time, and ends them all on a cancel. It sends nothing itself: the exchanges send
through the client they are started with, which the queue holds as the narrow
:class:`~gcs.station.clientport.ClientPort` (the client,
:class:`~gcs.station.mavclient.VehicleClient`, imports this module, not the other way round).
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

from gcs.station.exchanges import Exchange, ExchangeStatus, VehicleError
from vehicles.mavlink import MAVLinkMessage

if TYPE_CHECKING:
    from gcs.station.clientport import ClientPort

__all__ = ["ExchangeQueue"]


class ExchangeQueue:
    """The exchanges submitted to ``client``, the running one first (see the module
    docstring)."""

    def __init__(self, client: "ClientPort") -> None:
        self._client = client
        self._queue: deque[Exchange] = deque()

    def __bool__(self) -> bool:
        """Whether an exchange runs or waits."""
        return bool(self._queue)

    def submit(self, exchange: Exchange, t_s: float) -> Exchange:
        """Queue ``exchange``; it starts at ``t_s`` when nothing else runs (its first message
        goes out now). Returns it."""
        self._queue.append(exchange)
        if len(self._queue) == 1:
            self._start_front(t_s)
        return exchange

    def pending(self, kind: type[Exchange] | None = None, what: str | None = None) -> bool:
        """Whether a queued exchange of this class (and ``what``) has not ended."""
        return any((kind is None or isinstance(e, kind)) and (what is None or e.what == what)
                   for e in self._queue)

    def cancel(self, reason: str, t_s: float) -> None:
        """End every queued exchange, the running one too, as failed with ``reason``."""
        for exchange in self._queue:
            exchange.fail(t_s, VehicleError(f"{exchange.what} cancelled: {reason}"))
        self._queue.clear()

    def on_message(self, msg: MAVLinkMessage, t_s: float) -> None:
        """A message of the vehicle (the client's state already updated with it), for the
        running exchange; the next one starts if it has ended."""
        if self._queue:
            self._queue[0].on_message(self._client, msg, t_s)
            self._advance(t_s)

    def on_time(self, t_s: float) -> None:
        """The client's service at ``t_s``: the running exchange's timeouts and retries; the
        next one starts if it has ended."""
        if self._queue:
            self._queue[0].on_time(self._client, t_s)
            self._advance(t_s)

    def _start_front(self, t_s: float) -> None:
        while self._queue:
            front = self._queue[0]
            if front.status is ExchangeStatus.WAITING:
                try:
                    front.start(self._client, t_s)
                except VehicleError as exc:
                    front.fail(t_s, exc)
            if not front.finished:
                return
            self._queue.popleft()

    def _advance(self, t_s: float) -> None:
        if self._queue and self._queue[0].finished:
            self._queue.popleft()
            self._start_front(t_s)
