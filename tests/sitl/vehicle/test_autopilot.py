"""The autopilot emulator, flown through the ground-station client in the deterministic harness
(real MAVLink encoding, simulated clock, no sockets)."""

from __future__ import annotations

import math

import pytest

from vehicles.frames import geodetic_to_enu, ned_to_enu
from vehicles.mavlink import CopterMode, mavlink
from gcs.station.mavclient import ClientGroup
from gcs.station.exchanges import CommandRefused, MissionRefused, VehicleError
from gcs.station.missionitems import waypoints_from_enu
from sitl.run.demo import start_missions
from sitl.sim.harness import Harness
from sitl.vehicle.autopilot import Autopilot, FlightState, FlightView

WAYPOINTS = ((1.0, 2.0), (2.2, 4.5), (3.8, 2.4), (1.5, 2.0))


@pytest.fixture
def harness(paper):
    return Harness(paper)


@pytest.fixture
def clients(harness):
    return ClientGroup.connect({name: harness.link(name) for name in ("uav", "ugv")}, 5.0)[1]


def fly_mission(paper, uav, ugv):
    start_missions(paper.world.origin, uav, ugv, WAYPOINTS, 2.0)
    uav.group.wait_until(lambda: set(uav.state.reached) >= {1, 2, 3, 4}
                         and set(ugv.state.reached) >= {1, 2, 3, 4}, 200.0, "mission")


def test_both_vehicles_fly_the_mission(paper, harness, clients):
    uav, ugv = clients["uav"], clients["ugv"]
    assert uav.state.mode == "STABILIZE" and ugv.state.mode == "MANUAL"
    seqs = []
    ugv.add_listener(lambda m: m.get_type() == "MISSION_CURRENT" and seqs.append(m.seq))
    fly_mission(paper, uav, ugv)
    assert uav.state.reached == (1, 2, 3, 4) and ugv.state.reached == (1, 2, 3, 4)
    assert sorted(set(seqs) - {0}) == [1, 2, 3, 4]  # 0 before any mission
    ugv.poll(1.0)
    assert ugv.state.mission_state == mavlink.MISSION_STATE_COMPLETE
    assert any("Mission complete" in t for _, t in ugv.state.statustexts)
    end = ugv.state.pos_enu_m
    assert math.dist(end[:2], WAYPOINTS[-1]) < 0.15
    assert harness.vehicles["ugv"].collisions == []


def test_downloaded_mission_matches_upload(paper, clients):
    ugv = clients["ugv"]
    ugv.upload_mission(waypoints_from_enu(paper.world.origin, WAYPOINTS, 0.0))
    items = ugv.download_mission()
    assert [i.seq for i in items] == [0, 1, 2, 3, 4]
    for it, (x, y) in zip(items[1:], WAYPOINTS):
        e, n, _ = geodetic_to_enu(paper.world.origin, it.x * 1e-7, it.y * 1e-7)
        assert (e, n) == pytest.approx((x, y), abs=0.02)
        assert it.command == mavlink.MAV_CMD_NAV_WAYPOINT
    e, n, _ = geodetic_to_enu(paper.world.origin, items[0].x * 1e-7, items[0].y * 1e-7)
    assert (e, n) == pytest.approx(paper.vehicles["ugv"].start_m, abs=0.02)


def test_out_of_arena_mission_is_refused_and_previous_kept(paper, clients):
    ugv = clients["ugv"]
    ugv.upload_mission(waypoints_from_enu(paper.world.origin, WAYPOINTS, 0.0))
    before = [(i.x, i.y) for i in ugv.download_mission()]
    with pytest.raises(MissionRefused) as info:
        ugv.upload_mission(waypoints_from_enu(paper.world.origin, [(1, 1), (11.0, 5.0)], 0.0))
    assert info.value.result == mavlink.MAV_MISSION_INVALID_PARAM6_Y
    assert "outside arena" in str(info.value)
    assert [(i.x, i.y) for i in ugv.download_mission()] == before


def test_global_and_local_positions_agree(paper, harness, clients):
    uav = clients["uav"]
    uav.take_off_to(2.0)
    uav.set_mode("GUIDED")
    pairs = {}

    def collect(m):
        if m.get_type() in ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"):
            pairs.setdefault(m.time_boot_ms, {})[m.get_type()] = m

    uav.add_listener(collect)
    uav.poll(3.0)
    both = [p for p in pairs.values() if len(p) == 2]
    assert len(both) >= 5
    for p in both:
        g, l = p["GLOBAL_POSITION_INT"], p["LOCAL_POSITION_NED"]
        e, n, u = geodetic_to_enu(paper.world.origin, g.lat * 1e-7, g.lon * 1e-7, g.alt * 1e-3)
        assert (e, n, u) == pytest.approx(ned_to_enu(l.x, l.y, l.z), abs=0.05)
        assert g.relative_alt * 1e-3 == pytest.approx(-l.z, abs=0.005)


def test_unsupported_command_gets_unsupported(clients):
    uav = clients["uav"]
    assert uav.command(mavlink.MAV_CMD_DO_PARACHUTE, 2) == mavlink.MAV_RESULT_UNSUPPORTED
    assert clients["ugv"].command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2) == \
        mavlink.MAV_RESULT_UNSUPPORTED


def test_copter_arming_rules(paper, clients):
    uav = clients["uav"]
    uav.upload_mission(waypoints_from_enu(paper.world.origin, WAYPOINTS, 2.0))
    uav.set_mode("AUTO")  # allowed while disarmed
    with pytest.raises(CommandRefused, match="Mode not armable"):
        uav.arm()
    uav.set_mode("GUIDED")
    uav.arm()
    with pytest.raises(CommandRefused, match="Missing Takeoff Cmd"):
        uav.set_mode("AUTO")


def test_copter_disarms_after_idle_on_ground(clients):
    uav = clients["uav"]
    uav.set_mode("GUIDED")
    uav.arm()
    armed_at = uav.now()
    uav.poll(armed_at + 8.0 - uav.now())  # the armed heartbeat comes up to 1 s after arming
    assert uav.state.armed
    uav.wait_until(lambda s: not s.armed, 3.0, "auto disarm")
    assert any("Auto disarmed" in t for _, t in uav.state.statustexts)


@pytest.mark.parametrize("name,expected", [("ugv", "HOLD"), ("uav", "LOITER")])
def test_gcs_failsafe_and_resume(paper, harness, clients, name, expected):
    c = clients[name]
    other = clients["uav" if name == "ugv" else "ugv"]
    c.upload_mission(waypoints_from_enu(paper.world.origin, WAYPOINTS, 2.0 if name == "uav" else 0))
    if name == "uav":
        c.take_off_to(2.0)
    else:
        c.arm()
    c.set_mode("AUTO")
    c.poll(2.0)
    c.send_heartbeats = False
    silent_from = harness.t_s
    c.wait_until(lambda s: s.mode == expected, 6.0, f"{expected} failsafe")
    silence = harness.t_s - silent_from
    assert 5.0 - 1.0 < silence <= 5.0 + 1.0  # last heartbeat sent up to 1 s before going silent
    assert any("GCS Failsafe" in t for _, t in c.state.statustexts)
    assert other.state.mode in ("MANUAL", "STABILIZE")  # the other vehicle still hears the GCS
    c.send_heartbeats = True
    c.wait_until(lambda s: any("Failsafe Cleared" in t for _, t in s.statustexts), 3.0, "clear")
    c.set_mode("AUTO")
    c.wait_reached([1, 2, 3, 4], 200.0)


def test_velocity_target_expires_after_3s(harness, clients):
    uav = clients["uav"]
    uav.take_off_to(2.0)
    link = harness.link("uav")
    mask = 0b110111000111  # velocity only
    link.send(mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, mask, 0, 0, 0, 0.3, 0.0, 0.0, 0, 0, 0, 0, 0))
    t0 = harness.t_s
    uav.wait_until(lambda s: s.vel_ned_mps[0] > 0.25, 2.0, "velocity")
    uav.poll(t0 + 2.5 - harness.t_s)
    assert uav.state.vel_ned_mps[0] > 0.25  # still moving before 3 s
    uav.poll(t0 + 4.5 - harness.t_s)
    assert abs(uav.state.vel_ned_mps[0]) < 0.05  # stopped after the target expired


def test_guided_position_targets(paper, harness, clients):
    uav, ugv = clients["uav"], clients["ugv"]
    uav.take_off_to(2.0)
    harness.link("uav").send(mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b110111111000, 3.0, 2.0, -2.0, 0, 0, 0, 0, 0, 0, 0, 0))
    uav.wait_until(lambda s: math.dist(s.pos_enu_m, (2.0, 3.0, 2.0)) < 0.05, 20.0, "target")
    ugv.set_mode("GUIDED")
    ugv.arm()
    from vehicles.frames import enu_to_geodetic
    lat, lon, _ = enu_to_geodetic(paper.world.origin, 1.5, 2.5)
    harness.link("ugv").send(mavlink.MAVLink_set_position_target_global_int_message(
        0, 2, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111111000, int(lat * 1e7),
        int(lon * 1e7), 0, 0, 0, 0, 0, 0, 0, 0, 0))
    ugv.wait_until(lambda s: math.dist(s.pos_enu_m[:2], (1.5, 2.5)) < 0.06, 30.0, "target")


def test_rtl_lands_and_disarms(paper, clients):
    uav = clients["uav"]
    uav.take_off_to(2.0)
    uav.set_mode("GUIDED")
    uav.command_ok(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    uav.wait_until(lambda s: not s.armed, 30.0, "landing")
    assert uav.state.relative_alt_m == pytest.approx(0.0, abs=0.01)
    assert math.dist(uav.state.pos_enu_m[:2], paper.vehicles["uav"].start_m) < 0.1


def test_message_intervals_and_requests(paper, harness, clients):
    ugv = clients["ugv"]
    counts = {"GLOBAL_POSITION_INT": 0, "ATTITUDE": 0}

    def count(m):
        if m.get_type() in counts:
            counts[m.get_type()] += 1

    ugv.add_listener(count)
    ugv.set_message_interval("GLOBAL_POSITION_INT", 0.1)
    ugv.set_message_interval("ATTITUDE", 0)
    ugv.poll(0.5)
    counts.update({k: 0 for k in counts})
    ugv.poll(4.0)
    assert 39 <= counts["GLOBAL_POSITION_INT"] <= 41 and counts["ATTITUDE"] == 0
    harness.link("ugv").send(mavlink.MAVLink_request_data_stream_message(
        2, 1, mavlink.MAV_DATA_STREAM_EXTRA1, 2, 1))
    ugv.poll(0.5)
    counts.update({k: 0 for k in counts})
    ugv.poll(4.0)
    assert 7 <= counts["ATTITUDE"] <= 9
    home = ugv.request_message("HOME_POSITION")
    e, n, _ = geodetic_to_enu(paper.world.origin, home.latitude * 1e-7, home.longitude * 1e-7)
    assert (e, n) == pytest.approx(paper.vehicles["ugv"].start_m, abs=0.02)
    assert ugv.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1e5) == \
        mavlink.MAV_RESULT_UNSUPPORTED


def test_collision_stops_rover_and_is_reported(paper, harness, clients):
    ugv = clients["ugv"]
    ugv.set_mode("GUIDED")
    ugv.arm()
    # straight through rectangle 0 (centre (2.6, 1.2), 1.0 x 0.6)
    harness.link("ugv").send(mavlink.MAVLink_set_position_target_local_ned_message(
        0, 2, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b110111111000, 1.2, 3.5, 0, 0, 0, 0, 0, 0, 0, 0, 0))
    ugv.wait_until(lambda s: any("Collision" in t for _, t in s.statustexts), 60.0, "collision")
    sev, text = next((s, t) for s, t in ugv.state.statustexts if "Collision" in t)
    assert sev == mavlink.MAV_SEVERITY_CRITICAL and "obstacle 0" in text
    ugv.poll(3.0)
    v = harness.vehicles["ugv"]
    assert len(v.collisions) == 1 and v.autopilot.counters.collisions == 1
    assert v.state.speed_mps == 0.0 and ugv.state.mode == "HOLD"
    assert v.obstacles.distances_m(v.state.x_m, v.state.y_m)[0] > 0.0


def test_garbage_is_counted_and_ignored(harness, clients):
    ugv = clients["ugv"]
    link = harness.link("ugv")
    for junk in (b"\x00" * 10, b"hello world", b"\xfd\x09\x00\x00\x00\x01\x01" + b"\x00" * 12):
        link.send_raw(junk)
    assert ugv.command(mavlink.MAV_CMD_DO_PARACHUTE) == mavlink.MAV_RESULT_UNSUPPORTED
    ugv.set_message_interval("SYS_STATUS", 0.2)
    ugv.wait_until(lambda s: s.errors_comm >= 3, 2.0, "SYS_STATUS errors")
    assert harness.links["ugv"].vehicle_codec.bad_data >= 3


def _scripted_run(paper):
    h = Harness(paper)
    _, c = ClientGroup.connect({n: h.link(n) for n in ("uav", "ugv")}, 5.0)
    fly_mission(paper, c["uav"], c["ugv"])
    return h.t_s, {n: v.state for n, v in h.vehicles.items()}


def test_harness_is_deterministic(paper):
    assert _scripted_run(paper) == _scripted_run(paper)


def test_parameters_list_read_and_set(harness, clients):
    uav, ugv = clients["uav"], clients["ugv"]
    values = []
    ugv.add_listener(lambda m: m.get_type() == "PARAM_VALUE" and values.append(m))
    harness.link("ugv").send(mavlink.MAVLink_param_request_list_message(2, 1))
    ugv.poll(0.5)
    assert {v.param_id for v in values} == {"SYSID_THISMAV", "FS_GCS_TIMEOUT", "WP_RADIUS",
                                            "WP_SPEED", "CRUISE_SPEED", "WP_PIVOT_ANGLE",
                                            "WP_PIVOT_RATE", "PSC_POS_P"}
    assert all(v.param_count == 8 for v in values)
    assert uav.get_param("SYSID_THISMAV") == 1.0
    assert uav.get_param("WPNAV_RADIUS") == pytest.approx(10.0)  # cm, as on ArduPilot Copter
    with pytest.raises(VehicleError, match="SYSID_THISMAV stays 1"):
        uav.set_param("SYSID_THISMAV", 7)
    with pytest.raises(VehicleError, match="stays 5"):
        ugv.set_param("FS_GCS_TIMEOUT", 0.5)  # below the minimum
    assert ugv.set_param("FS_GCS_TIMEOUT", 2.0) == 2.0
    ugv.arm()
    ugv.send_heartbeats = False
    silent_from = harness.t_s
    ugv.wait_until(lambda s: s.mode == "HOLD", 4.0, "failsafe at the new timeout")
    assert harness.t_s - silent_from <= 2.0 + 1.0 + 0.3


def test_the_parts_read_the_flight_state_and_only_the_core_writes_it(harness):
    """Each part is given a read-only view of the flight state (no setters, no new attributes)
    and holds neither the core nor another part: a mode change it asks for is the core's."""
    vehicle = harness.vehicles["uav"]
    autopilot = vehicle.autopilot
    parts = (autopilot.commands, autopilot.guided_targets, autopilot.mission_executor,
             autopilot.gcs_failsafe)
    for part in parts:
        view = part.flight
        assert isinstance(view, FlightView) and view.mode is CopterMode.STABILIZE
        for name, value in (("mode", CopterMode.GUIDED), ("mode_name", "GUIDED"),
                            ("armed", True), ("hold_enu_m", (1.0, 1.0, 1.0)), ("extra", 1)):
            with pytest.raises(AttributeError):
                setattr(view, name, value)
        assert not any(isinstance(v, Autopilot) or v in parts for v in vars(part).values())
    assert autopilot.mode is CopterMode.STABILIZE and not autopilot.armed
    ok, note = autopilot.set_mode(CopterMode.GUIDED, vehicle.t_s, vehicle.nav())
    assert ok and note == "Mode GUIDED"
    assert all(part.flight.mode_name == "GUIDED" for part in parts)  # the view is live
    with pytest.raises(AttributeError):
        FlightView(FlightState(CopterMode.LAND)).mode = CopterMode.AUTO
