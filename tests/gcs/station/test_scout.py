"""gcs.station.scout: the ground the UAV has covered, and where on the UGV's path it is led."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.planner.roadmap import Polyline
from gcs.station.scout import Coverage, lead_point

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
