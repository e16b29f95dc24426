"""``coopnav bench sitl``, ``bench fusion``, ``bench planners``, ``bench system`` and ``bench
targets``: what they run and report."""

from __future__ import annotations

import dataclasses
import io
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fusion.mapping.config import MapConfig
from sitl.bench.fusion_sitl import truth_association
from sitl.bench.planners import bench_planners, resolve_scenarios
from sitl.cli import main
from sitl.run.launcher import coopnav_argv
from short_missions import SHORT, SHORT_TARGETS
from sitl.scenarios.generator import scenario_toml
from vehicles.geometry import ObstacleField
from vehicles.scenario import RectangleObstacle, load_scenario, parse_scenario
from vehicles.sensors import Scan

@pytest.mark.integration
def test_bench_sitl_reports_each_vehicle(tmp_path):
    out = tmp_path / "bench.json"
    result = subprocess.run(coopnav_argv("bench", "sitl", "--speedups", "20,40", "--json",
                                         str(out)), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    assert set(data["summary"]) == {"quadrotor", "rover"}
    runs = data["runs"]
    assert [(r["vehicle"], r["speedup"]) for r in runs] == [
        ("uav", 20.0), ("uav", 40.0), ("ugv", 20.0), ("ugv", 40.0)]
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
    assert "kalman / CRLB" in result.stdout and "kalman / truth-association" in result.stdout
    # where the error is: each of paper's five obstacles, with both estimates' features
    assert [e["obstacle"] for e in data["by_obstacle"]] == [0, 1, 2, 3, 4]
    assert all(e["features"] > 10 and e["truth_features"] > 10 for e in data["by_obstacle"])
    assert "per obstacle" in result.stdout and "2 polygon" in result.stdout
    # the Kalman covariance alone does not know the bias where noise bands overlap: a margin
    # had to cover it; with the bias allowance (K3) the C-space's small margin does
    by, bias, kalman = data["bias_by_source"], data["bias"], data["bias_kalman"]
    assert set(by) >= {"uav", "uav+ugv"} and bias["features"] == data["features"]
    assert kalman["margin_needed_m"] > 0.05 and kalman["beyond_k_sigma"] > 10
    assert bias["margin_needed_m"] <= bias["margin_m"] < kalman["margin_needed_m"]
    assert bias["beyond_k_sigma"] < kalman["beyond_k_sigma"]
    assert "margin needed" in result.stdout and "Kalman covariance alone" in result.stdout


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
    (("--scenarios", "passage:0"), "expected passage:N with N >= 1"),
    (("--scenarios", "nosuch.toml"), "nosuch.toml"),
])
def test_bench_planners_refuses_bad_arguments_in_one_line(args, message, capsys):
    # the command line's own entry, in this process (the next test runs it as a process)
    assert main(["bench", "planners", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_bench_planners_names_the_bad_file_in_a_directory(tmp_path, paper):
    (tmp_path / "good.toml").write_text(Path(paper.source).read_text())
    (tmp_path / "bad.toml").write_text(Path(paper.source).read_text().replace(
        "radius = 0.6", 'radius = "wide"'))
    result = subprocess.run(coopnav_argv("bench", "planners", "--scenarios", str(tmp_path)),
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    line = result.stderr.strip()
    assert "bad.toml" in line and "obstacles[3].radius" in line and "\n" not in line


def test_passage_specs_name_generated_passage_scenarios():
    sources = resolve_scenarios("passage:2", seed=3)
    assert [s.name for s in sources] == ["passage-3-000", "passage-3-001"]
    assert all("passage" in s.text and s.source == "passage seed 3" for s in sources)


def test_bench_planners_skips_a_scenario_the_oracle_cannot_solve_and_flies_the_rest(
        tmp_path, paper):
    # paper with a wall from the arena's bottom edge to its top one, no opening: goal 2 is
    # beyond it
    wall = RectangleObstacle((7.0, 5.0), (0.3, 10.0), 0.0)
    walled = dataclasses.replace(paper, name="walls", obstacles=(*paper.obstacles, wall))
    (tmp_path / "walls.toml").write_text(scenario_toml(walled))
    out, json_path = io.StringIO(), tmp_path / "bench.json"
    status = bench_planners("oracle", f"paper,{tmp_path / 'walls.toml'}", 0, 1, json_path,
                            out=out)
    assert status == 0
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("planners on 1 scenario(s) (1 skipped: no oracle path);")
    row, = (line.split() for line in lines if line.startswith("oracle"))
    assert row[1] == "100%"
    assert ("  skipped walls.toml: the oracle finds no collision-free path to goal 2 at "
            "(8, 4.5)") in lines
    data = json.loads(json_path.read_text())
    assert data["scenarios"] == ["paper"]
    assert list(data["planners"]["oracle"]["scenarios"]) == ["paper"]
    assert data["planners"]["oracle"]["missions"] == 1
    skipped, = data["skipped"]
    assert skipped["scenario"] == "walls.toml" and "goal 2 at (8, 4.5)" in skipped["reason"]


@pytest.mark.integration
def test_bench_system_runs_the_multi_process_mission_at_each_speedup(tmp_path):
    out = tmp_path / "system.json"
    result = subprocess.run(coopnav_argv("bench", "system", "--speedup", "20", "--scenario",
                                         SHORT, "--out", str(tmp_path / "runs"), "--json",
                                         str(out)),
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    run, = json.loads(out.read_text())["runs"]
    assert run["speedup"] == "20" and run["goals"] == 2 and run["goal_times_s"]
    assert run["realtime_factor"] > 1.0 and Path(run["log"]).is_file()
    assert set(run["cpu_share"]) == {"record", "fusion", "uav", "ugv", "gcs"}
    assert "achieved" in result.stdout and " 20x" in result.stdout
    # where each process's round went: its rounds, and wall ms waiting, working and sending
    assert set(run["rounds"]) == {"record", "fusion", "uav", "ugv", "gcs"}
    for name, split in run["rounds"].items():
        assert split["rounds"] > 10, name
        assert split["wait_ms"] > 0.0 and split["work_ms"] > 0.0 and split["send_ms"] > 0.0
    assert "wall ms waiting / working / sending" in result.stdout


def test_feature_bias_measures_depth_inside_against_k_sigma():
    from gcs.planner.cspace import CSpaceConfig
    from sitl.bench.fusion_sitl import feature_bias
    from vehicles.geometry import ObstacleField
    from vehicles.scenario import RectangleObstacle

    truth = ObstacleField((RectangleObstacle((5.0, 5.0), (2.0, 2.0), 0.0),))  # x, y in 4..6
    pts = np.array([[4.2, 5.0],    # 0.2 m inside, sigma 0.02: needs 0.2 - 0.06 = 0.14 m
                    [4.05, 5.0],   # 0.05 m inside, sigma 0.02: 3 sigma covers it
                    [3.9, 5.0]])   # 0.1 m outside: no depth inside, but beyond 3 sigma
    cov = np.tile(np.eye(2) * 0.02 ** 2, (3, 1, 1))
    bias = feature_bias(pts, cov, truth, CSpaceConfig(k_sigma=3.0, margin_m=0.15))
    assert bias.features == 3
    assert bias.max_inside_m == pytest.approx(0.2)
    assert bias.margin_needed_m == pytest.approx(0.14)
    assert bias.beyond_k_sigma == 2 and bias.margin_m == 0.15
    none = feature_bias(np.empty((0, 2)), np.empty((0, 2, 2)), truth)
    assert (none.features, none.max_inside_m, none.margin_needed_m) == (0, 0.0, 0.0)


@pytest.mark.integration
def test_bench_targets_prints_the_team_against_both_baselines_and_writes_json(tmp_path):
    out = tmp_path / "targets.json"
    # a short targets mission (the shipped targets scenario's figures are the benchmark's own:
    # coopnav bench targets --scenarios targets,random:20, docs/benchmarks.md)
    result = subprocess.run(coopnav_argv("bench", "targets", "--scenarios", SHORT_TARGETS,
                                         "--json", str(out)),
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    rows = [line.split()[0] for line in result.stdout.splitlines()
            if line[:1].strip() and line.split()[0] in ("adp", "ugv-only", "lawnmower")]
    assert rows == ["adp", "ugv-only", "lawnmower"]  # the team first
    data = json.loads(out.read_text())
    assert list(data["planners"]) == ["adp", "ugv-only", "lawnmower"]
    for row in data["planners"].values():
        for key in ("success_rate", "detected_fraction", "first_detection_s_median",
                    "tracked_fraction_median", "track_rmse_m_median"):
            assert key in row and key in row["scenarios"]["short_targets"]
        assert len(row["scenarios"]["short_targets"]["targets"]) == 2
    adp = data["planners"]["adp"]
    assert adp["success_rate"] == 1.0 and adp["detected_fraction"] == 1.0
    assert adp["track_rmse_m_median"] < 0.5
    for m in adp["scenarios"]["short_targets"]["targets"]:  # each found, then met by the UGV
        assert m["first_detection_s"] <= m["ugv_measured_s"] and m["tracked_fraction"] > 0.0
    # the copter's lawnmower sweep covers the whole arena: every target found
    assert data["planners"]["lawnmower"]["detected_fraction"] == 1.0


def test_bench_targets_gives_a_scenario_without_targets_the_targets_familys():
    from sitl.bench.targets import give_targets

    sources = resolve_scenarios("paper,targets", seed=0)
    given = give_targets(sources, seed=0)
    paper, targets = (parse_scenario(s.text) for s in given)
    assert len(paper.targets) == 3 and paper.obstacles == load_scenario("paper").obstacles
    assert given[1].text == sources[1].text  # a scenario with targets keeps its own
    assert give_targets(sources, seed=0) == given  # the same seed, the same targets
