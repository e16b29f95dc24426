"""Vehicle geometry A_i, field of view S_i and true-obstacle distances."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from shapely.geometry import Point, box

from vehicles.geometry import DiskGeometry, FieldOfView, ObstacleField
from vehicles.scenario import CircleObstacle, PolygonObstacle, RectangleObstacle


def test_disk_intersection():
    disk = DiskGeometry(0.15)
    square = box(1.0, 0.0, 2.0, 1.0)
    assert disk.intersects(0.9, 0.5, square)
    assert not disk.intersects(0.8, 0.5, square)
    assert disk.footprint(0.0, 0.0).area == pytest.approx(math.pi * 0.15 ** 2, rel=0.01)


def test_sector_contains_by_range_and_angle():
    fov = FieldOfView(0.75, math.radians(45.0))
    pts = np.array([[0.5, 0.0], [0.8, 0.0], [0.5, 0.5 * math.tan(math.radians(22.0))],
                    [0.5, 0.5 * math.tan(math.radians(23.0))], [-0.5, 0.0]])
    assert fov.contains(0.0, 0.0, 0.0, pts).tolist() == [True, False, True, False, False]
    # rotated to face north
    assert fov.contains(0.0, 0.0, math.pi / 2, np.array([[0.0, 0.5]])).tolist() == [True]


def test_full_circle_and_polygon_intersection():
    fov = FieldOfView(1.5, 2 * math.pi)
    assert fov.is_full_circle
    assert fov.contains(1.0, 1.0, 0.3, np.array([[1.0, -0.4], [1.0, -0.6]])).tolist() == \
        [True, False]
    ugv = FieldOfView(0.75, math.radians(45.0))
    target = Point(0.0, 0.6).buffer(0.05)
    assert not ugv.intersects(0.0, 0.0, 0.0, target)
    assert ugv.intersects(0.0, 0.0, math.pi / 2, target)


def test_obstacle_field_distances():
    field = ObstacleField((RectangleObstacle((2.0, 2.0), (2.0, 1.0), 0.0),
                           CircleObstacle((6.0, 6.0), 1.0),
                           PolygonObstacle(((0.0, 8.0), (1.0, 8.0), (0.5, 9.0)))))
    d = field.distances_m(2.0, 3.5)
    assert d[0] == pytest.approx(1.0)
    assert d[1] == pytest.approx(math.hypot(4.0, 2.5) - 1.0)
    assert field.distances_m(6.0, 6.5)[1] == 0.0
    assert field.clearance_m(4.0, 2.0) == pytest.approx(1.0)
    assert field.colliding(3.1, 2.0, 0.15) == (0,)
    assert field.colliding(3.2, 2.0, 0.15) == ()
    assert ObstacleField(()).clearance_m(0.0, 0.0) == math.inf


def test_rotated_rectangle_corners():
    rect = RectangleObstacle((0.0, 0.0), (2.0, 1.0), math.radians(90.0)).polygon()
    minx, miny, maxx, maxy = rect.bounds
    assert (minx, miny, maxx, maxy) == pytest.approx((-0.5, -1.0, 0.5, 1.0))


def test_boundary_coordinates_name_the_nearest_boundary_and_the_arc_along_it():
    field = ObstacleField((RectangleObstacle((2.0, 2.0), (2.0, 1.0), 0.0),
                           CircleObstacle((6.0, 6.0), 1.0)))
    pts = np.array([[1.5, 1.4], [2.5, 1.45], [2.0, 1.6], [7.3, 6.0], [6.0, 7.2], [5.0, 4.8]])
    index, arc = field.boundary_coordinates_m(pts)
    assert index.tolist() == [0, 0, 0, 1, 1, 1]
    # the first two lie off the bottom face (y = 1.5), 1 m apart along it; the third, inside,
    # is nearest the same face
    assert abs(arc[1] - arc[0]) == pytest.approx(1.0)
    assert abs(arc[2] - arc[0]) == pytest.approx(0.5)
    assert arc[3] == pytest.approx(0.0)
    assert arc[4] == pytest.approx(math.pi / 2)
    assert arc[5] == pytest.approx(1.0 * (math.atan2(-1.2, -1.0) % (2 * math.pi)))
    assert np.allclose(field.boundary_distances_m(pts),
                       [0.1, 0.05, 0.1, 0.3, 0.2, math.hypot(1.0, 1.2) - 1.0])


@given(st.floats(-2.0, 12.0), st.floats(-2.0, 12.0))
def test_clearance_bound_never_exceeds_the_clearance(paper, x, y):
    field = ObstacleField(paper.obstacles)
    bound = field.clearance_bound_m(x, y)
    assert 0.0 <= bound <= field.clearance_m(x, y) + 1e-12


def test_disk_entry_time_is_where_a_straight_track_crosses_into_the_disk():
    from vehicles.geometry import disk_entry_time

    # from 1 m left of a unit disk's edge to its centre in 2 s: in at half the way, t = 1 s
    assert disk_entry_time((-2.0, 0.0), 0.0, (0.0, 0.0), 2.0, (0.0, 0.0), 1.0) == \
        pytest.approx(1.0)
    # a chord: y = 0.6 enters x^2 + 0.36 = 1 at x = -0.8
    assert disk_entry_time((-1.8, 0.6), 10.0, (0.2, 0.6), 12.0, (0.0, 0.0), 1.0) == \
        pytest.approx(11.0)
    assert disk_entry_time((0.1, 0.0), 3.0, (0.2, 0.0), 4.0, (0.0, 0.0), 1.0) == 3.0  # inside
    assert disk_entry_time((0.0, 0.0), 3.0, (0.0, 0.0), 4.0, (5.0, 0.0), 1.0) == 4.0  # still
