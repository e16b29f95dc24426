"""``coopnav run`` end to end with real processes, real UDP MAVLink, real zenoh sessions and a
real MCAP log on loopback, on the lockstep clock: the same goal times at any speedup and with
a process stopped for a while; ``coopnav replay`` on what it recorded; a recorder killed with
SIGKILL; a world held too long; Ctrl-C; a crashed child.

Nothing here waits a fixed wall time for something to happen: a test follows the run's own bus
(its events and the rover's true pose) and acts on what it sees."""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from fusion.bus import Bus, BusConfig
from gcs.log.mcaplog import read_log
from gcs.log.replay import Scene, measures, plot_at
from sitl.system.missionsim import run_mission

pytestmark = [pytest.mark.integration, pytest.mark.timeout(600)]

#: the speed of the disturbed runs: paced, so that a stop of a few wall seconds is a stop
#: within the mission
SPEEDUP = 10.0
#: the ground station's position telemetry period (LOCAL_POSITION_NED at 4 Hz)
TELEMETRY_PERIOD_S = 0.25
#: how close the goal times of two runs of the same mission must be (simulated s)
SAME_S = 0.2
#: how long a process is stopped (SIGSTOP) in the tests of a held world (wall s)
STOP_WALL_S = 3.0
#: a generous wall deadline for anything a run is to show (a busy 2-core machine is slow)
DEADLINE_WALL_S = 240.0
#: the short scenarios made for these tests (tests/sitl/system/scenarios): a test of the run's
#: machinery flies the smallest mission that shows what it checks; the paper's mission is flown
#: once, by ``adp_run``
SCENARIOS = Path(__file__).resolve().parent / "scenarios"
SHORT = str(SCENARIOS / "short.toml")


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
                [sys.executable, "-m", "sitl", "run", "--out", str(out), *args],
                stdout=f, stderr=subprocess.STDOUT, start_new_session=True)

    def endpoint(self, timeout_s: float = DEADLINE_WALL_S) -> str:
        """The run's zenoh endpoint, from its first line."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            found = re.search(r"zenoh on (tcp/[0-9.:]+)", self.stdout)
            if found:
                return found.group(1)
            assert self.popen.poll() is None, self.stdout
            time.sleep(0.05)
        raise AssertionError(f"no zenoh endpoint in {self.stdout!r}")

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


class Watch:
    """The run's bus as a test sees it: the ground station's events and the rover's latest
    true simulated time."""

    def __init__(self, endpoint: str) -> None:
        self.cond = threading.Condition()
        self.events: list[dict] = []
        self.t_s = 0.0
        self.bus = Bus(BusConfig(connect=(endpoint,))).open()
        self.bus.subscribe("coopnav/gcs/events", self._on_event)
        self.bus.subscribe("coopnav/truth/ugv/pose", self._on_pose)

    def _on_event(self, key, obj) -> None:
        with self.cond:
            self.events.append(obj)
            self.cond.notify_all()

    def _on_pose(self, key, obj) -> None:
        with self.cond:
            self.t_s = max(self.t_s, float(obj["stamp_s"]))
            self.cond.notify_all()

    def wait(self, condition, what: str, run: "CoopnavRun") -> None:
        deadline = time.monotonic() + DEADLINE_WALL_S
        with self.cond:
            while not condition(self):
                assert run.popen.poll() is None, f"the run ended before {what}: {run.stdout}"
                assert time.monotonic() < deadline, f"no {what} within {DEADLINE_WALL_S} s"
                self.cond.wait(0.1)

    def goals(self) -> int:
        return sum(1 for e in self.events if e.get("kind") == "goal")

    def close(self) -> None:
        self.bus.close()


def _goal_times(run_dir: Path) -> list[float]:
    return [m.data["data"]["mission_time_s"] for m in read_log(run_dir / "run.mcap")
            .on("coopnav/gcs/events") if m.data["kind"] == "goal"]


def _ours(pid: int) -> bool:
    """Whether ``pid`` is still one of the coopnav children (not a recycled pid)."""
    try:
        return b"-m\x00sitl\x00" in Path(f"/proc/{pid}/cmdline").read_bytes()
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
def short_run(tmp_path_factory):
    """The short mission at --speedup max: the reference of the disturbed runs."""
    run = CoopnavRun(tmp_path_factory.mktemp("short"), "--scenario", SHORT, "--speedup", "max")
    try:
        code = run.wait(DEADLINE_WALL_S)
        yield code, run.stdout, run.run_dir()
    finally:
        run.close()


@pytest.fixture(scope="module")
def adp_run(tmp_path_factory):
    run = CoopnavRun(tmp_path_factory.mktemp("adp"), "--scenario", "paper", "--planner", "adp",
                     "--speedup", "max")
    try:
        code = run.wait(DEADLINE_WALL_S)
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
    s = _summary(stdout)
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
    assert _goal_times(adp_run[2]) == pytest.approx(harness.goal_times_s, abs=1e-3)


def test_the_potential_field_ugv_stalls_and_the_run_says_where(tmp_path):
    # the paper's Fig. 3 in little (the paper's own is the harness's and bench planners' test)
    run = CoopnavRun(tmp_path, "--scenario", str(SCENARIOS / "short_cup.toml"), "--planner",
                     "potential", "--speedup", "max")
    try:
        code = run.wait(DEADLINE_WALL_S)
        stdout = run.stdout
    finally:
        run.close()
    assert code == 1, stdout
    assert "mission FAILED: stalled between goal 1 and goal 2" in stdout


def _disturbed_after_goal_1(tmp_path, name: str, disturb) -> tuple[int, str, Path]:
    """A paced run of the short mission: ``disturb(pid of child name)`` once goal 1 is reached; its exit
    status, output and folder."""
    run = CoopnavRun(tmp_path, "--scenario", SHORT, "--speedup", f"{SPEEDUP:g}")
    watch = None
    try:
        watch = Watch(run.endpoint())
        watch.wait(lambda w: w.goals() >= 1, "goal 1", run)
        disturb(run.pids()[name])
        code = run.wait(DEADLINE_WALL_S)
        return code, run.stdout, run.run_dir()
    finally:
        if watch is not None:
            watch.close()
        run.close()


def _stopped_for_3_wall_s(pid: int) -> None:
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(STOP_WALL_S)  # the stop itself: the world is to hold for as long as it lasts
    finally:
        os.kill(pid, signal.SIGCONT)


@pytest.mark.parametrize("stopped", ["gcs", "ugv"])
def test_a_process_stopped_for_a_while_holds_the_world_and_the_mission_flies_the_same(
        short_run, tmp_path, stopped):
    code, stdout, run_dir = _disturbed_after_goal_1(tmp_path, stopped, _stopped_for_3_wall_s)
    assert code == 0 and "goals reached    2/2" in stdout, stdout
    kinds = [m.data["kind"] for m in read_log(run_dir / "run.mcap").on("coopnav/gcs/events")]
    assert "link_lost" not in kinds, kinds
    assert short_run[0] == 0, short_run[1]
    reference = _goal_times(short_run[2])  # the same mission at --speedup max
    times = _goal_times(run_dir)
    assert len(times) == len(reference) == 2
    assert max(abs(a - b) for a, b in zip(times, reference)) <= SAME_S, (times, reference)


def test_a_world_held_longer_than_the_hold_timeout_fails_the_run_naming_who_holds_it(tmp_path):
    run = CoopnavRun(tmp_path, "--scenario", SHORT, "--speedup", "max", "--hold-timeout", "2")
    watch = None
    pid = None
    try:
        watch = Watch(run.endpoint())
        watch.wait(lambda w: w.t_s > 1.0, "the mission under way", run)
        pid = run.pids()["uav"]
        os.kill(pid, signal.SIGSTOP)  # until the run gives up
        code = run.wait(DEADLINE_WALL_S)
        stdout = run.stdout
    finally:
        if pid is not None and _ours(pid):
            os.kill(pid, signal.SIGCONT)
        if watch is not None:
            watch.close()
        run.close()
    assert code == 1, stdout
    assert "run: the world held for 2 s wall by uav" in stdout
    assert "mission FAILED" in stdout and "held by          uav" in stdout


def test_a_recorder_killed_with_sigkill_leaves_a_log_readable_to_its_last_second(tmp_path):
    run = CoopnavRun(tmp_path, "--scenario", SHORT, "--planner", "adp", "--speedup",
                     f"{SPEEDUP:g}")
    watch = None
    try:
        watch = Watch(run.endpoint())
        watch.wait(lambda w: w.goals() >= 1, "goal 1", run)
        os.kill(run.pids()["record"], signal.SIGKILL)
        with watch.cond:
            seen_s = watch.t_s  # the world had reached this when the recorder died
        code = run.wait(DEADLINE_WALL_S)
        stdout = run.stdout
        run_dir = run.run_dir()
    finally:
        if watch is not None:
            watch.close()
        run.close()
    assert code != 0 and "record ended unexpectedly" in stdout, stdout
    log = read_log(run_dir / "run.mcap")
    assert not log.complete and "did not finish" in log.problem
    assert log.end_s >= seen_s - 1.0, (log.end_s, seen_s)
    assert log.on("coopnav/truth/ugv/pose") and log.on("coopnav/map/obstacles")
    done = subprocess.run([sys.executable, "-m", "sitl", "replay", str(run_dir / "run.mcap")],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "cut short" in done.stdout, done.stdout + done.stderr


def _disturbed(tmp_path, disturb) -> tuple[int, str, Path, list[str]]:
    """A run of the short mission, ``disturb(run, children)`` once it is under way: its exit
    status, output and folder and the children still alive when it had exited."""
    run = CoopnavRun(tmp_path, "--scenario", SHORT, "--speedup", f"{SPEEDUP:g}")
    watch = None
    try:
        watch = Watch(run.endpoint())
        watch.wait(lambda w: any(e.get("kind") == "start" for e in w.events), "the start", run)
        children = run.pids()
        disturb(run, children)
        code = run.wait(DEADLINE_WALL_S)
        left = [name for name, pid in children.items() if _ours(pid)]
        return code, run.stdout, run.run_dir(), left
    finally:
        if watch is not None:
            watch.close()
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
    run = CoopnavRun(tmp_path, "--scenario", SHORT, "--speedup", f"{SPEEDUP:g}")
    watch = None
    try:
        watch = Watch(run.endpoint())
        watch.wait(lambda w: any(e.get("kind") == "start" for e in w.events), "the start", run)
        children = run.pids()
        run.popen.kill()  # no chance to stop its children: the kernel tells them
        run.wait(DEADLINE_WALL_S)
        deadline = time.monotonic() + DEADLINE_WALL_S
        while any(_ours(pid) for pid in children.values()) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = [name for name, pid in children.items() if _ours(pid)]
        run_dir = run.run_dir()
    finally:
        if watch is not None:
            watch.close()
        run.close()
    assert left == []
    assert read_log(run_dir / "run.mcap").complete


def _kill_fusion_each_time(run: CoopnavRun, children: dict[str, int]) -> None:
    """SIGKILL the fusion node, and each one started in its place, four times in all."""
    killed: set[int] = set()
    deadline = time.monotonic() + DEADLINE_WALL_S
    while len(killed) < 4 and run.popen.poll() is None and time.monotonic() < deadline:
        pid = run.pids().get("fusion")  # the latest one
        if pid is not None and pid not in killed and _ours(pid):
            os.kill(pid, signal.SIGKILL)
            killed.add(pid)
        time.sleep(0.05)  # until the next one is started


def test_a_child_that_keeps_crashing_stops_the_others_and_the_run_fails_naming_it(tmp_path):
    code, stdout, run_dir, _ = _disturbed(tmp_path, _kill_fusion_each_time)
    assert code == 1 and "started again (3 of 3)" in stdout, stdout
    assert "run: fusion ended unexpectedly; stopping every process" in stdout
    assert "crashed          fusion" in stdout and "restarted        fusion 3x" in stdout
    every = [int(line.split()[1]) for line in (run_dir / "processes.txt").read_text()
             .splitlines()]
    assert len(every) == 5 + 3 and not [pid for pid in every if _ours(pid)]
    assert read_log(run_dir / "run.mcap").complete


def test_a_passage_mission_flies_through_the_opening_its_test_decisions_confirm(tmp_path):
    # a wall whose one opening the UAV's features close: the planner sends the UGV to look,
    # and the opening confirmed is the way the rover goes (the passage family's figures over
    # 50 generated scenarios are coopnav bench planners --scenarios passage:50's)
    scenario = SCENARIOS / "short_passage.toml"
    run = CoopnavRun(tmp_path / "run", "--scenario", str(scenario), "--planner", "adp",
                     "--speedup", "max")
    try:
        code = run.wait(DEADLINE_WALL_S)
        stdout, run_dir = run.stdout, run.run_dir()
    finally:
        run.close()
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
    run = CoopnavRun(tmp_path / "run", "--scenario", str(SCENARIOS / "short_targets.toml"),
                     "--planner", "adp", "--speedup", "max")
    try:
        code = run.wait(DEADLINE_WALL_S)
        stdout, run_dir = run.stdout, run.run_dir()
    finally:
        run.close()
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
