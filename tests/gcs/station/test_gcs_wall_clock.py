"""``coopnav gcs`` on the wall clock (its default, for real vehicles and stock tools) flies
SITL vehicles that were started on the wall clock too, each process on its own: the same
ground-station code as in a lockstep run, its exchanges retried on the wall clock."""

from __future__ import annotations

import re
import signal
import time

import pytest

from vehicles.scenario import VehicleKind
from sitl.run.launcher import coopnav_argv, free_port, sitl_argv

pytestmark = [pytest.mark.integration, pytest.mark.timeout(300)]

SPEEDUP = 4.0  # slow enough for a busy machine to keep up on the wall clock
DEADLINE_WALL_S = 200.0


def _wait_for_line(path, pattern: str, proc) -> str:
    deadline = time.monotonic() + DEADLINE_WALL_S
    rx = re.compile(pattern)
    while time.monotonic() < deadline:
        text = path.read_text() if path.exists() else ""
        found = rx.search(text)
        if found:
            return found.group(0)
        assert proc.alive(), text
        time.sleep(0.1)
    raise AssertionError(f"no {pattern!r} in {path}")


def test_the_ground_station_flies_wall_clock_vehicles_and_stops_them_on_ctrl_c(processes):
    epoch = time.time()
    ports = {"uav": free_port(), "ugv": free_port()}
    for name, kind, sysid in (("uav", VehicleKind.QUADROTOR, 1), ("ugv", VehicleKind.ROVER, 2)):
        processes.start(name, sitl_argv(kind, "paper", sysid,
                                        f"udpout:127.0.0.1:{ports[name]}", SPEEDUP, epoch,
                                        extra=("--clock", "wall")))
    gcs = processes.start("gcs", coopnav_argv(
        "gcs", "--scenario", "paper", "--planner", "oracle", "--clock", "wall",
        "--speedup", f"{SPEEDUP:g}", "--epoch", repr(epoch),
        "--vehicle", f"ugv=udpin:127.0.0.1:{ports['ugv']}",
        "--vehicle", f"uav=udpin:127.0.0.1:{ports['uav']}"))
    log = gcs.log_path
    _wait_for_line(log, r"mission started", gcs)
    _wait_for_line(log, r"goal 1 reached at t = ", gcs)
    gcs.popen.send_signal(signal.SIGINT)
    assert gcs.popen.wait(60) == 130
    text = log.read_text()
    assert "interrupted" in text and "Traceback" not in text
    # the end's mode changes went out at once: the rover (in AUTO since goal 1) holds, the
    # copter (in GUIDED) comes back
    for proc, mode in ((processes.processes[1], "HOLD"), (processes.processes[0], "RTL")):
        deadline = time.monotonic() + DEADLINE_WALL_S
        while _last_mode(proc.log_path) != mode and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _last_mode(proc.log_path) == mode, proc.log_path.read_text()


def _last_mode(path) -> str | None:
    modes = re.findall(r": Mode (\w+)$", path.read_text(), re.M)
    return modes[-1] if modes else None
