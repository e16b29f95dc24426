"""The ground station's procedures with a vehicle, built as exchanges.

Owns the builders of the exchanges a client submits with its ``begin_*`` methods (and its
waiting calls): a mode change until the heartbeat shows it, arming and disarming, a copter's
take-off, a stream rate, a requested message, a mission upload with the vehicle's home as item
0, a mission flown from item 1 in AUTO, a mission cleared, a parameter read or set. Each
function returns a new, not yet submitted :mod:`gcs.station.exchanges` exchange (or its steps,
for a :class:`~gcs.station.exchanges.Chain`); nothing here sends or reads a clock.

A step that is made when its turn comes is a function of the client typed as the narrow
:class:`~gcs.station.clientport.ClientPort` (it reads the vehicle's ``state`` and addresses
``target_sysid()``/``target_component``); this module does not import the client
(:class:`~gcs.station.mavclient.VehicleClient`), which imports it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence

from vehicles.mavlink import MAVLinkMessage, mavlink, mode_number

from gcs.station.exchanges import (HEARTBEAT_WAIT_S, RESPONSE_TIMEOUT_S, Chain, Command,
                                   Exchange, MessageWait, MissionUpload, Request, StateWait,
                                   VehicleError)
from gcs.station.missionitems import MissionItemSpec

if TYPE_CHECKING:
    from gcs.station.clientport import ClientPort


# -- modes and arming -------------------------------------------------------------------------
def mode_steps(name: str, timeout_s: float) -> list:
    """DO_SET_MODE to the ArduPilot mode ``name`` for the vehicle's type, then until the
    heartbeat shows it."""
    def command(client: "ClientPort") -> Exchange:
        number = mode_number(client.state.mav_type, name)
        if number is None:
            raise VehicleError(f"vehicle {client.target_sysid()}: no mode {name!r} for its "
                               f"type")
        return Command(mavlink.MAV_CMD_DO_SET_MODE,
                       (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number))

    def shown(client: "ClientPort") -> Exchange:
        number = mode_number(client.state.mav_type, name)
        return StateWait(lambda s: s.custom_mode == number, timeout_s, f"mode {name}")
    return [command, shown]


def mode_change(name: str, timeout_s: float = HEARTBEAT_WAIT_S) -> Chain:
    """The change to mode ``name``; its ``what`` is ``"mode NAME"``."""
    return Chain(f"mode {name}", mode_steps(name, timeout_s))


def arm_steps(arm: bool, force: bool, timeout_s: float) -> list:
    return [Command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1 if arm else 0,
                                                           21196 if force else 0)),
            StateWait((lambda s: s.armed) if arm else (lambda s: not s.armed), timeout_s,
                      "armed heartbeat" if arm else "disarmed heartbeat")]


def arming(arm: bool, force: bool = False, timeout_s: float = HEARTBEAT_WAIT_S) -> Chain:
    """Arm (or disarm) until the heartbeat shows it; its ``what`` is ``"arm"``/``"disarm"``."""
    return Chain("arm" if arm else "disarm", arm_steps(arm, force, timeout_s))


# -- take-off ---------------------------------------------------------------------------------
def takeoff_command(alt_m: float) -> Command:
    """NAV_TAKEOFF to ``alt_m`` above home."""
    return Command(mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, alt_m))


def take_off(alt_m: float, timeout_s: float = 30.0, tolerance_m: float = 0.15) -> Chain:
    """A copter's take-off as a ground station does it: GUIDED, arm, NAV_TAKEOFF, until the
    relative altitude is within ``tolerance_m`` of ``alt_m``."""
    return Chain("take-off", [
        *mode_steps("GUIDED", HEARTBEAT_WAIT_S), *arm_steps(True, False, HEARTBEAT_WAIT_S), takeoff_command(alt_m),
        StateWait(lambda s: (s.relative_alt_m or 0.0) > alt_m - tolerance_m, timeout_s,
                  f"take-off to {alt_m:g} m")])


# -- messages ---------------------------------------------------------------------------------
def message_interval(message: str, interval_s: float) -> Command:
    """Stream ``message`` every ``interval_s`` (<= 0 stops it)."""
    mid = getattr(mavlink, f"MAVLINK_MSG_ID_{message}")
    return Command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                   (mid, interval_s * 1e6 if interval_s > 0 else -1), what=f"{message} interval")


def request_message_steps(message: str, timeout_s: float) -> list:
    mid = getattr(mavlink, f"MAVLINK_MSG_ID_{message}")
    return [Command(mavlink.MAV_CMD_REQUEST_MESSAGE, (mid,)),
            MessageWait(lambda m: m.get_type() == message, timeout_s, f"{message} after request")]


def request_message(message: str, timeout_s: float = RESPONSE_TIMEOUT_S) -> Chain:
    """REQUEST_MESSAGE for one message; the result is the message."""
    return Chain(f"request {message}", request_message_steps(message, timeout_s))


# -- missions ---------------------------------------------------------------------------------
def set_current(seq: int) -> Command:
    return Command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, (seq,))


def upload_steps(items: Sequence[MissionItemSpec], home: MissionItemSpec | None,
                 vehicle_home_known: bool) -> list:
    """The steps of a mission upload: when neither ``home`` nor the vehicle's home is
    known, HOME_POSITION is asked for first (item 0 carries it, as QGroundControl sends
    it; without an answer item 0 goes empty)."""
    steps: list = []
    if home is None and not vehicle_home_known:
        steps.append(Chain("home", request_message_steps("HOME_POSITION", RESPONSE_TIMEOUT_S)))

    def upload(client: "ClientPort") -> Exchange:
        h = home
        if h is None:
            g = client.state.home or (0.0, 0.0, 0.0)
            h = MissionItemSpec(mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_INT, *g)
        return MissionUpload(items, h)
    return steps + [upload]


def mission_upload(items: Sequence[MissionItemSpec], home: MissionItemSpec | None,
                   vehicle_home_known: bool) -> Chain:
    """Upload ``items`` as items 1..n (see :class:`~gcs.station.exchanges.MissionUpload`)."""
    steps = upload_steps(items, home, vehicle_home_known)
    return Chain("mission upload", steps, tolerate=_home_unknown if len(steps) > 1 else None)


def fly_mission(items: Sequence[MissionItemSpec], vehicle_home_known: bool) -> Chain:
    """Fly ``items`` as a ground station starts a new mission: upload them, restart at
    item 1 (ArduPilot keeps the index it had before an upload) and, if the vehicle is not
    in it, AUTO; its ``what`` is ``"path upload"``."""
    steps = upload_steps(items, None, vehicle_home_known)
    tolerate = _home_unknown if len(steps) > 1 else None
    steps.append(Command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, (1,)))
    steps.append(lambda c: None if c.state.mode == "AUTO" else
                 Chain("mode AUTO", mode_steps("AUTO", HEARTBEAT_WAIT_S)))
    return Chain("path upload", steps, tolerate=tolerate)


def mission_clear() -> Request:
    """MISSION_CLEAR_ALL until its MISSION_ACK (the result, accepted or not)."""
    return Request(lambda c: mavlink.MAVLink_mission_clear_all_message(c.target_sysid(),
                                                                       c.target_component, 0),
                   lambda m: m.get_type() == "MISSION_ACK", "MISSION_ACK")


def _home_unknown(index: int, error: VehicleError) -> bool:
    """An upload goes on without the vehicle's home (step 0 asks for it), item 0 empty."""
    return index == 0


# -- parameters -------------------------------------------------------------------------------
def param_read(name: str) -> Request:
    """PARAM_REQUEST_READ by name until its PARAM_VALUE (the result)."""
    return Request(lambda c: mavlink.MAVLink_param_request_read_message(
        c.target_sysid(), c.target_component, name.encode(), -1),
        lambda m: _param_is(m, name), f"parameter {name}")


def param_write(name: str, value: float) -> Request:
    """PARAM_SET until the PARAM_VALUE echo (the result: the value the vehicle kept)."""
    return Request(lambda c: mavlink.MAVLink_param_set_message(
        c.target_sysid(), c.target_component, name.encode(), value,
        mavlink.MAV_PARAM_TYPE_REAL32),
        lambda m: _param_is(m, name), f"parameter {name}")


def _param_is(msg: MAVLinkMessage, name: str) -> bool:
    if msg.get_type() != "PARAM_VALUE":
        return False
    pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode("ascii", "replace")
    return pid.rstrip("\x00") == name
