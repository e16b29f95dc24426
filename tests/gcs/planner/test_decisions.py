"""gcs.planner.decisions: the information value (T2) and test decisions at a closed opening."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Point

from gcs.planner.cspace import CSpaceConfig
from gcs.planner.decisions import DecisionConfig, choose_tests, information_gain
from gcs.planner.records import PlanRequest, PlannerSetup, TestDecision
from gcs.planner.reach import free_space
from vehicles.geometry import FieldOfView
from vehicles.scenario import SensorSpec

UGV_SENSOR = SensorSpec(range_m=0.75, fov_rad=math.radians(45.0), sigma_m=0.05, rate_hz=5.0)
SETUP = PlannerSetup((10.0, 10.0), 0.15, 0.5, ((8.0, 5.0),), 0.2)
CONFIG = DecisionConfig(cspace=CSpaceConfig(k_sigma=3.0, margin_m=0.05))
#: (T1): what the UGV leaves of a feature's sigma
SIGMA_C = 0.05 * math.sqrt(1 / CONFIG.measurements + CONFIG.bias_fraction ** 2)


def wall(opening_m: float | None) -> np.ndarray:
    """Features 0.05 m apart along x = 5 across the arena, an opening of ``opening_m`` between
    the two either side of y = 5 (None: no opening)."""
    y = np.linspace(0.0, 10.0, 201)
    if opening_m is not None:
        y = np.r_[y[y <= 5.0 - opening_m / 2], 5.0 - opening_m / 2,
                  5.0 + opening_m / 2, y[y >= 5.0 + opening_m / 2]]
        y = np.unique(np.round(y, 9))
    return np.column_stack([np.full(len(y), 5.0), y])


def request(pts: np.ndarray, sigma_m: float = 0.05, ugv=(3.0, 5.0)) -> PlanRequest:
    return PlanRequest(ugv, 0, pts, np.tile(np.eye(2) * sigma_m ** 2, (len(pts), 1, 1)))


def test_the_information_value_falls_as_sigma_f_shrinks():
    sigma_c = 0.05 * math.sqrt(1 / 10 + 0.4 ** 2)  # (T1) for the UGV's 0.05 m, n = 10
    sigmas = np.array([0.15, 0.05, 0.03])
    cov = np.eye(2)[None] * (sigmas ** 2)[:, None, None]
    gain = information_gain(cov, sigma_c)
    assert np.all(np.diff(gain) < 0) and gain[-1] > 0.0
    # an isotropic P: 1/2 ln(sigma_f^4 / sigma_c^4) = 2 ln(sigma_f / sigma_c)
    assert gain[1] == pytest.approx(2 * math.log(0.05 / sigma_c))
    # nothing left to gain once sigma_f is down to what the UGV leaves
    done = information_gain(np.eye(2)[None] * np.array([sigma_c, 0.01])[:, None, None] ** 2,
                            sigma_c)
    assert np.all(done == 0.0)


def test_an_opening_closed_by_inflation_but_open_once_confirmed_gives_a_test():
    pts = wall(0.6)  # r + margin + 3 sigma_f = 0.35 a side: closed; confirmed 0.28: open
    decisions = choose_tests(SETUP, request(pts), UGV_SENSOR, CONFIG)
    assert decisions and all(isinstance(d, TestDecision) for d in decisions)
    best = decisions[0]
    # the blocking features are those about the opening, and the viewpoint is the UGV's side,
    # free on the map, facing features its field of view holds
    assert len(best.blocking) and np.all(np.abs(pts[best.blocking, 1] - 5.0) < 1.0)
    assert len(best.covered) and set(best.covered) <= set(best.blocking)
    fov = FieldOfView.from_sensor(UGV_SENSOR)
    x, y = best.viewpoint_xy_m
    assert fov.contains(x, y, best.yaw_rad, pts[best.covered]).all()
    assert x < 5.0
    sigma = np.full(len(pts), 0.05)
    radii = SETUP.radius_m + 0.05 + 3.0 * sigma
    assert free_space(SETUP, pts, radii).contains(Point(x, y))
    assert best.info_nats > 0 and best.value_s == pytest.approx(
        CONFIG.info_weight_s * best.info_nats - best.travel_s)


@pytest.mark.parametrize("pts, sigma_m", [
    (wall(None), 0.05),   # no opening: nothing to confirm (the goal is unreachable)
    (wall(0.25), SIGMA_C),  # narrower than the rover, its sides measured as well as can be
    (wall(0.9), 0.05),    # open on the map already
    (wall(0.6), 0.005),   # already confirmed: open
])
def test_no_test_where_looking_cannot_open_a_way_or_none_is_closed(pts, sigma_m):
    assert choose_tests(SETUP, request(pts, sigma_m), UGV_SENSOR, CONFIG) == []


def test_features_already_measured_lose_their_value_so_the_next_test_looks_elsewhere():
    pts = wall(0.6)  # closed until both of its sides are confirmed
    first = choose_tests(SETUP, request(pts), UGV_SENSOR, CONFIG)[0]
    cov = np.tile(np.eye(2) * 0.05 ** 2, (len(pts), 1, 1))
    # measured to what the UGV confirms (T1): no longer worth as much
    sigma_c = 0.05 * math.sqrt(1 / CONFIG.measurements + CONFIG.bias_fraction ** 2)
    cov[first.covered] = np.eye(2) * sigma_c ** 2
    # still closed: the other side of the opening keeps its sigma
    second = choose_tests(SETUP, PlanRequest((3.0, 5.0), 0, pts, cov), UGV_SENSOR, CONFIG)
    assert second and not set(second[0].covered) <= set(first.covered)


# -- the ADP planner's use of them -----------------------------------------------------------

from dataclasses import replace as _replace  # noqa: E402

from gcs.planner.planners import AdpConfig, AdpPlanner  # noqa: E402


def adp(**tests) -> AdpPlanner:
    setup = _replace(SETUP, sensor=UGV_SENSOR)
    return AdpPlanner(setup, AdpConfig(cspace=CONFIG.cspace, tests=_replace(CONFIG, **tests)))


def test_the_planner_sends_the_ugv_to_the_viewpoint_facing_what_it_measures():
    pts = wall(0.6)
    planner = adp()
    plan = planner.plan(request(pts))
    assert not plan.reachable and plan.test is not None
    test = plan.test
    end, before = plan.path_m[-1], plan.path_m[-2]
    # the path ends with a short leg into the viewpoint along its heading, toward the
    # features it looks at
    assert np.allclose(end, test.viewpoint_xy_m, atol=1e-6)
    heading = math.atan2(end[1] - before[1], end[0] - before[0])
    assert abs(math.remainder(heading - test.yaw_rad, math.tau)) < 1e-6
    assert math.dist(end, before) == pytest.approx(0.2)
    fov = FieldOfView.from_sensor(UGV_SENSOR)
    assert fov.contains(*test.viewpoint_xy_m, test.yaw_rad, pts[test.covered]).all()
    # and all of it is free on the map's C-obstacles
    cob = planner.cobstacles(request(pts))
    assert cob.segments_free(plan.path_m[:-1], plan.path_m[1:]).all()


def test_a_test_is_held_until_the_ugv_is_there():
    pts = wall(0.6)
    planner = adp()
    first = planner.plan(request(pts)).test
    on_the_way = planner.plan(request(pts, ugv=(3.5, 5.2))).test
    assert on_the_way is first


def test_no_test_without_the_ugvs_sensor_or_when_tests_are_off():
    pts = wall(0.6)
    assert AdpPlanner(SETUP, AdpConfig(cspace=CONFIG.cspace)).plan(request(pts)).test is None
    setup = _replace(SETUP, sensor=UGV_SENSOR)
    off = AdpPlanner(setup, AdpConfig(cspace=CONFIG.cspace, tests=None))
    assert off.plan(request(pts)).test is None


def test_an_opening_narrower_than_the_roadmaps_cells_is_threaded():
    # confirmed (sigma 0.005): r + margin + 3 sigma = 0.215 a side; 0.5 m leaves a way 0.07 m
    # wide, which the 0.2 m roadmap's nodes and edges miss
    pts = wall(0.5)
    planner = adp()
    plan = planner.plan(request(pts, 0.005))
    assert plan.reachable and plan.test is None
    crossing = plan.path_m[np.argmin(np.abs(plan.path_m[:, 0] - 5.0))]
    assert abs(crossing[1] - 5.0) < 0.1
    cob = planner.cobstacles(request(pts, 0.005))
    assert cob.segments_free(plan.path_m[:-1], plan.path_m[1:]).all()


def channel(width_m: float, depth_m: float) -> np.ndarray:
    """A wall from x = 5 to 5 + ``depth_m`` across the arena, its boundary sampled every
    0.05 m, with a channel of ``width_m`` through it about y = 5."""
    lo, hi = 5.0 - width_m / 2, 5.0 + width_m / 2
    y = np.linspace(0.0, 10.0, 201)
    y = y[(y <= lo) | (y >= hi)]
    x = np.linspace(5.0, 5.0 + depth_m, round(depth_m / 0.05) + 1)
    faces = [np.column_stack([np.full(len(y), x0), y]) for x0 in (5.0, 5.0 + depth_m)]
    sides = [np.column_stack([x, np.full(len(x), y0)]) for y0 in (lo, hi)]
    return np.unique(np.round(np.vstack(faces + sides), 9), axis=0)


def test_a_channel_deeper_than_the_sensor_reaches_is_looked_down_from_its_mouth():
    pts = channel(0.64, 1.5)  # closed on the map (0.7 m needed), open once confirmed (0.6 m)
    best = choose_tests(SETUP, request(pts), UGV_SENSOR, CONFIG)[0]
    x, y = best.viewpoint_xy_m
    # on the UGV's side, at the channel's mouth, facing into it
    assert 4.5 < x < 5.0 and abs(y - 5.0) < 0.2 and abs(best.yaw_rad) < math.radians(60.0)
    fov = FieldOfView.from_sensor(UGV_SENSOR)
    assert fov.contains(x, y, best.yaw_rad, pts[best.covered]).all()
    # no pose about the middle of the closed stretch lies in the UGV's free space: without
    # the mouth's poses there is no test
    assert choose_tests(SETUP, request(pts), UGV_SENSOR, _replace(CONFIG, mouth_cells=0)) == []
