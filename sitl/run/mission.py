"""``coopnav run``: one mission with every part as its own OS process, on one lockstep clock.

Starts the recorder (which listens for zenoh on a free loopback port; everyone else connects to
it), the fusion node, both SITL vehicles (MAVLink 2 over UDP on free ports) and the ground
station, each a participant of the lockstep clock whose master this process is
(:class:`~fusion.clock.master.ClockMaster`, DESIGN section 2): simulated t = 0 when all are ready,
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

import socket
import time
from pathlib import Path
from typing import Callable

from vehicles.scenario import Scenario, VehicleKind, load_scenario, resolve_scenario
from vehicles.signals import StopFlag
from fusion.bus.session import Bus
from fusion.bus.config import BusConfig
from fusion.bus.schemas import EVENTS_KEY
from vehicles.clock import QUANTUM_S

from gcs.log.record import speedup_text
from gcs.planner.kinds import map_policy_name
from fusion.clock.master import ClockMaster
from sitl.run.launcher import ProcessGroup, coopnav_argv, free_port, sitl_argv, wait_for
from sitl.run.runsecrets import RunSecrets
from sitl.run.children import RunChildren, link_name, linkproxy_argv, tcp_port_open
from sitl.run.follower import Follower
from sitl.run.options import (MAX_RESTARTS, PROGRESS_WALL_S, RESTARTABLE, STARTUP_TIMEOUT_WALL_S,
                               UAV_SYSID, UGV_SYSID, Outcome, RunError, RunOptions, run_folder)
from sitl.run.summary import RunSummary, summarise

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
        if not wait_for(lambda: tcp_port_open(self.zenoh_port) or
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
