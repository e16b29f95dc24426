"""Generated scenarios: valid files, feasible, the same for the same seed; the ``mixed`` draws
as they always were, and the ``passage`` family's wall with its one opening."""

from __future__ import annotations

import dataclasses
import hashlib
import subprocess

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, box
from shapely.ops import unary_union

from sitl.scenarios.generator import (MOVING_TARGETS, STATIONARY_TARGETS, TARGET_CLEARANCE_M,
                                      Family, FamilyError, draw, draw_passage, feasible, generate,
                                      scenario_toml, with_targets, write_scenarios)
from sitl.run.launcher import coopnav_argv
from sitl.cli import main
from vehicles.scenario import (PolygonObstacle, Scenario, VehicleKind, load_scenario,
                               parse_scenario)


def _without_source(s):
    return dataclasses.replace(s, source="")


def test_paper_round_trips_through_the_writer(paper):
    again = parse_scenario(scenario_toml(paper), source=paper.source)
    assert _without_source(again) == _without_source(paper)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1))
def test_any_draw_writes_a_file_that_reads_back_the_same(paper, seed):
    import numpy as np

    s = draw(np.random.default_rng(seed), paper, "d")
    text = scenario_toml(s)
    try:
        again = parse_scenario(text, source="d")
    except Exception as exc:  # a draw may break a placement rule; that is refused, not mangled
        assert "d:" in str(exc)
        return
    assert again.obstacles == s.obstacles and again.goals == s.goals
    assert scenario_toml(again) == text


@pytest.fixture(scope="module")
def mixed_seed_0() -> list[Scenario]:
    """The first ten scenarios of the mixed family for seed 0 (drawn once: each is checked
    feasible with the oracle as it is drawn)."""
    return list(generate(10, seed=0))


def test_generated_scenarios_are_feasible_varied_and_repeatable(mixed_seed_0):
    a = mixed_seed_0[:3]
    b = list(generate(3, seed=0))
    assert [scenario_toml(s) for s in a] == [scenario_toml(s) for s in b]
    assert len({s.name for s in a}) == 3
    for s in a:
        assert len(s.goals) >= 3
        assert any(isinstance(o, PolygonObstacle) for o in s.obstacles)  # a concave trap
        assert feasible(s) is not None
    assert scenario_toml(a[0]) != scenario_toml(list(generate(1, seed=12))[0])


def test_cli_generate_writes_files_that_check(tmp_path, capsys):
    out = tmp_path / "gen"
    r = subprocess.run(coopnav_argv("scenarios", "generate", "--count", "2", "--seed", "3",
                                    "--out", str(out)), capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    files = sorted(out.glob("*.toml"))
    assert len(files) == 2 and r.stdout.split() == [str(f) for f in files]
    for f in files:
        load_scenario(f)
    with pytest.raises(SystemExit) as refused:  # argparse's refusal, in this process
        main(["scenarios", "generate", "--count", "0", "--out", str(out)])
    err = capsys.readouterr().err
    assert refused.value.code == 2 and "--count" in err and "Traceback" not in err


# ------------------------------------------------------------------------------------------
# families


def test_mixed_draws_are_the_ones_published_figures_were_measured_on(mixed_seed_0):
    # `bench planners --scenarios random:50` and the published figures depend on them
    a = mixed_seed_0[:2]
    assert [(s.name, len(s.obstacles), len(s.goals), s.mission.seed) for s in a] == [
        ("random-0-000", 7, 4, 860813095), ("random-0-001", 9, 3, 302913355)]
    text = "".join(scenario_toml(s) for s in a)
    assert hashlib.sha256(text.encode()).hexdigest() == (
        "e06283e59f3f4f25a4104aac937f74829fc93f11977cf78dba864f746ba70d47")
    assert [scenario_toml(s) for s in generate(1, 0, family="mixed")] == [
        scenario_toml(a[0])]


def test_the_mixed_family_mixes_passage_walls_in(mixed_seed_0):
    kinds = ["passage" if s.description.startswith("generated passage") else "other"
             for s in mixed_seed_0]
    assert [i for i, k in enumerate(kinds) if k == "passage"] == [3, 8, 9]


def test_an_unknown_family_is_refused_naming_the_choices(tmp_path):
    with pytest.raises(FamilyError, match=r"scenario family 'maze': expected one of mixed, "
                                          r"passage, targets$"):
        generate(1, 0, family="maze")
    with pytest.raises(FamilyError):
        write_scenarios(1, 0, tmp_path / "out", family="maze")
    assert not (tmp_path / "out").exists()


def _passage_geometry(s: Scenario):
    """Measured from the obstacles alone: the wall (the obstacles that touch the arena's edge),
    whether it runs along y, the free gaps through it, and the side of it each point is on."""
    w, h = s.world.size_m
    edge = box(0.0, 0.0, w, h).exterior
    shapes = [o.polygon() for o in s.obstacles]
    wall = [g for g in shapes if g.distance(edge) < 1e-9]
    others = [g for g in shapes if g.distance(edge) >= 1e-9]
    minx, miny, maxx, maxy = unary_union(wall).bounds
    vertical = (miny, maxy) == (0.0, h)
    assert vertical or (minx, maxx) == (0.0, w), "the wall spans the arena"
    strip = box(minx, 0.0, maxx, h) if vertical else box(0.0, miny, w, maxy)
    free = strip.difference(unary_union(shapes))
    gaps = [g for g in getattr(free, "geoms", [free]) if g.area > 1e-9]
    lo, hi = (minx, maxx) if vertical else (miny, maxy)

    def side(xy) -> int:
        v = xy[0] if vertical else xy[1]
        assert not lo <= v <= hi
        return int(v > hi)
    return wall, others, strip, vertical, (hi - lo), gaps, side


def _check_passage(s: Scenario) -> None:
    w, h = s.world.size_m
    ugv = s.vehicle_of_kind(VehicleKind.ROVER)
    wall, others, strip, vertical, thickness, gaps, side = _passage_geometry(s)
    assert len(wall) == 2 and 0.2 - 1e-9 <= thickness <= 0.4 + 1e-9  # mm coordinates, in floats
    gap, = gaps  # exactly one opening
    gminx, gminy, gmaxx, gmaxy = gap.bounds
    (along, across, length) = ((gmaxy - gminy, gmaxx - gminx, h) if vertical
                               else (gmaxx - gminx, gmaxy - gminy, w))
    assert across == pytest.approx(thickness)  # it goes right through the wall
    r = ugv.radius_m
    assert 2 * r + 0.3 - 1e-9 <= along <= 2 * r + 0.5 + 1e-9
    ends = (gminy, h - gmaxy) if vertical else (gminx, w - gmaxx)
    assert min(ends) > 0.1 * length  # a real opening, not a notch at an end
    assert f"opening {along:.3f} m wide" in s.description and "passage" in s.description
    sides = [side(g.position_m) for g in s.goals]
    assert 3 <= len(sides) <= 4 and len(set(sides)) == 2  # goals on both sides of the wall,
    assert 1 - side(ugv.start_m) in sides  # so at least one beyond it from the start
    assert all(o.distance(strip) > 0.5 for o in others)  # clear of the wall and its opening


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1))
def test_any_passage_draw_has_one_opening_in_a_wall_across_and_reads_back(paper, seed):
    s = draw_passage(np.random.default_rng(seed), paper, "p")
    if s is None:  # no room for a goal on its side: generation draws again
        return
    text = scenario_toml(s)
    again = parse_scenario(text, source="p")
    assert again.obstacles == s.obstacles and again.goals == s.goals
    assert scenario_toml(again) == text
    _check_passage(again)


def test_passage_scenarios_are_feasible_repeatable_and_read_back_as_drawn():
    a = list(generate(2, seed=5, family=Family.PASSAGE))
    assert [scenario_toml(s) for s in a] == [scenario_toml(s) for s in
                                            generate(2, 5, family="passage")]
    assert [s.name for s in a] == ["passage-5-000", "passage-5-001"]
    for s in a:
        _check_passage(s)
        assert feasible(s) is not None
        assert _without_source(parse_scenario(scenario_toml(s))) == _without_source(s)
    assert scenario_toml(a[0]) != scenario_toml(next(generate(1, 6, family="passage")))


def test_cli_generates_passages_that_check(tmp_path, capsys):
    out = tmp_path / "gen"
    r = subprocess.run(coopnav_argv("scenarios", "generate", "--family", "passage", "--count",
                                    "2", "--out", str(out)), capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    files = sorted(out.glob("*.toml"))
    assert [f.name for f in files] == ["passage-0-000.toml", "passage-0-001.toml"]
    capsys.readouterr()
    assert main(["scenarios", "check", *map(str, files)]) == 0  # in this process from here on
    said = capsys.readouterr()
    assert [line.split(": ")[1].split(" ")[0] for line in said.out.splitlines()] == ["ok", "ok"]
    with pytest.raises(SystemExit) as refused:
        main(["scenarios", "generate", "--family", "maze", "--count", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert refused.value.code == 2 and "--family" in err and "passage" in err


def test_targets_scenarios_hold_moving_and_stationary_targets_clear_of_everything():
    a = list(generate(2, seed=4, family=Family.TARGETS))
    assert [scenario_toml(s) for s in a] == [scenario_toml(s) for s in
                                               generate(2, seed=4, family="targets")]
    for s in a:
        assert s.name.startswith("targets-4-")
        moving = [t for t in s.targets if t.speed_mps[1] > 0]
        assert len(moving) == MOVING_TARGETS
        assert len(s.targets) - len(moving) == STATIONARY_TARGETS
        shapes = unary_union([o.polygon() for o in s.obstacles])
        for t in s.targets:
            p = Point(t.start_m)
            assert shapes.distance(p) >= t.radius_m + TARGET_CLEARANCE_M - 1e-3
            assert all(v < min(spec.max_speed_mps for spec in s.vehicles.values())
                       for v in t.speed_mps)
        assert s.mission.time_limit_s >= 600.0
        assert parse_scenario(scenario_toml(s)).targets == s.targets  # reads back as drawn


def test_targets_can_be_given_to_any_scenario_and_detection_characteristics_are_written(paper):
    given = with_targets(np.random.default_rng(1), paper)
    assert given is not None and len(given.targets) == 3
    assert given.obstacles == paper.obstacles and given.goals == paper.goals
    ugv = paper.vehicles["ugv"]
    keen = dataclasses.replace(paper, vehicles={**paper.vehicles, "ugv": dataclasses.replace(
        ugv, sensor=dataclasses.replace(ugv.sensor, p_detect_near=0.99, p_detect_far=0.9,
                                        false_alarms_per_scan=0.0))})
    text = scenario_toml(keen)
    assert "p_detect = [0.99, 0.9]" in text and "false_alarm_rate = 0.0" in text
    assert parse_scenario(text).vehicles["ugv"].sensor == keen.vehicles["ugv"].sensor
    assert "p_detect" not in scenario_toml(paper)  # the defaults are not written
