"""The mission's records, and the one writer of its record: the bottom of the mission manager.

This module owns the value types the :class:`~gcs.station.manager.MissionManager` and its parts
(:mod:`~gcs.station.goals`, :mod:`~gcs.station.ugvdriver`, :mod:`~gcs.station.openings`,
:mod:`~gcs.station.pursuit`, :mod:`~gcs.station.freshness`,
:mod:`~gcs.station.watchedrequests`) share: the manager's config (:class:`ManagerConfig`) and
how the team searches for targets (:class:`SearchMode`), what a period is handed (the fused map,
:class:`MapSnapshot`, and the fused tracks, :class:`TrackSnapshot`), and what the mission leaves
behind (:class:`MissionStatus`, :class:`MissionEvent`, :class:`MissionRecord`).

It also owns :class:`MissionRecorder`, the record's only writer: the manager and its parts tell
it what happened (an event, a goal reached, the UGV stalled, a path uploaded, a plan made, the
end) and it writes the record; whoever reads the record (the manager, the station, the
harness) holds the record itself. The parts are handed the recorder through the narrow ports
(:class:`EventLog`, :class:`GoalLog`, :class:`UploadLog`) of what they tell, never the record.

Nothing here imports the manager or its parts.
"""

from __future__ import annotations

import enum
import logging
from dataclasses import dataclass, field
from typing import Protocol, Sequence

import numpy as np

from fusion.bus.tracks import Track

__all__ = ["EventLog", "GoalLog", "ManagerConfig", "MapSnapshot", "MissionEvent",
           "MissionRecord", "MissionRecorder", "MissionStatus", "SearchMode", "TrackSnapshot",
           "UploadLog"]

#: the events are logged in the mission manager's name, as they always were
log = logging.getLogger("gcs.station.manager")


class MissionStatus(enum.Enum):
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"


class SearchMode(enum.Enum):
    """How the team looks for targets: ``team`` (the UAV searches what is not covered and
    hands each target to the UGV, which the planner sends to the tracks worth pursuing) or
    ``lawnmower`` (the baseline: each vehicle sweeps a fixed pattern, the UGV once every goal
    is reached; no pursuit)."""

    TEAM = "team"
    LAWNMOWER = "lawnmower"


@dataclass(frozen=True)
class ManagerConfig:
    #: replan on a changed map at most this often (simulated seconds)
    replan_period_s: float = 1.0
    #: the UGV this far off its path triggers a replan
    deviation_m: float = 0.3
    #: a new path is uploaded only when it leaves the uploaded one by more than this
    path_change_m: float = 0.1
    uav_lead_m: float = 2.0
    #: the UAV is led on to the first point of the path up to this far ahead of the UGV that
    #: its sensor has not covered (:mod:`gcs.station.scout`; 0: never beyond ``uav_lead_m``)
    uav_scout_m: float = 6.0
    #: the ground within this fraction of the UAV's sensor range counts as covered
    uav_seen_fraction: float = 0.6
    uav_target_period_s: float = 0.5
    search: SearchMode = SearchMode.TEAM
    #: the lawnmower's lanes apart (each vehicle's: this share of its sensor's range, twice)
    #: and how near a sweep point counts as reached
    sweep_share: float = 0.6
    sweep_reach_m: float = 0.3
    #: the UGV's mission holds the path's next ``upload_waypoints`` waypoints (0: all of
    #: them), so that an upload, a round trip of the mission protocol per item, is short; the
    #: next ones go up as it reaches the first
    upload_waypoints: int = 2
    #: the UGV's autopilot counts a waypoint reached within this (the SITL rover's WP_RADIUS):
    #: the leading waypoints of a path the UGV is already this close to are not uploaded
    waypoint_reached_m: float = 0.1
    #: the UGV is stalled when it moved less than ``stall_distance_m`` in ``stall_window_s``
    stall_window_s: float = 30.0
    stall_distance_m: float = 0.2
    #: a vehicle's position older than this (simulated s) is stale: no decision is taken on it
    #: (the UGV's: the mission waits; the UAV's: it is not led), as a ground station on a
    #: lossy link must not steer by where a vehicle was. LOCAL_POSITION_NED comes at 4 Hz:
    #: on a link losing 30% each way, eight in a row are lost about once in 15,000
    stale_telemetry_s: float = 2.0


@dataclass(frozen=True, eq=False)
class MapSnapshot:
    """The fused map as the planner sees it: feature positions (N, 2), covariances (N, 2, 2),
    and a version that changes whenever the map does."""

    points_m: np.ndarray
    covariances_m2: np.ndarray
    version: int

    @classmethod
    def empty(cls) -> "MapSnapshot":
        return cls(np.empty((0, 2)), np.empty((0, 2, 2)), 0)


@dataclass(frozen=True, eq=False)
class TrackSnapshot:
    """The fused tracks as the ground station last received them: their stamp and a version
    that changes with every tracks message."""

    stamp_s: float
    tracks: "tuple[Track, ...]"
    version: int

    @classmethod
    def empty(cls) -> "TrackSnapshot":
        return cls(0.0, (), 0)


@dataclass(frozen=True)
class MissionEvent:
    """One thing that happened, at simulated time ``t_s``: its kind (start, goal, end,
    unreachable, vehicle, ...), a line of text, and what it is about (``data``, by kind)."""

    t_s: float
    kind: str
    text: str
    data: dict = field(default_factory=dict)


@dataclass
class MissionRecord:
    """What happened: the goals reached with their times, why it ended, the planning
    latencies (wall milliseconds), and the plans' roadmap sizes. Read by anyone who holds it;
    written only by its :class:`MissionRecorder`."""

    goals_reached: list[tuple[int, float]] = field(default_factory=list)
    status: MissionStatus = MissionStatus.RUNNING
    reason: str = ""
    end_s: float | None = None
    #: the first plan (which builds the roadmap) and every replan after it, wall milliseconds
    first_plan_ms: float | None = None
    replan_ms: list[float] = field(default_factory=list)
    roadmap_nodes: int = 0
    roadmap_edges: int = 0
    uploads: int = 0
    stalled_at_m: tuple[float, float] | None = None
    events: list[MissionEvent] = field(default_factory=list)

    @property
    def completion_time_s(self) -> float | None:
        if self.status is not MissionStatus.SUCCEEDED or not self.goals_reached:
            return None
        return self.goals_reached[-1][1]


# -- the ports the manager's parts tell what happened through ----------------------------------
class EventLog(Protocol):
    """What a part that only tells events is handed of the recorder."""

    def event(self, t_s: float, kind: str, text: str, **data: object) -> None: ...


class GoalLog(EventLog, Protocol):
    """What the goals' part (:class:`~gcs.station.goals.GoalTracker`) tells."""

    def goals_taken_over(self, reached: Sequence[tuple[int, float]]) -> None: ...

    def goal_reached(self, goal: int, mission_time_s: float) -> None: ...

    def stalled(self, at_m: tuple[float, float]) -> None: ...


class UploadLog(EventLog, Protocol):
    """What the UGV's driver (:class:`~gcs.station.ugvdriver.UgvDriver`) tells."""

    def path_uploaded(self) -> None: ...


class MissionRecorder:
    """The record of one mission as it is written: told what happened, it writes ``record``
    (each event appended, and logged, as it happens). It keeps no public handle on the record:
    a part handed the recorder can tell it things, not write the record."""

    __slots__ = ("_record",)

    def __init__(self, record: MissionRecord) -> None:
        self._record = record

    def event(self, t_s: float, kind: str, text: str, **data: object) -> None:
        """Something that happened at ``t_s``: appended to the events and logged."""
        self._record.events.append(MissionEvent(t_s, kind, text, data))
        log.info("%7.1f s  %s", t_s, text)

    def goals_taken_over(self, reached: Sequence[tuple[int, float]]) -> None:
        """The goals a ground station before this one had reached ((index, mission time s),
        in order), as the mission taken over from it had them."""
        self._record.goals_reached.extend(reached)

    def goal_reached(self, goal: int, mission_time_s: float) -> None:
        """Goal index ``goal`` reached at ``mission_time_s`` (counted from the start)."""
        self._record.goals_reached.append((goal, mission_time_s))

    def stalled(self, at_m: tuple[float, float]) -> None:
        """The UGV found stalled at ``at_m``."""
        self._record.stalled_at_m = at_m

    def path_uploaded(self) -> None:
        """A path upload the UGV has taken."""
        self._record.uploads += 1

    def planned(self, elapsed_ms: float, roadmap_nodes: int, roadmap_edges: int) -> None:
        """A plan made in ``elapsed_ms`` (wall; the first one builds the roadmap) on a roadmap
        of that size (the record keeps the largest)."""
        record = self._record
        if record.first_plan_ms is None:
            record.first_plan_ms = elapsed_ms
        else:
            record.replan_ms.append(elapsed_ms)
        record.roadmap_nodes = max(record.roadmap_nodes, roadmap_nodes)
        record.roadmap_edges = max(record.roadmap_edges, roadmap_edges)

    def ended(self, status: MissionStatus, reason: str, end_s: float) -> None:
        """The mission over with ``status`` for ``reason``, ``end_s`` after its start (the end's
        event is told apart, with :meth:`event`)."""
        record = self._record
        record.status = status
        record.reason = reason
        record.end_s = end_s
