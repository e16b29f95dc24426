"""Generated scenarios: valid files, feasible, the same for the same seed."""

from __future__ import annotations

import dataclasses
import subprocess

from hypothesis import given, settings
from hypothesis import strategies as st

from sitl.system.scenariogen import draw, feasible, generate, scenario_toml
from sitl.system.launcher import coopnav_argv
from vehicles.scenario import PolygonObstacle, load_scenario, parse_scenario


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


def test_generated_scenarios_are_feasible_varied_and_repeatable():
    a = list(generate(3, seed=11))
    b = list(generate(3, seed=11))
    assert [scenario_toml(s) for s in a] == [scenario_toml(s) for s in b]
    assert len({s.name for s in a}) == 3
    for s in a:
        assert len(s.goals) >= 3
        assert any(isinstance(o, PolygonObstacle) for o in s.obstacles)  # a concave trap
        assert feasible(s) is not None
    assert scenario_toml(a[0]) != scenario_toml(list(generate(1, seed=12))[0])


def test_cli_generate_writes_files_that_check(tmp_path):
    out = tmp_path / "gen"
    r = subprocess.run(coopnav_argv("scenarios", "generate", "--count", "2", "--seed", "3",
                                    "--out", str(out)), capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    files = sorted(out.glob("*.toml"))
    assert len(files) == 2 and r.stdout.split() == [str(f) for f in files]
    for f in files:
        load_scenario(f)
    r = subprocess.run(coopnav_argv("scenarios", "generate", "--count", "0", "--out",
                                    str(out)), capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--count" in r.stderr and "Traceback" not in r.stderr
