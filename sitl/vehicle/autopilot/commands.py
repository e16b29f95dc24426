"""Modes and commands of the autopilot: SET_MODE, COMMAND_LONG / COMMAND_INT answered with
COMMAND_ACK (the reason, as STATUSTEXT, before it), arming and disarming, take-off, land, RTL and
speed changes. Mode changes (and what entering a mode resets) are the core's: asked for through
its ``set_mode``. The commands of the other parts are handed on to the handlers the core gives
(mission start and current item to the mission executor, message intervals and requested
messages to the streams, DO_REPOSITION to the GUIDED targets). A command whose parameter must be
a number and is not (NaN, an infinity: :data:`FINITE_PARAMS`) is refused with MAV_RESULT_DENIED.

:class:`Commands` has no state of its own: it reads the flight state through a
:class:`FlightView` and changes it only through the core's callables. Every time is simulated
seconds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from vehicles.mavlink import CopterMode, MAVLinkMessage, RoverMode, mavlink
from sitl.vehicle.autopilot.flight_state import (Arm, CommandHandler, CommandPosition, Disarm,
                                                 FlightView, SetMode, SetSpeedOverride, TakeOff)
from sitl.vehicle.autopilot.records import (COPTER_ARMABLE, FORCE_ARM_MAGIC, NavState, _Counters,
                                            note_statustext, statustext)

#: The parameters each command needs finite, by index from 0 into (param1..param4, then the
#: position: param5..param7 of COMMAND_LONG, x * 1e-7, y * 1e-7, z of COMMAND_INT). MAVLink
#: sends every parameter as a float, the whole-number ones too (which are truncated, as
#: ArduPilot does); NaN or an infinity where a number is needed is refused with
#: MAV_RESULT_DENIED (the command is supported but its parameters are invalid) and a STATUSTEXT
#: naming the parameter, rather than reaching ``int()`` or the vehicle's setpoints.
FINITE_PARAMS: dict[int, tuple[int, ...]] = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: (0, 1),
    mavlink.MAV_CMD_DO_SET_MODE: (1,),
    mavlink.MAV_CMD_NAV_TAKEOFF: (6,),
    mavlink.MAV_CMD_MISSION_START: (0,),
    mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: (0,),
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: (0, 1),
    mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: (0,),
    mavlink.MAV_CMD_REQUEST_MESSAGE: (0,),
    mavlink.MAV_CMD_DO_REPOSITION: (4, 5, 6),
    mavlink.MAV_CMD_DO_CHANGE_SPEED: (1,),
}


class Commands:
    """The SET_MODE and commands of one autopilot.

    Its ports: ``flight`` (read only); ``set_mode``, ``arm``, ``disarm``, ``take_off`` and
    ``set_speed_override``, the core's, which change the flight state; ``handlers``, the
    commands of the other parts by MAV_CMD; ``counters``, where it counts the commands."""

    def __init__(self, flight: FlightView, is_copter: bool, takeoff_alt_m: float,
                 counters: _Counters, *, set_mode: SetMode, arm: Arm, disarm: Disarm,
                 take_off: TakeOff, set_speed_override: SetSpeedOverride,
                 handlers: Mapping[int, CommandHandler]) -> None:
        self.flight = flight
        self.is_copter = is_copter
        #: the altitude of a take-off that names none (m)
        self.takeoff_alt_m = takeoff_alt_m
        self.counters = counters
        self._set_mode = set_mode
        self._arm = arm
        self._disarm = disarm
        self._take_off = take_off
        self._set_speed_override = set_speed_override
        self._handlers = dict(handlers)

    # -- modes --------------------------------------------------------------------------------
    def on_set_mode(self, msg: MAVLinkMessage, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        ok, note = self._set_mode(int(msg.custom_mode), t_s, nav)
        result = mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_FAILED
        ack = mavlink.MAVLink_command_ack_message(mavlink.MAVLINK_MSG_ID_SET_MODE, result)
        return note_statustext(note, ok) + [ack]

    # -- commands -----------------------------------------------------------------------------
    def on_command(self, msg: MAVLinkMessage, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """COMMAND_LONG or COMMAND_INT: the COMMAND_ACK with any STATUSTEXT before it and any
        answer after it."""
        counters = self.counters
        counters.commands += 1
        cmd = int(msg.command)
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.get_type() == "COMMAND_INT":
            lat, lon, alt, frame = msg.x * 1e-7, msg.y * 1e-7, msg.z, int(msg.frame)
        else:
            lat, lon, alt, frame = msg.param5, msg.param6, msg.param7, \
                mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
        result, extra = self._command(cmd, p, (lat, lon, alt, frame), t_s, nav)
        if result == mavlink.MAV_RESULT_UNSUPPORTED:
            counters.unsupported_commands += 1
        ack = mavlink.MAVLink_command_ack_message(cmd, result, 0, 0, msg.get_srcSystem(),
                                                  msg.get_srcComponent())
        texts = [m for m in extra if m.get_type() == "STATUSTEXT"]  # the reason before the ACK,
        rest = [m for m in extra if m.get_type() != "STATUSTEXT"]   # as ArduPilot sends it
        return texts + [ack] + rest

    def _command(self, cmd: int, p: list[float], pos: CommandPosition, t_s: float,
                 nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        R = mavlink
        values = (*p, *pos[:3])
        for i in FINITE_PARAMS.get(cmd, ()):
            if not math.isfinite(values[i]):
                return R.MAV_RESULT_DENIED, statustext(
                    R.MAV_SEVERITY_WARNING, f"Command {cmd}: param{i + 1} not finite")
        if cmd == R.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm_disarm(p[0] > 0.5, int(p[1]) == FORCE_ARM_MAGIC, t_s, nav)
        if cmd == R.MAV_CMD_DO_SET_MODE:
            ok, note = self._set_mode(int(p[1]), t_s, nav)
            return (R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED), note_statustext(note, ok)
        if cmd == R.MAV_CMD_NAV_TAKEOFF:
            return self._takeoff(pos[2], nav)
        if cmd == R.MAV_CMD_NAV_LAND:
            if not self.is_copter:
                return R.MAV_RESULT_UNSUPPORTED, []
            ok, note = self._set_mode(CopterMode.LAND, t_s, nav)
            return (R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED), note_statustext(note, ok)
        if cmd == R.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            ok, note = self._set_mode(CopterMode.RTL if self.is_copter else RoverMode.RTL, t_s, nav)
            return (R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED), note_statustext(note, ok)
        if cmd == R.MAV_CMD_DO_CHANGE_SPEED:
            if p[1] <= 0:
                return R.MAV_RESULT_DENIED, []
            self._set_speed_override(float(p[1]))
            return R.MAV_RESULT_ACCEPTED, []
        handler = self._handlers.get(cmd)  # another part's command
        if handler is not None:
            return handler(p, pos, t_s, nav)
        return R.MAV_RESULT_UNSUPPORTED, []

    # -- arming and take-off -------------------------------------------------------------------
    def _arm_disarm(self, arm: bool, force: bool, t_s: float,
                    nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        R = mavlink
        flight = self.flight
        if arm == flight.armed:
            return R.MAV_RESULT_ACCEPTED, []
        if arm:
            if self.is_copter and flight.mode not in COPTER_ARMABLE and not force:
                return R.MAV_RESULT_FAILED, statustext(R.MAV_SEVERITY_CRITICAL,
                                                       "Arm: Mode not armable")
            self._arm(t_s, nav)
            return R.MAV_RESULT_ACCEPTED, statustext(R.MAV_SEVERITY_INFO, "Arming motors")
        if self.is_copter and not nav.on_ground and not force:
            return R.MAV_RESULT_FAILED, statustext(R.MAV_SEVERITY_CRITICAL,
                                                   "Disarm: vehicle is flying")
        return R.MAV_RESULT_ACCEPTED, self._disarm("Disarming motors")

    def _takeoff(self, alt_m: float, nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        R = mavlink
        flight = self.flight
        if not self.is_copter:
            return R.MAV_RESULT_UNSUPPORTED, []
        if flight.mode != CopterMode.GUIDED or not flight.armed:
            return R.MAV_RESULT_FAILED, statustext(R.MAV_SEVERITY_WARNING,
                                                   "Takeoff needs GUIDED and armed")
        if not nav.on_ground:
            return R.MAV_RESULT_FAILED, []
        alt = alt_m if alt_m > 0 else self.takeoff_alt_m
        x, y, _ = nav.pos_enu_m
        self._take_off((x, y, alt))
        return R.MAV_RESULT_ACCEPTED, statustext(R.MAV_SEVERITY_INFO, f"Takeoff to {alt:.1f} m")
