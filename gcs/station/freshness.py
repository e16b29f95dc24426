"""Whether a vehicle's position is recent enough to act on.

A ground station on a lossy link must not steer by where a vehicle was: a position older than
``stale_s`` (simulated seconds) is stale, and the mission manager takes no decision on it (the
UGV's: the mission waits; the UAV's: it is not led). :class:`PositionWatch` says so, and tells
each time the UGV's position goes stale and comes back as an event, to the mission's recorder
(its :class:`~gcs.station.missionrecords.EventLog` port); it knows nothing of the manager.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gcs.station.missionrecords import EventLog

if TYPE_CHECKING:
    from gcs.station.mavclient import VehicleClient


class PositionWatch:
    """Fresh or stale positions, against ``stale_s`` (see the module docstring)."""

    def __init__(self, stale_s: float, recorder: EventLog) -> None:
        self.stale_s = stale_s
        self.recorder = recorder
        self.ugv_stale = False  # told as an event when it changes

    def fresh(self, t_s: float, stamp_s: float | None) -> bool:
        """Whether telemetry stamped ``stamp_s`` (None: not known, taken as now) is recent
        enough at ``t_s`` to act on."""
        return stamp_s is None or t_s - stamp_s <= self.stale_s

    def ugv_xy(self, t_s: float, ugv: "VehicleClient") -> tuple[float, float] | None:
        """The UGV's position, None when there is none or it is stale (an event each time it
        goes stale and comes back)."""
        p = ugv.pos_enu_m
        fresh = p is not None and self.fresh(t_s, ugv.pos_time_s)
        if p is not None and fresh == self.ugv_stale:
            self.ugv_stale = not fresh
            text = "ugv: position fresh again; the mission goes on" if fresh else \
                "ugv: position stale; the mission waits"
            self.recorder.event(t_s, "telemetry", text)
        return (p[0], p[1]) if fresh else None
