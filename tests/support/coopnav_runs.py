"""``coopnav run`` as the system tests drive it: the run as a child ended by pid at teardown,
its bus as a test watches it, and what its log and output say. Nothing here waits a fixed wall
time for something to happen: a test follows the run's own bus (its events and the rover's true
pose) and acts on what it sees."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from fusion.bus.session import Bus
from fusion.bus.config import BusConfig
from gcs.log.mcaplog import read_log
from short_missions import SHORT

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
            if ours(pid):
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


def goal_times_of(run_dir: Path) -> list[float]:
    return [m.data["data"]["mission_time_s"] for m in read_log(run_dir / "run.mcap")
            .on("coopnav/gcs/events") if m.data["kind"] == "goal"]


def ours(pid: int) -> bool:
    """Whether ``pid`` is still one of the coopnav children (not a recycled pid)."""
    try:
        return b"-m\x00sitl\x00" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


def summary_of(stdout: str) -> dict[str, str]:
    found = {}
    for key in ("goals reached", "completion time", "collisions", "log", "plot"):
        m = re.search(rf"^\s*{key}:?\s+(.+)$", stdout, re.M)
        if m:
            found[key] = m.group(1).strip()
    return found


def flown(out: Path, *args: str) -> tuple[int, str, Path]:
    """``coopnav run ARGS`` flown to its end: its exit status, output and run folder (its
    processes ended by pid, pass or fail)."""
    run = CoopnavRun(out, *args)
    try:
        code = run.wait(DEADLINE_WALL_S)
        return code, run.stdout, run.run_dir()
    finally:
        run.close()


def disturbed_after_goal_1(tmp_path, names: str | tuple[str, ...], disturb
                           ) -> tuple[int, str, Path]:
    """A paced run of the short mission: ``disturb(pid of child name)`` for each of ``names``
    in turn once goal 1 is reached; its exit status, output and folder."""
    run = CoopnavRun(tmp_path, "--scenario", SHORT, "--speedup", f"{SPEEDUP:g}")
    watch = None
    try:
        watch = Watch(run.endpoint())
        watch.wait(lambda w: w.goals() >= 1, "goal 1", run)
        for name in (names,) if isinstance(names, str) else names:
            disturb(run.pids()[name])
        code = run.wait(DEADLINE_WALL_S)
        return code, run.stdout, run.run_dir()
    finally:
        if watch is not None:
            watch.close()
        run.close()


def disturbed(tmp_path, disturb) -> tuple[int, str, Path, list[str]]:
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
        left = [name for name, pid in children.items() if ours(pid)]
        return code, run.stdout, run.run_dir(), left
    finally:
        if watch is not None:
            watch.close()
        run.close()
