"""Both vehicles' sensors in the deterministic harness: scans at the sensor rate, points on the
true obstacle boundaries within the sensors' noise."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from vehicles.geometry import ObstacleField
from gcs.station.mavclient import ClientGroup
from sitl.sim.harness import Harness


def boundary_distance(paper, points):
    return ObstacleField(paper.obstacles).boundary_distances_m(points)


def test_scans_come_at_the_sensor_rate_and_lie_on_boundaries(paper):
    h = Harness(paper)
    ClientGroup.connect({n: h.link(n) for n in ("uav", "ugv")}, 5.0)
    for v in h.vehicles.values():
        v.take_scans()
    start = h.t_s
    h.run_for(10.0)
    for name, sigma in (("uav", 0.15), ("ugv", 0.05)):
        scans = h.vehicles[name].take_scans()
        assert len(scans) == pytest.approx(10.0 * 5.0, abs=1)
        assert [s.seq for s in scans] == list(range(scans[0].seq, scans[0].seq + len(scans)))
        assert all(s.stamp_s > start for s in scans) and scans[0].sigma_m == sigma
    quad = h.vehicles["uav"]
    quad.state = replace(quad.state, pos_enu_m=(2.0, 1.0, 2.0))
    uav_scan = quad.scan(quad.nav())
    assert len(uav_scan.points_m) > 50  # rectangle 0 is inside the footprint
    d = boundary_distance(paper, uav_scan.points_m)
    assert np.sqrt(np.mean(d ** 2)) < 0.15 * 1.2 and d.max() < 0.15 * 4.5


def test_rover_sees_the_obstacle_ahead(paper):
    h = Harness(paper)
    rover = h.vehicles["ugv"]
    rover.state = replace(rover.state, x_m=1.6, y_m=1.2, yaw_rad=0.0)  # facing rectangle 0
    scan = rover.scan(rover.nav())
    assert len(scan.points_m) > 10
    assert np.allclose(scan.points_m[:, 0], 2.1, atol=4 * 0.05)
    assert np.all(boundary_distance(paper, scan.points_m) < 4 * 0.05)
