"""The ground station's MAVLink exchanges as state machines: nothing waits, every timeout and
retry is on the time the caller passes in, and the same exchanges fly a SITL vehicle when
stepped a round at a time."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import pytest

from gcs.station import procedures
from gcs.station.clientport import ClientPort
from gcs.station.exchangequeue import ExchangeQueue
from gcs.station.exchanges import (COMMAND_RETRIES, Command, CommandRefused, ExchangeStatus,
                                   MissionUpload, VehicleError, VehicleTimeout)
from gcs.station.mavclient import VehicleClient
from gcs.station.missionitems import MissionItemSpec, waypoints_from_enu
from gcs.station.telemetry import VehicleState
from sitl.sim.harness import Harness
from vehicles.clock import round_time_s
from vehicles.mavlink import mavlink

VEHICLE = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)


class Wire:
    """A link that only keeps what is sent on it (the vehicle's answers are handed in)."""

    def __init__(self) -> None:
        self.sent = []

    def send(self, msg) -> bool:
        self.sent.append(msg)
        return True


def _from_vehicle(msg):
    msg.pack(VEHICLE)
    return msg


def _heartbeat(custom_mode: int = 0, armed: bool = False):
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | \
        (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return _from_vehicle(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, custom_mode,
        mavlink.MAV_STATE_ACTIVE, 3))


def _ack(command: int, result: int = mavlink.MAV_RESULT_ACCEPTED):
    return _from_vehicle(mavlink.MAVLink_command_ack_message(command, result))


@pytest.fixture
def client():
    c = VehicleClient(Wire(), send_heartbeat=False)
    assert c.accept(_heartbeat(), 0.0) and c.sysid == 2
    return c


def _commands(client):
    return [m for m in client.link.sent if m.get_type() == "COMMAND_LONG"]


def test_a_command_goes_out_at_once_and_again_on_the_callers_clock_until_acked(client):
    arm = client.begin_arm()
    first, = _commands(client)
    assert first.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and first.confirmation == 0
    client.service(1.0)  # within the 1.5 s answer timeout: nothing new
    assert len(_commands(client)) == 1 and arm.status is ExchangeStatus.ACTIVE
    client.service(1.6)
    assert [m.confirmation for m in _commands(client)] == [0, 1]
    client.accept(_ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM), 1.7)
    assert not arm.finished  # armed only once the heartbeat says so
    client.accept(_heartbeat(armed=True), 2.0)
    assert arm.ok and arm.ended_s == 2.0


def test_a_refused_command_and_one_never_answered_fail_with_their_reason(client):
    mode = client.begin_mode("AUTO")
    client.accept(_ack(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_RESULT_DENIED), 0.1)
    assert isinstance(mode.error, CommandRefused) and "DENIED" in str(mode.error)
    hold = client.begin_mode("HOLD")
    tries = COMMAND_RETRIES + 1
    for k in range(1, tries + 2):
        client.service(1.5 * k + 0.01)
    assert isinstance(hold.error, VehicleTimeout) and f"after {tries} tries" in str(hold.error)
    assert [m.confirmation for m in _commands(client)[1:]] == list(range(tries))


def test_exchanges_run_one_after_another_and_a_cancel_ends_them_all(client):
    first = client.begin_message_interval("SYS_STATUS", 1.0)
    second = client.begin_set_current(1)
    assert len(_commands(client)) == 1 and second.status is ExchangeStatus.WAITING
    client.accept(_ack(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL), 0.2)
    assert first.ok and second.status is ExchangeStatus.ACTIVE
    assert _commands(client)[-1].command == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT
    client.cancel("the mission ended")
    assert isinstance(second.error, VehicleError) and not client.busy


@dataclass(slots=True)
class PortOnly:
    """The six members of :class:`ClientPort` and nothing else: no ``accept``, ``service``,
    ``submit`` or ``begin_*``, no telemetry, no clock."""

    link: Wire = field(default_factory=Wire)
    sysid: int | None = 2
    target_component: int = mavlink.MAV_COMP_ID_AUTOPILOT1
    state: VehicleState = field(
        default_factory=lambda: VehicleState(sysid=2, mav_type=mavlink.MAV_TYPE_GROUND_ROVER))

    def target_sysid(self) -> int:
        assert self.sysid is not None
        return self.sysid

    def last_warning(self) -> str:
        return "PreArm: hold"


def test_exchanges_and_procedures_need_only_the_narrow_client_port():
    port = PortOnly()
    typed: ClientPort = port  # what the parts are typed against
    queue = ExchangeQueue(typed)
    # a procedure (a chain: DO_SET_MODE, then until the heartbeat shows it), queued
    mode = queue.submit(procedures.mode_change("GUIDED"), 0.0)
    upload = queue.submit(MissionUpload([MissionItemSpec.waypoint(1.0, 2.0, 3.0)],
                                        MissionItemSpec.waypoint(0.0, 0.0, 0.0)), 0.0)
    set_mode, = port.link.sent
    assert set_mode.target_system == 2 and set_mode.param2 == 15  # rover GUIDED
    queue.on_message(_ack(mavlink.MAV_CMD_DO_SET_MODE), 0.1)
    assert not mode.finished and upload.status is ExchangeStatus.WAITING
    port.state = replace(port.state, custom_mode=15)
    queue.on_message(_heartbeat(15), 0.5)
    assert mode.ok and upload.status is ExchangeStatus.ACTIVE
    assert port.link.sent[-1].get_type() == "MISSION_COUNT"
    for seq in (0, 1):
        queue.on_message(_from_vehicle(mavlink.MAVLink_mission_request_int_message(
            255, 190, seq, mavlink.MAV_MISSION_TYPE_MISSION)), 0.6 + seq / 10)
    queue.on_time(5.0)  # no answer to the last item for a while: it goes again
    queue.on_message(_from_vehicle(mavlink.MAVLink_mission_ack_message(
        255, 190, mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_TYPE_MISSION)), 5.1)
    assert upload.ok and not queue
    items = [m for m in port.link.sent if m.get_type() == "MISSION_ITEM_INT"]
    assert [m.seq for m in items] == [0, 1, 1] and items[1].x == 10_000_000
    assert all(m.target_system == 2 for m in items)
    # a refusal carries the vehicle's latest warning
    arm = queue.submit(Command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,)), 6.0)
    queue.on_message(_ack(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_DENIED), 6.1)
    assert isinstance(arm.error, CommandRefused) and "PreArm: hold" in str(arm.error)


def test_a_path_flown_by_exchanges_stepped_a_round_at_a_time(paper):
    """The ground station's way: a round takes what the vehicle sent, services the client,
    and never waits; the vehicle steps a quantum with what was sent before."""
    harness = Harness(paper)
    link = harness.link("ugv")
    ugv = VehicleClient(link)
    waypoints = waypoints_from_enu(paper.world.origin, [(1.0, 2.0), (2.2, 4.5)])
    fly = None
    for index in range(400):
        t0 = round_time_s(index)
        inbound = link.take()
        harness.run_to(round_time_s(index + 1))
        for msg in inbound:
            ugv.accept(msg, t0)
        ugv.service(t0)
        if fly is None and ugv.sysid is not None:
            arm = ugv.begin_arm()
            fly = ugv.begin_fly_mission(waypoints)
        if fly is not None and fly.finished:
            break
    assert arm.ok and fly.ok, (arm, fly)
    vehicle = harness.vehicles["ugv"]
    # the two waypoints after home (item 0, which the server keeps apart)
    assert vehicle.autopilot.mode_name == "AUTO" and len(vehicle.autopilot.mission.items) == 2
    # each request waited a round for its answer: the count, three items (home first), the
    # restart at item 1 and the mode change take rounds, not physics steps
    assert fly.ended_s - fly.started_s >= 5 * 2 * round_time_s(1)
