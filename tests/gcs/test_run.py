"""``coopnav run`` end to end with real processes, real UDP MAVLink, real zenoh sessions and a
real MCAP log on loopback; ``coopnav replay`` on what it recorded; a recorder killed with
SIGKILL; a rover whose link drops for a while."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs.mcaplog import read_log
from gcs.replay import measures

pytestmark = pytest.mark.integration

SPEEDUP = 10.0
#: the ground station's position telemetry period (LOCAL_POSITION_NED at 4 Hz)
TELEMETRY_PERIOD_S = 0.25


class CoopnavRun:
    """``coopnav run`` as a child; at teardown it and every process it started (listed in its
    run folder's processes.txt) are ended by pid, pass or fail."""

    def __init__(self, out: Path, *args: str) -> None:
        self.out = out
        self.stdout_path = out / "stdout.txt"
        out.mkdir(parents=True, exist_ok=True)
        with self.stdout_path.open("w") as f:
            # a session of its own, as a shell gives a command: a terminal's Ctrl-C goes to
            # its process group
            self.popen = subprocess.Popen(
                [sys.executable, "-m", "gcs", "run", "--out", str(out), *args],
                stdout=f, stderr=subprocess.STDOUT, start_new_session=True)

    def run_dir(self) -> Path | None:
        dirs = [d for d in self.out.iterdir() if d.is_dir()]
        return dirs[0] if dirs else None

    def pids(self) -> dict[str, int]:
        d = self.run_dir()
        path = d / "processes.txt" if d else None
        if path is None or not path.exists():
            return {}
        out = {}
        for line in path.read_text().splitlines():
            name, pid = line.split()
            out[name] = int(pid)
        return out

    def wait(self, timeout_s: float) -> int:
        return self.popen.wait(timeout_s)

    @property
    def stdout(self) -> str:
        return self.stdout_path.read_text()

    def close(self) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(20)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(5)
        for pid in self.pids().values():
            if _ours(pid):
                os.kill(pid, signal.SIGKILL)


def _ours(pid: int) -> bool:
    """Whether ``pid`` is still one of the coopnav children (not a recycled pid)."""
    try:
        return b"gcs" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


def _summary(stdout: str) -> dict[str, str]:
    found = {}
    for key in ("goals reached", "completion time", "collisions", "log", "plot"):
        m = re.search(rf"^\s*{key}:?\s+(.+)$", stdout, re.M)
        if m:
            found[key] = m.group(1).strip()
    return found


@pytest.fixture(scope="module")
def adp_run(tmp_path_factory):
    run = CoopnavRun(tmp_path_factory.mktemp("adp"), "--scenario", "paper", "--planner", "adp",
                     "--speedup", f"{SPEEDUP:g}")
    try:
        code = run.wait(180)
        yield code, run.stdout, run.run_dir()
    finally:
        run.close()


def test_the_adp_mission_reaches_every_goal_without_collision(adp_run):
    code, stdout, _ = adp_run
    assert code == 0, stdout
    assert "mission SUCCEEDED" in stdout
    s = _summary(stdout)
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
    assert kinds[0] == "start" and kinds.count("goal") == 4 and "end" in kinds
    # the channels carry their schemas, the Foxglove ones by Foxglove's names
    schema = {m.topic: m.schema_name for m in log.messages}
    assert schema["coopnav/gcs/plan"] == "coopnav.Plan"
    assert schema["coopnav/ugv/obstacles"] == "coopnav.ObstacleScan"
    assert schema["/foxglove/map"] == "foxglove.SceneUpdate"
    assert schema["/foxglove/plan/path"] == "foxglove.PosesInFrame"
    assert schema["/tf"] == "foxglove.FrameTransform"
    assert schema["/foxglove/log"] == "foxglove.Log"
    assert schema["/foxglove/ugv/location"] == "foxglove.LocationFix"
    assert log.run["planner"] == "adp" and log.run["speedup"] == f"{SPEEDUP:g}"
    assert log.scenario().name == "paper"


def test_replay_recomputes_the_runs_summary_from_the_log(adp_run):
    _, stdout, run_dir = adp_run
    s = _summary(stdout)
    m = measures(read_log(run_dir / "run.mcap"))
    assert f"{m.goals_reached}/{m.goals}" == s["goals reached"]
    assert m.collisions == int(s["collisions"])
    run_completion = float(s["completion time"].split()[0])
    assert m.completion_time_s == pytest.approx(run_completion, abs=TELEMETRY_PERIOD_S)
    assert m.success and m.path_length_m > 10.0


def test_replay_draws_the_papers_figure(adp_run, tmp_path):
    _, _, run_dir = adp_run
    png = tmp_path / "fig.png"
    done = subprocess.run([sys.executable, "-m", "gcs", "replay", str(run_dir / "run.mcap"),
                           "--plot", str(png), "--at", "60", "--csv", str(tmp_path / "csv")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "csv" / "coopnav__gcs__plan.csv").is_file()
    assert "goals" in done.stdout


def test_the_potential_field_ugv_stalls_and_the_run_says_where(tmp_path):
    run = CoopnavRun(tmp_path, "--scenario", "paper", "--planner", "potential", "--speedup",
                     f"{SPEEDUP:g}")
    try:
        code = run.wait(180)
        stdout = run.stdout
    finally:
        run.close()
    assert code == 1, stdout
    assert "mission FAILED: stalled between goal 1 and goal 2" in stdout


def test_a_recorder_killed_with_sigkill_leaves_a_log_readable_to_its_last_second(tmp_path):
    run = CoopnavRun(tmp_path, "--scenario", "paper", "--planner", "adp", "--speedup",
                     f"{SPEEDUP:g}")
    try:
        deadline = time.monotonic() + 60
        while "record" not in run.pids() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(6.0)  # well into the mission
        assert run.popen.poll() is None, run.stdout
        os.kill(run.pids()["record"], signal.SIGKILL)
        killed_wall_s = time.time()
        code = run.wait(60)
        stdout = run.stdout
        run_dir = run.run_dir()
    finally:
        run.close()
    assert code != 0 and "record ended unexpectedly" in stdout, stdout
    log = read_log(run_dir / "run.mcap")
    assert not log.complete and "did not finish" in log.problem
    killed_s = (killed_wall_s - float(log.run["epoch_wall_s"])) * SPEEDUP
    assert log.end_s >= killed_s - 1.0, (log.end_s, killed_s)
    assert log.on("coopnav/truth/ugv/pose") and log.on("coopnav/map/obstacles")
    done = subprocess.run([sys.executable, "-m", "gcs", "replay", str(run_dir / "run.mcap")],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "cut short" in done.stdout, done.stdout + done.stderr


def test_a_rover_link_lost_for_a_while_is_an_event_and_the_mission_resumes(tmp_path):
    run = CoopnavRun(tmp_path, "--scenario", "paper", "--planner", "adp", "--speedup", "10")
    try:
        deadline = time.monotonic() + 60
        while "ugv" not in run.pids() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(5.0)  # the mission under way
        ugv = run.pids()["ugv"]
        os.kill(ugv, signal.SIGSTOP)  # no heartbeat, no telemetry: 8 simulated seconds
        time.sleep(0.8)
        os.kill(ugv, signal.SIGCONT)
        code = run.wait(180)
        stdout = run.stdout
        run_dir = run.run_dir()
    finally:
        run.close()
    kinds = [m.data["kind"] for m in read_log(run_dir / "run.mcap").on("coopnav/gcs/events")]
    assert "link_lost" in kinds and "link_regained" in kinds and "resume" in kinds, kinds
    assert code == 0 and "goals reached    4/4" in stdout, stdout


def _wait_for(run: CoopnavRun, name: str, seconds_after: float) -> None:
    deadline = time.monotonic() + 60
    while name not in run.pids() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(seconds_after)
    assert run.popen.poll() is None, run.stdout


def _disturbed(tmp_path, disturb) -> tuple[int, str, Path, list[str]]:
    """A run on ``paper``, ``disturb(run, children)`` 5 s in: its exit status, output, folder
    and the children still alive when it had exited."""
    run = CoopnavRun(tmp_path, "--scenario", "paper", "--speedup", f"{SPEEDUP:g}")
    try:
        _wait_for(run, "gcs", 5.0)
        children = run.pids()
        disturb(run, children)
        code = run.wait(60)
        left = [name for name, pid in children.items() if _ours(pid)]
        return code, run.stdout, run.run_dir(), left
    finally:
        run.close()


def test_ctrl_c_stops_every_process_and_still_closes_the_log(tmp_path):
    # Ctrl-C at the terminal: the signal goes to the run's process group
    code, stdout, run_dir, left = _disturbed(
        tmp_path, lambda run, _: os.killpg(run.popen.pid, signal.SIGINT))
    assert code == 130, stdout
    assert "interrupted" in stdout and "log:" in stdout
    assert left == []  # stopped by the run itself, before it exited
    log = read_log(run_dir / "run.mcap")
    assert log.complete and log.on("coopnav/truth/ugv/pose")
    end, = [m.data for m in log.on("coopnav/gcs/events") if m.data["kind"] == "end"]
    assert end["text"] == "interrupted"  # the ground station's last word is in the log


def test_children_of_a_run_killed_outright_stop_and_close_the_log(tmp_path):
    run = CoopnavRun(tmp_path, "--scenario", "paper", "--speedup", f"{SPEEDUP:g}")
    try:
        _wait_for(run, "gcs", 3.0)
        children = run.pids()
        run.popen.kill()  # no chance to stop its children: the kernel tells them
        run.wait(10)
        deadline = time.monotonic() + 30
        while any(_ours(pid) for pid in children.values()) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = [name for name, pid in children.items() if _ours(pid)]
        run_dir = run.run_dir()
    finally:
        run.close()
    assert left == []
    assert read_log(run_dir / "run.mcap").complete


def test_a_crashed_child_stops_the_others_and_the_run_fails_naming_it(tmp_path):
    code, stdout, run_dir, left = _disturbed(
        tmp_path, lambda _, children: os.kill(children["fusion"], signal.SIGKILL))
    assert code == 1 and "fusion ended unexpectedly" in stdout, stdout
    assert "crashed          fusion" in stdout
    assert left == []
    assert read_log(run_dir / "run.mcap").complete
