"""The robotic sensors' measurement models (paper Sections III-A and V).

- UGV: forward-looking range sensor. Rays at a fixed angular step across the field of view S_i
  are cast against the true obstacle boundaries; each ray returns its first hit only (occlusion),
  displaced by N(0, sigma^2 I).
- UAV: downward-looking sensor with a 360-degree footprint of radius ``range_m`` about its ground
  projection. It returns points sampled along every obstacle boundary inside the footprint at a
  fixed spacing, each displaced by N(0, sigma^2 I).

Pure and vectorised with numpy: a scan is a function of (pose, boundaries, rng) only, and the
same seed gives the same scan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vehicles.geometry import ROUNDING_SLACK_M, box_gap
from vehicles.scenario import CircleObstacle, Obstacle, SensorSpec

DEFAULT_RAY_STEP_RAD = math.radians(1.0)
DEFAULT_SAMPLE_SPACING_M = 0.05
Box = tuple[float, float, float, float]  # min_x, min_y, max_x, max_y


@dataclass(frozen=True)
class Boundaries:
    """Obstacle boundaries as line segments and exact circles, for ray casting and sampling.

    ``segments``: (S, 4) rows x0, y0, x1, y1; ``circles``: (C, 3) rows cx, cy, r; the
    ``*_obstacle`` arrays give each row's obstacle index.
    """

    segments: np.ndarray
    segment_obstacle: np.ndarray
    circles: np.ndarray
    circle_obstacle: np.ndarray
    #: (obstacle index, bounding box of its boundary) for each obstacle with a boundary here
    _boxes: tuple[tuple[int, Box], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        boxes = []
        for ob in np.unique(self.segment_obstacle).tolist():
            segs = self.segments[self.segment_obstacle == ob]
            xs, ys = segs[:, [0, 2]], segs[:, [1, 3]]
            boxes.append((ob, (float(xs.min()), float(ys.min()), float(xs.max()),
                               float(ys.max()))))
        for ob, (cx, cy, r) in zip(self.circle_obstacle.tolist(), self.circles.tolist()):
            boxes.append((ob, (cx - r, cy - r, cx + r, cy + r)))
        object.__setattr__(self, "_boxes", tuple(boxes))

    def near(self, x_m: float, y_m: float, range_m: float) -> set[int]:
        """The obstacles whose boundary may come within ``range_m`` of (x, y): all but those
        whose bounding box is farther. Nothing else can be hit by a ray or sampled there."""
        reach = range_m + ROUNDING_SLACK_M
        out = set()
        for ob, box in self._boxes:
            dx, dy = box_gap(box, x_m, y_m)
            if dx * dx + dy * dy <= reach * reach:
                out.add(ob)
        return out

    def may_reach_box(self, box: Box) -> bool:
        """Some boundary may lie in ``box``: False only when it overlaps no obstacle's
        bounding box."""
        min_x, min_y, max_x, max_y = box
        m = ROUNDING_SLACK_M
        return any(b[0] <= max_x + m and min_x - m <= b[2] and b[1] <= max_y + m
                   and min_y - m <= b[3] for _, b in self._boxes)

    @classmethod
    def from_obstacles(cls, obstacles: tuple[Obstacle, ...]) -> "Boundaries":
        segs, seg_ob, circ, circ_ob = [], [], [], []
        for i, ob in enumerate(obstacles):
            if isinstance(ob, CircleObstacle):
                circ.append((*ob.center_m, ob.radius_m))
                circ_ob.append(i)
                continue
            ring = np.asarray(ob.polygon().exterior.coords)  # closed: last == first
            for a, b in zip(ring[:-1], ring[1:]):
                segs.append((a[0], a[1], b[0], b[1]))
                seg_ob.append(i)
        return cls(np.array(segs, dtype=float).reshape(-1, 4), np.array(seg_ob, dtype=int),
                   np.array(circ, dtype=float).reshape(-1, 3), np.array(circ_ob, dtype=int))

    def sample(self, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Points every ``spacing_m`` along every boundary: ((M, 2) points, (M,) obstacle)."""
        pts, idx = [], []
        for (x0, y0, x1, y1), ob in zip(self.segments, self.segment_obstacle):
            n = max(int(math.ceil(math.hypot(x1 - x0, y1 - y0) / spacing_m)), 1)
            s = np.arange(n) / n  # the end point is the next segment's start
            pts.append(np.column_stack([x0 + s * (x1 - x0), y0 + s * (y1 - y0)]))
            idx.append(np.full(n, ob))
        for (cx, cy, r), ob in zip(self.circles, self.circle_obstacle):
            n = max(int(math.ceil(2 * math.pi * r / spacing_m)), 3)
            a = 2 * math.pi * np.arange(n) / n
            pts.append(np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)]))
            idx.append(np.full(n, ob))
        if not pts:
            return np.empty((0, 2)), np.empty(0, dtype=int)
        return np.vstack(pts), np.concatenate(idx)


def cast_rays(origin_m: tuple[float, float], angles_rad: np.ndarray, max_range_m: float,
              boundaries: Boundaries) -> tuple[np.ndarray, np.ndarray]:
    """First hit of each ray from ``origin_m`` at ``angles_rad`` (shape (R,)).

    Returns (ranges (R,), inf where nothing is hit within ``max_range_m``; obstacle index (R,),
    -1 where nothing is hit). Segments: o + t d = p + u e with
    t = (w x e) / (d x e), u = (w x d) / (d x e), w = p - o, 0 <= u <= 1. Circles:
    |o + t d - c|^2 = r^2, t = -b -/+ sqrt(b^2 - |o - c|^2 + r^2), b = d . (o - c).
    """
    ox, oy = origin_m
    d = np.column_stack([np.cos(angles_rad), np.sin(angles_rad)])  # (R, 2)
    best = np.full(len(angles_rad), np.inf)
    best_ob = np.full(len(angles_rad), -1, dtype=int)
    segs, seg_ob = boundaries.segments, boundaries.segment_obstacle
    if len(segs):  # only the segments that come within range can be hit
        p, e = segs[:, :2], segs[:, 2:] - segs[:, :2]
        s = np.clip(np.einsum("ij,ij->i", np.array([ox, oy]) - p, e) /
                    np.maximum(np.einsum("ij,ij->i", e, e), 1e-18), 0.0, 1.0)
        gap = np.hypot(p[:, 0] + s * e[:, 0] - ox, p[:, 1] + s * e[:, 1] - oy)
        near = gap <= max_range_m
        segs, seg_ob = segs[near], seg_ob[near]
    if len(segs):
        p = segs[:, :2]
        e = segs[:, 2:] - p                                          # (S, 2)
        w = p - np.array([ox, oy])                                   # (S, 2)
        denom = d[:, :1] * e[:, 1] - d[:, 1:] * e[:, 0]              # (R, S)
        w_x_e = w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]                # (S,)
        w_x_d = w[:, 0] * d[:, 1:] - w[:, 1] * d[:, :1]              # (R, S)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # masked below
            t = w_x_e / denom
            u = w_x_d / denom
        ok = (np.abs(denom) > 1e-12) & (t >= 0) & (u >= 0) & (u <= 1)
        t = np.where(ok, t, np.inf)
        j = np.argmin(t, axis=1)
        tj = t[np.arange(len(t)), j]
        closer = tj < best
        best = np.where(closer, tj, best)
        best_ob = np.where(closer, seg_ob[j], best_ob)
    circles, circ_ob = boundaries.circles, boundaries.circle_obstacle
    if len(circles):  # likewise the circles
        near = np.hypot(circles[:, 0] - ox, circles[:, 1] - oy) - circles[:, 2] <= max_range_m
        circles, circ_ob = circles[near], circ_ob[near]
    if len(circles):
        oc = np.array([ox, oy]) - circles[:, :2]                     # (C, 2)
        b = d @ oc.T                                                 # (R, C)
        cc = np.einsum("ij,ij->i", oc, oc) - circles[:, 2] ** 2
        disc = b * b - cc
        root = np.sqrt(np.where(disc >= 0, disc, np.nan))
        t1, t2 = -b - root, -b + root
        t = np.where(t1 >= 0, t1, np.where(t2 >= 0, t2, np.inf))
        t = np.where(np.isnan(t), np.inf, t)
        j = np.argmin(t, axis=1)
        tj = t[np.arange(len(t)), j]
        closer = tj < best
        best = np.where(closer, tj, best)
        best_ob = np.where(closer, circ_ob[j], best_ob)
    miss = best > max_range_m
    return np.where(miss, np.inf, best), np.where(miss, -1, best_ob)


@dataclass(frozen=True)
class SensorReading:
    """The points one scan measured: (N, 2) in the local frame, and the true obstacle each point
    came from (simulation bookkeeping, never sent to the ground station)."""

    points_m: np.ndarray
    true_obstacle: np.ndarray


def sector_box(x_m: float, y_m: float, start_rad: float, end_rad: float, radius_m: float) -> Box:
    """Bounding box of the circular sector of ``radius_m`` about (x, y) from ``start_rad``
    counter-clockwise to ``end_rad`` (at most a full turn past it)."""
    xs, ys = [x_m, x_m + radius_m * math.cos(start_rad), x_m + radius_m * math.cos(end_rad)], \
        [y_m, y_m + radius_m * math.sin(start_rad), y_m + radius_m * math.sin(end_rad)]
    quarter = math.ceil(start_rad / (math.pi / 2))
    while quarter * (math.pi / 2) <= end_rad:  # the arc passes an axis direction: its extreme
        dx, dy = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[quarter % 4]
        xs.append(x_m + radius_m * dx)
        ys.append(y_m + radius_m * dy)
        quarter += 1
    return min(xs), min(ys), max(xs), max(ys)


def _nothing_seen() -> SensorReading:
    """The reading of a scan with nothing in range: no points (and so no noise drawn)."""
    return SensorReading(np.empty((0, 2)), np.empty(0, dtype=int))


@dataclass(frozen=True)
class RangeSensor:
    """The UGV's forward-looking ray sensor."""

    spec: SensorSpec
    ray_step_rad: float = DEFAULT_RAY_STEP_RAD
    boresight_rad: float = 0.0
    ray_offsets_rad: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = max(int(round(self.spec.fov_rad / self.ray_step_rad)), 0) + 1
        object.__setattr__(self, "ray_offsets_rad", self.boresight_rad + np.linspace(
            -self.spec.fov_rad / 2, self.spec.fov_rad / 2, n))

    def measure(self, x_m: float, y_m: float, yaw_rad: float, boundaries: Boundaries,
                rng: np.random.Generator) -> SensorReading:
        if not self._may_see(x_m, y_m, yaw_rad, boundaries):
            return _nothing_seen()  # most scans: no ray can hit anything
        angles = yaw_rad + self.ray_offsets_rad
        ranges, obstacle = cast_rays((x_m, y_m), angles, self.spec.range_m, boundaries)
        hit = np.isfinite(ranges)
        r, a = ranges[hit], angles[hit]
        true_pts = np.column_stack([x_m + r * np.cos(a), y_m + r * np.sin(a)])
        noisy = true_pts + rng.normal(0.0, self.spec.sigma_m, true_pts.shape)
        return SensorReading(noisy, obstacle[hit])

    def _may_see(self, x_m: float, y_m: float, yaw_rad: float, boundaries: Boundaries) -> bool:
        """Some boundary may lie within the rays' reach: in range, and (for less than a full
        circle of rays) in the bounding box of their sector."""
        if not boundaries.near(x_m, y_m, self.spec.range_m):
            return False
        first, last = self.ray_offsets_rad[0], self.ray_offsets_rad[-1]
        if last - first >= 2.0 * math.pi:
            return True
        box = sector_box(x_m, y_m, yaw_rad + first, yaw_rad + last, self.spec.range_m)
        return boundaries.may_reach_box(box)


@dataclass(frozen=True)
class FootprintSensor:
    """The UAV's downward-looking sensor: boundary samples inside its footprint circle."""

    spec: SensorSpec
    boundaries: Boundaries
    spacing_m: float = DEFAULT_SAMPLE_SPACING_M
    _samples: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)
    #: (obstacle, start, stop): the runs of _samples that belong to one obstacle, in order
    _runs: tuple[tuple[int, int, int], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pts, obstacle = self.boundaries.sample(self.spacing_m)
        object.__setattr__(self, "_samples", (pts, obstacle))
        cuts = [0] + [i for i in range(1, len(obstacle)) if obstacle[i] != obstacle[i - 1]] \
            + [len(obstacle)]
        object.__setattr__(self, "_runs", tuple((int(obstacle[a]), a, b)  # none if no samples
                                                for a, b in zip(cuts, cuts[1:]) if b > a))

    def measure(self, x_m: float, y_m: float, yaw_rad: float,
                rng: np.random.Generator) -> SensorReading:
        near = self.boundaries.near(x_m, y_m, self.spec.range_m)
        if not near:
            return _nothing_seen()
        pts, obstacle = self._candidates(near)
        d = pts - np.array([x_m, y_m])
        inside = np.einsum("ij,ij->i", d, d) <= self.spec.range_m ** 2
        true_pts = pts[inside]
        noisy = true_pts + rng.normal(0.0, self.spec.sigma_m, true_pts.shape)
        return SensorReading(noisy, obstacle[inside])

    def _candidates(self, near: set[int]) -> tuple[np.ndarray, np.ndarray]:
        """The samples of the ``near`` obstacles, in their order in _samples (so a scan lists
        the points it sees in the same order as if every sample had been tested)."""
        pts, obstacle = self._samples
        runs = [(a, b) for ob, a, b in self._runs if ob in near]
        if len(runs) == len(self._runs):
            return pts, obstacle
        if len(runs) == 1:
            (a, b), = runs
            return pts[a:b], obstacle[a:b]
        return (np.concatenate([pts[a:b] for a, b in runs]),
                np.concatenate([obstacle[a:b] for a, b in runs]))


@dataclass(frozen=True, eq=False)
class Scan:
    """One sensor scan as shared on the bus (DESIGN section 5).

    ``pose`` is the sensor's (x_m, y_m, z_m, yaw_rad) in the local frame when it measured;
    ``points_m`` is (N, 2); ``seq`` increases by one per scan of a vehicle. ``view`` is the
    (range_m, fov_rad) of a sensor that sees along rays, each returning its first hit (the
    UGV's): what it did not hit in that sector it saw free (:func:`seen_free`); None for a
    sensor whose points say nothing of where it did not measure.
    """

    vehicle: str
    sensor: str
    seq: int
    stamp_s: float
    pose: tuple[float, float, float, float]
    sigma_m: float
    points_m: np.ndarray
    view: tuple[float, float] | None = None

    def same_as(self, other: "Scan") -> bool:
        return (self.vehicle, self.sensor, self.seq, self.stamp_s, self.pose, self.sigma_m,
                self.view) == (other.vehicle, other.sensor, other.seq, other.stamp_s,
                               other.pose, other.sigma_m, other.view) \
            and np.array_equal(self.points_m, other.points_m)


def seen_free(scan: Scan, cell_m: float, k_sigma: float = 3.0, k_side: float = 2.0
              ) -> np.ndarray:
    """The grid cells (i, j) of side ``cell_m`` (cell (i, j) spans [i, i + 1) x [j, j + 1)
    cells) that a ray sensor's scan saw free, (K, 2) int64; empty for a scan without a view.

    A cell is seen free when all of it lies in the sector (``view``'s width about the pose's
    yaw), at least ``pad`` = k sigma + half the cell's diagonal short of the range, and
    no measured point lies within ``side`` = ``k_side`` sigma + half the diagonal of the sight
    line from the sensor to its centre, short of ``pad`` beyond it: each ray returns its first
    hit only, so nothing was in its way before that, and a cell near a hit (or behind one) is
    not counted."""
    if scan.view is None:
        return np.empty((0, 2), dtype=np.int64)
    range_m, fov_rad = scan.view
    x, y, _, yaw = (float(v) for v in scan.pose)
    pad = k_sigma * float(scan.sigma_m) + cell_m * math.sqrt(0.5)
    reach = range_m - pad
    if reach <= pad:
        return np.empty((0, 2), dtype=np.int64)
    half = fov_rad / 2.0
    rim = yaw + np.linspace(-half, half, 9)
    xs, ys = np.r_[x, x + reach * np.cos(rim)], np.r_[y, y + reach * np.sin(rim)]
    i = np.arange(math.floor(xs.min() / cell_m), math.floor(xs.max() / cell_m) + 1)
    j = np.arange(math.floor(ys.min() / cell_m), math.floor(ys.max() / cell_m) + 1)
    ii, jj = (a.ravel() for a in np.meshgrid(i, j, indexing="ij"))
    cx, cy = (ii + 0.5) * cell_m - x, (jj + 0.5) * cell_m - y
    d = np.hypot(cx, cy)
    off = np.abs(np.angle(np.exp(1j * (np.arctan2(cy, cx) - yaw))))
    # all of the cell in the sector: within reach, and its half diagonal inside the edges
    corner = cell_m * math.sqrt(0.5)
    inside = (d > pad) & (d < reach) & \
        (off + np.arcsin(np.minimum(corner / np.maximum(d, corner), 1.0)) < half)
    ii, jj, cx, cy, d = ii[inside], jj[inside], cx[inside], cy[inside], d[inside]
    pts = np.asarray(scan.points_m, dtype=float).reshape(-1, 2) - (x, y)
    if len(pts) and len(ii):
        side = k_side * float(scan.sigma_m) + cell_m * math.sqrt(0.5)
        # each point's place along each sight line (sensor -> cell centre, m from the sensor)
        # and its distance across it, (K, P)
        along = (cx[:, None] * pts[None, :, 0] + cy[:, None] * pts[None, :, 1]) / d[:, None]
        across = np.abs(cx[:, None] * pts[None, :, 1] - cy[:, None] * pts[None, :, 0]) \
            / d[:, None]
        blocked = (across < side) & (along < d[:, None] + pad) & (along > 0.0)
        clear = ~blocked.any(axis=1)
        ii, jj = ii[clear], jj[clear]
    return np.column_stack([ii, jj]).astype(np.int64)


FORWARD_RANGE = "forward_range"
DOWNWARD_FOOTPRINT = "downward_footprint"
