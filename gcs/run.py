"""``coopnav run``: one mission with every part as its own OS process.

Starts the recorder (which listens for zenoh on a free loopback port; everyone else connects to
it), the fusion node, both SITL vehicles (MAVLink 2 over UDP on free ports) and the ground
station, all on one start epoch and speedup; shows progress (simulated time, goals reached, the
UGV's position); when the ground station ends the mission, stops the others, closes the log,
draws the paper's figure from it and prints a summary. Exits 0 when the mission succeeded, 1
when it failed, and on Ctrl-C or a crashed child stops all the others and still closes the log.
"""

from __future__ import annotations

import logging
import math
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from vehicles.scenario import Scenario, VehicleKind, load_scenario, resolve_scenario
from vehicles.signals import StopFlag
from fusion.bus import Bus, BusConfig
from fusion.schemas import EVENTS_KEY

from gcs.mcaplog import LogError, read_log
from gcs.planner import PlannerKind, map_policy_of
from gcs.replay import path_length_m, plot_at
from sitl.launcher import ProcessGroup, coopnav_argv, free_port, sitl_argv, wait_for

log = logging.getLogger(__name__)

#: wall seconds from the start of the children to the run's simulated t = 0 (their start-up)
STARTUP_WALL_S = 3.0
#: wall seconds between progress lines
PROGRESS_WALL_S = 2.0
UAV_SYSID, UGV_SYSID = 1, 2


class RunError(Exception):
    """A run that could not be carried out (one line)."""


@dataclass(frozen=True)
class RunOptions:
    scenario: str = "paper"
    planner: PlannerKind = PlannerKind.ADP
    speedup: float = 10.0
    out: Path = Path("runs")
    with_uav: bool = True
    #: printed progress (None: quiet)
    progress: Callable[[str], None] | None = print


@dataclass
class RunSummary:
    scenario: str
    planner: str
    success: bool
    status: str
    reason: str
    goals: int
    goals_reached: int
    completion_time_s: float | None
    collisions: int
    path_length_m: float
    #: simulated seconds from the mission's start to its end
    mission_s: float
    #: wall seconds of the whole run, start-up and shut-down included
    wall_s: float
    #: simulated seconds per wall second, as the rover's true poses arrived
    realtime_factor: float
    log_path: Path
    plot_path: Path | None
    crashed: list[str] = field(default_factory=list)
    interrupted: bool = False
    #: CPU seconds of each child over the run (to its last sample)
    cpu_s: dict[str, float] = field(default_factory=dict)

    def lines(self) -> list[str]:
        done = f"{self.completion_time_s:.1f} s" if self.completion_time_s is not None else "-"
        verdict = "SUCCEEDED" if self.success else "FAILED"
        out = [f"mission {verdict}: {self.reason}",
               f"  goals reached    {self.goals_reached}/{self.goals}",
               f"  completion time  {done}",
               f"  collisions       {self.collisions}",
               f"  path length      {self.path_length_m:.2f} m",
               f"  mission          {self.mission_s:.1f} s simulated, real-time factor "
               f"{self.realtime_factor:.1f}x ({self.wall_s:.1f} s wall in all)"]
        if self.cpu_s:
            out.append("  CPU seconds      " + ", ".join(f"{n} {c:.1f}"
                                                         for n, c in self.cpu_s.items()))
        if self.crashed:
            out.append(f"  crashed          {', '.join(self.crashed)}")
        out.append(f"log:  {self.log_path}")
        out.append(f"plot: {self.plot_path if self.plot_path else '-'}")
        return out


class Follower:
    """What the run shows and sums up, from the bus: the ground station's events and the UGV's
    true poses (path length, collisions), taken on zenoh's threads."""

    def __init__(self, ugv: str) -> None:
        self.ugv = ugv
        self.lock = threading.Lock()
        self.malformed = 0
        self.events: list[dict[str, Any]] = []
        self.pose: dict[str, Any] | None = None
        self.collisions = 0
        #: the rover's true positions as they came: (t, x, y)
        self.track: list[tuple[float, float, float]] = []
        self.started_s: float | None = None
        self.ended_s: float | None = None
        self.first_stamp_s: float | None = None
        self.first_wall_s: float | None = None
        self.last_stamp_s: float | None = None
        self.last_wall_s: float | None = None

    def on_event(self, key: str, obj: dict[str, Any]) -> None:
        with self.lock:
            self.events.append(obj)
            if obj.get("kind") == "start" and self.started_s is None:
                self.started_s = float(obj.get("stamp_s", 0.0))
            if obj.get("kind") == "end" and self.ended_s is None:
                self.ended_s = float(obj.get("stamp_s", 0.0))

    def on_pose(self, key: str, obj: dict[str, Any]) -> None:
        try:
            x, y, t = float(obj["x_m"]), float(obj["y_m"]), float(obj["stamp_s"])
            collisions = int(obj["collisions"])
        except (KeyError, TypeError, ValueError, OverflowError):
            self.malformed += 1  # counted; the run's progress goes on without it
            return
        wall = time.monotonic()
        with self.lock:
            # the clock counts from the first pose after simulated t = 0 (before the common
            # epoch the vehicles wait at t = 0)
            if self.first_stamp_s is None and t > 0.0:
                self.first_stamp_s, self.first_wall_s = t, wall
            self.last_stamp_s, self.last_wall_s = t, wall
            self.track.append((t, x, y))
            self.pose = {"x_m": x, "y_m": y, "stamp_s": t}
            self.collisions = max(self.collisions, collisions)

    def path_length_m(self) -> float:
        """The rover's path from the mission's start to its end (as replay measures it)."""
        with self.lock:
            start = self.started_s if self.started_s is not None else math.inf
            end = self.ended_s if self.ended_s is not None else math.inf
            track = sorted(p for p in self.track if start <= p[0] <= end)
        return path_length_m([(x, y) for _, x, y in track])

    def end_event(self) -> dict[str, Any] | None:
        with self.lock:
            return next((e for e in self.events if e.get("kind") == "end"), None)

    def progress(self, goals: int) -> str:
        with self.lock:
            reached = sum(1 for e in self.events if e.get("kind") == "goal")
            pose = self.pose
        if pose is None:
            return "waiting for the vehicles"
        return (f"t={pose['stamp_s']:6.1f} s  goals {reached}/{goals}  "
                f"ugv ({pose['x_m']:.2f}, {pose['y_m']:.2f})")

    def achieved_realtime_factor(self) -> float:
        """Simulated seconds per wall second of the rover's true poses as they arrived."""
        with self.lock:
            if self.first_stamp_s is None or self.last_wall_s == self.first_wall_s:
                return math.nan
            return (self.last_stamp_s - self.first_stamp_s) / (self.last_wall_s -
                                                               self.first_wall_s)


def _tcp_port_open(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


class MissionRun:
    """The children of one run and what the run knows of them."""

    def __init__(self, opts: RunOptions, scenario: Scenario, run_dir: Path) -> None:
        self.opts = opts
        self.scenario = scenario
        self.run_dir = run_dir
        self.log_path = run_dir / "run.mcap"
        self.procs = ProcessGroup(log_dir=run_dir)
        self.zenoh_port = free_port(socket.SOCK_STREAM)
        self.endpoint = f"tcp/127.0.0.1:{self.zenoh_port}"
        self.uav = scenario.vehicle_of_kind(VehicleKind.QUADROTOR).name
        self.ugv = scenario.vehicle_of_kind(VehicleKind.ROVER).name
        self.source = str(resolve_scenario(opts.scenario))
        self.cpu_s: dict[str, float] = {}

    def start(self, epoch_wall_s: float) -> None:
        o = self.opts
        common = ("--speedup", f"{o.speedup:g}", "--epoch", repr(epoch_wall_s))
        connect = ("--zenoh-connect", self.endpoint)
        self.procs.start("record", coopnav_argv(
            "record", "--out", str(self.log_path), "--scenario", self.source, "--planner",
            o.planner.value, "--zenoh-listen", self.endpoint, *common))
        if not wait_for(lambda: _tcp_port_open(self.zenoh_port) or
                        not self.procs.processes[0].alive(), 30.0):
            raise RunError("the recorder did not open its zenoh port within 30 s")
        if not self.procs.processes[0].alive():
            raise RunError(f"the recorder ended at start; see {self.run_dir / 'record.log'}")
        policy = map_policy_of(o.planner)
        if policy is not None:
            self.procs.start("fusion", coopnav_argv("fusion", "--policy", policy.value,
                                                    *connect, *common))
        ports = {self.ugv: free_port()}
        if o.with_uav:
            ports[self.uav] = free_port()
        for name, port in ports.items():
            kind = VehicleKind.QUADROTOR if name == self.uav else VehicleKind.ROVER
            sysid = UAV_SYSID if name == self.uav else UGV_SYSID
            self.procs.start(name, sitl_argv(kind, self.source, sysid,
                                             f"udpout:127.0.0.1:{port}", o.speedup,
                                             epoch_wall_s, extra=connect))
        vehicles = []
        for name, port in ports.items():
            vehicles += ["--vehicle", f"{name}=udpin:127.0.0.1:{port}"]
        self.procs.start("gcs", coopnav_argv("gcs", "--scenario", self.source, "--planner",
                                             o.planner.value, *vehicles, *connect, *common))
        self.write_pids()

    def write_pids(self) -> None:
        """``processes.txt`` in the run's folder: each child's name and pid, a line each."""
        (self.run_dir / "processes.txt").write_text(
            "".join(f"{p.name} {p.pid}\n" for p in self.procs.processes))

    def child(self, name: str):
        return next(p for p in self.procs.processes if p.name == name)

    def sample_cpu(self) -> None:
        """Each live child's CPU seconds so far into ``cpu_s`` (a child that has ended keeps
        its last sample)."""
        for proc in self.procs.processes:
            if proc.alive():
                cpu = proc.cpu_seconds()
                if math.isfinite(cpu):
                    self.cpu_s[proc.name] = cpu

    def stop(self) -> None:
        """Everyone but the recorder first (so it records their last words), then the
        recorder, which closes the log."""
        self.sample_cpu()
        for proc in reversed(self.procs.processes):
            if proc.name != "record":
                proc.stop()
        self.child("record").stop(timeout_s=15.0)


def run(opts: RunOptions) -> RunSummary:
    """Fly one mission with real processes; returns its summary (see :class:`RunSummary`)."""
    scenario = load_scenario(opts.scenario)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = opts.out / f"{scenario.name}-{opts.planner.value}-{stamp}"
    suffix = 1
    while run_dir.exists():
        suffix += 1
        run_dir = opts.out / f"{scenario.name}-{opts.planner.value}-{stamp}-{suffix}"
    say = opts.progress or (lambda line: None)
    mission = MissionRun(opts, scenario, run_dir)
    follower = Follower(mission.ugv)
    epoch = time.time() + STARTUP_WALL_S
    wall0 = time.monotonic()
    crashed: list[str] = []
    interrupted = False
    with StopFlag() as stop:
        try:
            mission.start(epoch)
            say(f"run: {scenario.name}, planner {opts.planner.value}, speedup "
                f"{opts.speedup:g}, processes in {run_dir}")
            with Bus(BusConfig(connect=(mission.endpoint,))) as bus:
                bus.subscribe(EVENTS_KEY, follower.on_event)
                bus.subscribe(f"coopnav/truth/{mission.ugv}/pose", follower.on_pose)
                crashed, interrupted = _wait(mission, follower, stop, say, len(scenario.goals))
        finally:
            mission.stop()
    wall_s = time.monotonic() - wall0
    gcs_status = mission.child("gcs").popen.returncode if mission.procs.processes else None
    end = follower.end_event()
    data = (end or {}).get("data", {})
    reached = int(data.get("goals_reached", 0) or 0)
    status = str(data.get("status", "failed"))
    reason = (end or {}).get("text") or ("interrupted" if interrupted else
                                         f"{', '.join(crashed)} ended unexpectedly" if crashed
                                         else "no end of mission from the ground station")
    success = status == "succeeded" and follower.collisions == 0 and not crashed and \
        not interrupted and gcs_status == 0
    plot_path = _plot(mission.log_path, run_dir / "run.png")
    mission_s = 0.0
    if follower.started_s is not None and follower.ended_s is not None:
        mission_s = follower.ended_s - follower.started_s
    completion = data.get("completion_time_s")
    return RunSummary(scenario.name, opts.planner.value, success, status, reason,
                      len(scenario.goals), reached,
                      float(completion) if completion is not None else None,
                      follower.collisions, follower.path_length_m(), mission_s, wall_s,
                      follower.achieved_realtime_factor(), mission.log_path, plot_path,
                      crashed, interrupted, dict(mission.cpu_s))


def _wait(mission: MissionRun, follower: Follower, stop: StopFlag,
          say: Callable[[str], None], goals: int) -> tuple[list[str], bool]:
    """Until the ground station ends (or a child crashes, or Ctrl-C); shows progress."""
    next_line = time.monotonic() + PROGRESS_WALL_S
    last = ""
    while True:
        if stop.requested:
            say("run: interrupted; stopping every process")
            return [], True
        gcs = mission.child("gcs")
        if not gcs.alive():
            return [], False
        dead = [p.name for p in mission.procs.processes if p.name != "gcs" and not p.alive()]
        if dead:
            say(f"run: {', '.join(dead)} ended unexpectedly; stopping every process "
                f"(see {mission.run_dir})")
            return dead, False
        if time.monotonic() >= next_line:
            mission.sample_cpu()
            line = follower.progress(goals)
            if line != last:
                say(line)
                last = line
            next_line += PROGRESS_WALL_S
        time.sleep(0.05)


def _plot(log_path: Path, png: Path) -> Path | None:
    """The paper's figure drawn from the log (None, with a warning, when it cannot be)."""
    try:
        return plot_at(read_log(log_path), png)
    except (LogError, OSError, ValueError) as exc:
        log.warning("no plot: %s", exc)
        return None


def run_main(opts: RunOptions) -> int:
    summary = run(opts)
    for line in summary.lines():
        print(line, flush=True)
    if summary.interrupted:
        return 130
    return 0 if summary.success else 1

