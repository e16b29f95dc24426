"""The MAVLink codec of the in-memory link, and the shared mode tables."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from vehicles.mavlink import (Codec, CopterMode, RoverMode, mav_type, mavlink, mode_name,
                              mode_number)
from vehicles.scenario import VehicleKind

i32 = st.integers(-2**31, 2**31 - 1)
f32 = st.floats(-1e6, 1e6, width=32)


@given(seq=st.integers(0, 65535), x=i32, y=i32, z=f32, params=st.tuples(f32, f32, f32, f32),
       command=st.integers(0, 65535), frame=st.integers(0, 21))
def test_mission_item_int_round_trip(seq, x, y, z, params, command, frame):
    tx, rx = Codec(255, 190), Codec(1, 1)
    msg = mavlink.MAVLink_mission_item_int_message(1, 1, seq, frame, command, 0, 1, *params,
                                                   x, y, z, 0)
    (back,) = rx.decode(tx.encode(msg))
    assert back.get_srcSystem() == 255 and back.get_srcComponent() == 190
    assert (back.seq, back.x, back.y, back.z, back.command, back.frame) == (seq, x, y, z, command,
                                                                            frame)
    assert (back.param1, back.param2, back.param3, back.param4) == params
    assert rx.bad_data == 0


@settings(max_examples=200)
@given(st.binary(max_size=300))
def test_arbitrary_bytes_never_raise(data):
    rx = Codec(1, 1)
    for m in rx.decode(data):
        assert m.get_type() != "BAD_DATA"


def test_corruption_is_counted():
    tx, rx = Codec(255, 190), Codec(1, 1)
    good = tx.encode(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    bad = bytearray(good)
    bad[-1] ^= 0xFF  # CRC
    assert rx.decode(bytes(bad)) == []
    assert rx.bad_data >= 1
    assert [m.get_type() for m in rx.decode(good)] == ["HEARTBEAT"]


def _parsed(data: bytes) -> list:
    """What pymavlink's own stream parser makes of ``data``."""
    mav = mavlink.MAVLink(None, 0, 0)
    mav.robust_parsing = True
    return mav.parse_buffer(data) or []


def _same_message(a, b) -> bool:
    return (a.get_type(), a.to_dict(), a.get_seq(), a.get_srcSystem(), a.get_srcComponent(),
            bytes(a.get_msgbuf()), a.get_crc()) == \
        (b.get_type(), b.to_dict(), b.get_seq(), b.get_srcSystem(), b.get_srcComponent(),
         bytes(b.get_msgbuf()), b.get_crc())


def test_whole_frames_decode_as_the_stream_parser_does():
    tx = Codec(3, 1)
    msgs = [mavlink.MAVLink_heartbeat_message(2, 3, 81, 4, 3, 3),
            mavlink.MAVLink_global_position_int_message(5, 350841000, -1066198000, 1600000,
                                                        2000, -12, 7, 0, 9000),
            mavlink.MAVLink_statustext_message(6, b"Mission complete"),
            mavlink.MAVLink_attitude_message(5, 0.0, 0.0, 1.2345678, 0.0, 0.0, -0.1)]
    rx = Codec(255, 190)
    for msg in msgs * 3:
        data = tx.encode(msg)
        (fast,) = rx.decode(data)
        (parsed,) = _parsed(data)
        assert _same_message(fast, parsed)
    assert rx.bad_data == 0 and rx.mav.total_packets_received == len(msgs) * 3


def test_joined_and_split_frames_still_decode():
    tx, rx = Codec(3, 1), Codec(255, 190)
    a = tx.encode(mavlink.MAVLink_heartbeat_message(2, 3, 81, 4, 3, 3))
    b = tx.encode(mavlink.MAVLink_sys_status_message(1, 1, 1, 0, 0xFFFF, -1, -1, 0, 0, 0, 0, 0,
                                                     0))
    assert [m.get_type() for m in rx.decode(a + b)] == ["HEARTBEAT", "SYS_STATUS"]
    assert rx.decode(b[:5]) == []
    # with part of b pending, a whole frame is not decoded on its own: it is read as the rest
    # of b, which then fails its CRC, as on a stream
    assert rx.decode(a) == []
    assert rx.decode(b[5:]) == [] and rx.bad_data >= 1
    assert [m.get_type() for m in rx.decode(a)] == ["HEARTBEAT"]


def test_a_corrupt_whole_frame_counts_once():
    tx, rx = Codec(255, 190), Codec(1, 1)
    bad = bytearray(tx.encode(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)))
    bad[12] ^= 0x01  # payload: the CRC no longer matches
    assert rx.decode(bytes(bad)) == [] and rx.bad_data == 1
    assert rx.mav.total_receive_errors == 1


def test_mode_tables_are_ardupilots():
    q, r = mav_type(VehicleKind.QUADROTOR), mav_type(VehicleKind.ROVER)
    for mode in CopterMode:
        assert mode_name(q, mode) == mode.name and mode_number(q, mode.name) == mode
    for mode in RoverMode:
        assert mode_name(r, mode) == mode.name and mode_number(r, mode.name.lower()) == mode
