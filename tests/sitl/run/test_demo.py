"""``coopnav demo`` (what ``make run`` runs) and the command line's error handling."""

from __future__ import annotations

import json
import re
import subprocess

import numpy as np
import pytest

from vehicles.geometry import ObstacleField
from sitl.cli import main
from sitl.run.demo import PAPER_DEMO_WAYPOINTS_M
from sitl.run.launcher import coopnav_argv


def test_demo_route_is_clear_of_obstacles(paper):
    field = ObstacleField(paper.obstacles)
    route = [paper.vehicles["ugv"].start_m, *PAPER_DEMO_WAYPOINTS_M]
    radius = paper.vehicles["ugv"].radius_m
    for a, b in zip(route, route[1:]):
        for s in np.linspace(0.0, 1.0, 200):
            x, y = np.add(a, s * np.subtract(b, a))
            assert field.clearance_m(x, y) > radius + 0.1


@pytest.mark.integration
def test_demo_flies_both_vehicles_and_writes_log_and_plot(tmp_path):
    result = subprocess.run(coopnav_argv("demo", "--speedup", "20", "--out", str(tmp_path)),
                            capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "demo: mission complete" in result.stdout
    log = re.search(r"^log:\s+(\S+)$", result.stdout, re.M).group(1)
    plot = re.search(r"^plot:\s+(\S+)$", result.stdout, re.M).group(1)
    rows = [json.loads(line) for line in open(log)]
    reached = {(r["vehicle"], r["seq"]) for r in rows if r["msg"] == "MISSION_ITEM_REACHED"}
    assert reached == {(v, s) for v in ("uav", "ugv") for s in (1, 2, 3, 4)}
    with open(plot, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_scenarios_check_prints_one_line_per_file(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[world]\nsize = [1, 2, 3]\n")
    assert main(["scenarios", "check", "paper", str(bad)]) == 2
    out = capsys.readouterr().out.strip().splitlines()
    assert out[0].startswith("paper: ok (5 obstacles, 4 goals, 2 vehicles)")
    assert out[1] == f"{bad}: name: a value (missing)"


def test_bad_arguments_are_one_line(capsys):
    with pytest.raises(SystemExit) as info:
        main(["demo", "--speedup", "-3"])
    assert info.value.code == 2
    assert "--speedup: expected a number > 0, got '-3'" in capsys.readouterr().err
    assert main(["demo", "--scenario", "nowhere"]) == 2
    assert "coopnav: error: nowhere: scenario: a .toml file or one of: paper" in \
        capsys.readouterr().err
