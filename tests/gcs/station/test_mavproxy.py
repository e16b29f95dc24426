"""A stock ground station, MAVProxy, flies a coopnav SITL vehicle through a mission.

MAVProxy runs as its own process, reading its commands from stdin as a user would type them
(``wp load``, ``mode``, ``arm throttle``, ``takeoff``); the test waits for what it prints.
"""

from __future__ import annotations

import os
import queue
import re
import sys
import threading
import time

import pytest

from vehicles.frames import enu_to_geodetic
from vehicles.scenario import VehicleKind
from sitl.run.launcher import free_port, sitl_argv

pytestmark = pytest.mark.integration

SPEEDUP = 4.0  # MAVProxy's heartbeat is 1 Hz wall: below the 5 s simulated GCS failsafe
#: how long (wall s) MAVProxy may take to print what a step is to make it print, on a busy machine
DEADLINE_S = 120.0
MAVPROXY = os.path.join(os.path.dirname(sys.executable), "mavproxy.py")


def write_waypoints(path, origin, start, points, alt):
    """A QGC WPL 110 file, as MAVProxy and QGroundControl save them."""
    lines = ["QGC WPL 110"]
    lat, lon, a = enu_to_geodetic(origin, *start)
    lines.append(f"0\t1\t0\t16\t0\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t{a:.2f}\t1")
    for i, (x, y) in enumerate(points, start=1):
        lat, lon, _ = enu_to_geodetic(origin, x, y)
        lines.append(f"{i}\t0\t3\t16\t0\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t{alt:.2f}\t1")
    path.write_text("\n".join(lines) + "\n")


class Console:
    """MAVProxy's stdin and stdout."""

    def __init__(self, proc):
        self.proc = proc
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.popen.stdout:
            self.lines.put(line.rstrip())

    def send(self, command: str) -> None:
        self.proc.popen.stdin.write(command + "\n")
        self.proc.popen.stdin.flush()

    def expect(self, pattern: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        rx = re.compile(pattern)
        for line in self.seen:
            if rx.search(line):
                self.seen.remove(line)
                return line
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            if rx.search(line):
                return line
            self.seen.append(line)
        raise AssertionError(f"MAVProxy did not print {pattern!r}; it printed:\n" +
                             "\n".join(self.seen[-30:]))


def _wait_for_altitude(mp: Console, alt_m: float) -> None:
    """Ask MAVProxy for the latest GLOBAL_POSITION_INT (``status``) until the vehicle is
    ``alt_m`` above home."""
    deadline = time.monotonic() + DEADLINE_S
    while time.monotonic() < deadline:
        mp.send("status GLOBAL_POSITION_INT")
        line = mp.expect(r"GLOBAL_POSITION_INT \{.*relative_alt : -?\d+", DEADLINE_S)
        if int(re.search(r"relative_alt : (-?\d+)", line).group(1)) >= alt_m * 1000.0:
            return
    raise AssertionError(f"the vehicle did not climb to {alt_m} m")


@pytest.mark.parametrize("kind", [VehicleKind.ROVER, VehicleKind.QUADROTOR])
def test_mavproxy_flies_a_mission(paper, processes, tmp_path, kind):
    port = free_port()
    processes.start("vehicle", sitl_argv(kind, "paper", 1, f"udpout:127.0.0.1:{port}", SPEEDUP))
    spec = paper.vehicle_of_kind(kind)
    points = [(1.0, 1.5), (1.8, 2.2), (1.0, 2.6)]
    wp = tmp_path / "mission.waypoints"
    write_waypoints(wp, paper.world.origin, spec.start_m, points, spec.altitude_m or 0.0)
    mp = Console(processes.start("mavproxy", [
        sys.executable, MAVPROXY, f"--master=udpin:127.0.0.1:{port}", "--no-state",
        "--default-modules=wp,mode,arm,cmdlong,misc"], interactive=True))
    mp.expect(r"Detected vehicle 1:1", DEADLINE_S)
    mp.expect(r"Mode (MANUAL|STABILIZE)", DEADLINE_S)
    mp.send(f"wp load {wp}")
    mp.expect(r"Sent all 4 waypoints", DEADLINE_S)
    mp.expect(r"MISSION_ACK: TYPE_MISSION: ACCEPTED", DEADLINE_S)
    if kind is VehicleKind.QUADROTOR:
        mp.send("mode GUIDED")
        mp.expect(r"DO_SET_MODE: ACCEPTED", DEADLINE_S)
    mp.send("arm throttle")
    mp.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", DEADLINE_S)
    mp.expect(r"^ARMED", DEADLINE_S)
    if kind is VehicleKind.QUADROTOR:
        mp.send(f"takeoff {spec.altitude_m}")
        mp.expect(r"NAV_TAKEOFF: ACCEPTED", DEADLINE_S)
        _wait_for_altitude(mp, spec.altitude_m - 0.15)
    mp.send("mode AUTO")
    mp.expect(r"DO_SET_MODE: ACCEPTED", DEADLINE_S)
    for seq in (1, 2, 3):
        mp.expect(rf"AP: Reached command #{seq}", DEADLINE_S)
    mp.expect(r"AP: Mission complete", DEADLINE_S)
    if kind is VehicleKind.QUADROTOR:
        mp.send("mode RTL")
        mp.expect(r"DISARMED", DEADLINE_S)
    mp.proc.popen.stdin.close()  # end of input: MAVProxy exits as it does at a terminal's EOF
    mp.proc.popen.wait(10)
