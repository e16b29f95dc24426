"""Whether a goal can be reached at all, on the most optimistic reading of the map.

The planners plan on C-obstacles inflated by r + margin + k sigma_f (:mod:`gcs.planner.cspace`),
so an opening narrower than that reads closed until the UGV's measurements shrink sigma_f. When
no path reaches the goal there, this module asks the question that decides whether waiting (or
looking) can help: is there a way on the *optimistic* C-space, with every map feature exactly
where the map has it and every obstacle, known or measured, inflated by the UGV's radius r
alone (no margin, no sigma)? If not, no measurement can open one: the goal is unreachable.

The optimistic free space is the arena shrunk by r minus the union of those disks and polygons
(shapely), in connected pieces; the goal is reachable when the piece the UGV stands in (or the
nearest one, if an optimistic disk covers the UGV's own position) comes within the goal's
tolerance of the goal.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import shapely
from shapely.geometry import Point, box
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from gcs.planner.planners import PlannerSetup, PlanRequest

__all__ = ["free_space", "goal_reachable"]

#: disks are drawn as polygons of 4 x this many sides (a small outward error is on the side of
#: reachability: an opening reads at most a millimetre narrower)
QUAD_SEGS = 8


def free_space(setup: PlannerSetup, features_m: np.ndarray) -> BaseGeometry:
    """The optimistic free space of the UGV's centre: the arena shrunk by r, minus a disk of
    radius r about each feature (N, 2) and every known obstacle buffered by r; a (Multi)Polygon,
    possibly empty."""
    w_m, h_m = setup.size_m
    r_m = setup.radius_m
    arena = box(r_m, r_m, w_m - r_m, h_m - r_m)
    pts = np.asarray(features_m, dtype=float).reshape(-1, 2)
    blocked = [ob.polygon().buffer(r_m, quad_segs=QUAD_SEGS) for ob in setup.known_obstacles]
    if len(pts):
        blocked += list(shapely.buffer(shapely.points(pts), r_m, quad_segs=QUAD_SEGS))
    if not blocked:
        return arena
    return arena.difference(unary_union(blocked))


def goal_reachable(setup: PlannerSetup, request: PlanRequest) -> bool:
    """Whether the goal ``request.next_goal`` can be reached from ``request.ugv_xy_m`` on the
    optimistic free space of ``request``'s map (see the module docstring). True when every
    goal is already behind the UGV."""
    if request.next_goal >= len(setup.goals_m):
        return True
    pieces = _pieces(free_space(setup, request.map_points_m))
    if not pieces:
        return False
    here = Point(request.ugv_xy_m)
    goal = Point(setup.goals_m[request.next_goal])
    # the piece the UGV is in: distance 0, or the nearest one when a disk covers its position
    mine = min(pieces, key=lambda piece: piece.distance(here))
    return mine.distance(goal) <= setup.goal_tolerance_m


def _pieces(space: BaseGeometry) -> Sequence[BaseGeometry]:
    """The connected pieces of a (Multi)Polygon."""
    if space.is_empty:
        return []
    return list(getattr(space, "geoms", [space]))
