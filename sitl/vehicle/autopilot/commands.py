"""Modes and commands of the autopilot: SET_MODE and mode changes in ArduPilot numbering (and what
entering a mode resets), COMMAND_LONG / COMMAND_INT answered with COMMAND_ACK (the reason, as
STATUSTEXT, before it), arming and disarming, take-off, land, RTL and speed changes. The commands
of the other parts are handed on: mission start and current item to the mission executor, message
intervals and requested messages to the streams, DO_REPOSITION to the GUIDED targets. A command
whose parameter must be a number and is not (NaN, an infinity: :data:`FINITE_PARAMS`) is
refused with MAV_RESULT_DENIED.

:class:`Commands` has no state of its own: it changes the autopilot's mode, arming and hold state.
Every time is simulated seconds.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from vehicles.mavlink import CopterMode, MAVLinkMessage, RoverMode, mavlink
from sitl.vehicle.autopilot.guided import _Guided
from sitl.vehicle.autopilot.records import (COPTER_ARMABLE, FORCE_ARM_MAGIC, NavState,
                                            note_statustext, statustext)

if TYPE_CHECKING:
    from sitl.vehicle.autopilot.core import Autopilot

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
    """The mode changes and commands of one autopilot."""

    def __init__(self, autopilot: Autopilot) -> None:
        self.ap = autopilot
        self.is_copter = autopilot.is_copter

    # -- modes --------------------------------------------------------------------------------
    def on_set_mode(self, msg: MAVLinkMessage, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        ok, note = self.set_mode(int(msg.custom_mode), t_s, nav)
        result = mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_FAILED
        ack = mavlink.MAVLink_command_ack_message(mavlink.MAVLINK_MSG_ID_SET_MODE, result)
        return note_statustext(note, ok) + [ack]

    def set_mode(self, number: int, t_s: float, nav: NavState) -> tuple[bool, str]:
        """Change mode by ArduPilot number; returns (accepted, the reason or announcement)."""
        ap = self.ap
        modes = CopterMode if self.is_copter else RoverMode
        try:
            mode = modes(number)
        except ValueError:
            return False, f"Mode change to {number} failed: unknown mode"
        if mode == ap.mode:
            return True, ""
        if mode.name == "AUTO":
            ok, why = ap.mission_executor.can_enter_auto(nav)
            if not ok:
                return False, why
        ap.mode = mode
        self._enter(mode, t_s, nav)
        return True, f"Mode {mode.name}"

    def _enter(self, mode: CopterMode | RoverMode, t_s: float, nav: NavState) -> None:
        ap = self.ap
        ap.guided_targets.clear()
        ap.rtl_phase_land = False
        ap.hold_enu_m = nav.pos_enu_m
        if mode.name != "GUIDED":
            ap.taking_off_to_m = None
        if mode.name == "AUTO":
            ap.mission_executor.enter_auto(nav)

    # -- commands -----------------------------------------------------------------------------
    def on_command(self, msg: MAVLinkMessage, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """COMMAND_LONG or COMMAND_INT: the COMMAND_ACK with any STATUSTEXT before it and any
        answer after it."""
        counters = self.ap.counters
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

    def _command(self, cmd: int, p: list[float], pos: tuple[float, float, float, int], t_s: float,
                 nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        R = mavlink
        ap = self.ap
        values = (*p, *pos[:3])
        for i in FINITE_PARAMS.get(cmd, ()):
            if not math.isfinite(values[i]):
                return R.MAV_RESULT_DENIED, statustext(
                    R.MAV_SEVERITY_WARNING, f"Command {cmd}: param{i + 1} not finite")
        if cmd == R.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm_disarm(p[0] > 0.5, int(p[1]) == FORCE_ARM_MAGIC, t_s, nav)
        if cmd == R.MAV_CMD_DO_SET_MODE:
            ok, note = self.set_mode(int(p[1]), t_s, nav)
            return (R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED), note_statustext(note, ok)
        if cmd == R.MAV_CMD_NAV_TAKEOFF:
            return self._takeoff(pos[2], nav)
        if cmd == R.MAV_CMD_NAV_LAND:
            if not self.is_copter:
                return R.MAV_RESULT_UNSUPPORTED, []
            ok, note = self.set_mode(CopterMode.LAND, t_s, nav)
            return (R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED), note_statustext(note, ok)
        if cmd == R.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            ok, note = self.set_mode(CopterMode.RTL if self.is_copter else RoverMode.RTL, t_s, nav)
            return (R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED), note_statustext(note, ok)
        if cmd == R.MAV_CMD_MISSION_START:
            return ap.mission_executor.start(int(p[0]), t_s, nav)
        if cmd == R.MAV_CMD_DO_SET_MISSION_CURRENT:
            return ap.mission_executor.set_current(int(p[0]), nav)
        if cmd == R.MAV_CMD_SET_MESSAGE_INTERVAL:
            return ap.streams.set_interval(int(p[0]), p[1], t_s), []
        if cmd == R.MAV_CMD_GET_MESSAGE_INTERVAL:
            return ap.streams.get_interval(int(p[0]))
        if cmd == R.MAV_CMD_REQUEST_MESSAGE:
            msg = ap.streams.build(int(p[0]), t_s, nav)
            return (R.MAV_RESULT_ACCEPTED, [msg]) if msg is not None else (R.MAV_RESULT_UNSUPPORTED, [])
        if cmd == R.MAV_CMD_GET_HOME_POSITION:
            return R.MAV_RESULT_ACCEPTED, [ap.streams.build(R.MAVLINK_MSG_ID_HOME_POSITION,
                                                            t_s, nav)]
        if cmd == R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return R.MAV_RESULT_ACCEPTED, [ap.streams.build(R.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                                            t_s, nav)]
        if cmd == R.MAV_CMD_DO_REPOSITION:
            return ap.guided_targets.reposition(pos, nav)
        if cmd == R.MAV_CMD_DO_CHANGE_SPEED:
            if p[1] <= 0:
                return R.MAV_RESULT_DENIED, []
            ap.speed_override_mps = float(p[1])
            return R.MAV_RESULT_ACCEPTED, []
        return R.MAV_RESULT_UNSUPPORTED, []

    # -- arming and take-off -------------------------------------------------------------------
    def _arm_disarm(self, arm: bool, force: bool, t_s: float,
                    nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        R = mavlink
        ap = self.ap
        if arm == ap.armed:
            return R.MAV_RESULT_ACCEPTED, []
        if arm:
            if self.is_copter and ap.mode not in COPTER_ARMABLE and not force:
                return R.MAV_RESULT_FAILED, statustext(R.MAV_SEVERITY_CRITICAL,
                                                       "Arm: Mode not armable")
            ap.armed = True
            ap.landed_since_s = t_s
            ap.hold_enu_m = nav.pos_enu_m
            return R.MAV_RESULT_ACCEPTED, statustext(R.MAV_SEVERITY_INFO, "Arming motors")
        if self.is_copter and not nav.on_ground and not force:
            return R.MAV_RESULT_FAILED, statustext(R.MAV_SEVERITY_CRITICAL,
                                                   "Disarm: vehicle is flying")
        return R.MAV_RESULT_ACCEPTED, self.disarm("Disarming motors")

    def disarm(self, why: str) -> list[MAVLinkMessage]:
        """Disarm now (a command, a landing, the failsafe), saying ``why``."""
        ap = self.ap
        ap.armed = False
        ap.taking_off_to_m = None
        ap.guided_targets.clear()
        return statustext(mavlink.MAV_SEVERITY_INFO, why)

    def _takeoff(self, alt_m: float, nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        R = mavlink
        ap = self.ap
        if not self.is_copter:
            return R.MAV_RESULT_UNSUPPORTED, []
        if ap.mode != CopterMode.GUIDED or not ap.armed:
            return R.MAV_RESULT_FAILED, statustext(R.MAV_SEVERITY_WARNING,
                                                   "Takeoff needs GUIDED and armed")
        if not nav.on_ground:
            return R.MAV_RESULT_FAILED, []
        alt = alt_m if alt_m > 0 else (ap.spec.altitude_m or 1.0)
        ap.taking_off_to_m = alt
        x, y, _ = nav.pos_enu_m
        ap.guided_targets.current = _Guided(target_enu_m=(x, y, alt))
        return R.MAV_RESULT_ACCEPTED, statustext(R.MAV_SEVERITY_INFO, f"Takeoff to {alt:.1f} m")
