"""Whether a goal can be reached at all, on the most optimistic reading of the map.

The planners plan on C-obstacles inflated by r + margin + k sigma_f (:mod:`gcs.planner.cspace`),
so an opening narrower than that reads closed until the UGV's measurements shrink sigma_f. When
no path reaches the goal there, this module asks the question that decides whether waiting (or
looking) can help: is there a way on the *optimistic* C-space, with every map feature as far
from the way as its uncertainty allows, inflated by r - k sigma_f (no margin; never less than
``SAMPLE_REACH_M``, so that a boundary the map samples stays closed), and every known obstacle
by r alone? If not, no measurement can open one: the goal is unreachable.

The optimistic free space is the arena shrunk by r minus the union of those disks and polygons
(shapely), in connected pieces; the goal is reachable when the piece the UGV stands in (or the
nearest one, if an optimistic disk covers the UGV's own position) comes within the goal's
tolerance of the goal.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import shapely
from shapely.geometry import Point, box
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from gcs.planner.cspace import CSpaceConfig, disk_radii_m, feature_sigma_m
from gcs.planner.records import PlannerSetup, PlanRequest

__all__ = ["free_space", "goal_reachable", "optimistic_radii", "piece_of", "pieces_of",
           "shortest_way"]

#: disks are drawn as polygons of 4 x this many sides (a small outward error is on the side of
#: reachability: an opening reads at most a millimetre narrower)
QUAD_SEGS = 8
#: the least optimistic radius of a feature: more than half the fused map's spacing of features
#: along a boundary (0.1 m), so that the disks of a boundary's samples overlap and a measured
#: wall stays closed
SAMPLE_REACH_M = 0.06
#: a feature within this factor of the sigma the UGV leaves counts as measured by it
CONFIRMED_SLACK = 1.05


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



def map_free_space(setup: PlannerSetup, request: PlanRequest, cspace: CSpaceConfig
                   ) -> BaseGeometry:
    """The free space of the UGV's centre on the request's map, its features' disks as the
    C-obstacles have them (r + margin + k sigma_f) and the known obstacles inflated by
    r + margin."""
    points = np.asarray(request.map_points_m, dtype=float).reshape(-1, 2)
    radii = disk_radii_m(setup.radius_m, request.map_covariances_m2, cspace)
    return free_space(setup, points, radii, setup.radius_m + cspace.margin_m)

def optimistic_radii(setup: PlannerSetup, covariances_m2: np.ndarray, k_sigma: float = 3.0,
                     confirmed_sigma_m: float = 0.0) -> np.ndarray:
    """Each feature's optimistic radius (N,) for its covariance (N, 2, 2): the feature anywhere
    within k sigma_f of its estimate, r - k sigma_f (sigma_f = sqrt(trace(P) / 2)), but never
    so small that a boundary's samples part (``SAMPLE_REACH_M``); a feature measured down to
    ``confirmed_sigma_m`` (what the UGV leaves of it, :mod:`gcs.planner.decisions` (T1)) is
    where the map has it: r."""
    sigma = feature_sigma_m(covariances_m2)
    loose = np.maximum(setup.radius_m - k_sigma * sigma, SAMPLE_REACH_M)
    return np.where(sigma <= CONFIRMED_SLACK * confirmed_sigma_m, setup.radius_m, loose)


def goal_reachable(setup: PlannerSetup, request: PlanRequest, k_sigma: float = 3.0) -> bool:
    """Whether the goal ``request.next_goal`` can be reached from ``request.ugv_xy_m`` on the
    optimistic free space of ``request``'s map (see the module docstring). True when every
    goal is already behind the UGV."""
    if request.next_goal >= len(setup.goals_m):
        return True
    radii = optimistic_radii(setup, request.map_covariances_m2, k_sigma)
    mine = piece_of(free_space(setup, request.map_points_m, radii), request.ugv_xy_m)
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


def shortest_way(free: BaseGeometry, start_xy: Sequence[float], goal_xy: Sequence[float],
                 tol: float, cell_m: float, cheap: BaseGeometry | None = None,
                 penalty: float = 0.0) -> np.ndarray | None:
    """The shortest way through ``free`` from ``start_xy`` to within ``tol`` of ``goal_xy`` on
    a grid of ``cell_m`` (8-way, scipy Dijkstra over the cells inside ``free``): (K, 2) grid
    points from the cell nearest the start, or None when no cell near the goal is reached.
    Fine enough to thread an opening narrower than a roadmap's cells. With ``cheap``, a step
    between cells outside it costs 1 + ``penalty`` times its length (half that for a step
    with one end outside): the way keeps to ``cheap`` where it can."""
    minx, miny, maxx, maxy = free.bounds if not free.is_empty else (0.0, 0.0, 0.0, 0.0)
    xs = np.arange(minx, maxx + cell_m, cell_m)
    ys = np.arange(miny, maxy + cell_m, cell_m)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    inside = shapely.contains_xy(free, gx, gy)
    index = -np.ones(inside.shape, dtype=np.int64)
    index[inside] = np.arange(int(inside.sum()))
    cells = np.column_stack([gx[inside], gy[inside]])
    if not len(cells):
        return None
    rows, cols, lengths = [], [], []
    n0, n1 = index.shape
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        j0, j1 = max(0, -dj), n1 - max(0, dj)
        a = index[0:n0 - di, j0:j1]
        b = index[di:n0, j0 + dj:j1 + dj]
        both = (a >= 0) & (b >= 0)
        rows.append(a[both])
        cols.append(b[both])
        lengths.append(np.full(int(both.sum()), cell_m * math.hypot(di, dj)))
    rows_a, cols_a, lengths_a = (np.concatenate(v) for v in (rows, cols, lengths))
    if cheap is not None and penalty > 0.0:
        # cost = length (1 + penalty (outside(a) + outside(b)) / 2)
        outside = ~shapely.contains_xy(cheap, cells[:, 0], cells[:, 1])
        lengths_a = lengths_a * (1.0 + 0.5 * penalty * (outside[rows_a].astype(float) +
                                                          outside[cols_a]))
    graph = csr_matrix((lengths_a, (rows_a, cols_a)), shape=(len(cells), len(cells)))
    source = int(np.argmin(np.hypot(*(cells - np.asarray(start_xy)).T)))
    dist, pred = dijkstra(graph, directed=False, indices=source, return_predecessors=True)
    near_goal = np.flatnonzero(np.hypot(*(cells - np.asarray(goal_xy)).T) <= tol)
    near_goal = near_goal[np.isfinite(dist[near_goal])]
    if not len(near_goal):
        return None
    node = int(near_goal[np.argmin(dist[near_goal])])
    path = [node]
    while node != source:
        node = int(pred[node])
        path.append(node)
    return cells[path[::-1]]
