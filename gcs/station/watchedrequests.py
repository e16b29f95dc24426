"""The mission manager's requests to its vehicles whose failures become events.

Owns :class:`WatchedRequests`: the exchanges the :class:`~gcs.station.manager.MissionManager`
and its :class:`~gcs.station.ugvdriver.UgvDriver` submit during the mission (mode changes, path
uploads), watched until they end, each failed one told as a "vehicle" event on the next period;
the mode changes asked for only when the vehicle is not in the mode and none is under way; and
the messages that have no answer (guided targets), a failure to send told at once. The events
go to the mission's recorder (its :class:`~gcs.station.missionrecords.EventLog` port); it knows
nothing of the manager.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable

from gcs.station.exchanges import Exchange, VehicleError
from gcs.station.missionrecords import EventLog

if TYPE_CHECKING:
    from gcs.station.mavclient import VehicleClient

__all__ = ["WatchedRequests"]


class WatchedRequests:
    """The watched exchanges, as (role, exchange), and their failures as events told to the
    mission's ``recorder`` (see the module docstring)."""

    def __init__(self, recorder: EventLog) -> None:
        self.recorder = recorder
        #: exchanges whose failure is to be told as an event: (role, exchange)
        self._watched: list[tuple[str, Exchange]] = []

    def watch(self, role: str, exchange: Exchange) -> Exchange:
        """Tell ``exchange`` of the vehicle ``role`` as an event should it fail; returns it."""
        self._watched.append((role, exchange))
        return exchange

    def ensure_mode(self, role: str, client: "VehicleClient", name: str) -> None:
        """Ask for mode ``name`` unless the vehicle is in it or a change to it is under way."""
        if client.state.mode != name and not client.pending(what=f"mode {name}"):
            self._watched.append((role, client.begin_mode(name)))

    def send(self, role: str, t_s: float, send: Callable[[], None]) -> None:
        """A message that has no answer (a guided target); a failure to send is an event."""
        try:
            send()
        except VehicleError as e:
            self.recorder.event(t_s, "vehicle", f"{role}: {e}")

    def report_failures(self, t_s: float) -> None:
        """Each watched exchange that failed since the last period, as a "vehicle" event."""
        if not self._watched:
            return
        still = []
        for role, exchange in self._watched:
            if not exchange.finished:
                still.append((role, exchange))
            elif exchange.error is not None:
                self.recorder.event(t_s, "vehicle", f"{role}: {exchange.error}")
        self._watched = still
