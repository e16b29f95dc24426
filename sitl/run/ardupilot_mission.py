"""``coopnav run --autopilot ardupilot``: the mission flown by ArduPilot's own Copter and Rover.

Starts ArduCopter and the skid-steer ArduRover SITL (:mod:`sitl.run.ardupilot`: home at each
vehicle's start, every port free, a working folder each inside the run's folder, where their
own logs stay), then ``coopnav sensors`` (their simulated sensors, from ArduPilot's simulator
truth), the recorder, the fusion node and the ground station, every one on ``--clock vehicle``:
simulated time is the rover's own, so every timeout holds however fast ArduPilot actually runs
on a busy machine. Progress, summary, exit status, Ctrl-C, the log and its figure are those of
every run (:mod:`sitl.run.mission`); the log holds the ArduPilot MAVLink traffic both ways (the
ground station's mirror).
"""

from __future__ import annotations

import math
import socket
import time
from pathlib import Path
from typing import Callable

from vehicles.scenario import Scenario, VehicleKind, load_scenario, resolve_scenario
from vehicles.secretfiles import read_signing_key_file
from vehicles.signals import StopFlag
from fusion.bus.session import Bus
from fusion.bus.config import BusConfig
from fusion.bus.schemas import EVENTS_KEY
from gcs.log.record import speedup_text
from gcs.planner.kinds import map_policy_name
from sitl.run.ardupilot import ArdupilotVehicle, ardupilot_argv, find_ardupilot
from gcs.station.signing import setup_signing
from sitl.run.launcher import ProcessGroup, coopnav_argv, free_port, wait_for
from sitl.run.runsecrets import RunSecrets
from sitl.run.options import (PROGRESS_WALL_S, UAV_SYSID, UGV_SYSID, Outcome, RunError, RunOptions,
                              run_folder)
from sitl.run.summary import RunSummary, summarise
from sitl.run.follower import Follower
from sitl.run.children import tcp_port_open, RunChildren

#: the clearance the planner keeps beyond the radius of ArduPilot's skid-steer rover (m): with
#: the table's PSC_POS_P it strays up to 0.06 m from a 3 m leg at 0.25 m/s
ROVER_TRACKING_MARGIN_M = 0.1
#: wall seconds an ArduPilot may take to say its first word, with --secure (its heartbeat,
#: before the key is sent)
ARDUPILOT_START_WALL_S = 30.0


class ArdupilotRun(RunChildren):
    """The children of one ArduPilot run."""

    def __init__(self, opts: RunOptions, scenario: Scenario, run_dir: Path) -> None:
        self.opts, self.scenario, self.run_dir = opts, scenario, run_dir
        self.folder = find_ardupilot(opts.ardupilot_dir)
        self.log_path = run_dir / "run.mcap"
        self.procs = ProcessGroup(log_dir=run_dir)
        self.zenoh_port = free_port(socket.SOCK_STREAM)
        self.endpoint = f"tcp/127.0.0.1:{self.zenoh_port}"
        self.ugv = scenario.vehicle_of_kind(VehicleKind.ROVER).name
        self.uav = scenario.vehicle_of_kind(VehicleKind.QUADROTOR).name
        self.source = str(resolve_scenario(opts.scenario))
        names = [self.ugv] + ([self.uav] if opts.with_uav else [])
        self.vehicles = [ArdupilotVehicle(
            n, scenario.vehicles[n].kind, UAV_SYSID if n == self.uav else UGV_SYSID,
            free_port(), free_port(), run_dir / f"ardupilot-{n}") for n in names]
        self.cpu_s: dict[str, float] = {}
        self.secrets = RunSecrets(run_dir) if opts.secure else None

    def start(self) -> None:
        o = self.opts
        secrets = self.secrets
        clock = ("--clock", "vehicle", "--speedup", speedup_text(o.speedup),
                 *(secrets.zenoh_args() if secrets else ()))
        signed = secrets.signing_args() if secrets else ()
        connect = ("--zenoh-connect", self.endpoint)
        self.procs.start("record", coopnav_argv(
            "record", "--out", str(self.log_path), "--scenario", self.source, "--planner",
            o.planner.value, "--zenoh-listen", self.endpoint, *clock))
        if not wait_for(lambda: tcp_port_open(self.zenoh_port) or
                        not self.procs.processes[0].alive(), 30.0):
            raise RunError("the recorder did not open its zenoh port within 30 s")
        policy = map_policy_name(o.planner)
        if policy is not None:
            self.procs.start("fusion", coopnav_argv("fusion", "--policy", policy,
                                                    *connect, *clock))
        for v in self.vehicles:
            v.workdir.mkdir(parents=True, exist_ok=True)
            argv = ardupilot_argv(self.folder, v, self.scenario, o.speedup)
            self.procs.start(f"ardupilot-{v.name}", argv, cwd=v.workdir)
        if secrets is not None:  # the key in each vehicle before anyone else talks to it
            key = read_signing_key_file(secrets.key_file)
            for v in self.vehicles:
                setup_signing(f"udpin:127.0.0.1:{v.gcs_port}", key, v.sysid,
                              f"udpin:127.0.0.1:{v.sensors_port}", ARDUPILOT_START_WALL_S,
                              v.name)
        sensors, gcs = [], []
        for v in self.vehicles:
            sensors += ["--vehicle", f"{v.name}=udpin:127.0.0.1:{v.sensors_port}"]
            gcs += ["--vehicle", f"{v.name}=udpin:127.0.0.1:{v.gcs_port}"]
        self.procs.start("sensors", coopnav_argv("sensors", "--scenario", self.source,
                                                 *sensors, *connect, *clock, *signed))
        self.procs.start("gcs", coopnav_argv(
            "gcs", "--scenario", self.source, "--planner", o.planner.value, *gcs,
            "--tracking-margin", f"{ROVER_TRACKING_MARGIN_M:g}", *connect, *clock, *signed))
        (self.run_dir / "processes.txt").write_text(
            "".join(f"{p.name} {p.pid}\n" for p in self.procs.processes))


def lockstep_only(opts: RunOptions) -> list[str]:
    """The options given that only the lockstep clock serves, a line each."""
    out = []
    if opts.link_faults.any:
        out.append("--mavlink-loss/-dup/-reorder/-delay/-corrupt: the faulty links are "
                   "lockstep participants; ignored with --autopilot ardupilot")
    if opts.hold_timeout_s != RunOptions.hold_timeout_s:
        out.append("--hold-timeout: only the lockstep clock holds the world; ignored with "
                   "--autopilot ardupilot")
    return out


def run_ardupilot(opts: RunOptions) -> RunSummary:
    """Fly one mission with ArduPilot's SITL; returns its summary."""
    if math.isinf(opts.speedup):
        raise RunError("--speedup max: ArduPilot's SITL needs a number (--speedup K)")
    scenario = load_scenario(opts.scenario)
    say = opts.progress or (lambda line: None)
    for line in lockstep_only(opts):
        say(f"run: {line}")
    run_dir = run_folder(opts, scenario)
    mission = ArdupilotRun(opts, scenario, run_dir)
    follower = Follower(mission.ugv)
    wall0 = time.monotonic()
    cpu0 = time.process_time()
    interrupted = False
    crashed: list[str] = []
    if mission.secrets is not None:
        mission.secrets.create()
    credentials = mission.secrets.credentials_file if mission.secrets else None
    with StopFlag() as stop:
        try:
            with Bus(BusConfig(connect=(mission.endpoint,), credentials=credentials)) as bus:
                bus.subscribe(EVENTS_KEY, follower.on_event)
                bus.subscribe(f"coopnav/truth/{mission.ugv}/pose", follower.on_pose)
                mission.start()
                if mission.secrets is not None:
                    names = ", ".join(v.name for v in mission.vehicles)
                    say(f"run: MAVLink 2 signing set up on {names} (SETUP_SIGNING; unsigned "
                        "requests to them go unanswered)")
                say(f"run: {scenario.name}, planner {opts.planner.value}, ArduPilot SITL at "
                    f"speedup {speedup_text(opts.speedup)}, processes in {run_dir}, zenoh on "
                    f"{mission.endpoint}")
                interrupted, crashed = _wait(mission, follower, stop, say, len(scenario.goals))
        finally:
            mission.stop()
            if mission.secrets is not None:
                mission.secrets.remove()
    gcs_status = mission.child("gcs").popen.returncode
    return summarise(opts, scenario, follower, mission.log_path, gcs_status,
                     Outcome(crashed=crashed, interrupted=interrupted), [],
                     time.monotonic() - wall0, dict(mission.cpu_s), time.process_time() - cpu0)


def _wait(mission: ArdupilotRun, follower: Follower, stop: StopFlag,
          say: Callable[[str], None], goals: int) -> tuple[bool, list[str]]:
    """Until the ground station ends, a child crashes, or Ctrl-C: (interrupted, crashed)."""
    next_line = time.monotonic() + PROGRESS_WALL_S
    last = ""
    while True:
        if stop.requested:
            say("run: interrupted; stopping every process")
            return True, []
        ended = [p for p in mission.procs.processes if not p.alive()]
        if any(p.name == "gcs" for p in ended):
            return False, []
        if ended:
            names = [p.name for p in ended]
            for p in ended:
                if p.name.startswith("ardupilot-"):
                    say(f"run: ArduPilot SITL {p.name} ended (exit {p.popen.returncode}); "
                        f"see {p.log_path}")
            say(f"run: {', '.join(names)} ended unexpectedly; stopping every process (see "
                f"{mission.run_dir})")
            return False, names
        if time.monotonic() >= next_line:
            mission.sample_cpu()
            line = follower.progress(goals)
            if line != last:
                say(line)
                last = line
            next_line += PROGRESS_WALL_S
        time.sleep(0.05)
