"""Both vehicles look for the scenario's targets at every scan: detections near the truth, a
target behind an obstacle hidden from the rover but not from the quadrotor above, and the
obstacle scans the same with targets in the scenario or without."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vehicles.detection import detection_probability
from vehicles.scenario import VehicleKind, parse_scenario, resolve_scenario
from sitl.sim.harness import Harness
from sitl.vehicle.autopilot import AutopilotConfig
from sitl.run.launcher import free_port
from sitl.vehicle.process import SitlOptions, build_vehicle
from sitl.vehicle.simvehicle import SimVehicle, detect_rng, sight_blocked, vehicle_rng
from sitl.vehicle.targets import TargetTruth

PAPER_TEXT = resolve_scenario("paper").read_text()
#: a still target 0.3 m ahead of the rover placed by ``place`` (0.2 m short of rectangle 0)
TARGET = (1.9, 1.2)
NEAR_TARGET = """
[[targets]]
start = [1.9, 1.2]
radius = 0.08
speed = [0.0, 0.0]
dwell = [1.0, 2.0]
heading = 0.0
"""


def with_targets(block: str):
    return parse_scenario(PAPER_TEXT + block, "targets.toml")


def place(h: Harness, rover_pose=(1.6, 1.2, 0.0), uav_xy=(2.0, 1.0)) -> None:
    """The rover (at rest, so it stays) and the quadrotor (on the ground) where they look."""
    rover, quad = h.vehicles["ugv"], h.vehicles["uav"]
    x, y, yaw = rover_pose
    rover.state = replace(rover.state, x_m=x, y_m=y, yaw_rad=yaw)
    quad.state = replace(quad.state, pos_enu_m=(uav_xy[0], uav_xy[1], 0.0))


def test_target_scans_come_with_every_scan_and_see_the_target_near_its_truth():
    scenario = with_targets(NEAR_TARGET)
    h = Harness(scenario)
    place(h)
    h.run_for(30.0)
    for name in ("ugv", "uav"):
        vehicle = h.vehicles[name]
        scans, looks = vehicle.take_scans(), vehicle.take_target_scans()
        assert len(looks) == len(scans) == pytest.approx(30.0 * 5.0, abs=1)
        assert [s.stamp_s for s in looks] == [s.stamp_s for s in scans]
        assert [s.seq for s in looks] == list(range(1, len(looks) + 1))
        sensor = vehicle.spec.sensor
        fov = sensor.fov_rad if name == "ugv" else 2 * math.pi
        assert all(s.view == (sensor.range_m, fov) and s.sigma_m == sensor.sigma_m
                   and s.vehicle == name and s.pose[:2] == scans[0].pose[:2] for s in looks)
        true = np.vstack([s.points_m[s.true_target == 0] for s in looks])
        assert np.all(np.hypot(*(true - TARGET).T) < 4.5 * sensor.sigma_m)
        seen = np.mean([bool(np.any(s.true_target == 0)) for s in looks])
        want = detection_probability(np.array([math.dist(scans[0].pose[:2], TARGET)]), sensor)
        assert seen == pytest.approx(float(want[0]), abs=0.12)  # 150 looks: sd < 0.035
        assert vehicle.take_target_scans() == []


def test_obstacle_scans_are_the_same_with_targets_in_the_scenario_or_without(paper):
    plain, among = Harness(paper, seed=3), Harness(with_targets(NEAR_TARGET), seed=3)
    for h in (plain, among):
        place(h)
        h.run_for(10.0)
    for name in ("ugv", "uav"):
        a, b = plain.vehicles[name].take_scans(), among.vehicles[name].take_scans()
        assert len(a) == len(b) > 40 and all(x.same_as(y) for x, y in zip(a, b))
        assert sum(len(s.points_m) for s in a) > 100  # they did see (and draw noise for) walls
        assert plain.vehicles[name].take_target_scans() == []
        assert len(among.vehicles[name].take_target_scans()) == len(b)


def test_a_scenario_without_targets_draws_nothing_for_them(paper):
    h = Harness(paper, seed=5)
    place(h)
    h.run_for(5.0)
    for name, vehicle in h.vehicles.items():
        assert vehicle.targets is None and vehicle.take_target_scans() == []
        fresh = detect_rng(5, vehicle.autopilot.config.sysid)
        assert vehicle.detect_rng.bit_generator.state == fresh.bit_generator.state


def test_a_target_behind_an_obstacle_is_hidden_from_the_rover_not_from_above():
    wall = with_targets("").obstacles[4]  # 1.6 m x 0.5 m, turned 20 degrees
    cx, cy = wall.center_m
    nx, ny = -math.sin(wall.yaw_rad), math.cos(wall.yaw_rad)  # its short axis
    rover_xy = (cx - 0.42 * nx, cy - 0.42 * ny)  # 0.02 m of its disk short of the south face
    target = (cx + 0.34 * nx, cy + 0.34 * ny)  # 0.03 m of its disk short of the north face
    scenario = with_targets(f"""
[[targets]]
start = [{target[0]!r}, {target[1]!r}]
radius = 0.06
speed = [0.0, 0.0]
dwell = [1.0, 2.0]
heading = 0.0
""")
    h = Harness(scenario)
    place(h, rover_pose=(*rover_xy, wall.yaw_rad + math.pi / 2), uav_xy=target)
    assert sight_blocked(h.vehicles["ugv"].boundaries, rover_xy, np.array([target])).tolist() \
        == [True]
    h.run_for(20.0)
    rover_looks = h.vehicles["ugv"].take_target_scans()
    uav_looks = h.vehicles["uav"].take_target_scans()
    assert len(rover_looks) == len(uav_looks) > 90
    assert not any(np.any(s.true_target == 0) for s in rover_looks)  # p_far 0.6 if it could
    assert sum(bool(np.any(s.true_target == 0)) for s in uav_looks) > 0.8 * len(uav_looks)


def test_sight_lines_are_blocked_only_by_what_lies_before_the_point(paper):
    boundaries = Harness(paper).vehicles["ugv"].boundaries
    origin = (1.6, 1.2)  # 0.5 m west of rectangle 0, which spans x 2.1 to 3.1
    blocked = sight_blocked(boundaries, origin, np.array([[2.0, 1.2], [3.3, 1.2], [1.6, 2.5],
                                                          [3.3, 2.4]]))  # over its corner
    assert blocked.tolist() == [False, True, False, False]
    assert sight_blocked(boundaries, origin, np.empty((0, 2))).shape == (0,)


def test_a_vehicle_among_targets_needs_its_own_stream(paper):
    scenario = with_targets(NEAR_TARGET)
    spec = scenario.vehicles["ugv"]
    with pytest.raises(ValueError, match="detect_rng"):
        SimVehicle(spec, scenario, AutopilotConfig(sysid=2), vehicle_rng(1, 2),
                   targets=TargetTruth.of(scenario, 1))


def test_a_vehicle_process_is_built_with_the_targets_and_its_detection_stream(tmp_path):
    path = tmp_path / "targets.toml"
    path.write_text(PAPER_TEXT + NEAR_TARGET)
    opts = SitlOptions(kind=VehicleKind.ROVER, scenario=str(path), sysid=2,
                       mavlink=f"udpout:127.0.0.1:{free_port()}", seed=9)
    vehicle = build_vehicle(opts)
    assert vehicle.targets is not None and len(vehicle.targets) == 1
    assert vehicle.detect_rng.random() == detect_rng(9, 2).random()
    plain = tmp_path / "plain.toml"
    plain.write_text(PAPER_TEXT)
    assert build_vehicle(replace(opts, scenario=str(plain))).targets is None
