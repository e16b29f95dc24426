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


def test_mode_tables_are_ardupilots():
    q, r = mav_type(VehicleKind.QUADROTOR), mav_type(VehicleKind.ROVER)
    for mode in CopterMode:
        assert mode_name(q, mode) == mode.name and mode_number(q, mode.name) == mode
    for mode in RoverMode:
        assert mode_name(r, mode) == mode.name and mode_number(r, mode.name.lower()) == mode
