"""Vehicle geometry A_i, sensor field of view S_i and obstacle geometry (paper Section III-A).

A_i is a disk of the vehicle's radius centred on its position; S_i is a circular sector of the
sensor's range and angular width about a boresight fixed in the body frame (a full disk for a
360-degree downward sensor). Obstacles are shapely polygons, circles kept analytic where exact
distances matter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry

from vehicles.frames import wrap_pi
from vehicles.scenario import CircleObstacle, Obstacle, SensorSpec

_FULL_CIRCLE_RAD = 2.0 * math.pi - 1e-9
#: Slack on the cheap tests (bounding boxes, lower bounds of distances) that stand in for exact
#: distances and intersections: both are exact but for rounding, which is far smaller.
ROUNDING_SLACK_M = 1e-9


def box_gap(box: tuple[float, float, float, float], x_m: float, y_m: float
            ) -> tuple[float, float]:
    """How far (x, y) lies outside ``box`` (min_x, min_y, max_x, max_y) along x and along y
    (0 inside its span); hypot of the two is the distance to the box, which bounds from below
    the distance to anything inside it."""
    min_x, min_y, max_x, max_y = box
    return max(min_x - x_m, 0.0, x_m - max_x), max(min_y - y_m, 0.0, y_m - max_y)


def disk_entry_time(a_xy: tuple[float, float], t_a_s: float, b_xy: tuple[float, float],
                    t_b_s: float, centre_xy: tuple[float, float], radius_m: float) -> float:
    """When a point moving straight and evenly from ``a_xy`` (at ``t_a_s``) to ``b_xy`` (at
    ``t_b_s``, inside the disk) first enters the disk of ``radius_m`` about ``centre_xy``: the
    smaller root s in [0, 1] of |a + s (b - a) - c|^2 = r^2, at t_a + s (t_b - t_a) (``t_a_s``
    when a is inside already). How the time a position sample first falls inside a goal's
    tolerance is refined to the crossing between the last two samples."""
    fx, fy = a_xy[0] - centre_xy[0], a_xy[1] - centre_xy[1]
    dx, dy = b_xy[0] - a_xy[0], b_xy[1] - a_xy[1]
    # A s^2 + B s + C = 0, A = |d|^2, B = 2 f.d, C = |f|^2 - r^2
    a, b, c = dx * dx + dy * dy, 2.0 * (fx * dx + fy * dy), fx * fx + fy * fy - radius_m ** 2
    if c <= 0.0:
        return t_a_s
    if a <= 0.0:
        return t_b_s
    s = (-b - math.sqrt(max(b * b - 4.0 * a * c, 0.0))) / (2.0 * a)
    return t_a_s + min(max(s, 0.0), 1.0) * (t_b_s - t_a_s)


@dataclass(frozen=True)
class DiskGeometry:
    """Vehicle geometry A_i: a disk of ``radius_m`` about the vehicle's position."""

    radius_m: float

    def footprint(self, x_m: float, y_m: float) -> Polygon:
        return Point(x_m, y_m).buffer(self.radius_m, quad_segs=16)

    def intersects(self, x_m: float, y_m: float, shape: BaseGeometry) -> bool:
        """A(q) intersects ``shape``: its distance from the centre is below the radius."""
        return shape.distance(Point(x_m, y_m)) < self.radius_m


@dataclass(frozen=True)
class FieldOfView:
    """Sensor field of view S_i: a sector of ``range_m`` and width ``fov_rad`` about a boresight.

    ``boresight_rad`` is measured from the body x axis (0: straight ahead).
    """

    range_m: float
    fov_rad: float
    boresight_rad: float = 0.0

    @classmethod
    def from_sensor(cls, sensor: SensorSpec, boresight_rad: float = 0.0) -> "FieldOfView":
        return cls(sensor.range_m, sensor.fov_rad, boresight_rad)

    @property
    def is_full_circle(self) -> bool:
        return self.fov_rad >= _FULL_CIRCLE_RAD

    def polygon(self, x_m: float, y_m: float, yaw_rad: float, segments: int = 32) -> Polygon:
        """S(q) as a polygon for the pose (x, y, yaw)."""
        if self.is_full_circle:
            return Point(x_m, y_m).buffer(self.range_m, quad_segs=max(segments // 4, 4))
        centre = yaw_rad + self.boresight_rad
        angles = np.linspace(centre - self.fov_rad / 2, centre + self.fov_rad / 2, segments + 1)
        arc = np.column_stack([x_m + self.range_m * np.cos(angles),
                               y_m + self.range_m * np.sin(angles)])
        return Polygon(np.vstack([[x_m, y_m], arc]))

    def contains(self, x_m: float, y_m: float, yaw_rad: float, points_m: np.ndarray) -> np.ndarray:
        """Which of ``points_m`` (shape (N, 2)) lie in S(q); returns a bool array (N,)."""
        pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
        d = pts - np.array([x_m, y_m])
        in_range = np.einsum("ij,ij->i", d, d) <= self.range_m ** 2
        if self.is_full_circle:
            return in_range
        bearing = np.arctan2(d[:, 1], d[:, 0]) - (yaw_rad + self.boresight_rad)
        off = np.abs((bearing + np.pi) % (2 * np.pi) - np.pi)
        return in_range & (off <= self.fov_rad / 2 + 1e-12)

    def intersects(self, x_m: float, y_m: float, yaw_rad: float, shape: BaseGeometry) -> bool:
        """S(q) intersects ``shape`` (an obstacle or a target geometry)."""
        return self.polygon(x_m, y_m, yaw_rad).intersects(shape)

    def intersects_disks(self, x_m: float, y_m: float, yaw_rad: float, centres_m: np.ndarray,
                         radii_m: np.ndarray) -> np.ndarray:
        """Which disks (centres (T, 2), radii (T,)) the exact sector S(q) intersects (touching
        counts); returns a bool array (T,). The S_i cap T_l != empty test of paper (10).

        With d the centre's offset from the apex and phi its angle off the boresight: a centre
        within the sector's wedge (|phi| <= fov / 2) is |d| - range from the sector (0 inside),
        one outside it is nearest to one of the two straight edges, the segments from the apex
        to range * u(boresight +/- fov / 2). A full circle is a disk: |d| <= range + r.
        """
        c = np.asarray(centres_m, dtype=float).reshape(-1, 2)
        r = np.broadcast_to(np.asarray(radii_m, dtype=float), (len(c),))
        d = c - np.array([x_m, y_m])
        dist = np.hypot(d[:, 0], d[:, 1])
        near = dist <= self.range_m + r
        if self.is_full_circle:
            return near
        half = self.fov_rad / 2.0
        axis = yaw_rad + self.boresight_rad
        off = np.abs(np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - axis))))
        in_wedge = off <= half
        edge_gap = np.full(len(c), np.inf)
        for edge in (axis - half, axis + half):
            u = np.array([math.cos(edge), math.sin(edge)])
            # nearest point of the edge segment: t u, t = clamp(d . u, 0, range)
            t = np.clip(d @ u, 0.0, self.range_m)
            edge_gap = np.minimum(edge_gap, np.hypot(d[:, 0] - t * u[0], d[:, 1] - t * u[1]))
        # (10): S_i cap T_l != empty <=> |d| <= range + r and (|phi| <= fov / 2 or edge gap <= r)
        return near & (in_wedge | (edge_gap <= r))

    def bearing_in_view(self, yaw_rad: float, bearing_rad: float) -> bool:
        return abs(wrap_pi(bearing_rad - yaw_rad - self.boresight_rad)) <= self.fov_rad / 2


@dataclass(frozen=True)
class ObstacleField:
    """The true static obstacles, for collision and clearance queries.

    Polygons and rectangles are exact shapely polygons; circles are exact (centre, radius).
    """

    obstacles: tuple[Obstacle, ...]
    _polygons: tuple[BaseGeometry, ...] = field(init=False, repr=False, compare=False)
    _poly_index: tuple[int, ...] = field(init=False, repr=False, compare=False)
    _circles: np.ndarray = field(init=False, repr=False, compare=False)
    _circle_index: tuple[int, ...] = field(init=False, repr=False, compare=False)
    _circle_list: tuple[tuple[float, float, float], ...] = field(init=False, repr=False,
                                                                 compare=False)
    _bounds: tuple[tuple[float, float, float, float], ...] = field(init=False, repr=False,
                                                                   compare=False)

    def __post_init__(self) -> None:
        polys, pidx, circles, cidx = [], [], [], []
        for i, ob in enumerate(self.obstacles):
            if isinstance(ob, CircleObstacle):
                circles.append((ob.center_m[0], ob.center_m[1], ob.radius_m))
                cidx.append(i)
            else:
                poly = ob.polygon()
                shapely.prepare(poly)
                polys.append(poly)
                pidx.append(i)
        object.__setattr__(self, "_polygons", tuple(polys))
        object.__setattr__(self, "_poly_index", tuple(pidx))
        object.__setattr__(self, "_circles", np.array(circles, dtype=float).reshape(-1, 3))
        object.__setattr__(self, "_circle_index", tuple(cidx))
        object.__setattr__(self, "_circle_list", tuple(circles))
        object.__setattr__(self, "_bounds", tuple(p.bounds for p in polys))

    def distances_m(self, x_m: float, y_m: float) -> np.ndarray:
        """Distance from (x, y) to each obstacle, 0 inside; shape (n_obstacles,)."""
        out = np.empty(len(self.obstacles))
        if self._polygons:
            out[list(self._poly_index)] = shapely.distance(np.array(self._polygons, dtype=object),
                                                           Point(x_m, y_m))
        if len(self._circles):
            c = self._circles
            d = np.hypot(c[:, 0] - x_m, c[:, 1] - y_m) - c[:, 2]
            out[list(self._circle_index)] = np.maximum(d, 0.0)
        return out

    def clearance_m(self, x_m: float, y_m: float, within_m: float = math.inf) -> float:
        """Distance from (x, y) to the nearest obstacle (inf with no obstacles): the minimum of
        :meth:`distances_m`.

        With ``within_m`` finite the distance is exact where it is below ``within_m`` and
        reported as inf elsewhere (a running minimum needs no more). An obstacle is measured
        only when a cheap lower bound of its distance (its bounding box's, for a polygon) is
        below both ``within_m`` and the nearest distance measured so far.
        """
        best = within_m
        for cx, cy, r in self._circle_list:
            if math.hypot(cx - x_m, cy - y_m) - r >= best + ROUNDING_SLACK_M:
                continue
            # np.hypot, as distances_m measures it: math.hypot can differ in the last bit
            best = min(best, max(float(np.hypot(cx - x_m, cy - y_m)) - r, 0.0))
        point = None
        for box, poly in zip(self._bounds, self._polygons):
            dx, dy = box_gap(box, x_m, y_m)
            if math.hypot(dx, dy) >= best + ROUNDING_SLACK_M:
                continue
            if point is None:
                point = Point(x_m, y_m)
            best = min(best, poly.distance(point))
        return best if best < within_m else math.inf

    def clearance_bound_m(self, x_m: float, y_m: float) -> float:
        """A lower bound of :meth:`clearance_m`, without shapely: the distance to each polygon's
        bounding box (never more than to the polygon) and the exact distance to each circle."""
        best = math.inf
        for box in self._bounds:
            best = min(best, math.hypot(*box_gap(box, x_m, y_m)))
        for cx, cy, r in self._circle_list:
            best = min(best, math.hypot(cx - x_m, cy - y_m) - r)
        return max(best, 0.0)

    def boundary_distances_m(self, points_m: np.ndarray) -> np.ndarray:
        """Distance of each point (N, 2) to the nearest true obstacle boundary (inside or
        outside); shape (N,). Inf with no obstacles."""
        pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
        best = np.full(len(pts), np.inf)
        if self._polygons:
            geoms = shapely.points(pts)
            for poly in self._polygons:
                best = np.minimum(best, shapely.distance(poly.exterior, geoms))
        for cx, cy, r in self._circle_list:
            best = np.minimum(best, np.abs(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - r))
        return best

    def boundary_coordinates_m(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each point (N, 2): the index of the obstacle whose boundary is nearest and the
        arc length along that boundary (from its first vertex, or from angle 0 of a circle,
        counter-clockwise for circles) of the nearest boundary point; shapes (N,), (N,)."""
        pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
        best = np.full(len(pts), np.inf)
        index = np.full(len(pts), -1, dtype=np.int64)
        arc = np.zeros(len(pts))
        if self._polygons:
            geoms = shapely.points(pts)
            for i, poly in zip(self._poly_index, self._polygons):
                d = shapely.distance(poly.exterior, geoms)
                nearer = d < best
                best[nearer], index[nearer] = d[nearer], i
                arc[nearer] = shapely.line_locate_point(poly.exterior, geoms[nearer])
        for i, (cx, cy, r) in zip(self._circle_index, self._circle_list):
            d = np.abs(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - r)
            nearer = d < best
            best[nearer], index[nearer] = d[nearer], i
            angle = np.arctan2(pts[nearer, 1] - cy, pts[nearer, 0] - cx) % (2.0 * math.pi)
            arc[nearer] = r * angle
        return index, arc

    def colliding(self, x_m: float, y_m: float, radius_m: float) -> tuple[int, ...]:
        """Indices of the obstacles a disk of ``radius_m`` at (x, y) intersects.

        A polygon is measured exactly only when its bounding box is nearer than the radius
        (the distance to a box bounds the distance to what it contains from below).
        """
        hits = []
        point = None
        for i, box, poly in zip(self._poly_index, self._bounds, self._polygons):
            dx, dy = box_gap(box, x_m, y_m)
            if dx * dx + dy * dy >= radius_m * radius_m:
                continue
            point = point or Point(x_m, y_m)
            if poly.distance(point) < radius_m:
                hits.append(i)
        for i, (cx, cy, r) in zip(self._circle_index, self._circle_list):
            if math.hypot(cx - x_m, cy - y_m) - r < radius_m:
                hits.append(i)
        return tuple(sorted(hits))


def path_length_m(xy_m) -> float:
    """The length of a track (N, 2) of positions in time order: sum |p_k+1 - p_k|."""
    xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
    return float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0
