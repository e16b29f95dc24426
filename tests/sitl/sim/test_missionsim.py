"""Whole missions in the deterministic harness: the paper's Fig. 3 stall, ADP past it, and
the targets found, tracked and measured."""

from __future__ import annotations

import pytest

from gcs.planner.planners import OraclePlanner
from sitl.sim.missionsim import run_mission
from vehicles.scenario import load_scenario
from short_missions import SHORT, SHORT_SEARCH


@pytest.fixture(scope="module")
def oracle(paper):
    return OraclePlanner.for_scenario(paper)


def test_potential_field_ugv_stalls_in_the_cup_between_goal_1_and_goal_2(paper, oracle):
    result = run_mission(paper, "potential", oracle=oracle)
    assert not result.success
    assert result.goals_reached == 1
    assert "stalled between goal 1 and goal 2" in result.reason
    x, y = result.stalled_at_m
    assert 4.6 < x < 5.8 and 3.4 < y < 5.6  # inside the C-shape's cup
    assert result.collisions == 0


def test_adp_visits_all_four_goals_without_collision_near_the_oracle_time(paper, oracle):
    result = run_mission(paper, "adp", oracle=oracle)
    assert result.success, result.reason
    assert result.goals_reached == 4 and result.collisions == 0
    assert result.min_clearance_m > 0.0
    assert result.time_ratio <= 1.3
    assert len(result.goal_times_s) == 4 and result.goal_times_s == sorted(result.goal_times_s)
    assert len(result.replan_ms) > 10  # it replanned as the map was learned
    assert result.roadmap_nodes > 1000
    # the UAV pre-flies the UGV's path: ahead of it along the path most of the time
    leads = sorted(result.uav_lead_m)
    assert leads[len(leads) // 2] > 1.0
    assert sum(lead > 0.0 for lead in leads) > 0.8 * len(leads)


def test_the_same_seed_flies_the_same_mission():
    short = load_scenario(SHORT)
    a = run_mission(short, "adp", seed=5)
    b = run_mission(short, "adp", seed=5)
    assert a.goals_reached == 2
    assert (a.reason, a.goal_times_s, a.path_length_m) == (b.reason, b.goal_times_s,
                                                           b.path_length_m)


def test_the_ugv_alone_searches_for_targets_once_its_goals_are_reached():
    # a target in a corner away from the rover's way (the shipped targets scenario alone is
    # coopnav bench targets' ugv-only row)
    search = load_scenario(SHORT_SEARCH)
    alone = run_mission(search, "adp", with_uav=False)
    # no UAV: the UGV's own detections only, and its own search once its goals are reached
    assert alone.goals_reached == 2
    last_goal_s = alone.goal_times_s[-1]
    assert any(m.detected and m.first_detection_s > last_goal_s for m in alone.targets)
