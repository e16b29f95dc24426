"""The fusion node's core: scans into the fused obstacle map and target looks into the
target tracker, the map and the tracks out at their period.

One implementation for ``coopnav fusion`` (fed from the bus) and the deterministic harness (fed
in process): scans and looks are applied in the order given (the node takes them by key, then
as they came). The map is put out when it has changed since the last one, at most once a period
(the first, empty, at once), and again every REFRESH_S when it has not. The tracks
(:class:`~fusion.tracking.tracker.TargetTracker`, predicted to the time they are put out) once a period
from the first target look on, changed or not: they move. A scan or look no sensor could have
made (:func:`implausible`: an absurd pose, sigma or point) is refused, counted and logged, and
changes nothing.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from vehicles.detection import TargetScan
from vehicles.sensors import Scan
from fusion.mapping.obstacle_map import ObstacleMap
from fusion.mapping.config import MapConfig
from fusion.mapping.policy import Policy
from fusion.bus.codecs import map_to_json, tracks_to_json
from fusion.tracking.tracker import TargetTracker, TrackerConfig

log = logging.getLogger(__name__)

#: simulated seconds between maps at the most: the ground station replans on a changed map at
#: most once a second, so a map more often would feed nobody
MAP_PERIOD_S = 1.0
#: simulated seconds after which an unchanged map is put out again, for subscribers that came
#: late
REFRESH_S = 5.0

# What a scan or a look for targets must be to be fused: well-formed (its schema) is not enough,
# a pose, sigma or point no sensor could give would poison the map or the tracks for good, or
# cost the map's feature extraction (which holds dense grids over the bounding box of all its
# points, of squares of its feature spacing and of buckets of twice the largest sigma, and
# whose kernel reaches twice the sigma about every square) more memory and time than the node
# has. The fusion node does not know the arena (it is started without a scenario), so the
# limits are scenario-free plausibility bounds, well beyond what a shipped sensor gives and
# within what the map can afford (measured: scans at the corners of the 100 m square below, all
# of sigma 0.01 m, take 0.4 GB and 1 s to extract; five scans of 10,000 points of sigma 10 m
# 90 s, of sigma 1 m 10 s):
#: [m] |x|, |y|, |z| of a sensor pose and of every point: five times the shipped 10 m arenas
#: (whose frame has its origin at a corner), so every point of a map lies in a 100 m square
MAX_COORDINATE_M = 50.0
#: [m] sigma, per axis, of the measurements: at least MIN_SIGMA_M (a centimetre, a fifth of the
#: finest shipped sensor's 0.05 m) and at most MAX_SIGMA_M (a metre, 7 times the coarsest one's
#: 0.15 m: a point that uncertain says nothing of an obstacle on the map's 5 cm cells)
MIN_SIGMA_M = 0.01
MAX_SIGMA_M = 1.0
#: [m] how far from the sensor's pose (in the plane) a point may lie, and a view may reach: ten
#: times the longest range of a shipped sensor (the UAV's 1.5 m footprint)
MAX_RANGE_M = 15.0
#: points (detections) of one scan at the most: ten times what a shipped sensor returns (the
#: UGV's rays 46, the UAV's footprint some 200 along the boundaries under it)
MAX_POINTS = 2_000
#: a scan with a view (a ray sensor's) is tested for the free space it saw cell by cell of its
#: sector, each cell against each point (:func:`vehicles.sensors.seen_free`: arrays of cells x
#: points): at most this many tests, the cells counted as the sector's area over the map's
#: cell (16 MB an array; a UGV scan needs some 4,000)
MAX_FREE_SPACE_TESTS = 2_000_000


def implausible(look: Scan | TargetScan, cell_m: float = MapConfig.cell_m) -> str | None:
    """Why ``look`` (a scan, or a look for targets) cannot be a sensor's measurement, in one
    line naming the field, or None when it is plausible: its pose and every point finite and
    within MAX_COORDINATE_M, sigma in [MIN_SIGMA_M, MAX_SIGMA_M], a view's range in
    (0, MAX_RANGE_M], every point within MAX_RANGE_M of the pose, at most MAX_POINTS of them,
    and a scan's view (on the map's cells of ``cell_m``) at most MAX_FREE_SPACE_TESTS tests."""
    pose = np.asarray(look.pose, dtype=float).ravel()
    if pose.shape != (4,) or not np.isfinite(pose).all():
        return f"pose {tuple(pose.tolist())}: expected 4 finite numbers"
    if np.abs(pose[:3]).max() > MAX_COORDINATE_M:
        return f"pose {tuple(pose.tolist())}: more than {MAX_COORDINATE_M:g} m from the origin"
    sigma = float(look.sigma_m)
    if not MIN_SIGMA_M <= sigma <= MAX_SIGMA_M:  # NaN fails too
        return f"sigma_m {sigma:g}: expected {MIN_SIGMA_M:g} to {MAX_SIGMA_M:g} m"
    points = np.asarray(look.points_m, dtype=float).reshape(-1, 2)
    if len(points) > MAX_POINTS:
        return f"points: {len(points)}, more than {MAX_POINTS}"
    if look.view is not None:
        range_m, fov_rad = (float(v) for v in look.view)
        if not 0.0 < range_m <= MAX_RANGE_M:
            return f"view range_m {range_m:g}: expected more than 0 and at most " \
                   f"{MAX_RANGE_M:g} m"
        # the cells of the sector (its area over a cell's) times the points, for seen_free
        tests = 0.5 * fov_rad * range_m ** 2 / cell_m ** 2 * len(points)
        if isinstance(look, Scan) and tests > MAX_FREE_SPACE_TESTS:
            return f"view: {len(points)} points in {range_m:g} m x {fov_rad:g} rad, " \
                   f"{tests:.3g} free-space tests, more than {MAX_FREE_SPACE_TESTS:g}"
    if not np.isfinite(points).all():
        bad = int(np.flatnonzero(~np.isfinite(points).all(axis=1))[0])
        return f"points/{bad}: expected finite numbers"
    if len(points):
        far = np.hypot(points[:, 0] - pose[0], points[:, 1] - pose[1])
        if far.max() > MAX_RANGE_M:
            bad = int(np.argmax(far))
            return f"points/{bad}: {far[bad]:g} m from the sensor, more than {MAX_RANGE_M:g} m"
        out = np.abs(points).max(axis=1)
        if out.max() > MAX_COORDINATE_M:
            bad = int(np.argmax(out))
            return f"points/{bad}: more than {MAX_COORDINATE_M:g} m from the origin"
    return None


class Fuser:
    """The fused map of ``policy``, the target tracks, and when each is next due (both at most
    once every ``period_s``).

    A scan or look that is not plausible (:func:`implausible`) is refused: not fused (the map
    and the tracks stay as they were, and its number stays free for a good one), counted in
    :attr:`refused_scans` or :attr:`refused_looks` (the reason of the last in
    :attr:`last_refusal`), logged as one warning, and counted with the malformed payloads of
    the map and tracks payloads."""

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
        #: scans and looks for targets refused as not plausible, and the last one's reason
        self.refused_scans = 0
        self.refused_looks = 0
        self.last_refusal: str | None = None

    def _refused(self, what: str, look: Scan | TargetScan) -> bool:
        """Whether ``look`` is refused (see the class docstring); logs it if so."""
        reason = implausible(look, self.map.config.cell_m)
        if reason is None:
            return False
        self.last_refusal = f"{what} {look.vehicle}/{look.sensor} #{look.seq}: {reason}"
        log.warning("refused a %s", self.last_refusal)
        return True

    def apply(self, scan: Scan) -> bool:
        """Fuse one scan (a repeated one, or one with no points, changes nothing); False if it
        was refused as not plausible."""
        if self._refused("scan", scan):
            self.refused_scans += 1
            return False
        self.changed |= self.map.apply(scan) and len(scan.points_m) > 0
        return True

    def due(self, t_s: float) -> bool:
        """Whether a map is to be put out at ``t_s``: changed and a period after the last, or
        unchanged for ``refresh_s``."""
        since = t_s - self._last_s
        return since >= self.period_s - 1e-9 and (self.changed or since >= self.refresh_s - 1e-9)

    def take_map(self, t_s: float, malformed: int = 0) -> dict[str, Any]:
        """The map payload of ``coopnav/map/obstacles`` at ``t_s`` (``malformed``: payloads
        dropped so far, to which the scans refused here are added); the next is due a period
        later."""
        self._last_s, self.changed = t_s, False
        m = self.map
        return map_to_json(t_s, m.policy.value, m.scans_applied, m.points_applied,
                           malformed + self.refused_scans, m.features())

    def apply_targets(self, scan: TargetScan) -> bool:
        """Apply one look for targets to the tracker (a repeated one changes nothing); False if
        it was refused as not plausible."""
        if self._refused("look", scan):
            self.refused_looks += 1
            return False
        self.tracker.update(scan)
        return True

    def tracks_due(self, t_s: float) -> bool:
        """Whether the tracks are to be put out at ``t_s``: once a target look has been applied,
        at once the first time, then a period after the last."""
        return self.tracker.scans_applied > 0 and \
            t_s - self._tracks_last_s >= self.period_s - 1e-9

    def take_tracks(self, t_s: float, malformed: int = 0) -> dict[str, Any]:
        """The tracks payload of ``coopnav/map/targets`` at ``t_s``, the tracks predicted to it
        (``malformed``: payloads dropped so far, to which the looks refused here are added);
        the next is due a period later."""
        self._tracks_last_s = t_s
        tr = self.tracker
        return tracks_to_json(t_s, tr.tracks(t_s), tr.scans_applied, tr.detections_applied,
                              malformed + self.refused_looks)
