"""gcs.station.scout: the ground the UAV has covered, and where on the UGV's path it is led."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.planner.roadmap import Polyline
from gcs.station.scout import Coverage, Sweep, lawnmower, lead_point

PATH = Polyline(np.array([(1.0, 1.0), (9.0, 1.0)]))


def test_coverage_holds_the_ground_within_reach_of_each_position_seen():
    coverage = Coverage((10.0, 10.0), reach_m=1.0, cell_m=0.25)
    coverage.see((2.0, 2.0))
    near, far = (2.6, 2.6), (3.2, 2.0)  # 0.85 m and 1.2 m away
    assert coverage.is_covered(np.array([near, far])).tolist() == [True, False]
    coverage.see((3.5, 2.0))
    assert coverage.is_covered(np.array([far])).all()
    # off the arena there is nothing to see
    assert coverage.is_covered(np.array([(-1.0, 5.0), (5.0, 11.0)])).all()
    coverage.see((-5.0, -5.0))  # a position off the arena marks nothing on it
    assert not coverage.is_covered(np.array([(0.1, 0.1)])).any()


def test_the_uav_is_led_on_to_the_first_point_of_the_path_it_has_not_seen():
    coverage = Coverage((10.0, 10.0), reach_m=1.0, cell_m=0.25)
    for x in np.arange(1.0, 5.01, 0.5):
        coverage.see((x, 1.0))  # the path seen up to x = 6
    x, y = lead_point(PATH, (1.0, 1.0), coverage, lead_m=2.0, scout_m=7.0)
    assert y == pytest.approx(1.0) and 6.0 <= x <= 6.3
    # the path seen as far as the scouting reaches: led lead_m ahead
    assert lead_point(PATH, (1.0, 1.0), coverage, 2.0, 4.0) == pytest.approx((3.0, 1.0))
    assert lead_point(PATH, (1.0, 1.0), None, 2.0, 7.0) == pytest.approx((3.0, 1.0))
    assert lead_point(PATH, (1.0, 1.0), coverage, 2.0, 0.0) == pytest.approx((3.0, 1.0))
    # unseen ground nearer than the lead: the UAV goes there first
    near = Coverage((10.0, 10.0), reach_m=1.0, cell_m=0.25)
    near.see((3.0, 1.0))  # from x = 2 to 4, but not the UGV's next metre
    x, y = lead_point(PATH, (0.5, 1.0), near, lead_m=2.0, scout_m=7.0)
    assert x < 2.0 and y == pytest.approx(1.0)


def test_the_nearest_uncovered_cell_is_where_the_uav_searches_next():
    coverage = Coverage((4.0, 4.0), reach_m=1.0, cell_m=0.5)
    coverage.see((1.0, 1.0))
    x, y = coverage.nearest_uncovered((1.0, 1.0))
    assert not coverage.is_covered(np.array([(x, y)]))[0]
    # no uncovered cell is nearer than the one returned
    free = np.argwhere(~coverage.covered)
    centres = (free + 0.5) * 0.5
    assert np.hypot(x - 1.0, y - 1.0) == pytest.approx(
        np.hypot(*(centres - (1.0, 1.0)).T).min())
    for cx in np.arange(0.25, 4.0, 0.5):
        for cy in np.arange(0.25, 4.0, 0.5):
            coverage.see((cx, cy))
    assert coverage.nearest_uncovered((1.0, 1.0)) is None


def test_the_lawnmower_sweeps_the_arena_in_lanes_and_the_sweep_starts_over():
    corners = lawnmower((10.0, 6.0), spacing_m=2.0, margin_m=0.5)
    ys = sorted(set(corners[:, 1].tolist()))
    assert ys[0] == pytest.approx(0.5) and ys[-1] == pytest.approx(5.5)
    assert max(np.diff(ys)) <= 2.0 + 1e-9
    assert corners[:, 0].min() == pytest.approx(0.5) and corners[:, 0].max() == 9.5
    # each lane is flown the other way from the last
    assert corners[0, 0] < corners[1, 0] and corners[2, 0] > corners[3, 0]
    sweep = Sweep(corners)
    assert sweep.current == pytest.approx(tuple(corners[0]))
    assert not sweep.follow((5.0, 3.0), 0.3)
    assert sweep.follow(tuple(corners[0]), 0.3) and sweep.index == 1
    for _ in range(len(corners) - 1):
        sweep.skip()
    assert sweep.index == 0  # after the last, the first again
