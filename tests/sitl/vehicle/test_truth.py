"""The truth a mission is measured by: the clearance from the true obstacles, however little of
it is measured, is exactly the nearest of the obstacles' distances."""

from __future__ import annotations

import math

import numpy as np

from vehicles.geometry import ObstacleField
from vehicles.scenario import CircleObstacle, RectangleObstacle


def test_clearance_is_the_nearest_obstacle_distance_bit_for_bit(paper):
    field = ObstacleField(paper.obstacles)
    rng = np.random.default_rng(3)
    w, h = paper.world.size_m
    points = np.vstack([rng.uniform(-1.0, max(w, h) + 1.0, (3000, 2)),
                        [ob.center_m for ob in paper.obstacles if hasattr(ob, "center_m")]])
    for x, y in points.tolist():
        nearest = float(field.distances_m(x, y).min())
        assert field.clearance_m(x, y) == nearest
        within = float(rng.uniform(0.0, 3.0))
        assert field.clearance_m(x, y, within_m=within) == (nearest if nearest < within
                                                             else math.inf)
        # right at the limit: exact just above it, inf at it
        assert field.clearance_m(x, y, within_m=math.nextafter(nearest, math.inf)) == nearest
        assert field.clearance_m(x, y, within_m=nearest) == math.inf


def test_clearance_where_box_and_polygon_distances_coincide():
    # an axis-aligned rectangle: the distance to its box is the distance to it
    field = ObstacleField((RectangleObstacle((2.0, 2.0), (2.0, 1.0), 0.0),
                           RectangleObstacle((6.0, 2.0), (2.0, 1.0), 0.0),
                           CircleObstacle((4.0, 6.0), 1.0)))
    for x, y in [(4.0, 2.0), (4.0, 4.25), (2.0, 3.5), (4.0, 2.5), (4.0, 6.0), (7.0, 2.0)]:
        assert field.clearance_m(x, y) == float(field.distances_m(x, y).min())
    assert ObstacleField(()).clearance_m(1.0, 1.0, within_m=2.0) == math.inf


def test_a_running_minimum_of_bounded_clearances_is_the_minimum_of_clearances(paper):
    field = ObstacleField(paper.obstacles)
    rng = np.random.default_rng(4)
    track = np.cumsum(rng.normal(0.0, 0.3, (400, 2)), axis=0) % 10.0
    radius = 0.15
    want = math.inf
    least = math.inf
    for x, y in track.tolist():
        want = min(want, field.clearance_m(x, y) - radius)
        least = min(least, field.clearance_m(x, y, within_m=least))
    assert least - radius == want
