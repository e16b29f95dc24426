"""The ADP planner's pursuit of target tracks (paper Section IV, with :mod:`gcs.planner.targets`).

:class:`Pursuit` gives the cone-like C-targets of a request's tracks (Proposition 4.2) and
chooses the one track most worth pursuing: each track the UGV has not measured is a leg solved
by the planner as a goal's is (its cone as the C-target, attracting by (14) with its
information value H), valued by :func:`~gcs.planner.targets.pursuit_value` (kappa H less the
detour from the way to the next goal), and pursued when that is positive, or whenever no goal is
left. The pursuit under way is kept until the UGV has measured its track. A pursuit's path ends
a stand-off short of the track, facing it, so that the rover, which turns to each waypoint,
looks at it. Pure: the legs are solved by the planner's callable.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from gcs.planner.cspace import CTarget
from gcs.planner.records import PlannerSetup, PlanRequest
from gcs.planner.roadmap import polyline_length_m
from gcs.planner.targets import ConeConfig, ConeCTarget, cone_of, pursuit_value

__all__ = ["Pursuit"]

#: the planner's leg into a C-target: the UGV's path (K, 2) and the sweeps it took, or None
LegTo = Callable[[CTarget], "tuple[np.ndarray, int] | None"]
#: the C-obstacles' straight-segment test: (K, 2) starts and ends -> (K,) free
SegmentsFree = Callable[[np.ndarray, np.ndarray], np.ndarray]


class Pursuit:
    """The pursuit of the tracks of ``setup``'s targets (see the module docstring)."""

    def __init__(self, setup: PlannerSetup, config: ConeConfig = ConeConfig(),
                 stand_off_share: float = 0.4) -> None:
        self.setup = setup
        self.config = config
        self.stand_off_share = stand_off_share
        #: the track the last plan pursued (kept while it is still to be measured)
        self.held: int | None = None

    def cones(self, request: PlanRequest) -> tuple[ConeCTarget, ...]:
        """The C-targets (Proposition 4.2) of the request's tracks for the UGV's sensor."""
        motion, sensor = self.setup.target_motion, self.setup.sensor
        if motion is None or sensor is None:
            return ()
        return tuple(cone_of(t, motion, sensor.range_m, sensor.sigma_m, self.config)
                     for t in request.tracks)

    def choose(self, request: PlanRequest, cones: tuple[ConeCTarget, ...],
               goal_path: list[np.ndarray], goal_vertices: list[int], leg_to: LegTo,
               segments_free: SegmentsFree) -> tuple[list[np.ndarray], int, int] | None:
        """The path to the track most worth pursuing, its id and the sweeps it took, or None
        (``goal_path`` and ``goal_vertices``: the plan through the goals left, for the
        detour)."""
        setup = self.setup
        speed = setup.max_speed_mps
        open_tracks = {t.track_id for t in request.tracks if not t.ugv_measured}
        if self.held not in open_tracks:
            self.held = None
        candidates = [c for c in cones if c.track_id in open_tracks]
        if not candidates:
            return None
        goals_left = request.next_goal < len(setup.goals_m)
        direct_s = 0.0
        if goals_left:
            direct_s = polyline_length_m(np.array(goal_path[:goal_vertices[0] + 1])) / speed
            goal_xy = np.asarray(setup.goals_m[request.next_goal], dtype=float)
        best: tuple[float, list[np.ndarray], int, int] | None = None
        for cone in candidates:
            found = leg_to(cone)
            if found is None:
                continue
            leg = self._facing(found[0], cone, segments_free)
            pursuit_s = polyline_length_m(np.array(leg)) / speed
            on_s = float(np.hypot(*(goal_xy - np.asarray(cone.apex_m)))) / speed \
                if goals_left else 0.0
            value = pursuit_value(cone.info_value, pursuit_s, on_s, direct_s, self.config)
            if cone.track_id == self.held:
                value = math.inf  # under way: kept until the UGV has measured it
            if best is None or value > best[0]:
                best = (value, leg, cone.track_id, found[1])
        if best is None or (goals_left and best[0] <= 0.0):
            self.held = None
            return None
        self.held = best[2]
        return best[1], best[2], best[3]

    def _facing(self, leg: np.ndarray, cone: ConeCTarget, segments_free: SegmentsFree
                ) -> list[np.ndarray]:
        """``leg`` (K, 2) on toward the cone's apex, to a stand-off short of it (or a short
        step when nearer, to face it), where C-free allows."""
        apex = np.asarray(cone.apex_m, dtype=float)
        last = leg[-1]
        gap = float(np.hypot(*(apex - last)))
        stand_off = self.stand_off_share * self.setup.sensor.range_m
        step = gap - stand_off if gap > stand_off else min(gap, 0.05)
        if step > 1e-6:
            end = last + (apex - last) / gap * step
            if segments_free(last[None], end[None])[0]:
                leg = np.vstack([leg, end[None]])
        return list(leg)
