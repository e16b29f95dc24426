"""Fuzzing the SITL vehicles' MAVLink handling: random messages of the ardupilotmega dialect
with random fields (every field by its C type: integers over their whole range, floats with NaN
and infinities, char arrays, arrays), packed by one real codec (a valid CRC) and decoded by
another, then handed to :meth:`SimVehicle.receive`; and the messages the autopilot answers,
with values where its checks are thinnest, in sequences that reach GUIDED and the mission
protocol. No exception escapes; every answer packs; the vehicle's state stays finite and
inside the arena's fence; a command gets its COMMAND_ACK; and a valid message after the junk
(REQUEST_MESSAGE, PARAM_REQUEST_READ, a mission upload) is still answered.

Each test builds its two vehicles once and reuses them, junk after junk: what one message left
behind meets the next."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vehicles.frames import enu_to_geodetic
from vehicles.mavlink import (AUTOPILOT_COMPONENT, GCS_COMPONENT, GCS_SYSID, POSITION_ONLY_MASK,
                              VELOCITY_ONLY_MASK, Codec, CopterMode, RoverMode, mavlink)
from sitl.sim.harness import Harness
from sitl.vehicle.autopilot.commands import FINITE_PARAMS

FUZZ = settings(max_examples=100, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
R = mavlink

# -- every field of every message, by its C type ------------------------------------------------

_INT_RANGES = {"int8_t": (-2 ** 7, 2 ** 7 - 1), "uint8_t": (0, 2 ** 8 - 1),
               "int16_t": (-2 ** 15, 2 ** 15 - 1), "uint16_t": (0, 2 ** 16 - 1),
               "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (0, 2 ** 32 - 1),
               "int64_t": (-2 ** 63, 2 ** 63 - 1), "uint64_t": (0, 2 ** 64 - 1)}
#: floats a float32 holds, the special ones often
F32 = st.floats(width=32) | st.sampled_from([0.0, -0.0, 1.0, -1.0, 0.5, 2.0, math.nan, math.inf,
                                              -math.inf, 3.4e38, -3.4e38, 1e-45])
F64 = st.floats() | st.sampled_from([math.nan, math.inf, -math.inf, 1.7e308])


def scalar(ftype: str):
    if ftype == "float":
        return F32
    if ftype == "double":
        return F64
    lo, hi = _INT_RANGES[ftype]
    return st.integers(lo, hi) | st.sampled_from([lo, hi, 0, 1])


def field(ftype: str, length: int):
    """A value of a field of C type ``ftype`` (``length`` > 0: an array of that many)."""
    if ftype == "char":
        return st.binary(max_size=max(length, 1))
    return scalar(ftype) if length == 0 else st.lists(scalar(ftype), min_size=length,
                                                      max_size=length)


@st.composite
def message(draw, cls, overrides=None):
    """A message of ``cls`` with every field drawn by its type, or, three times in four, from
    ``overrides`` (a strategy by field name) where it has one."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))  # wire order
    values = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):        # constructor order
        extra = (overrides or {}).get(name)
        if extra is not None and draw(st.integers(0, 3)):
            values.append(draw(extra))
        else:
            values.append(draw(field(ftype, lengths[name])))
    return cls(*values)


CLASSES = [mavlink.mavlink_map[k] for k in sorted(mavlink.mavlink_map)]


# -- the vehicles and their wire ----------------------------------------------------------------

class Wire:
    """A vehicle with the codecs of both ends: what the ground station packs, the vehicle's
    codec parses (so every message has a valid CRC and went through the wire codec)."""

    def __init__(self, vehicle) -> None:
        self.vehicle = vehicle
        self.sysid = vehicle.autopilot.config.sysid
        self.gcs = Codec(GCS_SYSID, GCS_COMPONENT)
        self.here = Codec(self.sysid, AUTOPILOT_COMPONENT)
        self.back = Codec(GCS_SYSID, GCS_COMPONENT)

    def send(self, msg) -> list:
        """``msg`` over the wire to the vehicle; its answers, over the wire back."""
        decoded = self.here.decode(self.gcs.encode(msg))
        assert len(decoded) == 1 and self.here.bad_data == 0, (msg, decoded)
        return self.wire_back(self.vehicle.receive(decoded[0]))

    def wire_back(self, out: list) -> list:
        """What the vehicle sends, each packed (it must pack) and parsed at the ground."""
        back = []
        for m in out:
            got = self.back.decode(self.here.encode(m))
            assert len(got) == 1, m
            back += got
        return back

    def run(self, duration_s: float) -> list:
        return self.wire_back(self.vehicle.advance_to(self.vehicle.t_s + duration_s))


@pytest.fixture(scope="module")
def wires(paper):
    harness = Harness(paper)
    return {name: Wire(v) for name, v in harness.vehicles.items()}


def assert_sane(wire: Wire) -> None:
    """The vehicle's state finite and inside the arena's fence (the ground below it)."""
    v = wire.vehicle
    nav = v.nav()
    values = (*nav.pos_enu_m, *nav.vel_enu_mps, nav.yaw_rad, nav.yaw_rate_radps)
    assert all(math.isfinite(x) for x in values), nav
    w, h = v.scenario.world.size_m
    x, y, z = nav.pos_enu_m
    assert 0.0 <= x <= w and 0.0 <= y <= h and z >= 0.0, nav.pos_enu_m


def assert_still_answers(wire: Wire) -> None:
    """Valid requests after the junk are answered as always (nothing lost)."""
    out = wire.send(R.MAVLink_command_long_message(
        wire.sysid, AUTOPILOT_COMPONENT, R.MAV_CMD_REQUEST_MESSAGE, 0,
        R.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0))
    acks = [m for m in out if m.get_type() == "COMMAND_ACK"]
    assert [(a.command, a.result) for a in acks] == [(R.MAV_CMD_REQUEST_MESSAGE,
                                                      R.MAV_RESULT_ACCEPTED)]
    beat, = [m for m in out if m.get_type() == "HEARTBEAT"]
    assert beat.get_srcSystem() == wire.sysid and beat.custom_mode == int(
        wire.vehicle.autopilot.mode)
    value, = wire.send(R.MAVLink_param_request_read_message(wire.sysid, AUTOPILOT_COMPONENT,
                                                            b"", 0))
    assert value.get_type() == "PARAM_VALUE" and value.param_id == "SYSID_THISMAV"
    assert value.param_value == wire.sysid


def addressed(msg, sysid: int) -> bool:
    """Whether the autopilot takes ``msg`` as its own (as Autopilot.handle decides)."""
    if getattr(msg, "target_system", 0) not in (0, sysid):
        return False
    return msg.get_type() == "SET_MODE" or getattr(msg, "target_component", 0) in (0, 1)


def check_answers(wire: Wire, sent, out: list) -> None:
    """A command addressed to the vehicle gets exactly one COMMAND_ACK, for it, with a
    MAV_RESULT; every answer is a message of the dialect."""
    assert all(m.get_msgId() in mavlink.mavlink_map for m in out)
    if sent.get_type() in ("COMMAND_LONG", "COMMAND_INT") and addressed(sent, wire.sysid):
        acks = [m for m in out if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1 and acks[0].command == sent.command, out
        assert acks[0].result in R.enums["MAV_RESULT"]


def junk_then_check(wire: Wire, messages) -> None:
    for msg in messages:
        check_answers(wire, msg, wire.send(msg))
        assert_sane(wire)
    wire.run(0.1)  # a few physics steps: the telemetry is built from the state, and packed
    assert_sane(wire)
    assert_still_answers(wire)


# -- any message of the dialect -------------------------------------------------------------------

def _own(sysid: int) -> dict:
    """Overrides that address a message to the vehicle often."""
    return {"target_system": st.sampled_from([0, sysid]),
            "target_component": st.sampled_from([0, AUTOPILOT_COMPONENT])}


@FUZZ
@given(data=st.data())
def test_any_message_of_the_dialect_is_survived(wires, data):
    name = data.draw(st.sampled_from(sorted(wires)))
    wire = wires[name]
    messages = data.draw(st.lists(st.sampled_from(CLASSES).flatmap(
        lambda cls: message(cls, _own(wire.sysid))), min_size=1, max_size=4))
    junk_then_check(wire, messages)


# -- the messages the autopilot answers, with the values that matter -----------------------------

#: the commands the autopilot knows, and a few it does not
COMMANDS = st.sampled_from(sorted(FINITE_PARAMS) + [
    R.MAV_CMD_NAV_LAND, R.MAV_CMD_NAV_RETURN_TO_LAUNCH, R.MAV_CMD_GET_HOME_POSITION,
    R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, R.MAV_CMD_DO_PARACHUTE, R.MAV_CMD_DO_SET_SERVO])
#: message ids, modes and sequence numbers that mean something to it
WHOLE = st.sampled_from([0, 1, 2, 3, 4, 5, 6, 9, 10, 11, 15, 17, 21196, 33, 32, 30, 24, 242,
                         148, 512, 65535, -1])
PARAM = F32 | WHOLE.map(float)


def _near_origin(paper, axis: int):
    """Latitude (axis 0) or longitude (1) * 1e7 of points in and around the arena."""
    o = paper.world.origin
    w, h = paper.world.size_m
    lo = enu_to_geodetic(o, -2.0, -2.0, 0.0)[axis]
    hi = enu_to_geodetic(o, w + 2.0, h + 2.0, 0.0)[axis]
    return st.integers(int(lo * 1e7), int(hi * 1e7)), st.floats(lo, hi)


def targeted(paper, sysid: int):
    """The messages the autopilot answers (HEARTBEAT, SET_MODE, COMMAND_*, MISSION_*,
    SET_POSITION_TARGET_*, REQUEST_DATA_STREAM, PARAM_*), with values where it decides."""
    lat_i, lat_f = _near_origin(paper, 0)
    lon_i, lon_f = _near_origin(paper, 1)
    own = _own(sysid)
    common = {**own, "command": COMMANDS, "param1": PARAM, "param2": PARAM, "param3": PARAM,
              "param4": PARAM, "param5": F32 | lat_f, "param6": F32 | lon_f,
              "param7": F32 | st.floats(0.0, 5.0),
              "frame": st.sampled_from([0, 1, 3, 5, 6, 10, 11, 2]),
              "seq": st.integers(0, 4), "count": st.integers(0, 4) | st.just(701),
              "mission_type": st.just(0), "current": st.sampled_from([0, 1, 2]),
              "z": F32 | st.floats(0.0, 5.0)}
    item_cmds = st.sampled_from([R.MAV_CMD_NAV_WAYPOINT, R.MAV_CMD_NAV_TAKEOFF,
                                 R.MAV_CMD_NAV_LAND, R.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                                 R.MAV_CMD_DO_CHANGE_SPEED])
    local = st.floats(-1.0, 11.0)
    modes = st.sampled_from([int(m) for m in (*CopterMode, *RoverMode)])
    kinds = {
        "HEARTBEAT": {"type": st.just(R.MAV_TYPE_GCS)},
        "SET_MODE": {"target_system": st.just(sysid), "custom_mode": modes},
        "COMMAND_LONG": common,
        "COMMAND_INT": {**common, "x": lat_i, "y": lon_i},
        "MISSION_COUNT": common,
        "MISSION_ITEM_INT": {**common, "command": item_cmds, "x": lat_i | st.integers(0, 10 ** 5),
                             "y": lon_i | st.integers(0, 10 ** 5)},
        "MISSION_ITEM": {**common, "command": item_cmds, "x": lat_f | local | F32,
                         "y": lon_f | local | F32},
        "MISSION_REQUEST_INT": common, "MISSION_REQUEST": common,
        "MISSION_REQUEST_LIST": common, "MISSION_ACK": common, "MISSION_CLEAR_ALL": common,
        "MISSION_SET_CURRENT": common,
        "SET_POSITION_TARGET_LOCAL_NED": {
            **own, "coordinate_frame": st.sampled_from([1, 7, 8, 9, 0]),
            "type_mask": st.sampled_from([POSITION_ONLY_MASK, VELOCITY_ONLY_MASK]),
            "x": F32 | local, "y": F32 | local, "z": F32 | st.floats(-5.0, 0.0),
            "vx": F32 | st.floats(-1, 1), "vy": F32 | st.floats(-1, 1),
            "vz": F32 | st.floats(-1, 1)},
        "SET_POSITION_TARGET_GLOBAL_INT": {
            **own, "coordinate_frame": st.sampled_from([0, 5, 6, 11]),
            "type_mask": st.sampled_from([POSITION_ONLY_MASK, VELOCITY_ONLY_MASK]),
            "lat_int": lat_i, "lon_int": lon_i, "alt": F32 | st.floats(0.0, 5.0),
            "vx": F32 | st.floats(-1, 1), "vy": F32 | st.floats(-1, 1)},
        "REQUEST_DATA_STREAM": {**own, "req_stream_id": st.integers(0, 12),
                                "start_stop": st.integers(0, 1)},
        "PARAM_REQUEST_LIST": own,
        "PARAM_REQUEST_READ": {**own, "param_index": st.integers(-1, 6),
                               "param_id": st.sampled_from([b"WP_RADIUS", b"RTL_ALT",
                                                            b"FS_GCS_TIMEOUT", b"\xff"])},
        "PARAM_SET": {**own, "param_id": st.sampled_from([b"WP_RADIUS", b"WPNAV_RADIUS",
                                                          b"DISARM_DELAY", b"SYSID_THISMAV",
                                                          b"FS_GCS_TIMEOUT", b"NOPE"])},
    }
    # the commands and the guided targets, where most of the values are, the most often
    often = ["COMMAND_LONG"] * 4 + ["COMMAND_INT"] * 2 + ["SET_POSITION_TARGET_LOCAL_NED",
                                                          "SET_POSITION_TARGET_GLOBAL_INT",
                                                          "MISSION_ITEM_INT", "MISSION_ITEM"]
    return st.sampled_from(sorted(kinds) + often).flatmap(
        lambda n: message(mavlink.mavlink_map[getattr(R, f"MAVLINK_MSG_ID_{n}")], kinds[n]))


def _command(sysid: int, command: int, *params: float):
    params = [*params, *[0.0] * (7 - len(params))]
    return R.MAVLink_command_long_message(sysid, AUTOPILOT_COMPONENT, command, 0, *params)


def setups(wire: Wire):
    """Valid messages that bring the vehicle where the junk reaches further: nothing, GUIDED
    and armed (a copter taking off), or flying a mission of its own in AUTO."""
    sysid, v = wire.sysid, wire.vehicle
    guided = int(CopterMode.GUIDED if v.is_copter else RoverMode.GUIDED)
    auto = int(CopterMode.AUTO if v.is_copter else RoverMode.AUTO)
    fly = [_command(sysid, R.MAV_CMD_DO_SET_MODE, 1, guided),
           _command(sysid, R.MAV_CMD_COMPONENT_ARM_DISARM, 1)]
    if v.is_copter:
        fly.append(_command(sysid, R.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1.5))
    o = v.scenario.world.origin
    lat, lon, _ = enu_to_geodetic(o, 3.0, 2.0, 0.0)
    items = [(R.MAV_CMD_NAV_WAYPOINT, 0.0)] + ([(R.MAV_CMD_NAV_TAKEOFF, 1.5)] if v.is_copter
                                              else []) + [(R.MAV_CMD_NAV_WAYPOINT, 1.5)]
    upload = [R.MAVLink_mission_count_message(sysid, AUTOPILOT_COMPONENT, len(items), 0)] + [
        R.MAVLink_mission_item_int_message(sysid, AUTOPILOT_COMPONENT, seq,
                                           R.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1,
                                           0, 0, 0, 0, int(lat * 1e7), int(lon * 1e7), z, 0)
        for seq, (cmd, z) in enumerate(items)]
    return st.sampled_from([[], fly, fly + upload + [_command(sysid, R.MAV_CMD_DO_SET_MODE, 1,
                                                             auto)]])


@FUZZ
@given(data=st.data())
def test_the_messages_it_answers_with_any_values_are_answered_or_refused(wires, paper, data):
    name = data.draw(st.sampled_from(sorted(wires)))
    wire = wires[name]
    setup = data.draw(setups(wire))
    for msg in setup:
        wire.send(msg)
    junk = data.draw(st.lists(targeted(paper, wire.sysid), min_size=1, max_size=6))
    junk_then_check(wire, junk)
    # a valid mission upload after the junk is taken whole
    _upload_is_accepted(wire)


def _upload_is_accepted(wire: Wire) -> None:
    sysid, o = wire.sysid, wire.vehicle.scenario.world.origin
    lat, lon, _ = enu_to_geodetic(o, 2.0, 3.0, 0.0)
    asked = wire.send(R.MAVLink_mission_count_message(sysid, AUTOPILOT_COMPONENT, 2, 0))
    assert [(m.get_type(), m.seq) for m in asked] == [("MISSION_REQUEST_INT", 0)]
    for seq in (0, 1):
        out = wire.send(R.MAVLink_mission_item_int_message(
            sysid, AUTOPILOT_COMPONENT, seq, R.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            R.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, int(lat * 1e7), int(lon * 1e7), 1.0, 0))
    ack, = [m for m in out if m.get_type() == "MISSION_ACK"]
    assert ack.type == R.MAV_MISSION_ACCEPTED and len(wire.vehicle.autopilot.mission.items) == 1


# -- what the fuzzing found: each refused with its MAVLink reason --------------------------------

NAN, INF = math.nan, math.inf


@pytest.fixture
def fresh(paper):
    return {name: Wire(v) for name, v in Harness(paper).vehicles.items()}


def _ack_of(out, command):
    ack, = [m for m in out if m.get_type() == "COMMAND_ACK" and m.command == command]
    return ack.result


@pytest.mark.parametrize("command,params", [
    (R.MAV_CMD_COMPONENT_ARM_DISARM, (1, NAN)), (R.MAV_CMD_COMPONENT_ARM_DISARM, (NAN,)),
    (R.MAV_CMD_DO_SET_MODE, (1, NAN)), (R.MAV_CMD_DO_SET_MODE, (1, INF)),
    (R.MAV_CMD_MISSION_START, (NAN,)), (R.MAV_CMD_DO_SET_MISSION_CURRENT, (-INF,)),
    (R.MAV_CMD_SET_MESSAGE_INTERVAL, (NAN, 1e6)), (R.MAV_CMD_SET_MESSAGE_INTERVAL, (33, NAN)),
    (R.MAV_CMD_SET_MESSAGE_INTERVAL, (33, INF)), (R.MAV_CMD_GET_MESSAGE_INTERVAL, (NAN,)),
    (R.MAV_CMD_REQUEST_MESSAGE, (NAN,)), (R.MAV_CMD_REQUEST_MESSAGE, (INF,)),
    (R.MAV_CMD_DO_CHANGE_SPEED, (0, NAN)), (R.MAV_CMD_DO_CHANGE_SPEED, (0, INF)),
    (R.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, INF)),
    (R.MAV_CMD_DO_REPOSITION, (0, 0, 0, 0, 35.08411, -106.61975, NAN)),
])
def test_a_command_with_a_parameter_that_is_no_number_is_denied(fresh, command, params):
    wire = fresh["uav"]
    before = (wire.vehicle.autopilot.mode, wire.vehicle.autopilot.armed,
              dict(wire.vehicle.autopilot.intervals_s), wire.vehicle.autopilot.speed_override_mps)
    out = wire.send(_command(wire.sysid, command, *params))
    assert _ack_of(out, command) == R.MAV_RESULT_DENIED
    text, = [m for m in out if m.get_type() == "STATUSTEXT"]
    assert "not finite" in text.text
    assert out.index(text) < out.index([m for m in out if m.get_type() == "COMMAND_ACK"][0])
    ap = wire.vehicle.autopilot
    assert (ap.mode, ap.armed, dict(ap.intervals_s), ap.speed_override_mps) == before
    junk_then_check(wire, [])


def _guided_and_flying(wire: Wire) -> None:
    v = wire.vehicle
    guided = int(CopterMode.GUIDED if v.is_copter else RoverMode.GUIDED)
    assert _ack_of(wire.send(_command(wire.sysid, R.MAV_CMD_DO_SET_MODE, 1, guided)),
                   R.MAV_CMD_DO_SET_MODE) == R.MAV_RESULT_ACCEPTED
    assert _ack_of(wire.send(_command(wire.sysid, R.MAV_CMD_COMPONENT_ARM_DISARM, 1)),
                   R.MAV_CMD_COMPONENT_ARM_DISARM) == R.MAV_RESULT_ACCEPTED
    if v.is_copter:
        wire.send(_command(wire.sysid, R.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1.0))
        wire.run(1.0)


@pytest.mark.parametrize("name", ["uav", "ugv"])
@pytest.mark.parametrize("values", [
    {"type_mask": VELOCITY_ONLY_MASK, "vx": NAN}, {"type_mask": VELOCITY_ONLY_MASK, "vy": INF},
    {"type_mask": POSITION_ONLY_MASK, "x": 2.0, "y": 2.0, "z": NAN},
    {"type_mask": POSITION_ONLY_MASK, "x": INF, "y": 2.0, "z": -1.0}])
def test_a_guided_target_that_is_no_number_is_refused_and_the_vehicle_flies_on(fresh, name,
                                                                               values):
    wire = fresh[name]
    _guided_and_flying(wire)
    before = wire.vehicle.autopilot.guided
    fields = {"x": 0.0, "y": 0.0, "z": 0.0, "vx": 0.0, "vy": 0.0, "vz": 0.0, **values}
    out = wire.send(R.MAVLink_set_position_target_local_ned_message(
        0, wire.sysid, AUTOPILOT_COMPONENT, R.MAV_FRAME_LOCAL_NED, fields["type_mask"],
        fields["x"], fields["y"], fields["z"], fields["vx"], fields["vy"], fields["vz"],
        0, 0, 0, 0, 0))
    if name == "ugv" and "z" in values and math.isnan(values["z"]):
        assert out == []  # a rover's target has no altitude: the NaN is not used
    else:
        text, = [m.text for m in out]
        assert "not finite" in text and wire.vehicle.autopilot.guided is before
    junk_then_check(wire, [])


def test_a_fly_to_here_without_an_altitude_is_refused_with_invalid_param7(fresh, paper):
    wire = fresh["uav"]
    _guided_and_flying(wire)
    lat, lon, _ = enu_to_geodetic(paper.world.origin, 2.0, 2.0, 0.0)
    out = wire.send(R.MAVLink_mission_item_int_message(
        wire.sysid, AUTOPILOT_COMPONENT, 0, R.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        R.MAV_CMD_NAV_WAYPOINT, 2, 1, 0, 0, 0, 0, int(lat * 1e7), int(lon * 1e7), NAN, 0))
    ack, = out
    assert ack.get_type() == "MISSION_ACK" and ack.type == R.MAV_MISSION_INVALID_PARAM7
    junk_then_check(wire, [])


@pytest.mark.parametrize("x,y,result", [(NAN, 1.0, R.MAV_MISSION_INVALID_PARAM5_X),
                                        (1.0, -INF, R.MAV_MISSION_INVALID_PARAM6_Y)])
def test_a_float_mission_item_with_no_position_is_refused_and_the_mission_kept(fresh, x, y,
                                                                               result):
    wire = fresh["ugv"]
    _upload_is_accepted(wire)
    kept = wire.vehicle.autopilot.mission.items
    wire.send(R.MAVLink_mission_count_message(wire.sysid, AUTOPILOT_COMPONENT, 2, 0))
    wire.send(R.MAVLink_mission_item_message(wire.sysid, AUTOPILOT_COMPONENT, 0,
                                             R.MAV_FRAME_LOCAL_ENU, R.MAV_CMD_NAV_WAYPOINT,
                                             0, 1, 0, 0, 0, 0, 0, 0, 0, 0))
    out = wire.send(R.MAVLink_mission_item_message(wire.sysid, AUTOPILOT_COMPONENT, 1,
                                                   R.MAV_FRAME_LOCAL_ENU,
                                                   R.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                                                   x, y, 0, 0))
    ack, = [m for m in out if m.get_type() == "MISSION_ACK"]
    assert ack.type == result and wire.vehicle.autopilot.mission.items == kept
    assert any("not finite" in m.text for m in out if m.get_type() == "STATUSTEXT")
    junk_then_check(wire, [])


def test_a_waypoint_hold_of_nan_holds_not_at_all(fresh, paper):
    """MAVLink leaves param1 NaN for "unset": the vehicle goes on at once, as with 0."""
    wire = fresh["ugv"]
    o = paper.world.origin
    near = [enu_to_geodetic(o, *xy, 0.0) for xy in ((0.5, 0.5), (0.5, 0.6), (0.8, 0.8))]
    out = wire.send(R.MAVLink_mission_count_message(wire.sysid, AUTOPILOT_COMPONENT, 3, 0))
    for seq, (lat, lon, _) in enumerate(near):
        out = wire.send(R.MAVLink_mission_item_int_message(
            wire.sysid, AUTOPILOT_COMPONENT, seq, R.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            R.MAV_CMD_NAV_WAYPOINT, 0, 1, NAN, 0, 0, 0, int(lat * 1e7), int(lon * 1e7), 0, 0))
    ack, = [m for m in out if m.get_type() == "MISSION_ACK"]
    assert ack.type == R.MAV_MISSION_ACCEPTED
    wire.send(_command(wire.sysid, R.MAV_CMD_DO_SET_MODE, 1, int(RoverMode.AUTO)))
    wire.send(_command(wire.sysid, R.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    out = wire.run(20.0)
    reached = [m.seq for m in out if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [1, 2]


def test_a_message_interval_too_long_for_int32_is_said_as_the_longest(fresh):
    wire = fresh["ugv"]
    mid = R.MAVLINK_MSG_ID_ATTITUDE
    assert _ack_of(wire.send(_command(wire.sysid, R.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 3e38)),
                   R.MAV_CMD_SET_MESSAGE_INTERVAL) == R.MAV_RESULT_ACCEPTED
    out = wire.send(_command(wire.sysid, R.MAV_CMD_GET_MESSAGE_INTERVAL, mid))
    interval, = [m for m in out if m.get_type() == "MESSAGE_INTERVAL"]
    assert interval.interval_us == 2 ** 31 - 1
