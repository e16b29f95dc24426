"""Targets in the planner: the information value, the cone-like C-target (Proposition 4.2)
and the pursuit of a track by the ADP planner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.planner.planners import AdpPlanner
from gcs.planner.records import PlannerSetup, PlanRequest
from gcs.planner.targets import (ConeConfig, TargetMotion, TrackEstimate, cone_of,
                                 information_value, pursuit_value)
from sitl.vehicle.targets import TargetTrajectory
from vehicles.geometry import ObstacleField
from vehicles.scenario import GeoOrigin, SensorSpec, TargetSpec, World

UGV_SENSOR = SensorSpec(0.75, math.radians(45.0), 0.05, 5.0)


def track(xy, v=(0.0, 0.0), sigma_m=0.05, sigma_v=0.01, track_id=1, measured=False):
    return TrackEstimate(track_id, xy, v, np.eye(2) * sigma_m ** 2, np.eye(2) * sigma_v ** 2,
                         measured)


# -- information value ------------------------------------------------------------------------

def test_information_value_falls_as_the_covariance_shrinks():
    sigmas = [1.0, 0.5, 0.2, 0.1, 0.05, 0.02, 0.005]
    values = [information_value(np.eye(2) * s * s, 0.05) for s in sigmas]
    assert all(a > b for a, b in zip(values, values[1:]))
    assert values[-1] > 0.0


def test_information_value_is_the_gaussian_entropy_reduction():
    p = np.array([[0.04, 0.01], [0.01, 0.02]])
    r = 0.1 ** 2 * np.eye(2)
    posterior = np.linalg.inv(np.linalg.inv(p) + np.linalg.inv(r))
    expected = 0.5 * math.log(np.linalg.det(p) / np.linalg.det(posterior))
    assert information_value(p, 0.1) == pytest.approx(expected, rel=1e-12)


def test_a_more_valuable_target_is_worth_a_longer_detour():
    config = ConeConfig(seconds_per_nat=60.0)
    assert pursuit_value(1.0, 30.0, 20.0, 10.0, config) == pytest.approx(60.0 - 40.0)
    assert pursuit_value(0.5, 30.0, 20.0, 10.0, config) < 0.0


# -- the cone ---------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(6))
def test_the_cone_holds_every_position_the_target_reaches_over_the_horizon(seed):
    """Markov trajectories in an open arena (no reflection within the horizon): the cone built
    from the true state at t0 holds the true position at every t0 + tau, tau <= horizon."""
    dwell = (6.0, 12.0)
    spec = TargetSpec((50.0, 50.0), 0.15, (0.05, 0.3), dwell, math.radians(37.0 * seed))
    world = World((100.0, 100.0), GeoOrigin(0.0, 0.0, 0.0))
    trajectory = TargetTrajectory(spec, world, ObstacleField(()), seed, 0)
    motion = TargetMotion(spec.speed_mps[1], dwell[0], spec.radius_m)
    config = ConeConfig(horizon_s=dwell[0])
    rng = np.random.default_rng(seed)
    for t0 in rng.uniform(0.0, 120.0, 40):
        xy = trajectory.position_m(float(t0))
        v = trajectory.velocity_mps(float(t0))
        cone = cone_of(track(xy, v, sigma_m=0.0, sigma_v=0.0), motion, UGV_SENSOR.range_m,
                       UGV_SENSOR.sigma_m, config)
        assert cone.half_angle_rad == pytest.approx(math.pi / 2)
        later = np.array([trajectory.position_m(float(t0 + tau))
                          for tau in np.linspace(0.0, config.horizon_s, 25)])
        assert cone.region_distance_m(later).max() <= 1e-9


def test_the_cone_opens_to_a_disk_when_the_heading_is_unknown_or_may_change_twice():
    motion = TargetMotion(0.1, 5.0, 0.15)
    still = cone_of(track((5.0, 5.0), (0.0, 0.0)), motion, 0.75, 0.05)
    assert still.half_angle_rad == math.pi
    long = cone_of(track((5.0, 5.0), (0.1, 0.0)), motion, 0.75, 0.05,
                   ConeConfig(horizon_s=10.0))
    assert long.half_angle_rad == math.pi
    behind = np.array([[5.0 - 0.9, 5.0]])  # within v tau = 1 m behind: reachable by turns
    assert long.region_distance_m(behind)[0] == 0.0


def test_the_cone_is_ahead_of_a_moving_target_and_the_c_target_within_sensor_reach():
    motion = TargetMotion(0.1, 10.0, 0.15)
    cone = cone_of(track((5.0, 5.0), (0.08, 0.0), sigma_m=0.01), motion, 0.75, 0.05,
                   ConeConfig(horizon_s=5.0, reach_share=0.5))
    ahead, behind = np.array([[5.45, 5.0]]), np.array([[4.0, 5.0]])
    assert cone.region_distance_m(ahead)[0] == 0.0
    assert cone.region_distance_m(behind)[0] > 0.5
    # configurations within reach (0.375 m) of the region are in the C-target
    side = 5.0 + cone.length_m + cone.base_m  # the cone's edge abeam of the apex
    near, far = np.array([[5.0, side + 0.3]]), np.array([[5.0, side + 0.5]])
    assert cone.contains(near)[0] and not cone.contains(far)[0]
    assert cone.distance_m(far)[0] == pytest.approx(0.5 - 0.375, abs=1e-6)
    outline = cone.outline_m()
    assert cone.region_distance_m(outline).max() < 0.02


# -- pursuit ----------------------------------------------------------------------------------

def setup_with_targets(goals=((9.0, 9.0),)):
    return PlannerSetup((10.0, 10.0), 0.15, 0.25, goals, 0.2, sensor=UGV_SENSOR,
                        n_targets=1, target_motion=TargetMotion(0.08, 10.0, 0.15))


def test_the_planner_pursues_an_unmeasured_track_when_no_goal_is_left():
    planner = AdpPlanner(setup_with_targets())
    request = PlanRequest((1.0, 1.0), 1, tracks=(track((6.0, 3.0), (0.05, 0.0)),))
    plan = planner.plan(request)
    assert plan.pursuit == 1 and plan.reachable
    assert len(plan.ctargets) == 1
    end = plan.path_m[-1]
    assert math.dist(end, (6.0, 3.0)) <= UGV_SENSOR.range_m
    # the last leg points at the target: the rover, turned to its waypoint, faces it
    heading = math.atan2(*(plan.path_m[-1] - plan.path_m[-2])[::-1])
    bearing = math.atan2(3.0 - end[1], 6.0 - end[0])
    assert abs((heading - bearing + math.pi) % (2 * math.pi) - math.pi) < UGV_SENSOR.fov_rad / 2


def test_a_measured_track_is_not_pursued_and_the_ugv_holds_when_nothing_is_left():
    planner = AdpPlanner(setup_with_targets())
    plan = planner.plan(PlanRequest((1.0, 1.0), 1,
                                    tracks=(track((6.0, 3.0), measured=True),)))
    assert plan.pursuit is None and len(plan.path_m) == 1


def test_a_track_on_the_way_is_pursued_before_the_goal_and_a_far_one_is_not():
    setup = setup_with_targets()
    near = AdpPlanner(setup).plan(PlanRequest((1.0, 1.0), 0,
                                              tracks=(track((5.0, 5.0), sigma_m=0.1),)))
    assert near.pursuit == 1
    far_track = track((9.5, 0.5), sigma_m=0.02)  # off the way, and its H small
    far = AdpPlanner(setup).plan(PlanRequest((1.0, 1.0), 0, tracks=(far_track,)))
    assert far.pursuit is None and far.goal_vertices
