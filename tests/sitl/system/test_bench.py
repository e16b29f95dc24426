"""``coopnav bench sitl``, ``bench fusion``, ``bench planners`` and ``bench system``: what they run
and report."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fusion.obstacle_map import MapConfig
from sitl.system.bench import truth_association
from sitl.system.launcher import coopnav_argv
from vehicles.geometry import ObstacleField
from vehicles.scenario import RectangleObstacle
from vehicles.sensors import Scan

@pytest.mark.integration
def test_bench_sitl_reports_each_vehicle(tmp_path):
    out = tmp_path / "bench.json"
    result = subprocess.run(coopnav_argv("bench", "sitl", "--speedups", "10,20", "--json",
                                         str(out)), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert set(data["summary"]) == {"quadrotor", "rover"}
    runs = data["runs"]
    assert [(r["vehicle"], r["speedup"]) for r in runs] == [
        ("uav", 10.0), ("uav", 20.0), ("ugv", 10.0), ("ugv", 20.0)]
    for r in runs:
        assert 0.0 < r["cpu_share"] <= 1.5
        if r["completed"]:
            assert len(r["reached_m"]) == 4
    assert "max speedup" in result.stdout


@pytest.mark.integration
def test_bench_fusion_prints_and_writes_its_figures(tmp_path):
    out = tmp_path / "fusion.json"
    result = subprocess.run(coopnav_argv("bench", "fusion", "--json", str(out)),
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    for key in ("rmse_kalman_m", "rmse_last_m", "crlb_m", "points_per_s",
                "rmse_truth_association_m", "crlb_truth_association_m"):
        assert data[key] > 0.0, key
    assert data["collisions"] == 0
    assert data["features"] > 100
    # fused with the sensors' noise, the map is well inside the paper's rule's error, and no
    # estimate beats the Cramer-Rao figure of its own measurement counts
    assert data["rmse_kalman_m"] < data["rmse_last_m"]
    assert data["rmse_kalman_m"] > data["crlb_m"]
    assert data["rmse_truth_association_m"] > data["crlb_truth_association_m"]
    assert "kalman / CRLB" in result.stdout and "truth-association" in result.stdout


def test_truth_association_on_an_isolated_face_reaches_the_cramer_rao_figure():
    # one long face far from any other boundary: associating by the truth is unbiased there
    scenario_obstacles = (RectangleObstacle((5.0, 5.0), (4.0, 2.0), 0.0),)
    truth = ObstacleField(scenario_obstacles)
    rng = np.random.default_rng(7)
    x = np.arange(3.5, 6.5, 0.05)
    face = np.column_stack([x, np.full_like(x, 4.0)])
    scans = [Scan("uav", "downward_footprint", k, 0.2 * k, (5.0, 3.0, 2.0, 0.0), 0.15,
                  face + rng.normal(0.0, 0.15, face.shape)) for k in range(30)]
    rmse, crlb = truth_association(scans, truth, MapConfig())
    assert crlb == pytest.approx(0.15 / np.sqrt(60), rel=0.2)  # about 60 points a bin
    assert rmse / crlb == pytest.approx(1.0, abs=0.3)


@pytest.mark.integration
def test_bench_planners_prints_a_row_per_planner_and_writes_json(tmp_path):
    out = tmp_path / "planners.json"
    result = subprocess.run(coopnav_argv("bench", "planners", "--planner", "potential,oracle",
                                         "--scenarios", "paper", "--json", str(out)),
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert any(line.startswith("potential") for line in lines)
    assert any(line.startswith("oracle") for line in lines)
    assert "potential paper: stalled between goal 1 and goal 2" in " ".join(result.stdout.split())
    data = json.loads(out.read_text())
    for name in ("potential", "oracle"):
        row = data["planners"][name]
        for key in ("success_rate", "time_ratio_median", "collisions", "replan_p95_ms",
                    "realtime_factor"):
            assert key in row
        entry = row["scenarios"]["paper"]
        assert {"success", "completion_time_s", "oracle_time_s"} <= set(entry)
    assert data["planners"]["oracle"]["success_rate"] == 1.0
    assert data["planners"]["potential"]["scenarios"]["paper"]["success"] is False
    assert data["planners"]["potential"]["scenarios"]["paper"]["oracle_time_s"] > 60.0


@pytest.mark.parametrize("args, message", [
    (("--planner", "astar"), "--planner: 'astar' is not one of adp, potential, oracle"),
    (("--scenarios", "random:x"), "expected random:N"),
    (("--scenarios", "nosuch.toml"), "nosuch.toml"),
])
def test_bench_planners_refuses_bad_arguments_in_one_line(args, message):
    result = subprocess.run(coopnav_argv("bench", "planners", *args), capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 2
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_bench_planners_names_the_bad_file_in_a_directory(tmp_path, paper):
    (tmp_path / "good.toml").write_text(Path(paper.source).read_text())
    (tmp_path / "bad.toml").write_text(Path(paper.source).read_text().replace(
        "radius = 0.6", 'radius = "wide"'))
    result = subprocess.run(coopnav_argv("bench", "planners", "--scenarios", str(tmp_path)),
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    line = result.stderr.strip()
    assert "bad.toml" in line and "obstacles[3].radius" in line and "\n" not in line


@pytest.mark.integration
def test_bench_system_runs_the_multi_process_mission_at_each_speedup(tmp_path):
    out = tmp_path / "system.json"
    result = subprocess.run(coopnav_argv("bench", "system", "--speedup", "20", "--out",
                                         str(tmp_path / "runs"), "--json", str(out)),
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    run, = json.loads(out.read_text())["runs"]
    assert run["speedup"] == "20" and run["goals"] == 4 and run["goal_times_s"]
    assert run["realtime_factor"] > 1.0 and Path(run["log"]).is_file()
    assert set(run["cpu_share"]) == {"record", "fusion", "uav", "ugv", "gcs"}
    assert "achieved" in result.stdout and " 20x" in result.stdout
