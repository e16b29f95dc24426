"""The scenario loader: the reference file, and every refusal as one line naming the field."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vehicles.scenario import (CircleObstacle, PolygonObstacle, RectangleObstacle,
                               ScenarioError, VehicleKind, builtin_scenarios, load_scenario,
                               parse_scenario, resolve_scenario)

PAPER_TEXT = resolve_scenario("paper").read_text()
SHARED_PAPER = Path(__file__).resolve().parents[3] / "shared" / "scenarios" / "paper.toml"


def test_paper_loads_as_typed_records(paper):
    assert paper.name == "paper"
    assert paper.world.size_m == (10.0, 10.0)
    assert paper.world.origin.lat_deg == pytest.approx(35.0841)
    kinds = [type(o) for o in paper.obstacles]
    assert kinds == [RectangleObstacle, RectangleObstacle, PolygonObstacle, CircleObstacle,
                     RectangleObstacle]
    assert paper.obstacles[4].yaw_rad == pytest.approx(math.radians(20.0))
    assert [g.position_m for g in paper.goals] == [(2.2, 4.5), (8.0, 4.5), (8.6, 9.0), (1.6, 8.8)]
    uav, ugv = paper.vehicles["uav"], paper.vehicles["ugv"]
    assert uav.kind is VehicleKind.QUADROTOR and uav.altitude_m == 2.0
    assert ugv.kind is VehicleKind.ROVER and ugv.max_yaw_rate_radps == pytest.approx(math.pi / 2)
    assert ugv.sensor.fov_rad == pytest.approx(math.radians(45.0))
    assert uav.sensor.sigma_m == 0.15 and ugv.sensor.sigma_m == 0.05
    assert paper.mission.time_limit_s == 400.0 and paper.mission.known_obstacles == ()


def test_records_are_immutable(paper):
    with pytest.raises(AttributeError):
        paper.name = "x"  # type: ignore[misc]
    with pytest.raises(TypeError):
        paper.vehicles["x"] = paper.vehicles["uav"]  # type: ignore[index]


def test_builtin_name_and_shipped_copy():
    assert "paper" in builtin_scenarios()
    if SHARED_PAPER.exists():
        assert PAPER_TEXT == SHARED_PAPER.read_text()


def _edit(old: str, new: str) -> str:
    assert old in PAPER_TEXT, old
    return PAPER_TEXT.replace(old, new, 1)


BAD_CASES = [
    ("missing field", _edit('name = "paper"\n', ""), "name", "missing"),
    ("missing nested field", _edit("max_speed = 0.25\n", ""), "vehicles.ugv.max_speed", "missing"),
    ("wrong type", _edit("size = [10.0, 10.0]", 'size = "big"'), "world.size",
     "an array of 2 numbers"),
    ("wrong number type", _edit("radius = 0.6", 'radius = "0.6"'), "obstacles[3].radius",
     "a number"),
    ("not simple", _edit("[4.6, 3.4]]", "[4.6, 3.4], [7.0, 4.0]]"), "obstacles[2].points",
     "simple polygon"),
    ("goal in obstacle", _edit("position = [8.0, 4.5]", "position = [6.0, 4.5]"),
     "goals[1].position", "inside obstacles[2]"),
    ("goal outside arena", _edit("position = [1.6, 8.8]", "position = [1.6, 10.8]"),
     "goals[3].position", "inside the arena"),
    ("unknown obstacle type", _edit('type = "circle"', 'type = "hexagon"'), "obstacles[3].type",
     "one of rectangle, polygon, circle"),
    ("unknown field", _edit('yaw = 0.0\n', 'yaw = 0.0\ncolour = "red"\n'), "obstacles[0].colour",
     "no such field"),
    ("unknown vehicle kind", _edit('kind = "rover"', 'kind = "boat"'), "vehicles.ugv.kind",
     "one of quadrotor, rover"),
    ("obstacle index", _edit("known_obstacles = []", "known_obstacles = [7]"),
     "mission.known_obstacles[0]", "an obstacle index"),
    ("not toml", PAPER_TEXT + "\n[[[", "toml", "valid TOML"),
]


UGV_SENSOR = "sensor = { range = 0.75, fov = 45.0, sigma = 0.05, rate = 5.0 }"


def _target(start="[1.5, 3.0]", radius="0.2", speed="[0.05, 0.2]", dwell="[2.0, 6.0]",
            extra="") -> str:
    return PAPER_TEXT + (f"\n[[targets]]\nstart = {start}\nradius = {radius}\nspeed = {speed}\n"
                         f"dwell = {dwell}\nheading = 30.0\n{extra}")


def _ugv_sensor(extra: str) -> str:
    return _edit(UGV_SENSOR, UGV_SENSOR[:-2] + ", " + extra + " }")


BAD_CASES += [
    ("p_detect above 1", _ugv_sensor("p_detect = [1.2, 0.5]"), "vehicles.ugv.sensor.p_detect",
     "0 <= p_far <= p_near <= 1"),
    ("p_far above p_near", _ugv_sensor("p_detect = [0.5, 0.6]"), "vehicles.ugv.sensor.p_detect",
     "0 <= p_far <= p_near <= 1"),
    ("p_far below 0", _ugv_sensor("p_detect = [0.5, -0.1]"), "vehicles.ugv.sensor.p_detect",
     "0 <= p_far <= p_near <= 1"),
    ("p_detect not a pair", _ugv_sensor("p_detect = [0.9]"), "vehicles.ugv.sensor.p_detect",
     "an array of 2 numbers"),
    ("negative false alarms", _ugv_sensor("false_alarm_rate = -0.1"),
     "vehicles.ugv.sensor.false_alarm_rate", "a number >= 0"),
    ("unknown sensor field", _ugv_sensor("colour = 1"), "vehicles.ugv.sensor.colour",
     "no such field"),
    ("target speeds reversed", _target(speed="[0.2, 0.1]"), "targets[0].speed", "min <= max"),
    ("target negative speed", _target(speed="[-0.1, 0.1]"), "targets[0].speed[0]", ">= 0"),
    ("target as fast as a vehicle", _target(speed="[0.1, 0.25]"), "targets[0].speed",
     "below the sensors' top speed (vehicles.ugv.max_speed = 0.25), got 0.25"),
    ("target zero dwell", _target(dwell="[0.0, 2.0]"), "targets[0].dwell", "0 < t_min <= t_max"),
    ("target dwell reversed", _target(dwell="[3.0, 2.0]"), "targets[0].dwell", "min <= max"),
    ("target outside arena", _target(start="[11.0, 3.0]"), "targets[0].start",
     "inside the arena"),
    ("target in obstacle", _target(start="[5.0, 3.2]"), "targets[0].start",
     "inside obstacles[2]"),
    ("target disk over the edge", _target(start="[0.1, 3.0]"), "targets[0].start",
     "a target disk of radius 0.2 inside the arena"),
    ("target disk on a circle", _target(start="[3.4, 6.65]"), "targets[0].start",
     "overlapping obstacles[3]"),
    ("target unknown field", _target(extra="colour = 1\n"), "targets[0].colour",
     "no such field"),
]


@pytest.mark.parametrize("case,text,field,expected", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_scenario_refused_with_one_line(tmp_path, case, text, field, expected):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: {field}: "), message
    assert expected in message
    assert info.value.field == field


def test_detection_characteristics_default_and_read():
    paper = parse_scenario(PAPER_TEXT)
    for v in paper.vehicles.values():
        assert (v.sensor.p_detect_near, v.sensor.p_detect_far,
                v.sensor.false_alarms_per_scan) == (0.95, 0.6, 0.01)
    ugv = parse_scenario(_ugv_sensor("p_detect = [0.8, 0.0], false_alarm_rate = 0")
                         ).vehicles["ugv"].sensor
    assert (ugv.p_detect_near, ugv.p_detect_far, ugv.false_alarms_per_scan) == (0.8, 0.0, 0.0)
    assert ugv.range_m == 0.75 and ugv.rate_hz == 5.0


def test_targets_are_read_and_a_still_one_is_allowed():
    target, = parse_scenario(_target(speed="[0.0, 0.0]")).targets
    assert target.start_m == (1.5, 3.0) and target.radius_m == 0.2
    assert target.speed_mps == (0.0, 0.0) and target.dwell_s == (2.0, 6.0)
    assert target.heading_rad == pytest.approx(math.radians(30.0))
    # a disk that just touches an obstacle or the arena's edge is clear of it
    assert parse_scenario(_target(start="[0.2, 3.0]")).targets[0].start_m == (0.2, 3.0)
    assert parse_scenario(_target(start="[3.4, 6.6]", radius="0.2")).targets


def test_missing_file_and_unknown_name(tmp_path):
    with pytest.raises(ScenarioError, match="readable file"):
        load_scenario(tmp_path / "none.toml")
    with pytest.raises(ScenarioError, match="one of: .*paper"):
        load_scenario("no-such-scenario")


_values = st.one_of(st.none(), st.booleans(), st.integers(-5, 50), st.floats(-20, 20),
                    st.text(max_size=5), st.lists(st.floats(-2, 12), max_size=4))


def _toml_value(v) -> str:
    if v is None:
        return "[]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"
    return repr(v)


_assignments = [m for m in re.finditer(r"^(\s*)([a-z_]+) = (.*)$", PAPER_TEXT, re.M)]


@settings(max_examples=150, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(index=st.integers(0, len(_assignments) - 1), value=_values)
def test_any_single_field_change_is_loaded_or_refused_cleanly(index, value):
    m = _assignments[index]
    text = PAPER_TEXT[:m.start(3)] + _toml_value(value) + PAPER_TEXT[m.end(3):]
    try:
        parse_scenario(text, "mutated.toml")
    except ScenarioError as exc:
        assert str(exc).startswith("mutated.toml: ") and "\n" not in str(exc)


@settings(max_examples=100, deadline=None)
@given(st.text(max_size=200))
def test_arbitrary_text_never_crashes(text):
    try:
        parse_scenario(text, "x.toml")
    except ScenarioError:
        pass
