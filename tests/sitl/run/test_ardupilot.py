"""ArduPilot's own SITL flies coopnav's missions: through ``coopnav run --autopilot ardupilot``,
and as vehicles a user started, with ``coopnav sensors``, ``fusion``, ``record`` and ``gcs``
pointed at them. Run when ``COOPNAV_ARDUPILOT`` names a folder of ArduPilot's SITL (bin/ and
params/; ``make test`` sets it to ../shared/ardupilot where that exists), skipped otherwise."""

from __future__ import annotations

import os
import socket
import subprocess
from pathlib import Path

import pytest

from vehicles.frames import enu_to_geodetic
from vehicles.scenario import VehicleKind, load_scenario
from gcs.log.mcaplog import read_log
from gcs.log.reports import check_track, position_reports
from sitl.run.ardupilot import ARDUPILOT_ENV, ArdupilotVehicle, ardupilot_argv, find_ardupilot
from sitl.run.launcher import coopnav_argv, free_port, wait_for
from short_missions import SCENARIOS

pytestmark = pytest.mark.integration

#: how much further than the goal tolerance a goal may lie from the vehicle's own reports'
#: track (m): 4 Hz reports at 0.25 m/s are 6 cm apart
REPORTS_MARGIN_M = 0.05

SHORT = str(SCENARIOS / "ardupilot_short.toml")
#: ArduPilot's own speedup in these tests (its readiness takes about 45 s of its time)
SPEEDUP = "10"
#: ArduPilot's speedup where the rover flies alone, on its own clock: nothing maps its way
#: ahead, so it sees the obstacle only with its own narrow sensor, 0.6 m (2.4 s of its time)
#: before its disk would meet it; at 10x that is 0.24 wall seconds for the scan, the fused map,
#: the replan and the mission upload, which a busy machine does not always give (the rover's
#: own physics has no obstacles: it drove into one). At 5x it has twice that.
ALONE_SPEEDUP = "5"


@pytest.fixture(scope="module")
def ardupilot():
    folder = os.environ.get(ARDUPILOT_ENV)
    if not folder:
        pytest.skip(f"{ARDUPILOT_ENV} is not set: no ArduPilot SITL to fly")
    return find_ardupilot(Path(folder))


def _check_log(log_path: Path, vehicle: str = "ugv") -> None:
    """The rover's own reports passed every goal in order within the tolerance (and the
    reports' margin), no segment
    between two of them came within its radius of a true obstacle, and it kept to 1.2 times
    its speed limit."""
    log = read_log(log_path)
    scenario = log.scenario()
    reports = position_reports(log, vehicle)
    # the station counts a goal from LOCAL_POSITION_NED; these GLOBAL_POSITION_INT reports come
    # at other instants of the wall clock: a segment between two of them at a turn lies a few
    # cm from the track the station saw
    check = check_track(reports, scenario, vehicle, margin_m=REPORTS_MARGIN_M)
    assert check.goals_in_order, check
    assert check.min_clearance_m > 0.0, check
    assert check.max_speed_mps <= 1.2 * scenario.vehicles[vehicle].max_speed_mps, check
    events = [m.data for m in log.on("coopnav/gcs/events")]
    params = {e["data"]["param"]: e["data"] for e in events if e["kind"] == "param"}
    assert params["WP_SPEED"]["ok"] and params["WP_SPEED"]["after"] == pytest.approx(0.25)
    assert params["WP_SPEED"]["before"] != pytest.approx(0.25)  # ArduPilot's own was not it
    assert any(e["kind"] == "ready" for e in events)
    directions = {m.data["direction"] for m in log.on("coopnav/gcs/mavlink/*/*")}
    assert directions == {"in", "out"}


def test_coopnav_run_flies_the_mission_with_ardupilots_copter_and_rover(ardupilot, tmp_path):
    """Signed and authenticated (--secure): the key set up on both vehicles with SETUP_SIGNING,
    which then leave unsigned requests unanswered (the run checks it before the mission)."""
    out = subprocess.run(coopnav_argv("run", "--autopilot", "ardupilot", "--ardupilot",
                                      str(ardupilot.root), "--scenario", SHORT, "--planner",
                                      "adp", "--speedup", SPEEDUP, "--out", str(tmp_path),
                                      "--secure"),
                         capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "mission SUCCEEDED" in out.stdout and "collisions       0" in out.stdout
    assert "signing set up on ugv, uav" in out.stdout and "secured" in out.stdout
    run_dir = next(tmp_path.glob("ardupilot_short-adp-ardupilot-*"))
    assert (run_dir / "ardupilot-ugv" / "logs").is_dir()  # ArduPilot's own logs kept
    _check_log(run_dir / "run.mcap")
    log = read_log(run_dir / "run.mcap")
    poses = log.on("coopnav/truth/ugv/pose")
    # the simulator's truth from its first SIMSTATE on (a position report heard before it is
    # the fallback), never stamped before the vehicles' time was heard
    sources = [m.data.get("source") for m in poses]
    assert "simstate" in sources and set(sources[sources.index("simstate"):]) == {"simstate"}
    assert all(m.data["stamp_s"] > 0.0 for m in poses)


def test_vehicles_started_by_hand_fly_with_sensors_fusion_record_and_gcs(ardupilot, tmp_path,
                                                                       processes):
    """A user's own ArduRover, home at its start (not the scenario's origin), and each coopnav
    process started on its own, on the rover's clock."""
    scenario = load_scenario(SHORT)
    gcs_port, sensors_port = free_port(), free_port()
    rover = ArdupilotVehicle("ugv", VehicleKind.ROVER, 2, gcs_port, sensors_port,
                             tmp_path / "ardurover")
    rover.workdir.mkdir()
    zenoh_port = free_port(socket.SOCK_STREAM)
    endpoint = f"tcp/127.0.0.1:{zenoh_port}"
    clock = ("--clock", "vehicle", "--speedup", ALONE_SPEEDUP)
    log_path = tmp_path / "run.mcap"
    processes.start("record", coopnav_argv("record", "--out", str(log_path), "--scenario", SHORT,
                                           "--zenoh-listen", endpoint, *clock))
    connect = ("--zenoh-connect", endpoint)
    processes.start("fusion", coopnav_argv("fusion", *connect, *clock))
    processes.start("sensors", coopnav_argv("sensors", "--scenario", SHORT, "--vehicle",
                                            f"ugv=udpin:127.0.0.1:{sensors_port}", *connect,
                                            *clock))
    processes.start("ardurover", ardupilot_argv(ardupilot, rover, scenario,
                                                 float(ALONE_SPEEDUP)),
                    cwd=rover.workdir)
    gcs = processes.start("gcs", coopnav_argv("gcs", "--scenario", SHORT, "--planner", "adp",
                                              "--vehicle", f"ugv=udpin:127.0.0.1:{gcs_port}",
                                              *connect, *clock))
    assert wait_for(lambda: not gcs.alive(), 200.0), "the ground station did not end"
    text = gcs.log_path.read_text()
    assert gcs.popen.returncode == 0, text[-3000:]
    assert "all goals reached" in text
    for proc in reversed(processes.processes):
        proc.stop()
    _check_log(log_path)
    log = read_log(log_path)
    origin = log.on("coopnav/gcs/mavlink/*/GPS_GLOBAL_ORIGIN")[0].data["fields"]
    lat, lon, _ = enu_to_geodetic(scenario.world.origin, *scenario.vehicles["ugv"].start_m)
    assert origin["latitude"] * 1e-7 == pytest.approx(lat, abs=2e-7)  # the rover's start...
    assert origin["longitude"] * 1e-7 == pytest.approx(lon, abs=2e-6)
    assert abs(origin["latitude"] * 1e-7 - scenario.world.origin.lat_deg) > 5e-6  # ...not (0, 0)
    assert log.on("coopnav/ugv/obstacles") and log.on("coopnav/map/obstacles")


@pytest.mark.parametrize("args, said", [
    (("--ardupilot", "/nonexistent"), "/nonexistent/bin/arducopter is missing"),
    (("--speedup", "max"), "needs a number"),
])
def test_an_ardupilot_run_that_cannot_be_made_says_why_in_one_line(tmp_path, args, said):
    env = {**os.environ, ARDUPILOT_ENV: "/nonexistent"}
    out = subprocess.run(coopnav_argv("run", "--autopilot", "ardupilot", "--out", str(tmp_path),
                                      *args), capture_output=True, text=True, timeout=60,
                         env=env)
    assert out.returncode == 2 and said in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and not any(tmp_path.iterdir())
