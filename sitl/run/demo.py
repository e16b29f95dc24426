"""``coopnav demo``: both SITL vehicles fly a short obstacle-free mission on a scenario.

Starts the quadrotor and the rover as separate processes on free loopback UDP ports, connects to
each as a ground station, uploads the mission, arms, takes the quadrotor off, flies both in
AUTO, then lands the quadrotor (RTL) and holds the rover. Writes the telemetry it received as
JSON lines and a plot of both tracks, and prints where they are.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vehicles.clock import SimClock
from vehicles.mavlink import MAVLinkMessage
from vehicles.scenario import GeoOrigin, Scenario, VehicleKind, load_scenario
from gcs.station.link import EndpointLink
from gcs.station.mavclient import ClientGroup, VehicleClient
from gcs.station.exchanges import VehicleError
from gcs.station.missionitems import waypoints_from_enu
from gcs.log.plots import plot_run
from sitl.run.launcher import ProcessGroup, free_port, sitl_argv

#: The demonstration route on ``paper``: clear of every obstacle by more than the rover's radius.
PAPER_DEMO_WAYPOINTS_M = ((1.0, 2.0), (2.2, 4.5), (3.8, 2.4), (1.5, 2.0))


@dataclass
class TelemetryLog:
    """Rows of received telemetry, one JSON object per line."""

    rows: list[dict] = field(default_factory=list)

    def listener(self, name: str, clock):
        def record(msg: MAVLinkMessage) -> None:
            kind = msg.get_type()
            if kind in ("LOCAL_POSITION_NED", "MISSION_ITEM_REACHED", "STATUSTEXT",
                        "MISSION_CURRENT", "HEARTBEAT"):
                row = {"t_s": round(clock(), 3), "vehicle": name, "msg": kind}
                row.update({k: v for k, v in msg.to_dict().items() if k != "mavpackettype"})
                self.rows.append(row)
        return record

    def track(self, name: str) -> np.ndarray:
        pts = [(r["y"], r["x"]) for r in self.rows
               if r["vehicle"] == name and r["msg"] == "LOCAL_POSITION_NED"]
        return np.array(pts).reshape(-1, 2)

    def write(self, path: Path) -> Path:
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("w") as f:
            for row in self.rows:
                f.write(json.dumps(row, default=str) + "\n")
        return path


def demo_waypoints(scenario: Scenario) -> tuple[tuple[float, float], ...]:
    if scenario.name == "paper":
        return PAPER_DEMO_WAYPOINTS_M
    w, h = scenario.world.size_m  # elsewhere: a small square near the start
    x, y = scenario.vehicle_of_kind(VehicleKind.ROVER).start_m
    d = 0.1 * min(w, h)
    return ((x + d, y), (x + d, y + d), (x, y + d), (x, y))


def run_demo(scenario_name: str, speedup: float, out_dir: Path) -> int:
    scenario = load_scenario(scenario_name)
    uav = scenario.vehicle_of_kind(VehicleKind.QUADROTOR)
    waypoints = demo_waypoints(scenario)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run_dir = out_dir / f"demo-{stamp}"
    clock = SimClock(speedup, time.time())
    ports = {"uav": free_port(), "ugv": free_port()}
    telemetry = TelemetryLog()
    group = ClientGroup()
    with ProcessGroup(log_dir=run_dir) as procs:
        procs.start("uav", sitl_argv(VehicleKind.QUADROTOR, scenario_name, 1,
                                     f"udpout:127.0.0.1:{ports['uav']}", speedup,
                                     clock.epoch_wall_s))
        procs.start("ugv", sitl_argv(VehicleKind.ROVER, scenario_name, 2,
                                     f"udpout:127.0.0.1:{ports['ugv']}", speedup,
                                     clock.epoch_wall_s))
        links = {n: EndpointLink(f"udpin:127.0.0.1:{p}", clock) for n, p in ports.items()}
        clients = {n: VehicleClient(links[n], sysid=i, group=group)
                   for i, n in ((1, "uav"), (2, "ugv"))}
        for name, c in clients.items():
            c.add_listener(telemetry.listener(name, clock.now))
        try:
            ok = _fly(scenario, clients, group, waypoints, uav.altitude_m or 2.0, procs)
        except VehicleError as exc:
            print(f"demo: {exc}")
            ok = False
        finally:
            for link in links.values():
                link.close()
    log_path = telemetry.write(run_dir / "telemetry.jsonl")
    plot_path = plot_run(scenario, {n: telemetry.track(n) for n in clients}, run_dir / "tracks.png",
                         waypoints, title=f"{scenario.name}: demonstration mission")
    print(f"demo: {'mission complete' if ok else 'mission FAILED'}")
    print(f"log:  {log_path}")
    print(f"plot: {plot_path}")
    return 0 if ok else 1


#: wall seconds the vehicle processes may take to start and send their first heartbeat
STARTUP_WALL_S = 60.0


def start_missions(origin: GeoOrigin, uav: VehicleClient, ugv: VehicleClient,
                   waypoints_m, alt_m: float) -> None:
    """Both vehicles flying ``waypoints_m`` in AUTO: upload to each, take the quadrotor off to
    ``alt_m``, arm the rover, switch both to AUTO."""
    uav.upload_mission(waypoints_from_enu(origin, waypoints_m, alt_m))
    ugv.upload_mission(waypoints_from_enu(origin, waypoints_m, 0.0))
    uav.take_off_to(alt_m)
    ugv.arm()
    uav.set_mode("AUTO")
    ugv.set_mode("AUTO")


def _fly(scenario: Scenario, clients: dict[str, VehicleClient], group: ClientGroup,
         waypoints, alt_m: float, procs: ProcessGroup) -> bool:
    uav, ugv = clients["uav"], clients["ugv"]
    n = len(waypoints)
    for c in clients.values():
        # the vehicles' clock runs from their common epoch while they start: wait for as long
        # as a process may take to start on a busy machine, in simulated seconds
        c.wait_heartbeat(timeout_s=STARTUP_WALL_S * c.link.clock.speedup)
    start_missions(scenario.world.origin, uav, ugv, waypoints, alt_m)
    limit_s = scenario.mission.time_limit_s
    next_report = [0.0]

    def done() -> bool:
        t = uav.now()
        if t >= next_report[0]:
            next_report[0] = t + 10.0
            pos = ugv.state.pos_enu_m or (math.nan, math.nan, 0.0)
            print(f"t={t:6.1f} s  ugv ({pos[0]:.2f}, {pos[1]:.2f})  waypoints reached: "
                  f"uav {len(set(uav.state.reached))}/{n}  ugv {len(set(ugv.state.reached))}/{n}",
                  flush=True)
        if procs.crashed():
            raise VehicleError(f"{procs.crashed()[0].name} process ended")
        return set(range(1, n + 1)) <= set(ugv.state.reached) and \
            set(range(1, n + 1)) <= set(uav.state.reached)

    group.wait_until(done, limit_s, "mission completion")
    ugv.set_mode("HOLD")
    uav.set_mode("RTL")
    uav.wait_until(lambda s: not s.armed, 60.0, "landing")
    return True
