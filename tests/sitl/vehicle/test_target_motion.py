"""The targets' true motion, the Markov model (11)-(12): the drawn dwell times, heading changes
and speeds, the straight legs between them, reflection off the arena's edges, no entry into an
obstacle, and one trajectory however it is queried."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from vehicles.frames import wrap_pi
from vehicles.geometry import ObstacleField
from vehicles.scenario import (CircleObstacle, GeoOrigin, RectangleObstacle, TargetSpec, World,
                               parse_scenario, resolve_scenario)
from sitl.vehicle.targets import (INTERNAL_STEP_S, TargetLeg, TargetTrajectory, TargetTruth,
                                  target_rng)

ORIGIN = GeoOrigin(35.0, -106.0, 1600.0)
OPEN = World((1000.0, 1000.0), ORIGIN)
NO_OBSTACLES = ObstacleField(())
#: an open-arena run: 1500 s at <= 0.3 m/s from the centre never reaches an edge
RUN_S = 1500.0
WANDERER = TargetSpec((500.0, 500.0), 0.3, (0.1, 0.3), (1.0, 3.0), math.radians(30.0))


@pytest.fixture(scope="module")
def wanderer() -> tuple[TargetTrajectory, list[TargetLeg]]:
    track = TargetTrajectory(WANDERER, OPEN, NO_OBSTACLES, seed=1, index=0)
    return track, track.legs_until(RUN_S)


def test_dwell_times_are_uniform_in_the_dwell_interval(wanderer):
    _, legs = wanderer
    durations = np.array([leg.duration_s for leg in legs])
    assert len(durations) > 600
    assert durations.min() >= 1.0 and durations.max() <= 3.0
    # the standard error of the mean is 0.577 / sqrt(600) < 0.024
    assert durations.mean() == pytest.approx(2.0, abs=0.08)
    assert stats.kstest(durations, "uniform", args=(1.0, 2.0)).pvalue > 0.01
    # each leg starts where the one before it ends
    assert all(b.t0_s == pytest.approx(a.end_s, abs=1e-9) for a, b in zip(legs, legs[1:]))
    assert legs[0].t0_s == 0.0 and legs[-1].t0_s <= RUN_S


def test_heading_changes_are_uniform_within_a_right_angle_either_side(wanderer):
    _, legs = wanderer
    assert legs[0].heading_rad == pytest.approx(math.radians(30.0))
    turns = np.array([wrap_pi(b.heading_rad - a.heading_rad) for a, b in zip(legs, legs[1:])])
    assert np.all(np.abs(turns) < math.pi / 2)
    assert stats.kstest(turns, "uniform", args=(-math.pi / 2, math.pi)).pvalue > 0.01


def test_speeds_are_uniform_in_the_speed_interval(wanderer):
    _, legs = wanderer
    speeds = np.array([leg.speed_mps for leg in legs])
    assert speeds.min() >= 0.1 and speeds.max() <= 0.3
    assert stats.kstest(speeds, "uniform", args=(0.1, 0.2)).pvalue > 0.01


def test_each_leg_is_the_straight_line_of_12(wanderer):
    track, legs = wanderer
    dt = INTERNAL_STEP_S
    for leg in legs[:40]:
        for frac in (0.0, 0.3, 0.8, 1.0):
            t = leg.t0_s + frac * leg.duration_s
            want = (leg.x0_m + leg.speed_mps * (t - leg.t0_s) * math.cos(leg.heading_rad),
                    leg.y0_m + leg.speed_mps * (t - leg.t0_s) * math.sin(leg.heading_rad))
            got = track.position_m(t)
            if leg.t0_s <= math.floor(t / dt) * dt and math.ceil(t / dt) * dt <= leg.end_s:
                # between two steps of this leg: on its line
                assert got == pytest.approx(want, abs=1e-9)
                assert track.velocity_mps(t) == pytest.approx(
                    (leg.speed_mps * math.cos(leg.heading_rad),
                     leg.speed_mps * math.sin(leg.heading_rad)))
            else:  # in the step of a change: interpolated across the corner
                assert math.dist(got, want) <= WANDERER.speed_mps[1] * dt


@pytest.mark.parametrize("heading_deg,axis,sign", [(0.0, 0, 1), (90.0, 1, 1), (180.0, 0, -1),
                                                   (270.0, 1, -1)])
def test_a_target_reflects_off_each_edge_of_the_arena(heading_deg, axis, sign):
    world = World((4.0, 4.0), ORIGIN)
    spec = TargetSpec((2.0, 2.0), 0.3, (0.2, 0.2), (100.0, 100.0), math.radians(heading_deg))
    track = TargetTrajectory(spec, world, NO_OBSTACLES, seed=2, index=0)
    for t in np.arange(0.0, 20.0, 0.01):
        x, y = track.position_m(float(t))
        assert 0.3 - 1e-12 <= x <= 3.7 + 1e-12 and 0.3 - 1e-12 <= y <= 3.7 + 1e-12
    # it meets the wall at t = 1.7 / 0.2 = 8.5 s and comes back as it went
    before, after = track.velocity_mps(5.0), track.velocity_mps(12.0)
    assert before[axis] == pytest.approx(0.2 * sign) and after[axis] == pytest.approx(-0.2 * sign)
    assert before[1 - axis] == pytest.approx(0.0, abs=1e-12)
    assert after[1 - axis] == pytest.approx(0.0, abs=1e-12)
    back = list(track.position_m(12.0))
    assert back[axis] == pytest.approx(2.0 + sign * (1.7 - 3.5 * 0.2), abs=1e-9)
    assert len(track.legs_until(20.0)) == 1  # a reflection is no new leg


def test_a_target_never_enters_an_obstacle_in_a_cluttered_arena():
    world = World((10.0, 10.0), ORIGIN)
    obstacles = (RectangleObstacle((2.6, 1.2), (1.0, 0.6), 0.0),
                 RectangleObstacle((5.0, 5.0), (3.0, 0.4), math.radians(30.0)),
                 RectangleObstacle((7.5, 2.5), (0.5, 2.5), math.radians(-15.0)),
                 CircleObstacle((3.4, 7.4), 0.6), CircleObstacle((8.0, 8.0), 0.9),
                 CircleObstacle((1.5, 4.5), 0.4), CircleObstacle((5.0, 2.5), 0.5))
    field = ObstacleField(obstacles)
    starts = [(1.0, 1.0), (6.0, 6.5), (9.0, 1.0), (4.0, 9.0)]
    contacts = 0
    for index, start in enumerate(starts):
        spec = TargetSpec(start, 0.25, (0.2, 0.6), (1.0, 8.0), math.radians(40.0 * index))
        track = TargetTrajectory(spec, world, field, seed=3, index=index)
        for k in range(int(600.0 / INTERNAL_STEP_S)):
            x, y = track.position_m(k * INTERNAL_STEP_S)
            clearance = field.clearance_m(x, y)
            assert clearance >= 0.25 - 1e-9, (index, k, x, y)
            assert world.contains(x, y, margin_m=0.25 - 1e-9)
            contacts += clearance < 0.25 + 0.01
        for leg in track.legs_until(600.0):
            assert field.clearance_m(leg.x0_m, leg.y0_m) >= 0.25
    assert contacts > 50  # the targets did meet the obstacles


def _scenario_with_targets():
    text = resolve_scenario("paper").read_text() + """
[[targets]]
start = [1.5, 3.0]
radius = 0.2
speed = [0.05, 0.2]
dwell = [2.0, 6.0]
heading = 30.0

[[targets]]
start = [7.0, 6.0]
radius = 0.3
speed = [0.0, 0.0]
dwell = [1.0, 3.0]
heading = 200.0
"""
    return parse_scenario(text, "targets.toml")


def test_the_same_trajectory_however_and_whenever_it_is_asked_for():
    scenario = _scenario_with_targets()
    a, b = TargetTruth(scenario, 7), TargetTruth(scenario, 7)
    times = np.round(np.arange(0.0, 120.0, 0.37), 6)
    b.state_at(150.0)  # b integrates ahead first, then is read backwards
    for t in times[::-1]:
        pb, vb = b.state_at(float(t))
        assert pb.shape == (2, 2) and vb.shape == (2, 2)
    for t in times:
        pa, va = a.state_at(float(t))
        pb, vb = b.state_at(float(t))
        assert np.array_equal(pa, pb) and np.array_equal(va, vb)
    assert a.trajectories[0].legs_until(100.0) == b.trajectories[0].legs_until(100.0)
    other = TargetTruth(scenario, 8).state_at(60.0)[0]
    assert not np.array_equal(other[0], a.state_at(60.0)[0][0])  # another seed, another track


def test_a_stationary_target_stays_put():
    scenario = _scenario_with_targets()
    truth = TargetTruth(scenario, 7)
    for t in (0.0, 0.013, 5.0, 77.7, 300.0):
        pos, vel = truth.state_at(t)
        assert tuple(pos[1]) == (7.0, 6.0) and tuple(vel[1]) == (0.0, 0.0)
    assert truth.state_at(300.0)[0][0].tolist() != [1.5, 3.0]  # the other one moves


def test_truth_of_a_scenario(paper):
    assert TargetTruth.of(paper, 1) is None
    truth = TargetTruth.of(_scenario_with_targets(), 1)
    assert truth is not None and len(truth) == 2
    assert truth.radii_m.tolist() == [0.2, 0.3]
    assert truth.state_at(0.0)[0].tolist() == [[1.5, 3.0], [7.0, 6.0]]
    with pytest.raises(ValueError):
        truth.state_at(-1.0)


def test_a_dwell_that_is_no_time_is_refused():
    spec = replace(WANDERER, dwell_s=(0.0, 1.0))
    with pytest.raises(ValueError, match="dwell"):
        TargetTrajectory(spec, OPEN, NO_OBSTACLES, seed=1, index=0)


def test_each_target_draws_from_its_own_stream():
    assert target_rng(1, 0).random() == target_rng(1, 0).random()
    assert target_rng(1, 0).random() != target_rng(1, 1).random()
    assert target_rng(1, 0).random() != target_rng(2, 0).random()
    assert target_rng(1, 0).random() != np.random.default_rng([1, 0]).random()
