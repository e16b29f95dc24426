"""The target measurement model (10): the exact field-of-view test, the detection probability's
fall-off with range, the detections' noise, the false alarms, occlusion and determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Point

from vehicles.detection import (TargetScan, detect, detection_probability, fov_intersects,
                                sample_in_sector)
from vehicles.geometry import FieldOfView
from vehicles.scenario import SensorSpec

EPS = 1e-6
QUARTER = math.radians(90.0)  # a sector of 90 degrees: edges at +/- 45 degrees off the yaw


def sees(x, y, r, fov_rad=QUARTER, range_m=1.0, yaw_rad=0.0):
    """Whether a sensor at the origin sees the disk of radius r about (x, y)."""
    return bool(fov_intersects(0.0, 0.0, yaw_rad, range_m, fov_rad, np.array([[x, y]]),
                               np.array([r]))[0])


def polar(r, bearing_deg):
    a = math.radians(bearing_deg)
    return r * math.cos(a), r * math.sin(a)


def test_disk_just_inside_and_just_outside_the_range():
    assert sees(1.2 - EPS, 0.0, 0.2) and not sees(1.2 + EPS, 0.0, 0.2)
    # along the edge of the sector too: the arc's end is the nearest point
    assert sees(*polar(1.2 - EPS, 45.0), 0.2) and not sees(*polar(1.2 + EPS, 45.0), 0.2)


def test_disk_just_inside_and_just_outside_the_edge_angle():
    # centre in the sector, a hair inside its edge
    assert sees(*polar(0.5, 45.0 - 1e-4), 1e-9)
    # centre outside the wedge: seen while the disk reaches over the edge line
    off_deg = 5.0
    gap = 0.5 * math.sin(math.radians(off_deg))  # from the centre to the edge
    assert sees(*polar(0.5, 45.0 + off_deg), gap + EPS)
    assert not sees(*polar(0.5, 45.0 + off_deg), gap - EPS)
    assert sees(*polar(0.5, -45.0 - off_deg), gap + EPS)
    assert not sees(*polar(0.5, -45.0 - off_deg), gap - EPS)


def test_disk_touching_the_edge_counts_and_one_short_of_it_does_not():
    # a half-disk sector (edges along the y axis): a disk about (-0.5, 0.3) touches at (0, 0.3)
    half = math.pi
    assert sees(-0.5, 0.3, 0.5, fov_rad=half)
    assert not sees(-0.5, 0.3, 0.5 - 1e-9, fov_rad=half)


def test_full_circle_sees_all_round_and_a_sector_does_not_see_behind():
    assert sees(-1.1, 0.0, 0.2, fov_rad=2 * math.pi)
    assert not sees(-1.2 - EPS, 0.0, 0.2, fov_rad=2 * math.pi)
    assert not sees(-1.1, 0.0, 0.2)
    assert not sees(-0.3, 0.0, 0.2)  # behind: the apex is the nearest point, 0.3 away
    assert sees(-0.3, 0.0, 0.3 + EPS)  # a disk over the apex
    # the yaw turns the sector: yaw 180 degrees looks west
    assert sees(-1.1, 0.0, 0.2, yaw_rad=math.pi) and not sees(1.1, 0.0, 0.2, yaw_rad=math.pi)


def test_fov_test_agrees_with_shapely_away_from_the_boundary():
    rng = np.random.default_rng(11)
    n = 3000
    centres = rng.uniform(-2.0, 2.0, (n, 2))
    radii = rng.uniform(0.01, 0.5, n)
    for fov_deg, yaw in ((45.0, 0.3), (120.0, -2.0), (270.0, 1.0)):
        fov = FieldOfView(1.5, math.radians(fov_deg))
        got = fov.intersects_disks(0.2, -0.1, yaw, centres, radii)
        sector = fov.polygon(0.2, -0.1, yaw, segments=4096)
        gaps = np.array([sector.distance(Point(c)) for c in centres]) - radii
        clear = np.abs(gaps) > 1e-3  # the polygon is within 1e-7 m of the sector
        assert clear.sum() > 0.9 * n
        assert np.array_equal(got[clear], gaps[clear] <= 0.0)
        assert 0.05 * n < got.sum() < 0.95 * n  # both answers are tested


SENSOR = SensorSpec(range_m=2.0, fov_rad=2 * math.pi, sigma_m=0.1, rate_hz=5.0,
                    p_detect_near=0.9, p_detect_far=0.3, false_alarms_per_scan=0.0)


def test_detection_probability_falls_linearly_to_the_range_then_holds():
    p = detection_probability(np.array([0.0, 0.5, 1.0, 2.0, 3.0]), SENSOR)
    assert np.allclose(p, [0.9, 0.75, 0.6, 0.3, 0.3])


def test_empirical_detection_rate_follows_the_range():
    ranges = np.array([0.0, 0.5, 1.0, 1.5, 2.3])
    centres = np.column_stack([ranges, np.zeros(5)])
    radii = np.full(5, 0.4)  # the last one: centre out of range, disk in view
    rng = np.random.default_rng(5)
    n = 4000
    counts = np.zeros(5)
    for _ in range(n):
        _, truth = detect((0.0, 0.0, 0.0), SENSOR, centres, radii, rng)
        counts += np.bincount(truth, minlength=5)
    rate = counts / n
    # binomial standard deviation <= 0.008 at n = 4000: 0.03 is over 3.5 of them
    assert np.allclose(rate, detection_probability(ranges, SENSOR), atol=0.03)


def test_detections_are_the_centre_with_gaussian_noise():
    rng = np.random.default_rng(6)
    centre = np.array([[0.7, -0.4]])
    errors = []
    for _ in range(3000):
        points, truth = detect((0.0, 0.0, 1.0), SENSOR, centre, np.array([0.2]), rng)
        errors.append(points[truth == 0] - centre)
    e = np.vstack(errors)
    assert len(e) > 2000
    # the standard error of a std estimate is sigma / sqrt(2 n) < 2 % here
    assert np.allclose(e.std(axis=0), SENSOR.sigma_m, rtol=0.06)
    assert np.allclose(e.mean(axis=0), 0.0, atol=0.01)


def test_false_alarms_come_at_their_rate_inside_the_view():
    sensor = SensorSpec(range_m=1.0, fov_rad=QUARTER, sigma_m=0.05, rate_hz=5.0,
                        false_alarms_per_scan=0.7)
    rng = np.random.default_rng(7)
    n = 5000
    counts, points = [], []
    for _ in range(n):
        pts, truth = detect((1.0, 2.0, 0.5), sensor, np.empty((0, 2)), np.empty(0), rng)
        assert np.all(truth == -1)
        counts.append(len(pts))
        points.append(pts)
    # Poisson: standard error sqrt(0.7 / 5000) = 0.012
    assert np.mean(counts) == pytest.approx(0.7, abs=0.04)
    pts = np.vstack(points)
    inside = FieldOfView(1.0, QUARTER).contains(1.0, 2.0, 0.5, pts)
    assert inside.all()
    # uniform over the area: half of it lies within R / sqrt(2)
    near = np.hypot(pts[:, 0] - 1.0, pts[:, 1] - 2.0) < 1.0 / math.sqrt(2.0)
    assert near.mean() == pytest.approx(0.5, abs=0.03)


def test_sector_samples_span_the_whole_sector():
    u = np.array([[0.0, 0.0], [1.0, 1.0], [0.25, 0.5]])
    pts = sample_in_sector(0.0, 0.0, 0.0, 2.0, QUARTER, u)
    assert np.allclose(pts[0], 0.0)
    assert np.allclose(pts[1], polar(2.0, 45.0)) and np.allclose(pts[2], (1.0, 0.0))


def test_nothing_in_view_gives_only_false_alarms():
    behind = np.array([[-1.0, 0.0], [0.0, -1.5], [3.0, 0.0]])  # behind, aside, out of range
    radii = np.full(3, 0.2)
    sensor = SensorSpec(range_m=2.0, fov_rad=QUARTER, sigma_m=0.1, rate_hz=5.0,
                        p_detect_near=1.0, p_detect_far=1.0, false_alarms_per_scan=0.2)
    rng = np.random.default_rng(8)
    looks = [detect((0.0, 0.0, 0.0), sensor, behind, radii, rng) for _ in range(500)]
    truth = np.concatenate([t for _, t in looks])
    assert len(truth) > 50 and np.all(truth == -1)
    quiet = SensorSpec(range_m=2.0, fov_rad=QUARTER, sigma_m=0.1, rate_hz=5.0,
                       p_detect_near=1.0, p_detect_far=1.0, false_alarms_per_scan=0.0)
    points, truth = detect((0.0, 0.0, 0.0), quiet, behind, radii, rng)
    assert points.shape == (0, 2) and truth.shape == (0,)
    # the same targets with the sensor turned to them: all seen
    _, truth = detect((0.0, 0.0, math.pi), quiet, behind[:1], radii[:1], rng)
    assert truth.tolist() == [0]


def test_an_occluded_target_is_not_detected_and_only_those_in_view_are_asked_about():
    sensor = SensorSpec(range_m=2.0, fov_rad=QUARTER, sigma_m=0.1, rate_hz=5.0,
                        p_detect_near=1.0, p_detect_far=1.0, false_alarms_per_scan=0.0)
    centres = np.array([[1.0, 0.0], [1.0, 0.1], [-1.0, 0.0]])
    asked = []

    def occluded(origin, points):
        asked.append((origin, points.copy()))
        return points[:, 1] > 0.05  # the second target is behind something

    _, truth = detect((0.0, 0.0, 0.0), sensor, centres, np.full(3, 0.1),
                      np.random.default_rng(9), occluded)
    assert truth.tolist() == [0]
    (origin, points), = asked
    assert origin == (0.0, 0.0) and np.array_equal(points, centres[:2])


def test_the_same_seed_gives_the_same_detections():
    sensor = SensorSpec(range_m=2.0, fov_rad=QUARTER, sigma_m=0.1, rate_hz=5.0,
                        false_alarms_per_scan=1.5)
    centres = np.array([[1.0, 0.0], [0.5, 0.3], [1.8, -0.2]])
    a = [detect((0.0, 0.0, 0.0), sensor, centres, np.full(3, 0.1), np.random.default_rng(3))
         for _ in range(2)]
    assert np.array_equal(a[0][0], a[1][0]) and np.array_equal(a[0][1], a[1][1])
    b = detect((0.0, 0.0, 0.0), sensor, centres, np.full(3, 0.1), np.random.default_rng(4))
    assert not (len(b[0]) == len(a[0][0]) and np.array_equal(b[0], a[0][0]))


def test_target_scan_sameness_ignores_the_truth_bookkeeping():
    pts = np.array([[1.0, 2.0]])
    a = TargetScan("ugv", "forward_range", 3, 1.2, (0.0, 0.0, 0.0, 0.5), 0.05,
                   (0.75, QUARTER), pts, np.array([0]))
    b = TargetScan("ugv", "forward_range", 3, 1.2, (0.0, 0.0, 0.0, 0.5), 0.05,
                   (0.75, QUARTER), pts.copy())
    c = TargetScan("ugv", "forward_range", 4, 1.2, (0.0, 0.0, 0.0, 0.5), 0.05,
                   (0.75, QUARTER), pts.copy())
    d = TargetScan("ugv", "forward_range", 3, 1.2, (0.0, 0.0, 0.0, 0.5), 0.05,
                   (0.75, QUARTER), pts + 0.1)
    assert a.same_as(b) and not a.same_as(c) and not a.same_as(d)
    with pytest.raises(AttributeError):
        a.seq = 5  # type: ignore[misc]
