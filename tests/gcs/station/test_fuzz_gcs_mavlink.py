"""Fuzzing the ground station's MAVLink handling: random messages of the ardupilotmega dialect
with random fields (every field by its C type, floats with NaN and infinities), packed by the
vehicle's codec (a valid CRC) and parsed by the ground station's, handed to the vehicle client
(:meth:`VehicleClient.accept`: its telemetry, its running exchange) and to the bus mirror of
the traffic (:func:`gcs.station.messages.mavlink_to_json`); and the messages a ground station
reads, with the values that matter, while its exchanges run. No exception escapes; the client's
state stays finite (a message it cannot take changes nothing, and is counted); an exchange
ends only done or failed with a VehicleError; and after the junk a valid heartbeat, position
and command acknowledgement are still taken (nothing lost).

Each test builds its client once and reuses it, junk after junk."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fusion.bus.session import encode_payload
from fusion.bus.schemas import validate
from gcs.station.exchanges import ExchangeStatus, VehicleError
from gcs.station.mavclient import VehicleClient
from gcs.station.missionitems import MissionItemSpec
from gcs.station.messages import mavlink_to_json
from vehicles.mavlink import GCS_COMPONENT, GCS_SYSID, Codec, RoverMode, mavlink

FUZZ = settings(max_examples=100, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
R = mavlink
SYSID = 2

# -- every field of every message, by its C type ------------------------------------------------

_INT_RANGES = {"int8_t": (-2 ** 7, 2 ** 7 - 1), "uint8_t": (0, 2 ** 8 - 1),
               "int16_t": (-2 ** 15, 2 ** 15 - 1), "uint16_t": (0, 2 ** 16 - 1),
               "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (0, 2 ** 32 - 1),
               "int64_t": (-2 ** 63, 2 ** 63 - 1), "uint64_t": (0, 2 ** 64 - 1)}
F32 = st.floats(width=32) | st.sampled_from([0.0, 1.0, -1.0, math.nan, math.inf, -math.inf,
                                              3.4e38, -3.4e38])


def scalar(ftype: str):
    if ftype == "float":
        return F32
    if ftype == "double":
        return st.floats()
    lo, hi = _INT_RANGES[ftype]
    return st.integers(lo, hi) | st.sampled_from([lo, hi, 0, 1])


def field(ftype: str, length: int):
    if ftype == "char":
        return st.binary(max_size=max(length, 1))
    return scalar(ftype) if length == 0 else st.lists(scalar(ftype), min_size=length,
                                                      max_size=length)


@st.composite
def message(draw, cls, overrides=None):
    """A message of ``cls``, every field by its type or, three times in four, from
    ``overrides`` where it has one."""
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
ANY = st.sampled_from(CLASSES).flatmap(message)


def _class(name: str):
    return mavlink.mavlink_map[getattr(R, f"MAVLINK_MSG_ID_{name}")]


#: what a ground station reads from a vehicle, with the values it decides on
_to_us = {"target_system": st.sampled_from([0, GCS_SYSID]),
          "target_component": st.sampled_from([0, GCS_COMPONENT])}
_READ = {
    "HEARTBEAT": {"type": st.sampled_from([R.MAV_TYPE_GROUND_ROVER, R.MAV_TYPE_QUADROTOR,
                                           R.MAV_TYPE_GCS]),
                  "custom_mode": st.sampled_from([int(m) for m in RoverMode])},
    "GLOBAL_POSITION_INT": {"hdg": st.sampled_from([0, 35999, 65535])},
    "LOCAL_POSITION_NED": {},
    "ATTITUDE": {},
    "MISSION_CURRENT": {"seq": st.integers(0, 4)},
    "MISSION_ITEM_REACHED": {"seq": st.integers(0, 4)},
    "MISSION_REQUEST": {**_to_us, "seq": st.integers(0, 4), "mission_type": st.just(0)},
    "MISSION_REQUEST_INT": {**_to_us, "seq": st.integers(0, 4), "mission_type": st.just(0)},
    "MISSION_ACK": {**_to_us, "mission_type": st.just(0),
                    "type": st.sampled_from([R.MAV_MISSION_ACCEPTED, R.MAV_MISSION_ERROR,
                                             R.MAV_MISSION_INVALID_SEQUENCE])},
    "MISSION_COUNT": {**_to_us, "count": st.integers(0, 3), "mission_type": st.just(0)},
    "MISSION_ITEM_INT": {**_to_us, "seq": st.integers(0, 3), "mission_type": st.just(0)},
    "COMMAND_ACK": {"command": st.sampled_from([R.MAV_CMD_COMPONENT_ARM_DISARM,
                                                R.MAV_CMD_DO_SET_MODE,
                                                R.MAV_CMD_REQUEST_MESSAGE]),
                    "result": st.sampled_from([R.MAV_RESULT_ACCEPTED, R.MAV_RESULT_DENIED,
                                               R.MAV_RESULT_IN_PROGRESS, 200])},
    "STATUSTEXT": {"id": st.sampled_from([0, 1, 7]), "chunk_seq": st.integers(0, 3)},
    "SYS_STATUS": {},
    "HOME_POSITION": {},
    "PARAM_VALUE": {},
}
_often = ["LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "COMMAND_ACK", "MISSION_REQUEST_INT",
          "MISSION_ACK", "HEARTBEAT"]
READ = st.sampled_from(sorted(_READ) + _often).flatmap(
    lambda name: message(_class(name), _READ[name]))


# -- the ground station's end of a link --------------------------------------------------------

class Wire:
    """A link that keeps what the client sends (the vehicle's messages are handed in)."""

    def __init__(self) -> None:
        self.sent: list = []

    def send(self, msg) -> bool:
        self.sent.append(msg)
        return True


class Ground:
    """A vehicle client, and the codecs of the vehicle (and of another system) whose frames the
    ground station's codec parses."""

    def __init__(self) -> None:
        self.client = VehicleClient(Wire(), send_heartbeat=False)
        self.vehicle = Codec(SYSID, R.MAV_COMP_ID_AUTOPILOT1)
        self.stranger = Codec(SYSID + 5, R.MAV_COMP_ID_AUTOPILOT1)
        self.here = Codec(GCS_SYSID, GCS_COMPONENT)
        self.t_s = 0.0

    def deliver(self, msg, codec: Codec | None = None):
        """``msg`` from the vehicle (or ``codec``'s system) over the wire, to the client and
        the bus mirror; the message as the client got it."""
        got = self.here.decode((codec or self.vehicle).encode(msg))
        assert len(got) == 1 and self.here.bad_data == 0, (msg, got)
        self.t_s += 0.05
        self.client.accept(got[0], self.t_s)
        payload = mavlink_to_json(self.t_s, "in", "ugv", SYSID, got[0])
        validate("mavlink", payload)
        encode_payload(payload)  # strict JSON: the mirror puts NaN as null
        return got[0]

    def service(self) -> None:
        self.t_s += 0.05
        self.client.service(self.t_s)


def heartbeat(mode: RoverMode = RoverMode.HOLD, armed: bool = False):
    base = R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (R.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return R.MAVLink_heartbeat_message(R.MAV_TYPE_GROUND_ROVER, R.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                       base, int(mode), R.MAV_STATE_ACTIVE, 3)


@pytest.fixture(scope="module")
def ground() -> Ground:
    g = Ground()
    g.deliver(heartbeat())
    assert g.client.sysid == SYSID
    return g


def _finite(value) -> bool:
    if value is None:
        return True
    if isinstance(value, tuple):
        return all(_finite(v) for v in value)
    return isinstance(value, (int, float)) and math.isfinite(value)


def assert_sane(client: VehicleClient) -> None:
    """Every number of the client's state finite (or not yet known)."""
    s = client.state
    assert s.sysid == SYSID and isinstance(s.mode, str)
    for name in ("lat_deg", "lon_deg", "alt_amsl_m", "relative_alt_m", "heading_deg",
                 "pos_ned_m", "vel_ned_mps", "home", "last_heartbeat_s", "pos_time_s"):
        assert _finite(getattr(s, name)), (name, getattr(s, name))
    assert _finite(client.pos_enu_m)
    assert all(isinstance(sev, int) and isinstance(text, str) for sev, text in s.statustexts)


def assert_still_takes(g: Ground) -> None:
    """After the junk, valid messages are taken (nothing lost)."""
    client = g.client
    client.cancel("fuzz example over")
    g.deliver(heartbeat(RoverMode.GUIDED, armed=True))
    assert client.state.mode == "GUIDED" and client.state.armed
    g.deliver(R.MAVLink_local_position_ned_message(0, 1.0, 2.0, 0.0, 0.1, 0.0, 0.0))
    assert client.state.pos_ned_m == (1.0, 2.0, 0.0) and client.pos_enu_m == (2.0, 1.0, 0.0)
    command = client.begin_command(R.MAV_CMD_DO_SET_SERVO, 1, 1500)
    assert client.link.sent[-1].get_type() == "COMMAND_LONG"
    g.deliver(R.MAVLink_command_ack_message(R.MAV_CMD_DO_SET_SERVO, R.MAV_RESULT_ACCEPTED))
    assert command.ok and command.result == R.MAV_RESULT_ACCEPTED


def _take(g: Ground, msg, codec: Codec | None = None) -> None:
    """One junk message, with what must hold after it."""
    client = g.client
    before, rejected = client.state, client.telemetry.rejected
    got = g.deliver(msg, codec)
    if codec is g.stranger:  # another system's message: not the client's, nothing changes
        assert client.state == before
    elif got.get_type() == "LOCAL_POSITION_NED" and not all(
            math.isfinite(v) for v in (got.x, got.y, got.z, got.vx, got.vy, got.vz)):
        assert client.state.pos_ned_m == before.pos_ned_m  # refused, the last good one kept
        assert client.telemetry.rejected == rejected + 1
    assert_sane(client)


def _check_exchanges(exchanges) -> None:
    for e in exchanges:
        assert e.status in ExchangeStatus
        if e.status is ExchangeStatus.FAILED:
            assert isinstance(e.error, VehicleError) and str(e.error)


# -- the properties -----------------------------------------------------------------------------

@FUZZ
@given(junk=st.lists(st.tuples(ANY, st.booleans()), min_size=1, max_size=4))
def test_any_message_of_the_dialect_is_survived(ground, junk):
    for msg, stranger in junk:
        _take(ground, msg, ground.stranger if stranger else None)
    assert_still_takes(ground)


def _begin(client: VehicleClient, which: str):
    """An exchange the junk meets while it runs."""
    items = [MissionItemSpec(R.MAV_CMD_NAV_WAYPOINT, R.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                             35.08412, -106.61978, 0.0)]
    return {"arm": lambda: client.begin_arm(), "mode": lambda: client.begin_mode("GUIDED"),
            "upload": lambda: client.begin_upload(items),
            "fly": lambda: client.begin_fly_mission(items),
            "download": lambda: client.begin_download(),
            "request": lambda: client.begin_request_message("HOME_POSITION"),
            "command": lambda: client.begin_command(R.MAV_CMD_REQUEST_MESSAGE, 242),
            }[which]()


@FUZZ
@given(which=st.lists(st.sampled_from(["arm", "mode", "upload", "fly", "download", "request",
                                       "command"]), min_size=0, max_size=2),
       junk=st.lists(st.tuples(READ, st.integers(0, 2)), min_size=1, max_size=8))
def test_what_a_ground_station_reads_with_any_values_is_taken_or_refused(ground, which, junk):
    exchanges = [_begin(ground.client, w) for w in which]
    for msg, after in junk:
        _take(ground, msg)
        for _ in range(after):  # time goes by: the exchanges' timeouts and retries
            ground.service()
        _check_exchanges(exchanges)
    assert_still_takes(ground)
    _check_exchanges(exchanges)


# -- what the fuzzing found ---------------------------------------------------------------------

@pytest.mark.parametrize("values", [(math.nan, 0.0, 0.0, 0.0, 0.0, 0.0),
                                    (1.0, math.inf, 0.0, 0.0, 0.0, 0.0),
                                    (1.0, 2.0, 0.0, 0.0, -math.inf, 0.0),
                                    (1.0, 2.0, 0.0, 0.0, 0.0, math.nan)])
def test_a_position_that_is_no_number_is_refused_counted_and_logged(values, caplog):
    g = Ground()
    g.deliver(heartbeat())
    g.deliver(R.MAVLink_local_position_ned_message(0, 3.0, 4.0, -1.0, 0.0, 0.0, 0.0))
    before = g.client.state
    with caplog.at_level("WARNING", logger="gcs.station.mavclient"):
        g.deliver(R.MAVLink_local_position_ned_message(0, *values))
    assert g.client.state == before and g.client.pos_enu_m == (4.0, 3.0, 1.0)
    assert g.client.telemetry.rejected == 1
    line, = [r.getMessage() for r in caplog.records]
    assert line.startswith(f"vehicle {SYSID}: LOCAL_POSITION_NED dropped: ") and "finite" in line
    g.deliver(R.MAVLink_local_position_ned_message(0, 5.0, 6.0, -1.0, 0.0, 0.0, 0.0))
    assert g.client.state.pos_ned_m == (5.0, 6.0, -1.0)
