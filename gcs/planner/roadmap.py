"""The roadmap G = (C, E) of paper Section IV: a directed graph (networkx) of configurations
from a cell decomposition of the arena, edges for the obstacle-free straight paths between
neighbouring cells, and tagged nodes for the C-targets.

Nodes are the centres of a square grid of ``resolution_m`` inside the arena shrunk by the vehicle
radius, plus one node at each goal point. Candidate edges join each node to its 8 (or 16, with
the knight's moves) grid neighbours, and each goal node to the grid nodes around it, both ways.
An edge is in the graph while its segment lies in C-free. When the C-obstacles change, only the
edges near the disks that appeared or went away are checked again (``update``), and the graph is
repaired in place rather than rebuilt.

Arrays (what the vectorised planner sweeps use) and the networkx graph describe the same edges:
``src``, ``dst``, ``length_m`` are (E,) over all candidate edges, sorted by source node, and
``edge_free`` (E,) says which are in the graph. The graph is repaired when it is next read, from
the edges that changed since.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field
from typing import Sequence

import networkx as nx
import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from gcs.planner.cspace import CObstacles, CTarget, segment_projection


@dataclass(frozen=True)
class RoadmapConfig:
    resolution_m: float = 0.2
    #: 8: the grid neighbours; 16: also the knight's moves (straighter paths)
    connectivity: int = 8


@dataclass(frozen=True, eq=False)
class RoadmapChange:
    """What one ``update`` changed: edges checked again, edges that entered or left the graph,
    whether every edge had to be checked, and (when not) the disks that appeared or went away,
    (K, 3) rows of centre x, y and radius."""

    checked: int
    added: int
    removed: int
    full: bool
    disks_m: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))


_STEPS_8 = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))
_STEPS_16 = _STEPS_8 + ((2, 1), (1, 2), (-1, 2), (-2, 1), (-2, -1), (-1, -2), (1, -2), (2, -1))


class Roadmap:
    """A grid roadmap of the arena ``size_m`` for a vehicle of ``radius_m``, with a node at each
    of ``goals_m`` (K, 2)."""

    def __init__(self, size_m: tuple[float, float], radius_m: float,
                 goals_m: Sequence[Sequence[float]] = (), config: RoadmapConfig | None = None
                 ) -> None:
        self.config = config or RoadmapConfig()
        res = self.config.resolution_m
        w, h = size_m
        xs = np.arange(radius_m, w - radius_m + 1e-9, res)
        ys = np.arange(radius_m, h - radius_m + 1e-9, res)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        grid = np.column_stack([gx.ravel(), gy.ravel()])
        goals = np.asarray(goals_m, dtype=float).reshape(-1, 2)
        self.n_grid = len(grid)
        self.pos_m = np.vstack([grid, goals])
        self.goal_nodes = np.arange(self.n_grid, self.n_grid + len(goals))
        steps = _STEPS_16 if self.config.connectivity == 16 else _STEPS_8
        src, dst = [], []
        index = np.arange(self.n_grid).reshape(len(xs), len(ys))
        for di, dj in steps:
            i0, i1 = max(0, -di), len(xs) - max(0, di)
            j0, j1 = max(0, -dj), len(ys) - max(0, dj)
            if i1 <= i0 or j1 <= j0:
                continue
            src.append(index[i0:i1, j0:j1].ravel())
            dst.append(index[i0 + di:i1 + di, j0 + dj:j1 + dj].ravel())
        self._grid_tree = cKDTree(grid)
        for g, node in zip(goals, self.goal_nodes):  # goal nodes join the cells about them
            near = np.array(self._grid_tree.query_ball_point(g, 1.5 * res), dtype=np.int64)
            src += [np.full(len(near), node), near]
            dst += [near, np.full(len(near), node)]
        src_a = np.concatenate(src) if src else np.empty(0, dtype=np.int64)
        dst_a = np.concatenate(dst) if dst else np.empty(0, dtype=np.int64)
        order = np.lexsort((dst_a, src_a))
        self.src, self.dst = src_a[order], dst_a[order]
        self.length_m = np.hypot(*(self.pos_m[self.dst] - self.pos_m[self.src]).T)
        #: each edge's end points (E, 2), and the midpoints in buckets of the grid's cells
        self._a_m, self._b_m = self.pos_m[self.src], self.pos_m[self.dst]
        self._mids = _Buckets(0.5 * (self._a_m + self._b_m), res)
        self._half_max_m = 0.5 * float(self.length_m.max()) if len(self.length_m) else 0.0
        self._nodes = _Buckets(self.pos_m, res)
        self.edge_free = np.zeros(len(self.src), dtype=bool)
        #: edges whose state in the networkx graph is behind ``edge_free``
        self._unsynced = np.zeros(len(self.src), dtype=bool)
        self._graph = nx.DiGraph()
        for i, (x, y) in enumerate(self.pos_m):
            self._graph.add_node(i, pos=(float(x), float(y)), goal=bool(i >= self.n_grid))
        self.cobstacles: CObstacles | None = None

    @property
    def n_nodes(self) -> int:
        return len(self.pos_m)

    @property
    def n_free_edges(self) -> int:
        return int(self.edge_free.sum())

    # -- repair ------------------------------------------------------------------------------
    def update(self, cobstacles: CObstacles) -> RoadmapChange:
        """Bring the graph in line with ``cobstacles``, checking only the edges that can have
        changed: those within reach of a disk that appeared or went away (all edges the first
        time, or when the polygons changed)."""
        old = self.cobstacles
        full = old is None or old.polygons != cobstacles.polygons or \
            old.size_m != cobstacles.size_m or old.radius_m != cobstacles.radius_m
        disks = np.empty((0, 3))
        if full:
            candidates = np.arange(len(self.src))
        else:
            disks = np.vstack([cobstacles.disks_m(cobstacles.disks_not_in(old)),
                               old.disks_m(old.disks_not_in(cobstacles))])
            if not len(disks):
                self.cobstacles = cobstacles
                return RoadmapChange(0, 0, 0, False)
            # an edge can meet a disk when its midpoint is within r + half its length of the
            # centre
            reach = float(disks[:, 2].max()) + self._half_max_m
            candidates = self._mids.near(disks[:, :2], reach)
        free = cobstacles.segments_free(self._a_m[candidates], self._b_m[candidates])
        was = self.edge_free[candidates]
        added, removed = candidates[free & ~was], candidates[~free & was]
        self.edge_free[candidates] = free
        self._unsynced[added] = ~self._unsynced[added]
        self._unsynced[removed] = ~self._unsynced[removed]
        self.cobstacles = cobstacles
        return RoadmapChange(len(candidates), len(added), len(removed), full, disks)

    @property
    def graph(self) -> nx.DiGraph:
        """The roadmap as a networkx DiGraph: every node (``pos``, ``goal`` attributes) and the
        edges in C-free (``length`` attribute). Repaired in place from the edges that changed
        since it was last read."""
        flip = np.flatnonzero(self._unsynced)
        if len(flip):
            on = flip[self.edge_free[flip]]
            off = flip[~self.edge_free[flip]]
            self._graph.add_edges_from((int(self.src[e]), int(self.dst[e]),
                                        {"length": float(self.length_m[e])}) for e in on)
            self._graph.remove_edges_from((int(self.src[e]), int(self.dst[e])) for e in off)
            self._unsynced[flip] = False
        return self._graph

    # -- queries -----------------------------------------------------------------------------
    def tagged(self, target: CTarget) -> np.ndarray:
        """The nodes sampled from a C-target (node indices)."""
        return np.flatnonzero(target.contains(self.pos_m))

    def connect(self, point_m: Sequence[float]) -> tuple[np.ndarray, np.ndarray, bool]:
        """Nodes a configuration off the roadmap can reach in a straight line: (nodes, lengths,
        free). Free is False when no straight path to a node lies in C-free (the vehicle is
        inside a C-obstacle, say, after the map grew around it): then the nearest nodes in
        C-free are returned, to drive out the shortest way."""
        p = np.asarray(point_m, dtype=float).reshape(2)
        res = self.config.resolution_m
        near = np.array(self._grid_tree.query_ball_point(p, 2.0 * res), dtype=np.int64)
        if len(near) and self.cobstacles is not None:
            ok = self.cobstacles.segments_free(np.repeat(p[None], len(near), axis=0),
                                               self.pos_m[near])
            if ok.any():
                nodes = near[ok]
                return nodes, np.hypot(*(self.pos_m[nodes] - p).T), True
        if self.cobstacles is None:
            return near, np.hypot(*(self.pos_m[near] - p).T), True
        # escape: the nearest grid nodes that are themselves in C-free
        k = min(64, self.n_grid)
        d, j = self._grid_tree.query(p, k=k)
        j = np.atleast_1d(j)
        ok = self.cobstacles.points_free(self.pos_m[j])
        nodes = j[ok][:4]
        return nodes, np.hypot(*(self.pos_m[nodes] - p).T), False

    def nodes_near(self, centres_m: np.ndarray, reach_m: float) -> np.ndarray:
        """The nodes within ``reach_m`` of any of the points ``centres_m`` (K, 2), sorted."""
        c = np.asarray(centres_m, dtype=float).reshape(-1, 2)
        if not len(c):
            return np.empty(0, dtype=np.intp)
        return self._nodes.near(c, reach_m)


def warm_up() -> None:
    """Load (or compile, the first time on a machine) the compiled search, so that the first
    repair a process makes does not pay for it."""
    _Buckets(np.zeros((1, 2)), 1.0).near(np.zeros((1, 2)), 1.0)


class _Buckets:
    """Fixed points (M, 2) sorted into square buckets of ``cell_m``, for the searches of the
    points within a reach of a few centres (the disks that changed) in a compiled loop over the
    buckets each centre's reach covers."""

    def __init__(self, points_m: np.ndarray, cell_m: float) -> None:
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        self.n = len(p)
        self.cell_m = float(cell_m)
        self.origin_m = p.min(axis=0) if len(p) else np.zeros(2)
        ij = np.floor((p - self.origin_m) / self.cell_m).astype(np.int64)
        self.shape = (int(ij[:, 0].max(initial=0)) + 1, int(ij[:, 1].max(initial=0)) + 1)
        cell = ij[:, 0] * self.shape[1] + ij[:, 1]
        #: the points' indices by bucket; bucket k holds order[offsets[k]:offsets[k + 1]]
        self.order = np.argsort(cell, kind="stable")
        self.offsets = np.searchsorted(cell[self.order],
                                       np.arange(self.shape[0] * self.shape[1] + 1))
        self.x, self.y = p[self.order, 0].copy(), p[self.order, 1].copy()

    def near(self, centres_m: np.ndarray, reach_m: float) -> np.ndarray:
        """The indices (sorted) of the points within ``reach_m`` of any of ``centres_m``
        (K, 2): |p - c| = sqrt(dx^2 + dy^2) <= reach."""
        c = np.asarray(centres_m, dtype=float).reshape(-1, 2)
        hit = np.zeros(self.n, dtype=bool)
        if len(c) and self.n:
            hit[self.order[_bucket_hits(self.x, self.y, self.offsets, self.shape[0],
                                        self.shape[1], float(self.origin_m[0]),
                                        float(self.origin_m[1]), self.cell_m,
                                        c[:, 0].copy(), c[:, 1].copy(), float(reach_m))]] = True
        return np.flatnonzero(hit)


@njit(cache=True, error_model="numpy")
def _bucket_hits(x: np.ndarray, y: np.ndarray, offsets: np.ndarray, nx_: int, ny: int,
                 x0: float, y0: float, cell: float, cx: np.ndarray, cy: np.ndarray,
                 reach: float) -> np.ndarray:
    """The positions in the bucket order of the points (x, y) within ``reach`` of some centre
    (cx, cy): for each centre, the buckets its reach's square covers (one bucket of slack on
    each side for the rounding of floor), each point tested on sqrt(dx^2 + dy^2) <= reach."""
    hit = np.zeros(len(x), dtype=np.bool_)
    for k in range(len(cx)):
        i0 = max(int(math.floor((cx[k] - reach - x0) / cell)) - 1, 0)
        i1 = min(int(math.floor((cx[k] + reach - x0) / cell)) + 1, nx_ - 1)
        j0 = max(int(math.floor((cy[k] - reach - y0) / cell)) - 1, 0)
        j1 = min(int(math.floor((cy[k] + reach - y0) / cell)) + 1, ny - 1)
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                b = i * ny + j
                for m in range(offsets[b], offsets[b + 1]):
                    if not hit[m]:
                        dx, dy = x[m] - cx[k], y[m] - cy[k]
                        if math.sqrt(dx * dx + dy * dy) <= reach:
                            hit[m] = True
    return np.flatnonzero(hit)


def shortcut(path_m: np.ndarray, cobstacles: CObstacles | None) -> np.ndarray:
    """A path (K, 2) with corners cut where the straight segment stays in C-free: from each
    kept vertex, the next kept one is the furthest vertex it sees."""
    path = np.asarray(path_m, dtype=float).reshape(-1, 2)
    if len(path) <= 2 or cobstacles is None:
        return path
    keep = [0]
    i = 0
    while i < len(path) - 1:
        later = np.arange(i + 1, len(path))
        ok = cobstacles.segments_free(np.repeat(path[i][None], len(later), axis=0), path[later])
        ok[0] = True  # the roadmap edge itself (or the way out of a C-obstacle)
        i = int(later[np.flatnonzero(ok)[-1]])
        keep.append(i)
    return path[keep]


def polyline_length_m(path_m: np.ndarray) -> float:
    p = np.asarray(path_m, dtype=float).reshape(-1, 2)
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T))) if len(p) > 1 else 0.0


def point_along(path_m: np.ndarray, s_m: float) -> np.ndarray:
    """The point at arc length ``s_m`` along a polyline (clamped to its ends)."""
    return np.array(Polyline(path_m).point_at(s_m))


def project_onto(path_m: np.ndarray, point_m: Sequence[float]) -> float:
    """Arc length along a polyline of the point on it nearest ``point_m``."""
    x, y = np.asarray(point_m, dtype=float).reshape(2)
    return Polyline(path_m).project((float(x), float(y)))


#: two segments whose distances from a point are this close (relatively, or absolutely near
#: zero) may be in either order in math.hypot and in np.hypot, which differ in the last bit
_TIE_REL = 1e-12
_TIE_ABS = 1e-300


class Polyline:
    """A polyline (K, 2) set out once for the many queries along it: the mission loop projects
    both vehicles onto the UGV's path every control period, and the path only changes when the
    planner replans.

    Paths are a few vertices long, so the queries run on plain floats (numpy's cost per call
    would dwarf the arithmetic). They give exactly what the vectorised formulas give (the
    :func:`~gcs.planner.cspace.segment_projection` of every segment, arc lengths summed by numpy): the
    arc lengths are computed here with numpy, once, and each segment's projection is the same
    floating-point operations in the same order. Only the distances that pick the nearest
    segment come from math.hypot, which can differ from np.hypot in the last bit; when two
    segments are that close to a tie, the vectorised formula decides.
    """

    __slots__ = ("path_m", "_x", "_y", "_segments", "_seg_m", "_start_m", "_cum_m")

    def __init__(self, path_m: np.ndarray) -> None:
        p = np.asarray(path_m, dtype=float).reshape(-1, 2)
        self.path_m = p
        seg = np.hypot(*np.diff(p, axis=0).T)
        x, y = p[:, 0].tolist(), p[:, 1].tolist()
        self._x, self._y = x, y
        #: each segment as (ax, ay, bx - ax, by - ay, |b - a|^2)
        self._segments = tuple(
            (ax, ay, bx - ax, by - ay, (bx - ax) * (bx - ax) + (by - ay) * (by - ay))
            for ax, ay, bx, by in zip(x, y, x[1:], y[1:]))
        self._seg_m: list[float] = seg.tolist()
        #: the arc length at each segment's start, summed as np.sum does (pairwise, which is
        #: not the running sum's rounding) for :meth:`project` ...
        self._start_m = [float(np.sum(seg[:i])) for i in range(len(seg))]
        #: ... and as np.cumsum does, for :meth:`point_at`
        self._cum_m: list[float] = [0.0, *np.cumsum(seg).tolist()]

    def project(self, point_m: tuple[float, float]) -> float:
        """Arc length along the polyline of the point on it nearest ``point_m`` (x, y)."""
        if not self._segments:
            return 0.0
        px, py = point_m
        best = second = math.inf
        best_i, best_t = 0, 0.0
        for i, (ax, ay, abx, aby, denom) in enumerate(self._segments):
            if denom > 0.0:
                t = ((px - ax) * abx + (py - ay) * aby) / denom
                t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
            else:
                t = 0.0
            d = math.hypot(ax + t * abx - px, ay + t * aby - py)
            if d < best:
                second, best, best_i, best_t = best, d, i, t
            elif d < second:
                second = d
        if second <= best * (1.0 + _TIE_REL) + _TIE_ABS:
            return self._project_vectorised(px, py)
        return self._start_m[best_i] + best_t * self._seg_m[best_i]

    def _project_vectorised(self, px: float, py: float) -> float:
        """:meth:`project` by the vectorised formula, whose np.argmin settles near-ties."""
        p = self.path_m
        q = np.repeat(np.array([[px, py]]), len(p) - 1, axis=0)
        t, d = segment_projection(q, p[:-1], p[1:])
        i = int(np.argmin(d))
        return self._start_m[i] + float(t[i]) * self._seg_m[i]

    def point_at(self, s_m: float) -> tuple[float, float]:
        """The point (x, y) at arc length ``s_m`` along the polyline (clamped to its ends)."""
        x, y, cum, seg = self._x, self._y, self._cum_m, self._seg_m
        if not seg:
            return x[0], y[0]
        s = min(max(s_m, 0.0), cum[-1])
        i = min(bisect_right(cum, s) - 1, len(seg) - 1)
        t = 0.0 if seg[i] == 0 else (s - cum[i]) / seg[i]
        return x[i] + t * (x[i + 1] - x[i]), y[i] + t * (y[i + 1] - y[i])
