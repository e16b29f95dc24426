"""The three planners behind one interface, on the paper scenario."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.planner.cspace import CObstacles
from gcs.planner.planners import AdpConfig, AdpPlanner, make_planner, straight_route
from gcs.planner.records import PlanError, PlannerSetup, PlanRequest
from gcs.planner.kinds import PlannerKind
from vehicles.geometry import ObstacleField
from vehicles.sensors import Boundaries


@pytest.fixture(scope="module")
def setup(paper):
    return PlannerSetup.from_scenario(paper)


def _true_features(paper, sigma):
    """Points along every true boundary, as a fused map that measured them all would hold."""
    pts, _ = Boundaries.from_obstacles(paper.obstacles).sample(0.1)
    return pts, np.eye(2)[None].repeat(len(pts), 0) * sigma ** 2


def _collision_free(path, paper, radius):
    field = ObstacleField(paper.obstacles)
    for a, b in zip(path[:-1], path[1:]):
        for t in np.linspace(0.0, 1.0, 40):
            p = a + t * (b - a)
            if field.colliding(p[0], p[1], radius):
                return False
    return True


def test_adp_on_an_empty_map_goes_straight(setup):
    plan = make_planner("adp", setup).plan(PlanRequest((0.5, 0.5), 0))
    assert plan.reachable
    expected, vertices = straight_route((0.5, 0.5), setup.goals_m)
    assert plan.goal_vertices == vertices
    assert np.allclose(plan.path_m, expected, atol=1e-9)


def test_adp_with_the_whole_map_measured_finds_a_collision_free_path(paper, setup):
    planner = AdpPlanner(setup, AdpConfig(lookahead_m=math.inf))  # solve two legs every time
    pts, cov = _true_features(paper, 0.02)
    plan = planner.plan(PlanRequest((0.5, 0.5), 0, pts, cov))
    assert plan.reachable and len(plan.goal_vertices) == 4
    for v, goal in zip(plan.goal_vertices, setup.goals_m):
        assert np.hypot(*(plan.path_m[v] - goal)) <= setup.goal_tolerance_m
    # the first two legs are solved on the roadmap; they avoid the obstacles
    first_two = plan.path_m[:plan.goal_vertices[1] + 1]
    assert _collision_free(first_two, paper, setup.radius_m)
    oracle = make_planner("oracle", setup, paper.obstacles, (0.5, 0.5))
    leg2 = lambda p: float(np.sum(np.hypot(*np.diff(p.path_m[:p.goal_vertices[1] + 1],
                                                      axis=0).T)))
    assert leg2(plan) <= 1.15 * leg2(oracle.plan(PlanRequest((0.5, 0.5), 0)))
    # replanning on the same map is cheap: the sweeps start from the last solution
    again = planner.plan(PlanRequest((0.5, 0.5), 0, pts, cov))
    assert again.sweeps <= 10
    assert np.allclose(again.path_m, plan.path_m)
    # by default only the look-ahead is solved: leg 1 is longer than 3 m, so leg 2 is straight
    short = make_planner("adp", setup).plan(PlanRequest((0.5, 0.5), 0, pts, cov))
    v1, v2 = short.goal_vertices[:2]
    assert v2 == v1 + 1 and np.allclose(short.path_m[v2], setup.goals_m[1])


def test_oracle_path_is_collision_free_and_its_time_is_length_over_speed(paper, setup):
    oracle = make_planner("oracle", setup, paper.obstacles, (0.5, 0.5))
    assert _collision_free(oracle.path_m, paper, setup.radius_m)
    assert oracle.time_s == pytest.approx(oracle.length_m / setup.max_speed_mps)
    straight = float(np.sum(np.hypot(*np.diff(straight_route((0.5, 0.5), setup.goals_m)[0],
                                              axis=0).T)))
    assert straight < oracle.length_m < 1.2 * straight
    # from part way along, the rest of the path
    rest = oracle.plan(PlanRequest(tuple(oracle.path_m[oracle.goal_vertices[0]]), 1))
    assert len(rest.goal_vertices) == 3
    assert np.allclose(rest.path_m[rest.goal_vertices[-1]], setup.goals_m[-1])


def test_oracle_refuses_a_scenario_with_no_path(paper, setup):
    from vehicles.scenario import RectangleObstacle

    wall = (RectangleObstacle((5.0, 5.0), (0.3, 10.0), 0.0),)
    with pytest.raises(PlanError, match="no collision-free path"):
        make_planner("oracle", setup, wall, (0.5, 0.5))


def test_potential_planner_steers_down_the_gradient(paper, setup):
    planner = make_planner(PlannerKind.POTENTIAL, setup)
    plan = planner.plan(PlanRequest((0.5, 0.5), 0))
    vx, vy = plan.velocity_enu_mps
    goal = np.array(setup.goals_m[0]) - 0.5
    assert np.dot([vx, vy], goal) > 0.99 * np.hypot(vx, vy) * np.hypot(*goal)
    assert np.hypot(vx, vy) <= setup.max_speed_mps + 1e-12
    # inside the C-shape's cup, facing its back wall, the point map holds it in place
    pts, _ = _true_features(paper, 0.02)
    cup = planner.plan(PlanRequest((5.4, 4.5), 1, pts))
    assert cup.velocity_enu_mps[0] < 0.5 * setup.max_speed_mps


def test_unknown_planner_is_a_plan_error(setup):
    with pytest.raises(PlanError, match="expected one of adp, potential, oracle"):
        make_planner("astar", setup)


def test_cobstacles_of_the_adp_planner_come_from_the_map(setup):
    planner = make_planner("adp", setup)
    cob = planner.cobstacles(PlanRequest((0.5, 0.5), 0, np.array([[3.0, 3.0]]),
                                         np.eye(2)[None] * 0.01))
    assert isinstance(cob, CObstacles) and len(cob.radii_m) == 1


def test_known_obstacles_are_inflated_once_and_kept_out_of_every_plan(paper):
    setup = PlannerSetup.from_scenario(paper)
    setup = PlannerSetup(setup.size_m, setup.radius_m, setup.max_speed_mps, setup.goals_m,
                         setup.goal_tolerance_m, paper.obstacles)  # the whole map known
    planner = make_planner("adp", setup)
    a = planner.cobstacles(PlanRequest((0.5, 0.5), 0))
    b = planner.cobstacles(PlanRequest((0.5, 0.5), 0, np.array([[1.0, 1.0]]),
                                       np.eye(2)[None] * 1e-4))
    assert a.polygons is b.polygons and len(b.radii_m) == 1
    plan = planner.plan(PlanRequest((2.2, 4.5), 1))
    assert _collision_free(plan.path_m[:plan.goal_vertices[0] + 1], paper, setup.radius_m)
    assert plan.length_m > 5.8 + 0.3  # around the C-shape, not through it


def test_adp_repaired_and_warm_started_plans_equal_plans_from_scratch(paper, setup):
    """A planner that repairs its roadmap and clearance and warm-starts its sweeps through a
    run of maps plans what a planner built afresh for each map does."""
    pts, _ = _true_features(paper, 0.02)
    rng = np.random.default_rng(7)
    order = rng.permutation(len(pts))
    long_lived = AdpPlanner(setup, AdpConfig(lookahead_m=math.inf))
    ugv = np.array([0.5, 0.5])
    for k, seen in enumerate((40, 80, 80, 160, 240, len(pts))):
        # the map grows as it is measured, and the estimates settle (sigma falls)
        sigma = 0.15 * 0.7 ** k
        idx = order[:seen]
        request = PlanRequest(tuple(ugv), 0, pts[idx] + rng.normal(0.0, 0.002, (seen, 2)),
                              np.eye(2)[None].repeat(seen, 0) * sigma ** 2)
        plan = long_lived.plan(request)
        fresh = AdpPlanner(setup, AdpConfig(lookahead_m=math.inf, warm_start=False)).plan(request)
        assert plan.reachable == fresh.reachable
        assert plan.goal_vertices == fresh.goal_vertices
        assert np.allclose(plan.path_m, fresh.path_m, atol=1e-9), k
        if k >= 2:
            assert plan.sweeps < fresh.sweeps
        ugv = ugv + 0.3
