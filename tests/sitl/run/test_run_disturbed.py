"""``coopnav run`` disturbed, on a short mission: a process stopped for a while holds the world
and the mission flies the same; a world held too long fails naming who holds it; a recorder
killed with SIGKILL leaves its log readable; Ctrl-C, the run killed outright, a child that keeps
crashing. Real processes, MAVLink, zenoh and MCAP on loopback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from gcs.log.mcaplog import read_log
from sitl.sim.missionsim import run_mission
from vehicles.scenario import load_scenario
from short_missions import SHORT
from coopnav_runs import (DEADLINE_WALL_S, SPEEDUP, SAME_S, STOP_WALL_S, CoopnavRun, Watch,
                          disturbed, disturbed_after_goal_1, goal_times_of, ours)

pytestmark = [pytest.mark.integration, pytest.mark.timeout(600)]


def _stopped_for_3_wall_s(pid: int) -> None:
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(STOP_WALL_S)  # the stop itself: the world is to hold for as long as it lasts
    finally:
        os.kill(pid, signal.SIGCONT)


def test_a_process_stopped_for_a_while_holds_the_world_and_the_mission_flies_the_same(tmp_path):
    # the ground station, then the rover, each stopped for 3 wall s after goal 1
    code, stdout, run_dir = disturbed_after_goal_1(tmp_path, ("gcs", "ugv"),
                                                   _stopped_for_3_wall_s)
    assert code == 0 and "goals reached    2/2" in stdout, stdout
    kinds = [m.data["kind"] for m in read_log(run_dir / "run.mcap").on("coopnav/gcs/events")]
    assert "link_lost" not in kinds, kinds
    # the same mission undisturbed: the in-process harness steps the same rounds with the same
    # code, and flies what `coopnav run --speedup max` flies to the millisecond (test_run.py)
    reference = run_mission(load_scenario(SHORT), "adp").goal_times_s
    times = goal_times_of(run_dir)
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
        if pid is not None and ours(pid):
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


def test_ctrl_c_stops_every_process_and_still_closes_the_log(tmp_path):
    # Ctrl-C at the terminal: the signal goes to the run's process group
    code, stdout, run_dir, left = disturbed(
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
        while any(ours(pid) for pid in children.values()) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = [name for name, pid in children.items() if ours(pid)]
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
        if pid is not None and pid not in killed and ours(pid):
            os.kill(pid, signal.SIGKILL)
            killed.add(pid)
        time.sleep(0.05)  # until the next one is started


def test_a_child_that_keeps_crashing_stops_the_others_and_the_run_fails_naming_it(tmp_path):
    code, stdout, run_dir, _ = disturbed(tmp_path, _kill_fusion_each_time)
    assert code == 1 and "started again (3 of 3)" in stdout, stdout
    assert "run: fusion ended unexpectedly; stopping every process" in stdout
    assert "crashed          fusion" in stdout and "restarted        fusion 3x" in stdout
    every = [int(line.split()[1]) for line in (run_dir / "processes.txt").read_text()
             .splitlines()]
    assert len(every) == 5 + 3 and not [pid for pid in every if ours(pid)]
    assert read_log(run_dir / "run.mcap").complete
