"""gcs.planner.reach: whether a goal can be reached at all, on the optimistic free space."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.planner.records import PlannerSetup, PlanRequest
from gcs.planner.reach import free_space, goal_reachable
from vehicles.scenario import RectangleObstacle

SETUP = PlannerSetup((10.0, 10.0), 0.15, 0.5, ((8.0, 5.0), (2.0, 2.0)), 0.2)


def wall_x5(opening_m: float = 0.0, centre_y_m: float = 5.0) -> np.ndarray:
    """Features at most 0.1 m apart along x = 5 across the arena, the two either side of the
    opening (if any) opening_m apart, about centre_y_m."""
    if not opening_m:
        y = np.linspace(0.0, 10.0, 101)
    else:
        low, high = centre_y_m - opening_m / 2, centre_y_m + opening_m / 2
        y = np.r_[np.linspace(0.0, low, int(np.ceil(low / 0.1)) + 1),
                  np.linspace(high, 10.0, int(np.ceil((10.0 - high) / 0.1)) + 1)]
    return np.column_stack([np.full(len(y), 5.0), y])


def request(features: np.ndarray, ugv=(2.0, 5.0), next_goal: int = 0) -> PlanRequest:
    return PlanRequest(ugv, next_goal, features, np.zeros((len(features), 2, 2)))


def test_an_empty_map_reaches_every_goal():
    assert goal_reachable(SETUP, request(np.empty((0, 2))))


def test_a_wall_across_the_arena_closes_the_far_side_and_not_the_near_one():
    wall = wall_x5()
    assert not goal_reachable(SETUP, request(wall))  # goal 1 beyond it
    assert goal_reachable(SETUP, request(wall, next_goal=1))  # goal 2 on the UGV's side
    assert goal_reachable(SETUP, request(wall, next_goal=2))  # no goal left


@pytest.mark.parametrize("opening_m, reachable", [(0.6, True), (0.35, True), (0.25, False)])
def test_an_opening_is_a_way_once_it_is_wider_than_the_rover(opening_m, reachable):
    # the UGV's centre passes between two features more than 2r = 0.3 m apart
    assert goal_reachable(SETUP, request(wall_x5(opening_m))) is reachable


def test_a_ugv_covered_by_a_disk_starts_from_the_nearest_free_piece():
    wall = wall_x5(0.7)
    beside = np.vstack([wall, [[2.05, 5.0]]])  # a feature 0.05 m from the UGV
    assert goal_reachable(SETUP, request(beside))


def test_known_obstacles_close_ways_too():
    setup = PlannerSetup((10.0, 10.0), 0.15, 0.5, ((8.0, 5.0),), 0.2,
                         (RectangleObstacle((5.0, 5.0), (0.2, 10.0), 0.0),))
    assert not goal_reachable(setup, request(np.empty((0, 2))))
    assert free_space(setup, np.empty((0, 2))).geom_type == "MultiPolygon"
