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

__all__ = ["free_space", "goal_reachable", "piece_of", "pieces_of"]

#: disks are drawn as polygons of 4 x this many sides (a small outward error is on the side of
#: reachability: an opening reads at most a millimetre narrower)
QUAD_SEGS = 8


def free_space(setup: PlannerSetup, features_m: np.ndarray, radii_m: np.ndarray | None = None,
               known_radius_m: float | None = None) -> BaseGeometry:
    """The free space of the UGV's centre: the arena shrunk by r, minus a disk about each
    feature (N, 2) of its radius in ``radii_m`` (N,) and every known obstacle buffered by
    ``known_radius_m``; both r by default (the optimistic free space). A (Multi)Polygon,
    possibly empty."""
    w_m, h_m = setup.size_m
    r_m = setup.radius_m
    arena = box(r_m, r_m, w_m - r_m, h_m - r_m)
    pts = np.asarray(features_m, dtype=float).reshape(-1, 2)
    known_m = r_m if known_radius_m is None else known_radius_m
    blocked = [ob.polygon().buffer(known_m, quad_segs=QUAD_SEGS) for ob in setup.known_obstacles]
    if len(pts):
        radii = np.full(len(pts), r_m) if radii_m is None else np.asarray(radii_m, float)
        blocked += list(shapely.buffer(shapely.points(pts), radii, quad_segs=QUAD_SEGS))
    if not blocked:
        return arena
    return arena.difference(unary_union(blocked))


def goal_reachable(setup: PlannerSetup, request: PlanRequest) -> bool:
    """Whether the goal ``request.next_goal`` can be reached from ``request.ugv_xy_m`` on the
    optimistic free space of ``request``'s map (see the module docstring). True when every
    goal is already behind the UGV."""
    if request.next_goal >= len(setup.goals_m):
        return True
    mine = piece_of(free_space(setup, request.map_points_m), request.ugv_xy_m)
    goal = Point(setup.goals_m[request.next_goal])
    return mine is not None and mine.distance(goal) <= setup.goal_tolerance_m


def piece_of(space: BaseGeometry, xy_m: Sequence[float]) -> BaseGeometry | None:
    """The connected piece of ``space`` that holds ``xy_m``, or the nearest one when none
    does (a disk covers the point); None when ``space`` is empty."""
    pieces = pieces_of(space)
    if not pieces:
        return None
    here = Point(xy_m)
    return min(pieces, key=lambda piece: piece.distance(here))


def pieces_of(space: BaseGeometry) -> Sequence[BaseGeometry]:
    """The connected pieces of a (Multi)Polygon."""
    if space.is_empty:
        return []
    return list(getattr(space, "geoms", [space]))
