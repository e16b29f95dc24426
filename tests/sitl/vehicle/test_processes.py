"""The SITL vehicles as real processes on loopback UDP, driven by the ground-station client."""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import time

import pytest

from vehicles.clock import SimClock
from vehicles.frames import geodetic_to_enu, ned_to_enu
from vehicles.mavlink import mavlink, mavutil
from vehicles.scenario import VehicleKind
from gcs.station.link import EndpointLink
from gcs.station.mavclient import ClientGroup, VehicleClient
from gcs.station.exchanges import MissionRefused, VehicleTimeout
from gcs.station.missionitems import waypoints_from_enu
from sitl.run.demo import start_missions
from sitl.run.launcher import coopnav_argv, free_port, sitl_argv

pytestmark = pytest.mark.integration

WAYPOINTS = ((1.0, 2.0), (2.2, 4.5), (3.8, 2.4), (1.5, 2.0))
SPEEDUP = 10.0
#: simulated seconds a vehicle may take to start and send its first heartbeat: a minute of wall
#: time at SPEEDUP (its clock runs from the epoch while the process starts)
STARTUP_S = 60.0 * SPEEDUP


@pytest.fixture
def start_vehicle(processes):
    links = []

    def start(kind: VehicleKind, sysid: int, speedup: float = SPEEDUP, extra=(),
              link_key: bytes | None = None, group: ClientGroup | None = None):
        port = free_port()
        clock = SimClock(speedup, time.time())
        link = EndpointLink(f"udpin:127.0.0.1:{port}", clock, signing_key=link_key)
        links.append(link)
        proc = processes.start(f"{kind.value}{sysid}", sitl_argv(
            kind, "paper", sysid, f"udpout:127.0.0.1:{port}", speedup, clock.epoch_wall_s,
            extra=tuple(extra)))
        return proc, link, VehicleClient(link, sysid=sysid, group=group)

    yield start
    for link in links:
        link.close()


def test_both_processes_fly_their_missions_and_report_positions(paper, start_vehicle):
    group = ClientGroup()
    _, _, uav = start_vehicle(VehicleKind.QUADROTOR, 1, group=group)
    _, _, ugv = start_vehicle(VehicleKind.ROVER, 2, group=group)
    origin = paper.world.origin
    pairs = {1: {}, 2: {}}

    def collector(sysid):
        def collect(m):
            if m.get_type() in ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"):
                pairs[sysid].setdefault(m.time_boot_ms, {})[m.get_type()] = m
        return collect

    for c in (uav, ugv):
        c.wait_heartbeat(STARTUP_S)
        c.add_listener(collector(c.sysid))
        o = c.request_message("GPS_GLOBAL_ORIGIN")
        assert (o.latitude * 1e-7, o.longitude * 1e-7, o.altitude * 1e-3) == pytest.approx(
            (origin.lat_deg, origin.lon_deg, origin.alt_m), abs=1e-7)
    start_missions(paper.world.origin, uav, ugv, WAYPOINTS, 2.0)
    group.wait_until(lambda: set(uav.state.reached) >= {1, 2, 3, 4}
                     and set(ugv.state.reached) >= {1, 2, 3, 4}, 200.0, "both missions")
    assert uav.state.reached[:4] == (1, 2, 3, 4) and ugv.state.reached[:4] == (1, 2, 3, 4)
    for sysid, start in ((1, paper.vehicles["uav"].start_m), (2, paper.vehicles["ugv"].start_m)):
        both = [p for _, p in sorted(pairs[sysid].items()) if len(p) == 2]
        assert len(both) > 20
        for p in both:
            g, l = p["GLOBAL_POSITION_INT"], p["LOCAL_POSITION_NED"]
            geo = geodetic_to_enu(origin, g.lat * 1e-7, g.lon * 1e-7, g.alt * 1e-3)
            assert geo == pytest.approx(ned_to_enu(l.x, l.y, l.z), abs=0.05)
        first = both[0]["GLOBAL_POSITION_INT"]
        assert geodetic_to_enu(origin, first.lat * 1e-7, first.lon * 1e-7)[:2] == \
            pytest.approx(start, abs=0.05)
        last = both[-1]["LOCAL_POSITION_NED"]
        assert math.dist(ned_to_enu(last.x, last.y, last.z)[:2], WAYPOINTS[-1]) < 0.2


@pytest.mark.parametrize("vehicle_end,gcs_end,kind", [
    ("tcpin:127.0.0.1:{port}", "tcp:127.0.0.1:{port}", socket.SOCK_STREAM),
    ("udpin:127.0.0.1:{port}", "udpout:127.0.0.1:{port}", socket.SOCK_DGRAM)])
def test_other_connection_strings(processes, vehicle_end, gcs_end, kind):
    port = free_port(kind)
    clock = SimClock(SPEEDUP, time.time())
    processes.start("rover", sitl_argv(VehicleKind.ROVER, "paper", 2, vehicle_end.format(port=port),
                                       SPEEDUP, clock.epoch_wall_s))
    deadline = time.monotonic() + 120
    while True:  # a tcp client needs the vehicle's listening socket first
        try:
            link = EndpointLink(gcs_end.format(port=port), clock)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)
    with link:
        client = VehicleClient(link, sysid=2)
        client.wait_heartbeat(STARTUP_S)
        client.arm()
        assert client.state.armed and client.state.mode == "MANUAL"


def test_refusals_over_the_wire(paper, start_vehicle):
    proc, _, ugv = start_vehicle(VehicleKind.ROVER, 2)
    ugv.wait_heartbeat(STARTUP_S)
    ugv.upload_mission(waypoints_from_enu(paper.world.origin, WAYPOINTS, 0.0))
    kept = [(i.x, i.y) for i in ugv.download_mission()]
    with pytest.raises(MissionRefused) as info:
        ugv.upload_mission(waypoints_from_enu(paper.world.origin, [(2, 2), (5.0, -1.0)], 0.0))
    assert info.value.result == mavlink.MAV_MISSION_INVALID_PARAM5_X
    assert [(i.x, i.y) for i in ugv.download_mission()] == kept
    assert ugv.command(mavlink.MAV_CMD_DO_PARACHUTE, 1) == mavlink.MAV_RESULT_UNSUPPORTED
    assert ugv.command(mavlink.MAV_CMD_DO_SET_SERVO, 1, 1500) == mavlink.MAV_RESULT_UNSUPPORTED
    assert proc.alive()


def test_gcs_failsafe_in_processes(paper, start_vehicle):
    group = ClientGroup()
    _, _, uav = start_vehicle(VehicleKind.QUADROTOR, 1, speedup=5.0, group=group,
                              extra=("--gcs-timeout", "3"))
    _, _, ugv = start_vehicle(VehicleKind.ROVER, 2, speedup=5.0, group=group,
                              extra=("--gcs-timeout", "3"))
    for c in (uav, ugv):
        c.wait_heartbeat(STARTUP_S)
    start_missions(paper.world.origin, uav, ugv, WAYPOINTS, 2.0)
    for c in (uav, ugv):
        c.send_heartbeats = False
    # each process on its own notices the silence (how soon, to the simulated second, is
    # tests/sitl/vehicle/test_autopilot.py's, on the deterministic harness)
    group.wait_until(lambda: uav.state.mode == "LOITER" and ugv.state.mode == "HOLD",
                     STARTUP_S, "failsafe modes")
    assert uav.state.armed and ugv.state.armed


def test_pymavlink_mode_mapping_and_flightmode(start_vehicle):
    for kind, sysid, modes in ((VehicleKind.QUADROTOR, 1, {"STABILIZE": 0, "AUTO": 3,
                                                             "GUIDED": 4, "LOITER": 5, "RTL": 6,
                                                             "LAND": 9}),
                               (VehicleKind.ROVER, 2, {"MANUAL": 0, "HOLD": 4, "AUTO": 10,
                                                       "RTL": 11, "GUIDED": 15})):
        proc, link, client = start_vehicle(kind, sysid)
        link.close()  # a stock pymavlink connection takes the port instead
        port = int(link.endpoint.connection.rsplit(":", 1)[1])
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                          dialect="ardupilotmega")
        try:
            hb = conn.wait_heartbeat(timeout=60)
            assert hb is not None and hb.get_srcSystem() == sysid
            mapping = conn.mode_mapping()
            for name, number in modes.items():
                assert mapping[name] == number
            assert conn.flightmode == next(iter(modes))
            conn.set_mode("GUIDED")
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and conn.flightmode != "GUIDED":
                conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            assert conn.flightmode == "GUIDED"
        finally:
            conn.close()
            proc.stop()


def test_garbage_datagrams_are_counted_and_ignored(start_vehicle):
    proc, link, ugv = start_vehicle(VehicleKind.ROVER, 2)
    ugv.wait_heartbeat(STARTUP_S)
    vehicle_addr = next(iter(link.endpoint.conn.clients))
    junk = [b"\x00" * 20, os.urandom(64), b"GET / HTTP/1.1\r\n\r\n",
            bytes([0xFD, 9, 0, 0, 0, 255, 190, 0, 0, 0]) + os.urandom(11)]
    peer = link.endpoint.conn.port  # from the ground station's own port: its peer's junk
    for data in junk:
        peer.sendto(data, vehicle_addr)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger:  # anyone else's
        for data in junk:
            stranger.sendto(data, vehicle_addr)
    ugv.set_message_interval("SYS_STATUS", 0.2)
    ugv.wait_until(lambda st: st.errors_comm >= len(junk), STARTUP_S, "errors_comm count")
    assert ugv.command(mavlink.MAV_CMD_DO_PARACHUTE) == mavlink.MAV_RESULT_UNSUPPORTED
    ugv.arm()
    assert proc.alive()
    assert proc.stop() == 0
    text = proc.log_path.read_text()
    assert f"ugv dropped {len(junk)} datagrams of senders other than its peer" in text, text


def test_a_truncated_frame_does_not_swallow_the_next_datagram(start_vehicle):
    proc, link, ugv = start_vehicle(VehicleKind.ROVER, 2)
    ugv.wait_heartbeat(STARTUP_S)
    vehicle_addr = next(iter(link.endpoint.conn.clients))
    # junk from its peer's port that ends with the start of a MAVLink 2 frame header (a 9-byte
    # payload to come)
    ugv.set_message_interval("SYS_STATUS", 0.2)
    link.endpoint.conn.port.sendto(b"\x00" * 8 + bytes([0xFD, 9, 0, 0]), vehicle_addr)
    # it arrived, alone, and was counted (the truncated frame dropped at its datagram's end)
    # before the command's datagram is sent
    ugv.wait_until(lambda st: st.errors_comm >= 1, STARTUP_S, "errors_comm count")
    # no retry: the first COMMAND_LONG itself must get through (as long as a busy machine takes)
    assert ugv.command(mavlink.MAV_CMD_DO_PARACHUTE, timeout_s=STARTUP_S,
                       retries=0) == mavlink.MAV_RESULT_UNSUPPORTED
    assert proc.alive()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signals_end_the_process_cleanly(start_vehicle, sig):
    proc, _, client = start_vehicle(VehicleKind.ROVER, 2)
    client.wait_heartbeat(STARTUP_S)
    os.kill(proc.pid, sig)
    assert proc.popen.wait(10) == 0
    log = proc.log_path.read_text()
    assert "Traceback" not in log


def test_signing_refuses_unsigned_commands(start_vehicle):
    key = bytes(range(32))
    _, _, signed = start_vehicle(VehicleKind.ROVER, 2, link_key=key,
                                 extra=("--signing-key", key.hex()))
    signed.wait_heartbeat(STARTUP_S)
    assert signed.command(mavlink.MAV_CMD_DO_PARACHUTE) == mavlink.MAV_RESULT_UNSUPPORTED
    signed.arm()
    proc, _, unsigned = start_vehicle(VehicleKind.ROVER, 3, extra=("--signing-key", key.hex()))
    unsigned.wait_heartbeat(STARTUP_S)  # signing authenticates, it does not hide telemetry
    with pytest.raises(VehicleTimeout):
        unsigned.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, retries=1)
    unsigned.wait_until(lambda st: st.errors_comm >= 2, STARTUP_S, "rejected commands counted")
    assert not unsigned.state.armed
    proc.stop()
    proc, _, wrong = start_vehicle(VehicleKind.ROVER, 4, link_key=bytes(32),
                                   extra=("--signing-key", key.hex()))
    deadline = wrong.now() + 60.0  # the vehicle is up once its signed messages are refused here
    while wrong.link.endpoint.signature_rejects == 0 and wrong.now() < deadline:
        wrong.poll(0.5)
    assert wrong.link.endpoint.signature_rejects > 0
    with pytest.raises(VehicleTimeout):
        wrong.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, retries=2)
    assert proc.stop() == 0
    assert "Invalid signature" in proc.log_path.read_text()


def test_bad_scenario_is_refused_in_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n')
    result = subprocess.run(coopnav_argv("sitl", "rover", "--scenario", str(bad), "--sysid", "2",
                                         "--mavlink", f"udpout:127.0.0.1:{free_port()}"),
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert lines == [f"coopnav: error: {bad}: description: a value (missing)"]


def test_bad_arguments_are_refused_in_one_line():
    result = subprocess.run(coopnav_argv("sitl", "rover", "--scenario", "paper", "--sysid", "0",
                                         "--mavlink", "udpout:127.0.0.1:1"),
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert "--sysid: expected an integer 1..254, got '0'" in result.stderr


def test_a_vehicle_late_to_its_epoch_catches_up_before_it_hears_the_ground_station(processes):
    """A vehicle whose process starts well after the run's epoch takes the GCS heartbeats that
    reached it during its start-up at the present, not at t = 0 (which its failsafe would then
    find 5 simulated seconds old)."""
    port = free_port()
    epoch = time.time() - 4.8 / SPEEDUP  # the world is 4.8 s old when the process starts
    clock = SimClock(SPEEDUP, epoch)
    with EndpointLink(f"udpout:127.0.0.1:{port}", clock) as link:
        # a heartbeat every 10 ms of wall time, so that some reach the vehicle's socket while
        # it is still starting (those before it listens are lost, as on UDP)
        client = VehicleClient(link, sysid=2, heartbeat_period_s=0.1)
        rover = processes.start("rover", sitl_argv(VehicleKind.ROVER, "paper", 2,
                                                   f"udpin:127.0.0.1:{port}", SPEEDUP, epoch))
        client.wait_heartbeat(60.0)  # heartbeats go on every simulated second meanwhile
        client.poll(2.0)  # 2 simulated seconds with the ground station there
        assert "GCS Failsafe" not in rover.log_path.read_text()
        assert client.state.mode == "MANUAL"
