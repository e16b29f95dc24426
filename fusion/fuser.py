"""The fusion node's core: scans into the fused obstacle map, the map out at its period.

One implementation for ``coopnav fusion`` (fed from the bus) and the deterministic harness (fed
in process): scans are applied in the order given (the node takes them by key, then as they
came), and the map is put out when it has changed since the last one, at most once a period
(the first, empty, at once), and again every REFRESH_S when it has not.
"""

from __future__ import annotations

import math
from typing import Any

from vehicles.sensors import Scan
from fusion.obstacle_map import ObstacleMap, Policy
from fusion.schemas import map_to_json

#: simulated seconds between maps at the most: the ground station replans on a changed map at
#: most once a second, so a map more often would feed nobody
MAP_PERIOD_S = 1.0
#: simulated seconds after which an unchanged map is put out again, for subscribers that came
#: late
REFRESH_S = 5.0


class Fuser:
    """The fused map of ``policy`` and when it is next due."""

    def __init__(self, policy: Policy = Policy.KALMAN, period_s: float = MAP_PERIOD_S,
                 refresh_s: float = REFRESH_S) -> None:
        self.map = ObstacleMap(policy)
        self.period_s = period_s
        self.refresh_s = refresh_s
        #: the first map goes out at once, empty, so that subscribers know the node is there
        self.changed = True
        self._last_s = -math.inf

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
