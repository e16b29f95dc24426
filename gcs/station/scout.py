"""Where the UAV is led: ahead of the UGV along its path, and on to ground it has not seen.

The UAV pre-flies the UGV's planned path (DESIGN section 6), led ``lead_m`` ahead of the UGV,
so that its coarse measurements arrive first. A path planned through ground no scan has covered
is planned on the optimistic reading that it is free (a wall the UAV has not seen is not on the
map), and the UGV, at a third of the UAV's speed, would find out by driving there. So the lead
goes elsewhere when the path ahead is unseen: to the first point of the path, from the UGV to
``scout_m`` ahead of it, that lies outside what the UAV's sensor has covered. The UAV flies
there at its own speed, sees the path on the way, and the lead comes back to ``lead_m`` once
the path ahead is seen.

:class:`Coverage` is the ground the UAV's sensor has covered, a boolean grid of the arena marked
with a disk of the sensor's reach about each position the UAV reported (its nearest uncovered
cell is where the UAV searches for targets); :func:`lead_point` the UAV's target on a path.
:func:`lawnmower` and :class:`Sweep` are the fixed search pattern of the ``lawnmower``
baseline: lanes across the arena flown in turn, over and over. Pure: numpy, no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from gcs.planner.roadmap import Polyline

__all__ = ["Coverage", "Sweep", "lawnmower", "lead_point"]


class Coverage:
    """The ground within ``reach_m`` of a position the UAV reported, on a grid of ``cell_m``
    over an arena of ``size_m`` (width, height); a cell is covered when its centre is."""

    def __init__(self, size_m: tuple[float, float], reach_m: float, cell_m: float = 0.25
                 ) -> None:
        self.cell_m = cell_m
        self.reach_m = reach_m
        nx, ny = (max(1, math.ceil(s / cell_m)) for s in size_m)
        self.covered = np.zeros((nx, ny), dtype=bool)
        #: the cell centres, (nx, ny) each
        self._cx, self._cy = np.meshgrid((np.arange(nx) + 0.5) * cell_m,
                                         (np.arange(ny) + 0.5) * cell_m, indexing="ij")

    def see(self, xy_m: tuple[float, float]) -> None:
        """Mark the cells within ``reach_m`` of ``xy_m`` covered."""
        x, y = xy_m
        c, r = self.cell_m, self.reach_m
        nx, ny = self.covered.shape
        i0, i1 = max(0, int((x - r) / c)), min(nx, int((x + r) / c) + 1)
        j0, j1 = max(0, int((y - r) / c)), min(ny, int((y + r) / c) + 1)
        if i0 >= i1 or j0 >= j1:
            return
        cx, cy = self._cx[i0:i1, j0:j1], self._cy[i0:i1, j0:j1]
        self.covered[i0:i1, j0:j1] |= (cx - x) ** 2 + (cy - y) ** 2 <= r * r

    def is_covered(self, points_m: np.ndarray) -> np.ndarray:
        """Whether each point (K, 2) lies in a covered cell (points off the arena: covered,
        there is nothing to see there); shape (K,)."""
        p = np.asarray(points_m, dtype=float).reshape(-1, 2)
        i = np.floor(p[:, 0] / self.cell_m).astype(np.int64)
        j = np.floor(p[:, 1] / self.cell_m).astype(np.int64)
        nx, ny = self.covered.shape
        on = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
        out = np.ones(len(p), dtype=bool)
        out[on] = self.covered[i[on], j[on]]
        return out

    def nearest_uncovered(self, xy_m: tuple[float, float]) -> tuple[float, float] | None:
        """The centre of the uncovered cell nearest ``xy_m`` (None: every cell is covered):
        where the UAV searches for targets next."""
        free = ~self.covered
        if not free.any():
            return None
        cx, cy = self._cx[free], self._cy[free]
        k = int(np.argmin((cx - xy_m[0]) ** 2 + (cy - xy_m[1]) ** 2))
        return float(cx[k]), float(cy[k])


def lead_point(path: Polyline, ugv_xy_m: tuple[float, float], coverage: Coverage | None,
               lead_m: float, scout_m: float, step_m: float = 0.1) -> tuple[float, float]:
    """The UAV's target on ``path``: ``lead_m`` ahead of the UGV's projection on it, or, when
    the path from the UGV to ``scout_m`` ahead of it holds a point ``coverage`` lacks, the
    first such point (sampled every ``step_m``; nearer than ``lead_m`` too: the UGV is about
    to drive there)."""
    s0 = path.project(ugv_xy_m)
    if coverage is not None and scout_m > 0.0:
        s = s0 + np.arange(0.0, scout_m + step_m / 2, step_m)
        points = np.array([path.point_at(float(v)) for v in s])
        unseen = np.flatnonzero(~coverage.is_covered(points))
        if len(unseen):
            return tuple(points[unseen[0]])  # type: ignore[return-value]
    return path.point_at(s0 + lead_m)


def lawnmower(size_m: tuple[float, float], spacing_m: float, margin_m: float) -> np.ndarray:
    """The corners of a boustrophedon over the arena, (K, 2): lanes along x, ``spacing_m``
    apart in y, ``margin_m`` in from the edges, flown east, then west, and so on."""
    w, h = size_m
    n = max(1, math.ceil((h - 2 * margin_m) / spacing_m) + 1)
    ys = np.linspace(margin_m, h - margin_m, n)
    corners = []
    for k, y in enumerate(ys):
        xs = (margin_m, w - margin_m) if k % 2 == 0 else (w - margin_m, margin_m)
        corners += [(xs[0], float(y)), (xs[1], float(y))]
    return np.array(corners)


class Sweep:
    """A fixed pattern's points (K, 2) visited in turn, starting over after the last."""

    def __init__(self, points_m: np.ndarray) -> None:
        self.points_m = np.asarray(points_m, dtype=float).reshape(-1, 2)
        self.index = 0

    @property
    def current(self) -> tuple[float, float]:
        x, y = self.points_m[self.index]
        return float(x), float(y)

    def skip(self) -> None:
        """On to the next point (the current one cannot be reached)."""
        self.index = (self.index + 1) % len(self.points_m)

    def follow(self, xy_m: tuple[float, float], reach_m: float) -> bool:
        """Move on past the points within ``reach_m`` of ``xy_m``; whether it moved."""
        moved = False
        for _ in range(len(self.points_m)):
            if math.dist(self.current, xy_m) > reach_m:
                break
            self.skip()
            moved = True
        return moved
