"""A vehicle made ready before the mission: what it lacks, its parameters set and read back on
coopnav's own SITL, a refused arming asked again, its positions moved from its own origin, and a
link tried again until it opens."""

from __future__ import annotations

import logging
import socket
import threading
from dataclasses import replace

import pytest

from vehicles.frames import enu_to_geodetic
from vehicles.mavlink import mavlink
from gcs.station.core import Phase, Station
from gcs.station.exchanges import CommandRefused, Exchange
from gcs.station.mavclient import VehicleClient
from gcs.station.node import GcsOptions, open_link
from gcs.station.readiness import EKF_NEEDED, not_ready
from gcs.station.start import MissionError, MissionStart
from gcs.station.telemetry import VehicleState, VehicleTelemetry
from gcs.station.vehicleparams import AutopilotKind, param_settings
from gcs.planner.kinds import PlannerKind
from sitl.sim.harness import Harness, default_sysids
from sitl.vehicle.autopilot import AutopilotConfig

READY = VehicleState(sysid=1, gps_fix_type=mavlink.GPS_FIX_TYPE_3D_FIX, ekf_flags=EKF_NEEDED,
                     home=(35.0, -106.0, 1600.0), origin=(35.0, -106.0, 1600.0), prearm_ok=True)


def test_a_vehicle_is_ready_only_with_a_fix_its_ekf_home_origin_and_prearm_checks():
    assert not_ready(READY) == ()
    assert not_ready(replace(READY, gps_fix_type=1)) == ("GPS 3D fix",)
    assert not_ready(replace(READY, ekf_flags=EKF_NEEDED | mavlink.EKF_CONST_POS_MODE)) == \
        ("EKF position",)
    assert not_ready(replace(READY, ekf_flags=mavlink.EKF_ATTITUDE)) == ("EKF position",)
    assert not_ready(replace(READY, home=None, origin=None)) == ("home", "EKF origin")
    assert not_ready(replace(READY, prearm_ok=False)) == ("pre-arm checks",)
    assert not_ready(VehicleState(sysid=1)) == ("GPS 3D fix", "EKF position", "home",
                                                 "EKF origin")


def _run_station(scenario, configs=None, until=lambda s: False, limit_s=60.0):
    harness = Harness(scenario, configs=configs)
    station = Station(scenario, PlannerKind.ORACLE,
                      {n: harness.link(n) for n in scenario.vehicles})
    _step(harness, station, limit_s, until)
    return harness, station


def _step(harness, station, until_s, until=lambda s: False, each=None):
    """Step the harness and, every 0.1 s, the station, until ``until_s`` or ``until``."""
    while harness.t_s < until_s and not until(station):
        harness.step()
        if harness.steps % 5 == 0:
            station.step(harness.t_s, {n: harness.link(n).take() for n in station.clients})
        if each is not None:
            each()


def test_coopnavs_sitl_gets_the_table_of_each_autopilot_written_and_read_back(paper):
    harness, station = _run_station(paper, until=lambda s: s.phase is Phase.RUNNING)
    assert station.phase is Phase.RUNNING
    events = [e for e in station.manager.record.events if e.kind == "param"]
    ugv_table = param_settings(AutopilotKind.ARDUROVER, paper.vehicles["ugv"], paper)
    uav_table = param_settings(AutopilotKind.ARDUCOPTER, paper.vehicles["uav"], paper)
    assert {e.data["param"] for e in events} == {s.name for s in ugv_table + uav_table}
    assert all(e.data["ok"] for e in events)
    for name, table in (("ugv", ugv_table), ("uav", uav_table)):
        params = harness.vehicles[name].autopilot.params
        for setting in table:
            assert params[setting.name] == pytest.approx(setting.value)
    pivot = next(e for e in events if e.data["param"] == "WP_PIVOT_ANGLE")
    assert pivot.data["before"] == 40.0 and pivot.data["after"] == 30.0
    assert [e.kind for e in station.manager.record.events].count("ready") == 2


def test_the_rover_flies_at_the_speed_its_parameter_says(paper):
    """WP_SPEED has the effect on coopnav's SITL that it has on ArduPilot's Rover."""
    harness, station = _run_station(paper, until=lambda s: s.phase is Phase.RUNNING)
    rover = harness.vehicles["ugv"]
    rover.autopilot.params.values["WP_SPEED"] = 0.1
    speeds = []
    _step(harness, station, harness.t_s + 40.0, each=lambda: speeds.append(rover.state.speed_mps))
    assert 0.05 < max(speeds) <= 0.1 + 1e-9


def test_positions_and_guided_targets_land_right_wherever_the_vehicles_origin_is(paper):
    """coopnav's SITL with its origin at its start, as ArduPilot's: the ground station reads
    GPS_GLOBAL_ORIGIN and moves every local position to the arena's frame."""
    sysids = default_sysids(paper)
    configs = {n: AutopilotConfig(sysid=sysids[n], origin_at_start=True) for n in sysids}
    harness, station = _run_station(paper, configs, lambda s: s.phase is Phase.RUNNING)
    for name, vehicle in harness.vehicles.items():
        client = station.clients[name]
        x, y, _ = vehicle.nav().pos_enu_m
        assert client.state.origin_enu_m[:2] == pytest.approx(paper.vehicles[name].start_m,
                                                              abs=0.01)
        assert client.pos_enu_m[:2] == pytest.approx((x, y), abs=0.02)
        assert client.state.pos_ned_m[:2] == pytest.approx((y - vehicle.autopilot.home_enu_m[1],
                                                            x - vehicle.autopilot.home_enu_m[0]),
                                                           abs=0.02)


def test_a_guided_target_in_the_arena_goes_to_the_vehicles_local_frame(paper):
    sysids = default_sysids(paper)
    harness = Harness(paper, configs={"uav": AutopilotConfig(sysid=sysids["uav"],
                                                             origin_at_start=True)})
    uav = VehicleClient(harness.link("uav"), arena_origin=paper.world.origin)
    uav.wait_heartbeat()
    uav.request_message("GPS_GLOBAL_ORIGIN")
    assert uav.state.origin_enu_m[:2] == pytest.approx((0.5, 0.5), abs=0.01)
    uav.take_off_to(2.0)
    uav.set_position_target_enu(3.0, 2.0, 2.0)
    uav.wait_until(lambda s: abs(s.pos_enu_m[0] - 3.0) < 0.05 and
                   abs(s.pos_enu_m[1] - 2.0) < 0.05, 30.0, "the target")
    x, y, _ = harness.vehicles["uav"].nav().pos_enu_m
    assert (x, y) == pytest.approx((3.0, 2.0), abs=0.06)


def test_telemetry_moves_local_positions_by_the_vehicles_origin(paper):
    origin = paper.world.origin
    telemetry = VehicleTelemetry(1, mavlink.MAV_COMP_ID_AUTOPILOT1, origin)
    lat, lon, alt = enu_to_geodetic(origin, 2.0, 3.0, 0.0)
    msg = mavlink.MAVLink_gps_global_origin_message(int(round(lat * 1e7)),
                                                    int(round(lon * 1e7)), int(alt * 1000), 0)
    msg._header = mavlink.MAVLink_header(msg.id, srcSystem=1, srcComponent=1)
    telemetry.take(msg, "GPS_GLOBAL_ORIGIN", 0.0)
    local = mavlink.MAVLink_local_position_ned_message(0, 1.0, 0.5, 0.0, 0, 0, 0)
    telemetry.take(local, "LOCAL_POSITION_NED", 0.0)
    assert telemetry.pos_enu_m[:2] == pytest.approx((2.5, 4.0), abs=1e-2)
    assert telemetry.state.pos_enu_m[:2] == pytest.approx((2.5, 4.0), abs=1e-2)


class _Refusing:
    """A client whose arming is refused ``refusals`` times, then accepted."""

    sysid = 2

    def __init__(self, refusals: int) -> None:
        self.refusals = refusals
        self.state = VehicleState(sysid=2, mav_type=mavlink.MAV_TYPE_GROUND_ROVER)
        self.arms = 0

    def last_warning(self) -> str:
        return "Arm: Need Alt Estimate"

    def begin_mode(self, name):
        exchange = Exchange()
        exchange.succeed(0.0)
        return exchange

    def begin_arm(self):
        self.arms += 1
        exchange = Exchange()
        if self.arms <= self.refusals:
            exchange.fail(0.0, CommandRefused(mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                                              mavlink.MAV_RESULT_FAILED, self.last_warning()))
        else:
            exchange.succeed(0.0)
        return exchange


def test_a_refused_arming_is_asked_again_until_the_ready_timeout():
    client = _Refusing(3)
    start = MissionStart(client, None, 2.0, retry_until_s=60.0)
    start.begin()
    t, done = 0.0, False
    while not done and t < 30.0:
        done = start.finished(t)
        t += 0.2
    assert done and client.arms == 4 and len(start.refusals) == 3

    never = _Refusing(10 ** 6)
    start = MissionStart(never, None, 2.0, retry_until_s=5.0)
    start.begin()
    with pytest.raises(MissionError, match="Need Alt Estimate"):
        t = 0.0
        while t < 30.0:
            start.finished(t)
            t += 0.2


def test_a_link_that_refuses_at_first_is_tried_again_until_it_opens():
    """A vehicle still booting refuses its TCP connection: the vehicle starts listening only
    once the ground station has said it tries again (pymavlink alone had given up by then)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    retrying = threading.Event()

    class Said(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if "trying again" in record.getMessage():
                retrying.set()

    said, logger = Said(), logging.getLogger("gcs.station.link")
    level = logger.level
    logger.setLevel(logging.INFO)
    logger.addHandler(said)
    server = socket.socket()
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    accepted = threading.Event()

    def vehicle() -> None:  # listens once the ground station retries, then takes it in
        if not retrying.wait(60.0):
            return
        server.bind(("127.0.0.1", port))
        server.listen(1)
        conn, _ = server.accept()
        accepted.set()
        conn.close()

    thread = threading.Thread(target=vehicle, daemon=True)
    thread.start()
    opts = GcsOptions("paper", {"ugv": f"tcp:127.0.0.1:{port}"}, connect_timeout_s=60.0)
    try:
        link = open_link("ugv", f"tcp:127.0.0.1:{port}", opts)
        link.close()
        assert retrying.is_set()
        assert accepted.wait(30.0)
    finally:
        logger.removeHandler(said)
        logger.setLevel(level)
        retrying.set()
        thread.join(30.0)
        server.close()


def test_the_planner_keeps_the_tracking_margin_of_a_vehicle_that_strays(paper):
    """--tracking-margin: the rover planned for as a wider disk, its path that much farther
    from every true obstacle (here the oracle's, which keeps 0.05 m beyond the disk)."""
    from shapely.geometry import LineString

    from gcs.station.core import build_planner

    def clearance(margin_m: float) -> float:
        setup, oracle = build_planner(PlannerKind.ORACLE, paper, "ugv", margin_m)
        assert setup.radius_m == pytest.approx(paper.vehicles["ugv"].radius_m + margin_m)
        path = LineString([tuple(p) for p in oracle.path_m])
        return min(path.distance(ob.polygon()) for ob in paper.obstacles)

    assert clearance(0.0) < 0.15 + 0.05 + 0.02
    assert clearance(0.2) >= 0.15 + 0.2 + 0.05 - 0.01
