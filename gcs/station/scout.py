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
with a disk of the sensor's reach about each position the UAV reported; :func:`lead_point` the
UAV's target on a path. Pure: numpy, no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from gcs.planner.roadmap import Polyline

__all__ = ["Coverage", "lead_point"]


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
