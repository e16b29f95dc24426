"""``coopnav run``: one mission with every part as its own OS process, on one lockstep clock.

Starts the recorder (which listens for zenoh on a free loopback port; everyone else connects to
it), the fusion node, both SITL vehicles (MAVLink 2 over UDP on free ports) and the ground
station, each a participant of the lockstep clock whose master this process is
(:class:`~sitl.system.clockmaster.ClockMaster`, DESIGN section 2): simulated t = 0 when all are ready,
then a quantum at a time, paced to the wall clock at ``--speedup K`` or as fast as they go at
``--speedup max``. So the run flies the same whatever the speedup and however busy the machine:
a process that is slow, starved or stopped holds the world. Shows progress (simulated time,
goals reached, the UGV's position); when the ground station ends the mission, stops the others,
closes the log, draws the paper's figure from it and prints a summary. Exits 0 when the mission
succeeded, 1 when it failed (a crashed child, which is dropped from the clock at once, or a
world held longer than ``--hold-timeout`` wall seconds, both named), and on Ctrl-C stops all
the others and still closes the log.
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from vehicles.scenario import Scenario, VehicleKind, load_scenario, resolve_scenario
from vehicles.signals import StopFlag
from fusion.bus import Bus, BusConfig
from fusion.clocks import mavlink_stream
from fusion.schemas import EVENTS_KEY
from vehicles.clock import QUANTUM_S, completion_text, goal_times_text

from gcs.log.mcaplog import LogError, read_log
from gcs.log.record import speedup_text
from gcs.planner.kinds import PlannerKind, map_policy_name
from vehicles.geometry import path_length_m
from gcs.log.targets import TargetMeasures
from sitl.system.clockmaster import ClockMaster
from sitl.system.launcher import (ProcessGroup, coopnav_argv, free_port, sitl_argv, stop_together,
                                  wait_for)
from sitl.system.linkfaults import LinkFaults
from sitl.system.runsecrets import RunSecrets

log = logging.getLogger(__name__)

#: wall seconds the children may take to be ready (loaded, connected, subscribed)
STARTUP_TIMEOUT_WALL_S = 120.0
#: wall seconds between progress lines
PROGRESS_WALL_S = 2.0
UAV_SYSID, UGV_SYSID = 1, 2
#: the children started again when they end during a run (each at most MAX_RESTARTS times):
#: the fusion node, which rejoins the clock and catches up on the scans it missed, and the
#: ground station, killed (by a signal) before the mission's end, which takes it over
RESTARTABLE = ("fusion", "gcs")
MAX_RESTARTS = 3


class RunError(Exception):
    """A run that could not be carried out (one line)."""


@dataclass(frozen=True)
class RunOptions:
    scenario: str = "paper"
    planner: PlannerKind = PlannerKind.ADP
    #: simulated seconds per wall second at the most (math.inf: as fast as the processes go)
    speedup: float = 10.0
    out: Path = Path("runs")
    with_uav: bool = True
    #: printed progress (None: quiet)
    progress: Callable[[str], None] | None = print
    #: wall seconds the world may be held by a participant before the run fails
    hold_timeout_s: float = 60.0
    #: the faults of each vehicle's MAVLink link, each way (any: a lockstep linkproxy in
    #: front of each vehicle), and the seed of their draws
    link_faults: LinkFaults = LinkFaults()
    link_seed: int = 0
    #: MAVLink 2 signing on every vehicle link and zenoh authentication on every session,
    #: with a key and credentials made for the run (:mod:`sitl.system.runsecrets`)
    secure: bool = False
    #: the vehicles: coopnav's own SITL ("coopnav") or ArduPilot's ("ardupilot",
    #: :mod:`sitl.system.ardupilot_run`), whose folder is ``ardupilot_dir`` (None:
    #: ``$COOPNAV_ARDUPILOT``)
    autopilot: str = "coopnav"
    ardupilot_dir: Path | None = None
    #: the log's figure and measures made in a process of their own: for a process that flies
    #: mission after mission (a soak, a benchmark), whose heap would keep what reading each
    #: whole log leaves; a run on its own makes them in its own process, which ends after it
    analyse_apart: bool = False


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
    #: wall seconds from the start of the children until every one was ready (t = 0)
    startup_wall_s: float | None = None
    #: the participants that held the world past the hold timeout (the run failed)
    held_by: list[str] = field(default_factory=list)
    #: the clock's grants and the wall seconds they took (grant 0 to the last)
    grants: int = 0
    clock_wall_s: float = 0.0
    #: CPU seconds of this process (the clock master and the progress) over the run
    master_cpu_s: float = 0.0
    #: when each goal was reached (t, as the ground station's goal events say), in order
    goal_times_s: list[float] = field(default_factory=list)
    #: per target of the scenario, from the log: its detection, measurement and tracking
    targets: tuple[TargetMeasures, ...] = ()
    #: the vehicles (or their link proxies) that ended during the mission, which went on
    lost: list[str] = field(default_factory=list)
    #: the children started again after they ended, once for each time
    restarts: list[str] = field(default_factory=list)
    #: signed MAVLink and authenticated zenoh (``--secure``)
    secure: bool = False
    #: when the mission started (t; None: it never did)
    start_s: float | None = None

    def _span(self) -> str:
        if self.start_s is None:
            return "did not start"
        return f"t = {self.start_s:.1f} s to {self.start_s + self.mission_s:.1f} s " \
               f"({self.mission_s:.1f} s simulated)"

    def lines(self) -> list[str]:
        done = completion_text(self.completion_time_s, self.start_s or 0.0) \
            if self.completion_time_s is not None else "-"
        verdict = "SUCCEEDED" if self.success else "FAILED"
        out = [f"mission {verdict}: {self.reason}",
               f"  goals reached    {self.goals_reached}/{self.goals}",
               f"  goal times (t)   {goal_times_text(self.goal_times_s)}",
               f"  completion time  {done}",
               f"  collisions       {self.collisions}",
               f"  path length      {self.path_length_m:.2f} m",
               f"  mission          {self._span()}, real-time factor "
               f"{self.realtime_factor:.1f}x ({self.wall_s:.1f} s wall in all)"]
        if self.startup_wall_s is not None:
            out.append(f"  start-up         {self.startup_wall_s:.1f} s wall, before t = 0")
        if self.grants > 1 and self.clock_wall_s > 0:
            out.append(f"  clock            {self.grants} grants, "
                       f"{(self.grants - 1) / self.clock_wall_s:.0f} per wall second")
        if self.cpu_s:
            out.append("  CPU seconds      " + ", ".join(f"{n} {c:.1f}"
                                                         for n, c in self.cpu_s.items()))
        if self.crashed:
            out.append(f"  crashed          {', '.join(self.crashed)}")
        if self.lost:
            out.append(f"  lost             {', '.join(self.lost)} (ended during the mission, "
                       "which went on without it)")
        if self.secure:
            out.append("  secured          MAVLink 2 signing, zenoh authentication (a key and "
                       "credentials of the run's, removed)")
        if self.restarts:
            out.append("  restarted        " + ", ".join(
                f"{n} {self.restarts.count(n)}x" for n in dict.fromkeys(self.restarts)))
        if self.held_by:
            out.append(f"  held by          {', '.join(self.held_by)}")
        if self.targets:
            n = len(self.targets)
            out.append(f"  targets          {sum(m.detected for m in self.targets)}/{n} "
                       f"detected, {sum(m.ugv_measured for m in self.targets)}/{n} measured "
                       "by the UGV")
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

    def goal_times_s(self) -> list[float]:
        """When each goal was reached (t), from the ground station's goal events."""
        with self.lock:
            return [float(e["data"]["reached_t_s"]) for e in self.events
                    if e.get("kind") == "goal" and isinstance(e.get("data"), dict)
                    and isinstance(e["data"].get("reached_t_s"), (int, float))]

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


class RunChildren:
    """The children of a run (``procs``) and their CPU seconds (``cpu_s``)."""

    procs: ProcessGroup
    cpu_s: dict[str, float]

    def child(self, name: str):
        """The latest process of the child ``name`` (a restarted one's new process)."""
        return next(p for p in reversed(self.procs.processes) if p.name == name)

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
        stop_together([p for p in reversed(self.procs.processes) if p.name != "record"])
        if any(p.name == "record" for p in self.procs.processes):
            self.child("record").stop(timeout_s=15.0)


def link_name(vehicle: str) -> str:
    """The participant name of the link proxy in front of ``vehicle``."""
    return f"link-{vehicle}"


def linkproxy_argv(vehicle: str, listen: str, to: str, faults: LinkFaults, seed: int,
                   extra: tuple[str, ...]) -> list[str]:
    """``coopnav linkproxy`` on the lockstep clock between ``vehicle`` (on the ``listen`` side)
    and the ground station (``to``)."""
    return coopnav_argv(
        "linkproxy", "--listen", listen, "--to", to, "--loss", f"{faults.loss:g}",
        "--dup", f"{faults.dup:g}", "--reorder", f"{faults.reorder:g}",
        "--delay", f"{faults.delay_s * 1000:g}", "--corrupt", f"{faults.corrupt:g}",
        "--seed", str(seed), "--name", link_name(vehicle), "--streams",
        f"{mavlink_stream(vehicle, 'up')},{mavlink_stream(vehicle, 'down')}", *extra)


class MissionRun(RunChildren):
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
        #: each child's command line, for a restart
        self.argv: dict[str, list[str]] = {}
        self._ended: set[int] = set()  # the pids of the children seen ended
        self.secrets = RunSecrets(run_dir) if opts.secure else None

    def bus_config(self) -> BusConfig:
        """The zenoh session of the run's own (the clock master and the progress)."""
        credentials = self.secrets.credentials_file if self.secrets else None
        return BusConfig(connect=(self.endpoint,), credentials=credentials)

    def participants(self) -> list[str]:
        """The names of the children on the lockstep clock (every child is one)."""
        names = ["record"]
        if map_policy_name(self.opts.planner) is not None:
            names.append("fusion")
        if self.opts.with_uav:
            names.append(self.uav)
        names += [self.ugv, "gcs"]
        if self.opts.link_faults.any:
            names += [link_name(v) for v in self.vehicles()]
        return names

    def vehicles(self) -> list[str]:
        return [self.ugv] + ([self.uav] if self.opts.with_uav else [])

    def vehicle_parts(self) -> list[str]:
        """The children a vehicle is made of on the run: the vehicle and its link proxy. The
        mission can go on without them: without the UAV, the UGV alone; without the UGV, the
        ground station ends it and brings the UAV back."""
        return [n for v in self.vehicles() for n in (v, link_name(v))]

    def is_uav_part(self, name: str) -> bool:
        return name in (self.uav, link_name(self.uav))

    def start(self) -> None:
        o = self.opts
        common = ("--clock", "lockstep", *(self.secrets.zenoh_args() if self.secrets else ()))
        connect = ("--zenoh-connect", self.endpoint)
        signed = self.secrets.signing_args() if self.secrets else ()
        self.procs.start("record", coopnav_argv(
            "record", "--out", str(self.log_path), "--scenario", self.source, "--planner",
            o.planner.value, "--zenoh-listen", self.endpoint, *common,
            "--speedup", speedup_text(o.speedup)))
        if not wait_for(lambda: _tcp_port_open(self.zenoh_port) or
                        not self.procs.processes[0].alive(), 30.0):
            raise RunError("the recorder did not open its zenoh port within 30 s")
        if not self.procs.processes[0].alive():
            raise RunError(f"the recorder ended at start; see {self.run_dir / 'record.log'}")
        policy = map_policy_name(o.planner)
        if policy is not None:
            self.start_child("fusion", coopnav_argv("fusion", "--policy", policy,
                                                    *connect, *common))
        # each vehicle sends to the ground station's port, or to its proxy's, which sends on
        ports = {name: free_port() for name in self.vehicles()}
        proxied = ("--linkproxy",) if o.link_faults.any else ()
        vehicle_ports = {name: free_port() for name in ports} if proxied else ports
        for i, name in enumerate(ports if proxied else ()):
            self.procs.start(link_name(name), linkproxy_argv(
                name, f"udpin:127.0.0.1:{vehicle_ports[name]}", f"udpout:127.0.0.1:{ports[name]}",
                o.link_faults, o.link_seed + i, (*connect, *common)))
        for name, port in vehicle_ports.items():
            kind = VehicleKind.QUADROTOR if name == self.uav else VehicleKind.ROVER
            sysid = UAV_SYSID if name == self.uav else UGV_SYSID
            self.procs.start(name, sitl_argv(kind, self.source, sysid,
                                             f"udpout:127.0.0.1:{port}",
                                             extra=(*connect, *common, *proxied, *signed)))
        vehicles = []
        for name, port in ports.items():
            vehicles += ["--vehicle", f"{name}=udpin:127.0.0.1:{port}"]
        self.start_child("gcs", coopnav_argv("gcs", "--scenario", self.source, "--planner",
                                             o.planner.value, *vehicles, *connect, *common,
                                             *proxied, *signed))
        self.write_pids()

    def write_pids(self) -> None:
        """``processes.txt`` in the run's folder: each child's name and pid, a line each."""
        (self.run_dir / "processes.txt").write_text(
            "".join(f"{p.name} {p.pid}\n" for p in self.procs.processes))

    def start_child(self, name: str, argv: list[str]) -> None:
        self.argv[name] = argv
        self.procs.start(name, argv)

    def newly_ended(self) -> list:
        """The children that ended since the last call."""
        out = [p for p in self.procs.processes if p.pid not in self._ended and not p.alive()]
        self._ended.update(p.pid for p in out)
        return out

    def restart(self, name: str) -> None:
        """Start the child ``name`` again, rejoining the run's clock."""
        self.procs.start(name, [*self.argv[name], "--rejoin"])
        self.write_pids()

@dataclass
class Outcome:
    """How the wait for the ground station ended, besides its end of mission."""

    crashed: list[str] = field(default_factory=list)
    #: the vehicles (or their link proxies) that ended during the mission, which went on
    lost: list[str] = field(default_factory=list)
    #: the children started again after they ended, once for each time
    restarts: list[str] = field(default_factory=list)
    interrupted: bool = False
    held_by: list[str] = field(default_factory=list)
    startup_wall_s: float | None = None


def run_folder(opts: RunOptions, scenario: Scenario) -> Path:
    """A new folder for the run: ``OUT/SCENARIO-PLANNER-STAMP`` (``-2`` and on, if taken)."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    kind = "" if opts.autopilot == "coopnav" else f"-{opts.autopilot}"
    run_dir = opts.out / f"{scenario.name}-{opts.planner.value}{kind}-{stamp}"
    suffix = 1
    while run_dir.exists():
        suffix += 1
        run_dir = opts.out / f"{scenario.name}-{opts.planner.value}{kind}-{stamp}-{suffix}"
    return run_dir


def run(opts: RunOptions) -> RunSummary:
    """Fly one mission with real processes; returns its summary (see :class:`RunSummary`)."""
    scenario = load_scenario(opts.scenario)
    run_dir = run_folder(opts, scenario)
    say = opts.progress or (lambda line: None)
    mission = MissionRun(opts, scenario, run_dir)
    follower = Follower(mission.ugv)
    wall0 = time.monotonic()
    cpu0 = time.process_time()
    outcome = Outcome()
    stats = None
    if mission.secrets is not None:
        mission.secrets.create()
    with StopFlag() as stop:
        try:
            with Bus(mission.bus_config()) as bus:
                bus.subscribe(EVENTS_KEY, follower.on_event)
                bus.subscribe(f"coopnav/truth/{mission.ugv}/pose", follower.on_pose)
                with ClockMaster(bus, mission.participants(), opts.speedup, QUANTUM_S) as master:
                    mission.start()
                    say(f"run: {scenario.name}, planner {opts.planner.value}, speedup "
                        f"{speedup_text(opts.speedup)}, processes in {run_dir}, zenoh on "
                        f"{mission.endpoint}")
                    outcome = _wait(mission, master, follower, stop, say, len(scenario.goals))
                    stats = master.stats()
        finally:
            mission.stop()
            if mission.secrets is not None:
                mission.secrets.remove()
    gcs_status = mission.child("gcs").popen.returncode if mission.procs.processes else None
    ugv_lost = [n for n in outcome.lost if not mission.is_uav_part(n)]
    return summarise(opts, scenario, follower, mission.log_path, gcs_status, outcome, ugv_lost,
                     time.monotonic() - wall0, dict(mission.cpu_s),
                     time.process_time() - cpu0, stats)


def summarise(opts: RunOptions, scenario: Scenario, follower: Follower, log_path: Path,
              gcs_status: int | None, outcome: Outcome, ugv_lost: list[str], wall_s: float,
              cpu_s: dict[str, float], master_cpu_s: float, stats=None) -> RunSummary:
    """The summary of a run that has ended: the ground station's end of mission as the
    ``follower`` heard it, what the run saw of its children (``outcome``; ``ugv_lost``: the
    rover's parts among them), the log's figure and target measures, the clock's ``stats``
    (None: no lockstep clock)."""
    end = follower.end_event()
    data = (end or {}).get("data", {})
    reached = int(data.get("goals_reached", 0) or 0)
    status = str(data.get("status", "failed"))
    crashed, interrupted = outcome.crashed, outcome.interrupted
    reason = (end or {}).get("text") or (
        "interrupted" if interrupted else
        f"{', '.join(crashed)} ended unexpectedly" if crashed else
        f"held by {', '.join(outcome.held_by)} for {opts.hold_timeout_s:g} s"
        if outcome.held_by else "no end of mission from the ground station")
    if ugv_lost:
        reason += f" ({', '.join(ugv_lost)} ended unexpectedly)"
    success = status == "succeeded" and follower.collisions == 0 and not crashed and \
        not interrupted and not outcome.held_by and gcs_status == 0 and not ugv_lost
    plot_path, targets = _analysed(log_path, log_path.parent / "run.png", bool(scenario.targets),
                                   opts.analyse_apart)
    success = success and all(m.detected and m.ugv_measured for m in targets) and \
        len(targets) == len(scenario.targets)
    mission_s = 0.0
    if follower.started_s is not None and follower.ended_s is not None:
        mission_s = follower.ended_s - follower.started_s
    completion = data.get("completion_time_s")
    return RunSummary(scenario.name, opts.planner.value, success, status, reason,
                      len(scenario.goals), reached,
                      float(completion) if completion is not None else None,
                      follower.collisions, follower.path_length_m(), mission_s, wall_s,
                      follower.achieved_realtime_factor(), log_path, plot_path,
                      crashed, interrupted, cpu_s, outcome.startup_wall_s,
                      outcome.held_by, stats.grants if stats else 0,
                      stats.wall_s if stats else 0.0, master_cpu_s,
                      follower.goal_times_s(), targets, outcome.lost, outcome.restarts,
                      opts.secure, follower.started_s)


def _follow_ended(mission: MissionRun, master: ClockMaster, outcome: Outcome,
                  say: Callable[[str], None], mission_ended: Callable[[], bool]) -> bool:
    """The children that ended since the last look: a fusion node, or a ground station killed
    before the mission ended, is started again (at most MAX_RESTARTS times each), the world
    held until it has rejoined and caught up; the others are dropped from the clock: a vehicle
    (or its link proxy) is lost and the mission goes on, anything else crashed the run. True
    when the run is over (the ground station ended the mission, or a child crashed)."""
    crashed = []
    for proc in mission.newly_ended():
        name = proc.name
        killed = proc.popen.returncode is not None and proc.popen.returncode < 0
        t_s = master.granted_s or 0.0
        if name == "gcs" and (mission_ended() or not killed):
            master.drop(name)
            return True
        if name in RESTARTABLE and outcome.restarts.count(name) < MAX_RESTARTS and \
                master.expect_rejoin(name):  # the world holds until the new one joins
            outcome.restarts.append(name)
            mission.restart(name)
            say(f"run: {name} ended unexpectedly at t={t_s:.1f} s; started again "
                f"({outcome.restarts.count(name)} of {MAX_RESTARTS}); the world holds for it")
            continue
        master.drop(name)  # the world goes on without it
        if name in mission.vehicle_parts():
            outcome.lost.append(name)
            say(f"run: {name} ended unexpectedly at t={t_s:.1f} s; "
                + ("the ground station goes on without the UAV" if mission.is_uav_part(name)
                   else "the ground station ends the mission"))
        else:
            crashed.append(name)
    if crashed:
        say(f"run: {', '.join(crashed)} ended unexpectedly; stopping every process "
            f"(see {mission.run_dir})")
        outcome.crashed = crashed
    return bool(crashed)


def _wait(mission: MissionRun, master: ClockMaster, follower: Follower, stop: StopFlag,
          say: Callable[[str], None], goals: int) -> Outcome:
    """Until the ground station ends (or a child crashes, or the world is held too long, or
    Ctrl-C); drops the children that end from the clock, shows progress."""
    outcome = Outcome()
    started = time.monotonic()
    next_line = started + PROGRESS_WALL_S
    last = ""
    hold_timeout_s = mission.opts.hold_timeout_s
    while True:
        if stop.requested:
            say("run: interrupted; stopping every process")
            outcome.interrupted = True
            return outcome
        if outcome.startup_wall_s is None and master.started:
            outcome.startup_wall_s = time.monotonic() - started
            say(f"run: every process ready in {outcome.startup_wall_s:.1f} s; t = 0")
        if _follow_ended(mission, master, outcome, say,
                         lambda: follower.end_event() is not None):
            return outcome
        if not master.started and time.monotonic() - started > STARTUP_TIMEOUT_WALL_S:
            outcome.held_by = master.held_by()
            say(f"run: {', '.join(outcome.held_by)} not ready within "
                f"{STARTUP_TIMEOUT_WALL_S:g} s wall; stopping every process")
            return outcome
        if master.started and master.held_wall_s() > hold_timeout_s:
            outcome.held_by = master.held_by()
            say(f"run: the world held for {hold_timeout_s:g} s wall by "
                f"{', '.join(outcome.held_by) or 'nobody'} (at t={master.granted_s:.1f} s); "
                f"stopping every process")
            return outcome
        if time.monotonic() >= next_line:
            mission.sample_cpu()
            line = follower.progress(goals)
            if line != last:
                say(line)
                last = line
            next_line += PROGRESS_WALL_S
        time.sleep(0.05)


def _analysed(log_path: Path, png: Path, with_targets: bool, apart: bool
              ) -> tuple[Path | None, tuple[TargetMeasures, ...]]:
    """The paper's figure drawn from the log, and the per-target measures; ``apart``: made in a
    process of their own (reading a whole log makes a great many small objects, and the heap of
    a process that runs mission after mission would keep the arenas they leave)."""
    if not apart:
        return _analyse(log_path, png, with_targets)
    context = multiprocessing.get_context("spawn")
    with context.Pool(1) as pool:
        return pool.apply(_analyse, (log_path, png, with_targets))


def _analyse(log_path: Path, png: Path, with_targets: bool
             ) -> tuple[Path | None, tuple[TargetMeasures, ...]]:
    """The figure (None, with a warning, when it cannot be drawn) and the per-target measures
    (none, with a warning, when the log cannot be read) of one log, read once."""
    from gcs.log.replay import measures, plot_at  # matplotlib's, for this process alone

    try:
        recorded = read_log(log_path)
    except (LogError, OSError, ValueError) as exc:
        log.warning("no plot: %s", exc)
        return None, ()
    try:
        plot = plot_at(recorded, png)
    except (LogError, OSError, ValueError) as exc:
        log.warning("no plot: %s", exc)
        plot = None
    try:
        targets = measures(recorded).targets if with_targets else ()
    except (LogError, OSError, ValueError) as exc:
        log.warning("no target measures: %s", exc)
        targets = ()
    return plot, targets


def run_main(opts: RunOptions) -> int:
    if opts.autopilot == "ardupilot":
        from sitl.system.ardupilot_run import run_ardupilot

        summary = run_ardupilot(opts)
    else:
        summary = run(opts)
    for line in summary.lines():
        print(line, flush=True)
    if summary.interrupted:
        return 130
    return 0 if summary.success else 1

