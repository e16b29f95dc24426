"""The vehicle side of the mission protocol, fed messages directly (no link)."""

from __future__ import annotations

import pytest

from vehicles.frames import enu_to_geodetic
from vehicles.mavlink import Codec, mavlink
from vehicles.scenario import VehicleKind
from sitl.vehicle.mission import ITEM_TIMEOUT_S, MAX_RETRIES, MissionServer

GCS = Codec(255, 190)


def wire(msg):
    """Pass a message through the codec so it carries a real header."""
    return Codec(0, 0).decode(GCS.encode(msg))[0]


def item(paper, seq, x, y, z=0.0, command=mavlink.MAV_CMD_NAV_WAYPOINT,
         frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
    lat, lon, _ = enu_to_geodetic(paper.world.origin, x, y)
    return wire(mavlink.MAVLink_mission_item_int_message(
        2, 1, seq, frame, command, 0, 1, 0, 0, 0, 0, int(round(lat * 1e7)), int(round(lon * 1e7)),
        z, 0))


def upload(server, paper, points, t=0.0):
    out, replaced, note = server.handle(wire(mavlink.MAVLink_mission_count_message(
        2, 1, len(points) + 1, 0)), t, (0.5, 0.5, 0.0), 0)
    answers = [out]
    for seq, (x, y) in enumerate([(0.5, 0.5)] + list(points)):
        out, replaced, note = server.handle(item(paper, seq, x, y), t, (0.5, 0.5, 0.0), 0)
        answers.append(out)
        if out and out[0].get_type() == "MISSION_ACK":
            return out[0], replaced, note, answers
    return None, replaced, note, answers


@pytest.fixture
def server(paper):
    return MissionServer(VehicleKind.ROVER, paper.world, paper.world.origin)


def test_upload_requests_each_item_and_commits(server, paper):
    ack, replaced, _, answers = upload(server, paper, [(1, 2), (2, 3), (3, 1)])
    assert [a[0].seq for a in answers[:-1]] == [0, 1, 2, 3]
    assert all(a[0].get_type() == "MISSION_REQUEST_INT" for a in answers[:-1])
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert [i.target_enu_m[:2] for i in replaced.items] == [
        pytest.approx((1, 2), abs=0.02), pytest.approx((2, 3), abs=0.02),
        pytest.approx((3, 1), abs=0.02)]
    assert server.count == 4


def test_out_of_arena_refused_and_previous_mission_kept(server, paper):
    upload(server, paper, [(1, 2), (2, 3)])
    before = server.items
    ack, replaced, note, _ = upload(server, paper, [(1, 2), (12.0, 3.0), (2, 2)])
    assert ack.type == mavlink.MAV_MISSION_INVALID_PARAM6_Y  # longitude (east) out of range
    assert replaced is None and "outside arena" in note
    assert server.items == before
    ack, *_ = upload(server, paper, [(1, 11.0)])
    assert ack.type == mavlink.MAV_MISSION_INVALID_PARAM5_X


def test_unsupported_command_and_frame(server, paper):
    server.handle(wire(mavlink.MAVLink_mission_count_message(2, 1, 2, 0)), 0, (0, 0, 0), 0)
    server.handle(item(paper, 0, 0.5, 0.5), 0, (0, 0, 0), 0)
    out, *_ = server.handle(item(paper, 1, 1, 1, command=mavlink.MAV_CMD_NAV_TAKEOFF), 0,
                            (0, 0, 0), 0)
    assert out[0].type == mavlink.MAV_MISSION_UNSUPPORTED  # a rover does not take off
    server.handle(wire(mavlink.MAVLink_mission_count_message(2, 1, 2, 0)), 0, (0, 0, 0), 0)
    server.handle(item(paper, 0, 0.5, 0.5), 0, (0, 0, 0), 0)
    out, *_ = server.handle(item(paper, 1, 1, 1, frame=mavlink.MAV_FRAME_BODY_FRD), 0,
                            (0, 0, 0), 0)
    assert out[0].type == mavlink.MAV_MISSION_UNSUPPORTED_FRAME


def test_upload_retries_then_cancels_keeping_mission(server, paper):
    upload(server, paper, [(1, 2)])
    before = server.items
    out, *_ = server.handle(wire(mavlink.MAVLink_mission_count_message(2, 1, 3, 0)), 10.0,
                            (0, 0, 0), 0)
    requests, t = 1, 10.0
    while True:
        t += ITEM_TIMEOUT_S + 0.01
        out, note = server.tick(t)
        if out and out[0].get_type() == "MISSION_ACK":
            break
        assert out[0].get_type() == "MISSION_REQUEST_INT" and out[0].seq == 0
        requests += 1
    assert requests == 1 + MAX_RETRIES
    assert out[0].type == mavlink.MAV_MISSION_OPERATION_CANCELLED and "timed out" in note
    assert server.items == before and not server.uploading


def test_the_last_item_sent_again_after_a_lost_ack_is_acked_again_and_changes_nothing(
        server, paper):
    ack, replaced, _, _ = upload(server, paper, [(1, 2), (2, 3)])
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED and replaced is not None
    items = server.items
    out, replaced, note = server.handle(item(paper, 2, 2, 3), 5.0, (0.5, 0.5, 0.0), 0)
    assert [m.get_type() for m in out] == ["MISSION_ACK"]
    assert out[0].type == mavlink.MAV_MISSION_ACCEPTED and replaced is None
    assert server.items == items and not server.uploading
    # an earlier item of it, or the last item of an upload never accepted, gets nothing
    assert server.handle(item(paper, 1, 1, 2), 5.0, (0.5, 0.5, 0.0), 0)[0] == []


def test_duplicate_item_is_asked_again_not_failed(server, paper):
    server.handle(wire(mavlink.MAVLink_mission_count_message(2, 1, 3, 0)), 0, (0, 0, 0), 0)
    server.handle(item(paper, 0, 0.5, 0.5), 0, (0, 0, 0), 0)
    out, *_ = server.handle(item(paper, 0, 0.5, 0.5), 0, (0, 0, 0), 0)
    assert out[0].get_type() == "MISSION_REQUEST_INT" and out[0].seq == 1


def test_download_gives_home_first_and_clear(server, paper):
    upload(server, paper, [(1, 2)])
    out, *_ = server.handle(wire(mavlink.MAVLink_mission_request_list_message(2, 1, 0)), 0,
                            (0.5, 0.5, 0.0), 1)
    assert out[0].get_type() == "MISSION_COUNT" and out[0].count == 2
    out, *_ = server.handle(wire(mavlink.MAVLink_mission_request_int_message(2, 1, 0, 0)), 0,
                            (0.5, 0.5, 0.0), 1)
    lat, lon, _ = enu_to_geodetic(paper.world.origin, 0.5, 0.5)
    assert (out[0].seq, out[0].x, out[0].y) == (0, round(lat * 1e7), round(lon * 1e7))
    out, *_ = server.handle(wire(mavlink.MAVLink_mission_request_int_message(2, 1, 5, 0)), 0,
                            (0.5, 0.5, 0.0), 1)
    assert out[0].type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    out, replaced, _ = server.handle(wire(mavlink.MAVLink_mission_clear_all_message(2, 1, 0)), 0,
                                     (0, 0, 0), 1)
    assert out[0].type == mavlink.MAV_MISSION_ACCEPTED and replaced.items == () and server.count == 1


from hypothesis import example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from sitl.vehicle.mission import item_from_message, item_message  # noqa: E402


@settings(max_examples=100, deadline=None)
@given(x=st.floats(0, 10), y=st.floats(0, 10), z=st.floats(0, 5),
       frame=st.sampled_from([mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_GLOBAL_INT,
                              mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_ENU]))
@example(x=10.0, y=0.0, z=0.0, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)  # on the edge
def test_stored_item_downloads_as_uploaded(paper, x, y, z, frame):
    if frame in (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_ENU):
        ix, iy = (round(y * 1e4), round(x * 1e4)) if frame == mavlink.MAV_FRAME_LOCAL_NED \
            else (round(x * 1e4), round(y * 1e4))
        zz = -z if frame == mavlink.MAV_FRAME_LOCAL_NED else z
    else:
        lat, lon, _ = enu_to_geodetic(paper.world.origin, x, y)
        ix, iy = round(lat * 1e7), round(lon * 1e7)
        zz = z + (paper.world.origin.alt_m if frame == mavlink.MAV_FRAME_GLOBAL_INT else 0.0)
    sent = wire(mavlink.MAVLink_mission_item_int_message(
        1, 1, 3, frame, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 2.0, 0.3, 0, 0, ix, iy, zz, 0))
    stored = item_from_message(sent, paper.world.origin, paper.world, VehicleKind.QUADROTOR)
    assert stored.target_enu_m == pytest.approx((x, y, z), abs=0.02)
    back = wire(item_message(stored, (255, 190), True, 0))
    assert (back.x, back.y, back.z, back.frame, back.command, back.param1, back.param2) == \
        (sent.x, sent.y, sent.z, sent.frame, sent.command, sent.param1, sent.param2)
