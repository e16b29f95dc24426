"""``coopnav run`` end to end on the paper's mission, once, at --speedup max, with real processes,
real UDP MAVLink, real zenoh sessions and a real MCAP log on loopback: every goal without a
collision, what the log holds, ``coopnav replay`` on it, the same goal times everywhere and as
the in-process harness flies it, and the pages quoting what it prints."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.log.mcaplog import read_log
from gcs.log.measures import measures
from gcs.log.scene import Scene, plot_at
from sitl.sim.missionsim import run_mission
from coopnav_runs import TELEMETRY_PERIOD_S, flown, goal_times_of, summary_of

pytestmark = [pytest.mark.integration, pytest.mark.timeout(600)]


@pytest.fixture(scope="module")
def adp_run(tmp_path_factory):
    """The paper's mission, once, at --speedup max: (exit status, output, run folder)."""
    return flown(tmp_path_factory.mktemp("adp"), "--scenario", "paper", "--planner", "adp",
                 "--speedup", "max")


def test_the_adp_mission_reaches_every_goal_without_collision(adp_run):
    code, stdout, _ = adp_run
    assert code == 0, stdout
    assert "mission SUCCEEDED" in stdout
    s = summary_of(stdout)
    assert s["goals reached"] == "4/4" and s["collisions"] == "0", stdout
    assert Path(s["log"]).is_file() and Path(s["plot"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_log_holds_both_directions_of_mavlink_scans_map_plans_events_and_truth(adp_run):
    _, stdout, run_dir = adp_run
    log = read_log(run_dir / "run.mcap")
    assert log.complete and not log.problem
    topics = log.topics()
    for sysid in (1, 2):
        mirrored = log.on(f"coopnav/gcs/mavlink/{sysid}/*")
        directions = {m.data["direction"] for m in mirrored}
        assert directions == {"in", "out"}, sysid
        names_in = {m.data["name"] for m in mirrored if m.data["direction"] == "in"}
        names_out = {m.data["name"] for m in mirrored if m.data["direction"] == "out"}
        assert {"HEARTBEAT", "LOCAL_POSITION_NED", "COMMAND_ACK"} <= names_in
        assert {"HEARTBEAT", "COMMAND_LONG"} <= names_out
    assert "MISSION_ITEM_INT" in {m.data["name"] for m in log.on("coopnav/gcs/mavlink/2/*")}
    for vehicle in ("uav", "ugv"):
        assert topics.get(f"coopnav/{vehicle}/obstacles", 0) > 10
        assert topics.get(f"coopnav/truth/{vehicle}/pose", 0) > 100
    assert topics.get("coopnav/map/obstacles", 0) > 10 and topics.get("coopnav/gcs/plan", 0) > 5
    kinds = [m.data["kind"] for m in log.on("coopnav/gcs/events")]
    # the vehicles readied first (what each waits for, its parameters, ready), then the start
    before = kinds[:kinds.index("start")]
    assert set(before) <= {"waiting", "param", "ready", "statustext"} and "ready" in before
    assert kinds.count("goal") == 4 and "end" in kinds
    # the channels carry their schemas, the Foxglove ones by Foxglove's names
    schema = {m.topic: m.schema_name for m in log.messages}
    assert schema["coopnav/gcs/plan"] == "coopnav.Plan"
    assert schema["coopnav/ugv/obstacles"] == "coopnav.ObstacleScan"
    assert schema["/foxglove/map"] == "foxglove.SceneUpdate"
    assert schema["/foxglove/plan/path"] == "foxglove.PosesInFrame"
    assert schema["/tf"] == "foxglove.FrameTransform"
    assert schema["/foxglove/log"] == "foxglove.Log"
    assert schema["/foxglove/ugv/location"] == "foxglove.LocationFix"
    assert log.run["planner"] == "adp" and log.run["speedup"] == "max"
    assert not log.on("coopnav/clock/**")  # the clock's own traffic is not recorded
    assert log.scenario().name == "paper"


def test_replay_recomputes_the_runs_summary_from_the_log(adp_run):
    _, stdout, run_dir = adp_run
    s = summary_of(stdout)
    m = measures(read_log(run_dir / "run.mcap"))
    assert f"{m.goals_reached}/{m.goals}" == s["goals reached"]
    assert m.collisions == int(s["collisions"])
    run_completion = float(s["completion time"].split()[0])
    assert m.completion_time_s == pytest.approx(run_completion, abs=TELEMETRY_PERIOD_S)
    assert m.success and m.path_length_m > 10.0
    assert "start-up" in stdout and re.search(r"clock\s+\d+ grants", stdout)


def test_replay_draws_the_papers_figure(adp_run, tmp_path):
    _, _, run_dir = adp_run
    png = tmp_path / "fig.png"
    done = subprocess.run([sys.executable, "-m", "sitl", "replay", str(run_dir / "run.mcap"),
                           "--plot", str(png), "--at", "60", "--csv", str(tmp_path / "csv")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "csv" / "coopnav__gcs__plan.csv").is_file()
    assert "goals" in done.stdout


#: the repository's front page and reference, whose quoted outputs ``make docs`` regenerates
REPO = Path(__file__).resolve().parents[3]
#: the summary's lines that are simulated, so the same in every run of the mission
SIMULATED_LINES = ("mission ", "  goals reached", "  goal times (t)", "  completion time",
                   "  collisions", "  path length")


def _replay(log: Path, *args: str) -> str:
    done = subprocess.run([sys.executable, "-m", "sitl", "replay", str(log), *args],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


def _quoted(page: Path, name: str) -> str:
    """The output quoted in ``page`` between its ``make docs: name`` markers."""
    found = re.search(rf"<!-- make docs: {name} -->\n```\n(.*?)```\n<!-- /make docs -->",
                      page.read_text(), re.S)
    assert found, f"{page.name} quotes no {name}"
    return found.group(1)


def _goal_times_line(text: str) -> list[str]:
    found = re.search(r"^\s*goal times \(t\)\s+(.+) s$", text, re.M)
    assert found, text
    return found.group(1).split(", ")


def test_the_summary_gcs_log_events_and_replay_give_the_same_goal_times(adp_run):
    _, stdout, run_dir = adp_run
    summary = _goal_times_line(stdout)
    reached = re.compile(r"goal (\d) reached at t = ([\d.]+) s")
    gcs_log = [t for _, t in reached.findall((run_dir / "gcs.log").read_text())]
    events = [reached.search(m.data["text"]).group(2) for m in
              read_log(run_dir / "run.mcap").on("coopnav/gcs/events") if m.data["kind"] == "goal"]
    replay = _goal_times_line(_replay(run_dir / "run.mcap"))
    assert len(summary) == 4
    assert summary == gcs_log == events == replay


def test_replay_at_goal_2s_printed_time_draws_the_rover_inside_goal_2(adp_run, tmp_path, paper):
    _, _, run_dir = adp_run
    at = _goal_times_line(_replay(run_dir / "run.mcap"))[1]
    out = _replay(run_dir / "run.mcap", "--plot", str(tmp_path / "g2.png"), "--at", at)
    assert f"figure at t = {at} s: " in out and (tmp_path / "g2.png").stat().st_size > 0
    # the positions the figure draws at that time (the same function draws the PNG)
    scenes: list[Scene] = []
    plot_at(read_log(run_dir / "run.mcap"), tmp_path / "again.png", float(at), scenes)
    x, y, _ = scenes[0].poses["ugv"]
    gx, gy = paper.goals[1].position_m
    assert math.hypot(x - gx, y - gy) <= paper.mission.goal_tolerance_m, (x, y, at)


def test_the_pages_quote_what_the_paper_mission_prints(adp_run):
    _, stdout, run_dir = adp_run
    ran = [line for line in stdout.splitlines() if line.startswith(SIMULATED_LINES)]
    assert len(ran) == len(SIMULATED_LINES), stdout
    for page in (REPO / "README.md", REPO / "docs" / "run.md"):
        quoted = [line for line in _quoted(page, "paper-run").splitlines()
                  if line.startswith(SIMULATED_LINES)]
        assert quoted == ran, f"{page.name} is stale: run make docs"
    # the README's figure at goal 2 asks for goal 2's time as the summary gives it
    at = re.search(r"--plot g2.png --at ([\d.]+)", (REPO / "README.md").read_text()).group(1)
    assert at == _goal_times_line(stdout)[1]
    # replay's output is simulated throughout
    replayed = _replay(run_dir / "run.mcap").splitlines()
    quoted = _quoted(REPO / "docs" / "replay.md", "paper-replay").splitlines()
    assert quoted[0].startswith("$ coopnav replay ")
    assert quoted[1:] == replayed, "docs/replay.md is stale: run make docs"


def test_the_processes_fly_the_in_process_harness_mission_to_the_millisecond(adp_run, paper):
    # the same rounds, the same order of messages, the same code: the same mission
    harness = run_mission(paper, "adp")
    assert goal_times_of(adp_run[2]) == pytest.approx(harness.goal_times_s, abs=1e-3)
