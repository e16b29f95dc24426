"""The fusion node's core: scans into the fused obstacle map and target looks into the
target tracker, the map and the tracks out at their period.

One implementation for ``coopnav fusion`` (fed from the bus) and the deterministic harness (fed
in process): scans and looks are applied in the order given (the node takes them by key, then
as they came). The map is put out when it has changed since the last one, at most once a period
(the first, empty, at once), and again every REFRESH_S when it has not. The tracks
(:class:`~fusion.tracker.TargetTracker`, predicted to the time they are put out) once a period
from the first target look on, changed or not: they move.
"""

from __future__ import annotations

import math
from typing import Any

from vehicles.detection import TargetScan
from vehicles.sensors import Scan
from fusion.obstacle_map import ObstacleMap, Policy
from fusion.schemas import map_to_json, tracks_to_json
from fusion.tracker import TargetTracker, TrackerConfig

#: simulated seconds between maps at the most: the ground station replans on a changed map at
#: most once a second, so a map more often would feed nobody
MAP_PERIOD_S = 1.0
#: simulated seconds after which an unchanged map is put out again, for subscribers that came
#: late
REFRESH_S = 5.0


class Fuser:
    """The fused map of ``policy``, the target tracks, and when each is next due (both at most
    once every ``period_s``)."""

    def __init__(self, policy: Policy = Policy.KALMAN, period_s: float = MAP_PERIOD_S,
                 refresh_s: float = REFRESH_S, tracker_config: TrackerConfig | None = None
                 ) -> None:
        self.map = ObstacleMap(policy)
        self.tracker = TargetTracker(tracker_config)
        self.period_s = period_s
        self.refresh_s = refresh_s
        #: the first map goes out at once, empty, so that subscribers know the node is there
        self.changed = True
        self._last_s = -math.inf
        self._tracks_last_s = -math.inf

    def apply(self, scan: Scan) -> None:
        """Fuse one scan (a repeated one, or one with no points, changes nothing)."""
        self.changed |= self.map.apply(scan) and len(scan.points_m) > 0

    def due(self, t_s: float) -> bool:
        """Whether a map is to be put out at ``t_s``: changed and a period after the last, or
        unchanged for ``refresh_s``."""
        since = t_s - self._last_s
        return since >= self.period_s - 1e-9 and (self.changed or since >= self.refresh_s - 1e-9)

    def take_map(self, t_s: float, malformed: int = 0) -> dict[str, Any]:
        """The map payload of ``coopnav/map/obstacles`` at ``t_s`` (``malformed``: payloads
        dropped so far); the next is due a period later."""
        self._last_s, self.changed = t_s, False
        m = self.map
        return map_to_json(t_s, m.policy.value, m.scans_applied, m.points_applied, malformed,
                           m.features())

    def apply_targets(self, scan: TargetScan) -> None:
        """Apply one look for targets to the tracker (a repeated one changes nothing)."""
        self.tracker.update(scan)

    def tracks_due(self, t_s: float) -> bool:
        """Whether the tracks are to be put out at ``t_s``: once a target look has been applied,
        at once the first time, then a period after the last."""
        return self.tracker.scans_applied > 0 and \
            t_s - self._tracks_last_s >= self.period_s - 1e-9

    def take_tracks(self, t_s: float, malformed: int = 0) -> dict[str, Any]:
        """The tracks payload of ``coopnav/map/targets`` at ``t_s``, the tracks predicted to it
        (``malformed``: payloads dropped so far); the next is due a period later."""
        self._tracks_last_s = t_s
        tr = self.tracker
        return tracks_to_json(t_s, tr.tracks(t_s), tr.scans_applied, tr.detections_applied,
                              malformed)
