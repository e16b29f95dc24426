"""The sensor models: ray casting against each obstacle type, occlusion, footprint sampling,
noise statistics and determinism."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vehicles.scenario import CircleObstacle, PolygonObstacle, RectangleObstacle, SensorSpec
from vehicles.sensors import (Boundaries, FootprintSensor, RangeSensor, SensorReading,
                              cast_rays, sector_box)

UGV = SensorSpec(range_m=0.75, fov_rad=math.radians(45.0), sigma_m=0.05, rate_hz=5.0)
UAV = SensorSpec(range_m=1.5, fov_rad=2 * math.pi, sigma_m=0.15, rate_hz=5.0)


def ranges(obstacles, origin, angles_deg, max_range=10.0):
    b = Boundaries.from_obstacles(tuple(obstacles))
    r, ob = cast_rays(origin, np.radians(np.asarray(angles_deg, dtype=float)), max_range, b)
    return r, ob


def test_rectangle_distances():
    rect = RectangleObstacle((2.0, 0.0), (1.0, 1.0), 0.0)
    r, ob = ranges([rect], (0.0, 0.0), [0.0, 10.0, 90.0])
    assert r[0] == pytest.approx(1.5)
    assert r[1] == pytest.approx(1.5 / math.cos(math.radians(10.0)))
    assert math.isinf(r[2]) and ob.tolist() == [0, 0, -1]
    rotated = RectangleObstacle((2.0, 0.0), (1.0, 1.0), math.radians(45.0))
    r, _ = ranges([rotated], (0.0, 0.0), [0.0])
    assert r[0] == pytest.approx(2.0 - math.sqrt(0.5))  # a corner points at the origin


def test_circle_distances_and_tangent_miss():
    circle = CircleObstacle((3.0, 0.0), 1.0)
    r, ob = ranges([circle], (0.0, 0.0), [0.0, math.degrees(math.asin(1 / 3)) + 0.5, 5.0])
    assert r[0] == pytest.approx(2.0)
    assert math.isinf(r[1]) and ob[1] == -1
    d = 3 * math.cos(math.radians(5.0)) - math.sqrt(1 - (3 * math.sin(math.radians(5.0))) ** 2)
    assert r[2] == pytest.approx(d)


def test_polygon_cup_from_inside(paper):
    cup = paper.obstacles[2]  # the C-shape, open to the west
    r, ob = ranges([cup], (5.0, 4.5), [0.0, 90.0, 180.0, -90.0])
    assert r[0] == pytest.approx(0.8)          # inner wall at x = 5.8
    assert r[1] == pytest.approx(1.1)          # top arm's inner edge at y = 5.6
    assert math.isinf(r[2])                    # out through the open side
    assert r[3] == pytest.approx(1.1)          # bottom arm's inner edge at y = 3.4
    assert set(ob[np.isfinite(r)]) == {0}


def test_occlusion_by_a_nearer_obstacle():
    near = CircleObstacle((2.0, 0.0), 0.5)
    far = RectangleObstacle((4.0, 0.0), (1.0, 3.0), 0.0)
    r, ob = ranges([far, near], (0.0, 0.0), [0.0, 20.0])
    assert r[0] == pytest.approx(1.5) and ob[0] == 1
    assert r[1] == pytest.approx(3.5 / math.cos(math.radians(20.0))) and ob[1] == 0


def test_range_limit():
    r, ob = ranges([RectangleObstacle((2.0, 0.0), (1.0, 1.0), 0.0)], (0.0, 0.0), [0.0], 1.0)
    assert math.isinf(r[0]) and ob[0] == -1


def test_range_sensor_rays_and_noise():
    sensor = RangeSensor(UGV)
    assert len(sensor.ray_offsets_rad) == 46
    wall = Boundaries.from_obstacles((RectangleObstacle((1.0, 0.0), (0.2, 4.0), 0.0),))
    exact = RangeSensor(replace(UGV, sigma_m=0.0)).measure(0.5, 0.0, 0.0, wall,
                                                           np.random.default_rng(0))
    assert len(exact.points_m) > 0 and np.allclose(exact.points_m[:, 0], 0.9)
    rng = np.random.default_rng(42)
    err = np.vstack([sensor.measure(0.5, 0.0, 0.0, wall, rng).points_m - exact.points_m
                     for _ in range(400)])
    assert np.abs(err.mean(axis=0)).max() < 0.004
    assert np.cov(err.T) == pytest.approx(np.eye(2) * 0.05 ** 2, abs=2.5e-4)


def test_footprint_sensor_samples_inside_the_circle(paper):
    b = Boundaries.from_obstacles(paper.obstacles)
    exact = FootprintSensor(replace(UAV, sigma_m=0.0), b)
    reading = exact.measure(2.6, 1.2, 0.0, np.random.default_rng(0))
    # rectangle 0 (1.0 x 0.6) lies wholly inside: its perimeter at 5 cm spacing
    assert (reading.true_obstacle == 0).sum() == pytest.approx(2 * (1.0 + 0.6) / 0.05, abs=2)
    assert np.all(np.hypot(*(reading.points_m - [2.6, 1.2]).T) <= 1.5)
    noisy = FootprintSensor(UAV, b)
    rng = np.random.default_rng(7)
    err = np.vstack([noisy.measure(2.6, 1.2, 0.0, rng).points_m - reading.points_m
                     for _ in range(100)])
    assert np.abs(err.mean(axis=0)).max() < 0.01
    assert np.cov(err.T) == pytest.approx(np.eye(2) * 0.15 ** 2, abs=1.5e-3)


def test_scans_are_deterministic_for_a_seed(paper):
    b = Boundaries.from_obstacles(paper.obstacles)
    a = RangeSensor(UGV).measure(2.0, 0.5, 0.9, b, np.random.default_rng(3)).points_m
    c = RangeSensor(UGV).measure(2.0, 0.5, 0.9, b, np.random.default_rng(3)).points_m
    d = RangeSensor(UGV).measure(2.0, 0.5, 0.9, b, np.random.default_rng(4)).points_m
    assert len(a) > 0 and np.array_equal(a, c) and not np.array_equal(a, d)


def test_polygon_boundary_sampling_spacing():
    tri = PolygonObstacle(((0.0, 0.0), (1.0, 0.0), (0.0, 1.0)))
    pts, ob = Boundaries.from_obstacles((tri,)).sample(0.05)
    perimeter = 2 + math.sqrt(2)
    assert len(pts) == pytest.approx(perimeter / 0.05, abs=3) and set(ob) == {0}


def _every_ray(sensor: RangeSensor, x, y, yaw, b, rng) -> SensorReading:
    """RangeSensor.measure without its shortcuts: every ray cast."""
    angles = yaw + sensor.ray_offsets_rad
    ranges, obstacle = cast_rays((x, y), angles, sensor.spec.range_m, b)
    hit = np.isfinite(ranges)
    r, a = ranges[hit], angles[hit]
    pts = np.column_stack([x + r * np.cos(a), y + r * np.sin(a)])
    return SensorReading(pts + rng.normal(0.0, sensor.spec.sigma_m, pts.shape), obstacle[hit])


def _every_sample(sensor: FootprintSensor, x, y, rng) -> SensorReading:
    """FootprintSensor.measure without its shortcuts: every boundary sample tested."""
    pts, obstacle = sensor._samples
    d = pts - np.array([x, y])
    inside = np.einsum("ij,ij->i", d, d) <= sensor.spec.range_m ** 2
    seen = pts[inside]
    return SensorReading(seen + rng.normal(0.0, sensor.spec.sigma_m, seen.shape),
                         obstacle[inside])


def _identical(a: SensorReading, b: SensorReading) -> bool:
    return all(p.dtype == q.dtype and p.shape == q.shape and p.tobytes() == q.tobytes()
               for p, q in ((a.points_m, b.points_m), (a.true_obstacle, b.true_obstacle)))


poses = st.tuples(st.floats(-1.0, 11.0), st.floats(-1.0, 11.0), st.floats(-math.pi, math.pi))


@settings(max_examples=300, deadline=None)
@given(pose=poses, fov_deg=st.sampled_from([45.0, 200.0, 360.0]), seed=st.integers(0, 99))
def test_range_scans_are_those_of_every_ray(paper, pose, fov_deg, seed):
    b = Boundaries.from_obstacles(paper.obstacles)
    sensor = RangeSensor(replace(UGV, fov_rad=math.radians(fov_deg)))
    x, y, yaw = pose
    rng, ref = np.random.default_rng(seed), np.random.default_rng(seed)
    assert _identical(sensor.measure(x, y, yaw, b, rng), _every_ray(sensor, x, y, yaw, b, ref))
    assert rng.bit_generator.state == ref.bit_generator.state


@settings(max_examples=300, deadline=None)
@given(pose=poses, range_m=st.sampled_from([0.4, 1.5, 4.0]), seed=st.integers(0, 99))
def test_footprint_scans_are_those_of_every_sample(paper, pose, range_m, seed):
    sensor = FootprintSensor(replace(UAV, range_m=range_m),
                             Boundaries.from_obstacles(paper.obstacles))
    x, y, yaw = pose
    rng, ref = np.random.default_rng(seed), np.random.default_rng(seed)
    assert _identical(sensor.measure(x, y, yaw, rng), _every_sample(sensor, x, y, ref))
    assert rng.bit_generator.state == ref.bit_generator.state


@given(start=st.floats(-10.0, 10.0), span=st.floats(0.0, 2 * math.pi),
       radius=st.floats(0.01, 5.0), x=st.floats(-5.0, 5.0), y=st.floats(-5.0, 5.0))
def test_sector_box_holds_the_sector(start, span, radius, x, y):
    min_x, min_y, max_x, max_y = sector_box(x, y, start, start + span, radius)
    a = np.linspace(start, start + span, 181)
    px, py = x + radius * np.cos(a), y + radius * np.sin(a)
    eps = 1e-9
    assert min_x - eps <= x <= max_x + eps and min_y - eps <= y <= max_y + eps
    assert np.all((px >= min_x - eps) & (px <= max_x + eps))
    assert np.all((py >= min_y - eps) & (py <= max_y + eps))


def test_nothing_in_range_is_an_empty_scan(paper):
    b = Boundaries.from_obstacles(paper.obstacles)
    assert b.near(1.0, 9.0, 0.75) == set() and b.near(2.6, 1.2, 0.1) == {0}
    reading = RangeSensor(UGV).measure(1.0, 9.0, 0.0, b, np.random.default_rng(0))
    assert reading.points_m.shape == (0, 2) and reading.true_obstacle.shape == (0,)
    # facing away from rectangle 0, 0.2 m to its west: in range, but behind the rays
    assert b.near(1.9, 1.2, 0.75) == {0}
    assert len(RangeSensor(UGV).measure(1.9, 1.2, math.pi, b,
                                        np.random.default_rng(0)).points_m) == 0


# -- what a ray sensor saw free ------------------------------------------------------------

from vehicles.sensors import Scan, seen_free  # noqa: E402

CELL = 0.05


def _centres(cells):
    return (np.asarray(cells, dtype=float) + 0.5) * CELL


def test_an_empty_forward_scan_sees_its_sector_free_short_of_its_range():
    scan = Scan("ugv", "forward_range", 1, 0.0, (2.0, 2.0, 0.0, 0.0), 0.05,
                np.empty((0, 2)), (0.75, math.radians(45.0)))
    c = _centres(seen_free(scan, CELL))
    assert len(c) > 20
    rel = c - (2.0, 2.0)
    d = np.hypot(*rel.T)
    pad = 3 * 0.05 + CELL * math.sqrt(0.5)
    assert np.all(d < 0.75 - pad) and np.all(d > pad)
    assert np.all(np.abs(np.arctan2(rel[:, 1], rel[:, 0])) < math.radians(22.5))
    # a sensor that says nothing of where it did not measure sees nothing free
    assert len(seen_free(Scan("uav", "downward_footprint", 1, 0.0, (2.0, 2.0, 2.0, 0.0), 0.15,
                              np.empty((0, 2))), CELL)) == 0


def test_a_hit_keeps_the_cells_behind_it_and_about_it_from_being_seen_free():
    hit = np.array([[2.6, 2.0]])
    scan = Scan("ugv", "forward_range", 1, 0.0, (2.0, 2.0, 0.0, 0.0), 0.05, hit,
                (0.75, math.radians(45.0)))
    c = _centres(seen_free(scan, CELL))
    ahead = np.abs(c[:, 1] - 2.0) < 0.05
    pad = 3 * 0.05 + CELL * math.sqrt(0.5)
    # in line with the hit: free short of it, never near it or behind it
    assert np.any(ahead & (c[:, 0] < 2.4))
    assert not np.any(ahead & (c[:, 0] > 2.6 - pad))
    # off to the side the rays went on, past the hit's range
    assert np.any((np.abs(c[:, 1] - 2.0) > 0.14) & (c[:, 0] > 2.42))
