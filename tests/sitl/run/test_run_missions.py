"""``coopnav run`` on short missions that each show one behaviour whole: the potential field's
stall (the paper's Fig. 3 in little), an opening the planner's test decision confirms, targets
detected, tracked and measured. Real processes, MAVLink, zenoh and MCAP on loopback."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from gcs.log.mcaplog import read_log
from gcs.log.measures import measures
from short_missions import SHORT_CUP, SHORT_PASSAGE, SHORT_TARGETS
from coopnav_runs import DEADLINE_WALL_S, flown

pytestmark = [pytest.mark.integration, pytest.mark.timeout(600)]


def test_the_potential_field_ugv_stalls_and_the_run_says_where(tmp_path):
    # the paper's Fig. 3 in little (the paper's own is the harness's and bench planners' test)
    code, stdout, _ = flown(tmp_path, "--scenario", SHORT_CUP, "--planner", "potential",
                            "--speedup", "max")
    assert code == 1, stdout
    assert "mission FAILED: stalled between goal 1 and goal 2" in stdout


def test_a_passage_mission_flies_through_the_opening_its_test_decisions_confirm(tmp_path):
    # a wall whose one opening the UAV's features close: the planner sends the UGV to look,
    # and the opening confirmed is the way the rover goes (the passage family's figures over
    # 50 generated scenarios are coopnav bench planners --scenarios passage:50's)
    code, stdout, run_dir = flown(tmp_path / "run", "--scenario", SHORT_PASSAGE, "--planner",
                                  "adp", "--speedup", "max")
    assert code == 0, stdout
    events = [m.data for m in read_log(run_dir / "run.mcap").on("coopnav/gcs/events")]
    kinds = [e["kind"] for e in events]
    assert "test" in kinds and "opening" in kinds
    assert kinds.index("test") < kinds.index("opening") < kinds.index("end")
    test = events[kinds.index("test")]
    assert "test decision: ugv to" in test["text"] and test["data"]["covered"] >= 1
    assert "confirmed: measured width" in events[kinds.index("opening")]["text"]
    assert events[kinds.index("end")]["data"]["status"] == "succeeded"
    # and replay lists them from the log
    replay = subprocess.run([sys.executable, "-m", "sitl", "replay", str(run_dir / "run.mcap")],
                            capture_output=True, text=True, timeout=DEADLINE_WALL_S)
    assert replay.returncode == 0, replay.stderr
    assert "test decisions" in replay.stdout and "confirmed: measured width" in replay.stdout


def test_a_targets_mission_detects_tracks_and_measures_every_target(tmp_path):
    """``coopnav run`` on a short targets mission at --speedup max: the team finds the moving
    target and the stationary one, the UGV's sensor meets each, and the log holds the truth,
    every look and the tracks, from which replay prints the per-target measures (the shipped
    ``targets`` scenario is bench targets' and make docs')."""
    code, stdout, run_dir = flown(tmp_path / "run", "--scenario", SHORT_TARGETS, "--planner",
                                  "adp", "--speedup", "max")
    assert code == 0, stdout
    assert "mission SUCCEEDED: all goals reached and every target measured" in stdout
    assert re.search(r"targets\s+2/2 detected, 2/2 measured by the UGV", stdout), stdout
    log = read_log(run_dir / "run.mcap")
    topics = log.topics()
    assert topics.get("coopnav/truth/targets", 0) > 100
    for vehicle in ("uav", "ugv"):
        assert topics.get(f"coopnav/{vehicle}/targets", 0) > 100
    assert topics.get("coopnav/map/targets", 0) > 10
    schema = {m.topic: m.schema_name for m in log.messages}
    assert schema["coopnav/map/targets"] == "coopnav.TargetTracks"
    assert schema["/foxglove/targets/tracks"] == "foxglove.SceneUpdate"
    kinds = [m.data["kind"] for m in log.on("coopnav/gcs/events")]
    assert kinds.count("target_measured") >= 2 and "pursuit" in kinds
    m = measures(log)
    assert len(m.targets) == 2 and all(t.detected and t.ugv_measured for t in m.targets)
    assert m.success  # every goal, every target detected and measured, no collision
    assert all(t.track_rmse_m is not None and t.track_rmse_m < 0.5 for t in m.targets)
    replay = subprocess.run([sys.executable, "-m", "sitl", "replay", str(run_dir / "run.mcap")],
                            capture_output=True, text=True, timeout=DEADLINE_WALL_S)
    assert replay.returncode == 0, replay.stderr
    assert "targets: 2 detected of 2, 2 measured by the UGV" in replay.stdout
    # target 2's row: its times (t), tracked share, track RMS and the tracks that followed it
    assert re.search(r"^\s+2\s+\d+\.\d\s+\d+\.\d\s+\d+\.\d\s+0\.\d{3}\s+\d+( \d+)*$",
                     replay.stdout, re.M), replay.stdout
