"""Mission execution in AUTO: progress through the mission stored by the mission protocol
(:mod:`sitl.vehicle.mission`), item by item (take-off, waypoints with their acceptance radius and
hold time, speed changes, land, RTL), with MISSION_CURRENT and MISSION_ITEM_REACHED; MISSION_START,
MAV_CMD_DO_SET_MISSION_CURRENT and MISSION_SET_CURRENT; a new mission replacing the old.

:class:`MissionExecutor` owns the progress (a :class:`_MissionRun`), the memo of the current
item's target, and the items reached since the harness last asked. It reads the flight state
through a :class:`FlightView` and changes it through the core's callables (AUTO itself is asked
for with the core's ``set_mode``). Every time is simulated seconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from vehicles.mavlink import CopterMode, MAVLinkMessage, RoverMode, mavlink
from sitl.vehicle.mission import MissionItem, MissionServer
from sitl.vehicle.autopilot.flight_state import (CommandHandler, CommandPosition, FlightView,
                                                 HoldAt, NavSetpoint, PositionEnuM, SetMode,
                                                 SetpointOf, SetSpeedOverride)
from sitl.vehicle.autopilot.records import (IDLE, NavState, Setpoint, SetpointKind,
                                            note_statustext, statustext)
from sitl.vehicle.autopilot.tuning import Tuning


@dataclass
class _MissionRun:
    """Progress through the stored mission in AUTO."""

    current_seq: int = 0          # 0: no mission; 1..n: the item being flown
    complete: bool = False
    item_start_pos: tuple[float, float, float] | None = None
    hold_until_s: float | None = None
    landing: bool = False


def item_target(item: MissionItem, start: PositionEnuM, is_copter: bool) -> PositionEnuM:
    """Where ``item`` goes from ``start`` (where its vehicle began it)."""
    if item.target_enu_m is None:
        return start
    x, y, z = item.target_enu_m
    if not is_copter:
        return x, y, 0.0
    if z == 0.0:  # ArduPilot: altitude 0 means "keep the current altitude"
        z = start[2]
    return x, y, z


class MissionExecutor:
    """Flies the stored mission of one autopilot in AUTO and reports its progress.

    Its ports: ``flight`` and ``tuning`` (read only); ``set_mode``, ``hold_at``,
    ``set_speed_override`` and ``end_rtl_landing``, the core's, which change the flight state;
    ``setpoint_of``, ``hold_setpoint`` and ``rtl_setpoint`` (the setpoints the core makes) and
    ``speed_mps`` (the speed asked now)."""

    def __init__(self, flight: FlightView, tuning: Tuning, is_copter: bool,
                 mission: MissionServer, home_enu_m: PositionEnuM, takeoff_alt_m: float, *,
                 set_mode: SetMode, hold_at: HoldAt, set_speed_override: SetSpeedOverride,
                 end_rtl_landing: Callable[[], None], setpoint_of: SetpointOf,
                 hold_setpoint: NavSetpoint, rtl_setpoint: NavSetpoint,
                 speed_mps: Callable[[], float]) -> None:
        self.flight = flight
        self.tuning = tuning
        self.is_copter = is_copter
        self.mission = mission  # the autopilot's MissionServer: read every step
        self.home_enu_m = home_enu_m
        #: the altitude of a take-off item that names none (m)
        self.takeoff_alt_m = takeoff_alt_m
        self._set_mode = set_mode
        self._hold_at = hold_at
        self._set_speed_override = set_speed_override
        self._end_rtl_landing = end_rtl_landing
        self._setpoint_of = setpoint_of
        self._hold_setpoint = hold_setpoint
        self._rtl_setpoint = rtl_setpoint
        self._speed_mps = speed_mps
        self.run = _MissionRun()
        self._reached_now: list[int] = []
        self._target_memo: tuple[MissionItem, tuple, tuple[float, float, float]] | None = None

    def command_handlers(self) -> dict[int, CommandHandler]:
        """The commands this part answers (handed on by :mod:`.commands`)."""
        return {mavlink.MAV_CMD_MISSION_START: self._cmd_mission_start,
                mavlink.MAV_CMD_DO_SET_MISSION_CURRENT: self._cmd_set_current}

    def _cmd_mission_start(self, params: list[float], pos: CommandPosition, t_s: float,
                           nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        return self.start(int(params[0]), t_s, nav)

    def _cmd_set_current(self, params: list[float], pos: CommandPosition, t_s: float,
                         nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        return self.set_current(int(params[0]), nav)

    # -- entering AUTO, and choosing the item ---------------------------------------------------
    def can_enter_auto(self, nav: NavState) -> tuple[bool, str]:
        """Whether the core may enter AUTO (and why not)."""
        if not self.mission.items:
            return False, "Mode change to AUTO failed: no mission"
        if self.is_copter and self.flight.armed and nav.on_ground:
            seq = 1 if self.run.complete or self.run.current_seq == 0 else self.run.current_seq
            if self.mission.items[seq - 1].command != mavlink.MAV_CMD_NAV_TAKEOFF:
                return False, "Auto: Missing Takeoff Cmd"
        return True, ""

    def enter_auto(self, nav: NavState) -> None:
        """AUTO resumes the current item, or starts over at item 1 after the end."""
        if self.run.complete or self.run.current_seq == 0:
            self.run = _MissionRun(current_seq=1)
        self.start_item(nav)

    def start(self, first: int, t_s: float, nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        """MAV_CMD_MISSION_START from item ``first`` (0: where it stands)."""
        if first >= 1 and first <= len(self.mission.items):
            self.run = _MissionRun(current_seq=first)
        ok, note = self._set_mode(CopterMode.AUTO if self.is_copter else RoverMode.AUTO, t_s, nav)
        if ok and first >= 1:
            self.start_item(nav)
        return (mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_FAILED), \
            note_statustext(note, ok)

    def set_current(self, seq: int, nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        if not 1 <= seq <= len(self.mission.items):
            return mavlink.MAV_RESULT_DENIED, []
        self.run = _MissionRun(current_seq=seq)
        self.start_item(nav)
        return mavlink.MAV_RESULT_ACCEPTED, [self.mission_current()]

    # -- mission protocol ----------------------------------------------------------------------
    def on_mission(self, msg: MAVLinkMessage, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        if msg.get_type() == "MISSION_SET_CURRENT":
            result, out = self.set_current(int(msg.seq), nav)
            return out
        out, replaced, note = self.mission.handle(msg, t_s, self.home_enu_m,
                                                  self.run.current_seq)
        if note:
            sev = mavlink.MAV_SEVERITY_INFO if replaced is not None else mavlink.MAV_SEVERITY_WARNING
            out = statustext(sev, note) + out
        if replaced is not None:
            out = out + self._mission_replaced(t_s, nav)
        return out

    def _mission_replaced(self, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """A new mission restarts at item 1 (in AUTO the vehicle flies it at once)."""
        n = len(self.mission.items)
        self.run = _MissionRun(current_seq=1 if n else 0)
        out = statustext(mavlink.MAV_SEVERITY_INFO, f"Mission: {n} items") if n else []
        if self.flight.mode_name == "AUTO":
            if n:
                self.start_item(nav)
            else:
                self._hold_at(nav.pos_enu_m)
        return out + [self.mission_current()]

    def mission_current(self) -> MAVLinkMessage:
        R = mavlink
        n = len(self.mission.items)
        auto = self.flight.mode_name == "AUTO"
        if n == 0:
            state = R.MISSION_STATE_NO_MISSION
        elif self.run.complete:
            state = R.MISSION_STATE_COMPLETE
        elif auto:
            state = R.MISSION_STATE_ACTIVE
        else:
            state = R.MISSION_STATE_PAUSED if self.run.current_seq > 1 else R.MISSION_STATE_NOT_STARTED
        seq = self.run.current_seq if n else 0
        return R.MAVLink_mission_current_message(seq, n + 1, state, 1 if auto else 2)

    # -- the current item and its target -------------------------------------------------------
    def current_item(self) -> MissionItem | None:
        seq = self.run.current_seq
        if self.run.complete or not 1 <= seq <= len(self.mission.items):
            return None
        return self.mission.items[seq - 1]

    def start_item(self, nav: NavState) -> None:
        self.run.item_start_pos = nav.pos_enu_m
        self.run.hold_until_s = None
        self.run.landing = False

    def _item_target(self, item: MissionItem, nav: NavState) -> tuple[float, float, float]:
        """Where ``item`` goes; the same tuple again while item and start hold, so that the
        setpoint made of it is reused (see :class:`SetpointMemo`)."""
        start = self.run.item_start_pos or nav.pos_enu_m
        memo = self._target_memo
        if memo is not None and memo[0] is item and memo[1] is start:
            return memo[2]
        target = item_target(item, start, self.is_copter)
        self._target_memo = (item, start, target)
        return target

    # -- per step ---------------------------------------------------------------------------
    def setpoint(self, nav: NavState) -> Setpoint:
        """The setpoint in AUTO: the current item's, or the hold when the mission is done."""
        item = self.current_item()
        if item is None:
            return self._hold_setpoint(nav)
        cmd = item.command
        R = mavlink
        speed = self._speed_mps()
        if cmd == R.MAV_CMD_NAV_TAKEOFF:
            x, y, _ = self.run.item_start_pos or nav.pos_enu_m
            alt = item.z if item.z > 0 else self.takeoff_alt_m
            return Setpoint(SetpointKind.POSITION, (x, y, alt))
        if cmd == R.MAV_CMD_NAV_WAYPOINT:
            if self.is_copter and nav.on_ground:
                return IDLE
            return self._setpoint_of(SetpointKind.POSITION, self._item_target(item, nav),
                                     speed_mps=speed)
        if cmd == R.MAV_CMD_NAV_LAND:
            x, y, z = self._item_target(item, nav)
            if self.run.landing or math.hypot(nav.pos_enu_m[0] - x, nav.pos_enu_m[1] - y) \
                    <= self.tuning.wp_radius_m:
                self.run.landing = True
                return Setpoint(SetpointKind.LAND, (x, y, 0.0))
            return Setpoint(SetpointKind.POSITION, (x, y, nav.pos_enu_m[2]), speed_mps=speed)
        if cmd == R.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._rtl_setpoint(nav)
        return self._hold_setpoint(nav)

    def progress(self, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """After a physics step in AUTO, armed: advance past the current item once it is done."""
        item = self.current_item()
        if item is None:
            return []
        R = mavlink
        cmd = item.command
        x, y, z = nav.pos_enu_m
        if cmd == R.MAV_CMD_DO_CHANGE_SPEED:
            if item.params[1] > 0:
                self._set_speed_override(item.params[1])
            return self._advance(t_s, nav, reached=False)
        if cmd == R.MAV_CMD_NAV_TAKEOFF:
            alt = item.z if item.z > 0 else self.takeoff_alt_m
            if not self.is_copter or z >= alt - 0.1:
                return self._advance(t_s, nav)
            return []
        if cmd == R.MAV_CMD_NAV_WAYPOINT:
            tx, ty, tz = self._item_target(item, nav)
            radius = item.params[1] if item.params[1] > 0 else self.tuning.wp_radius_m
            if math.hypot(tx - x, ty - y) > radius or (self.is_copter and abs(tz - z) > 0.2):
                return []
            if self.run.hold_until_s is None:  # param1 NaN (MAVLink's "unset"): no hold;
                # max(NaN, 0) is NaN, and a NaN hold would never end
                hold_s = item.params[0] if item.params[0] > 0 else 0.0
                self.run.hold_until_s = t_s + hold_s
            if t_s >= self.run.hold_until_s:
                return self._advance(t_s, nav)
            return []
        if cmd in (R.MAV_CMD_NAV_LAND, R.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            hx, hy, _ = self.home_enu_m
            done = nav.on_ground and (self.run.landing or self.flight.rtl_phase_land) \
                if self.is_copter else cmd == R.MAV_CMD_NAV_RETURN_TO_LAUNCH and \
                math.hypot(hx - x, hy - y) <= self.tuning.wp_radius_m
            return self._advance(t_s, nav) if done else []
        return []

    def _advance(self, t_s: float, nav: NavState, reached: bool = True) -> list[MAVLinkMessage]:
        seq = self.run.current_seq
        out: list[MAVLinkMessage] = []
        if reached:
            out.append(mavlink.MAVLink_mission_item_reached_message(seq))
            out += statustext(mavlink.MAV_SEVERITY_INFO, f"Reached command #{seq}")
            self._reached_now.append(seq)
        if seq >= len(self.mission.items):
            self.run.complete = True
            item = self.mission.items[seq - 1]
            self._hold_at(self._item_target(item, nav)
                          if item.command == mavlink.MAV_CMD_NAV_WAYPOINT else nav.pos_enu_m)
            out += statustext(mavlink.MAV_SEVERITY_INFO, "Mission complete")
        else:
            self.run.current_seq = seq + 1
            self.start_item(nav)
        self._end_rtl_landing()
        return out + [self.mission_current()]

    def at_takeoff(self) -> bool:
        """The current item (of a mission not done) is a take-off."""
        item = self.current_item()
        return not self.run.complete and item is not None and \
            item.command == mavlink.MAV_CMD_NAV_TAKEOFF

    def take_reached(self) -> list[int]:
        """Mission items reached since the last call (for harness bookkeeping)."""
        out, self._reached_now = self._reached_now, []
        return out
