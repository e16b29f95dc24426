"""Mission execution in AUTO: progress through the mission stored by the mission protocol
(:mod:`sitl.vehicle.mission`), item by item (take-off, waypoints with their acceptance radius and
hold time, speed changes, land, RTL), with MISSION_CURRENT and MISSION_ITEM_REACHED; MISSION_START,
MAV_CMD_DO_SET_MISSION_CURRENT and MISSION_SET_CURRENT; a new mission replacing the old; and the
copter's landing and disarm, after a landing or ``DISARM_DELAY`` seconds armed on the ground.

:class:`MissionExecutor` owns the progress (a :class:`_MissionRun`), the memo of the current
item's target, and the items reached since the harness last asked. Every time is simulated
seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from vehicles.mavlink import CopterMode, MAVLinkMessage, RoverMode, mavlink
from sitl.vehicle.mission import MissionItem
from sitl.vehicle.autopilot.records import (IDLE, NavState, Setpoint, SetpointKind,
                                            note_statustext, statustext)

if TYPE_CHECKING:
    from sitl.vehicle.autopilot.core import Autopilot


@dataclass
class _MissionRun:
    """Progress through the stored mission in AUTO."""

    current_seq: int = 0          # 0: no mission; 1..n: the item being flown
    complete: bool = False
    item_start_pos: tuple[float, float, float] | None = None
    hold_until_s: float | None = None
    landing: bool = False


class MissionExecutor:
    """Flies the stored mission of one autopilot in AUTO and reports its progress."""

    def __init__(self, autopilot: Autopilot) -> None:
        self.ap = autopilot
        self.is_copter = autopilot.is_copter
        self.mission = autopilot.mission  # the same MissionServer: read every step
        self.run = _MissionRun()
        self._reached_now: list[int] = []
        self._target_memo: tuple[MissionItem, tuple, tuple[float, float, float]] | None = None

    # -- entering AUTO, and choosing the item ---------------------------------------------------
    def can_enter_auto(self, nav: NavState) -> tuple[bool, str]:
        if not self.mission.items:
            return False, "Mode change to AUTO failed: no mission"
        if self.is_copter and self.ap.armed and nav.on_ground:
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
        ok, note = self.ap.commands.set_mode(CopterMode.AUTO if self.is_copter else RoverMode.AUTO,
                                             t_s, nav)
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
        out, replaced, note = self.mission.handle(msg, t_s, self.ap.home_enu_m,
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
        if self.ap.mode_name == "AUTO":
            if n:
                self.start_item(nav)
            else:
                self.ap.hold_enu_m = nav.pos_enu_m
        return out + [self.mission_current()]

    def mission_current(self) -> MAVLinkMessage:
        R = mavlink
        n = len(self.mission.items)
        auto = self.ap.mode_name == "AUTO"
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
        setpoint made of it is reused (see Autopilot.setpoint_of)."""
        start = self.run.item_start_pos or nav.pos_enu_m
        memo = self._target_memo
        if memo is not None and memo[0] is item and memo[1] is start:
            return memo[2]
        target = self._resolve_target(item, start)
        self._target_memo = (item, start, target)
        return target

    def _resolve_target(self, item: MissionItem,
                        start: tuple[float, float, float]) -> tuple[float, float, float]:
        if item.target_enu_m is None:
            return start
        x, y, z = item.target_enu_m
        if not self.is_copter:
            return x, y, 0.0
        if z == 0.0:  # ArduPilot: altitude 0 means "keep the current altitude"
            z = start[2]
        return x, y, z

    # -- per step ---------------------------------------------------------------------------
    def setpoint(self, nav: NavState) -> Setpoint:
        """The setpoint in AUTO: the current item's, or the hold when the mission is done."""
        ap = self.ap
        item = self.current_item()
        if item is None:
            return ap.hold_setpoint(nav)
        cmd = item.command
        R = mavlink
        speed = ap.speed_mps
        if cmd == R.MAV_CMD_NAV_TAKEOFF:
            x, y, _ = self.run.item_start_pos or nav.pos_enu_m
            alt = item.z if item.z > 0 else (ap.spec.altitude_m or 1.0)
            return Setpoint(SetpointKind.POSITION, (x, y, alt))
        if cmd == R.MAV_CMD_NAV_WAYPOINT:
            if self.is_copter and nav.on_ground:
                return IDLE
            return ap.setpoint_of(SetpointKind.POSITION, self._item_target(item, nav),
                                  speed_mps=speed)
        if cmd == R.MAV_CMD_NAV_LAND:
            x, y, z = self._item_target(item, nav)
            if self.run.landing or math.hypot(nav.pos_enu_m[0] - x, nav.pos_enu_m[1] - y) \
                    <= ap.wp_radius_m:
                self.run.landing = True
                return Setpoint(SetpointKind.LAND, (x, y, 0.0))
            return Setpoint(SetpointKind.POSITION, (x, y, nav.pos_enu_m[2]), speed_mps=speed)
        if cmd == R.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ap.rtl_setpoint(nav)
        return ap.hold_setpoint(nav)

    def progress(self, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """After a physics step in AUTO, armed: advance past the current item once it is done."""
        item = self.current_item()
        if item is None:
            return []
        R = mavlink
        ap = self.ap
        cmd = item.command
        x, y, z = nav.pos_enu_m
        if cmd == R.MAV_CMD_DO_CHANGE_SPEED:
            if item.params[1] > 0:
                ap.speed_override_mps = item.params[1]
            return self._advance(t_s, nav, reached=False)
        if cmd == R.MAV_CMD_NAV_TAKEOFF:
            alt = item.z if item.z > 0 else (ap.spec.altitude_m or 1.0)
            if not self.is_copter or z >= alt - 0.1:
                return self._advance(t_s, nav)
            return []
        if cmd == R.MAV_CMD_NAV_WAYPOINT:
            tx, ty, tz = self._item_target(item, nav)
            radius = item.params[1] if item.params[1] > 0 else ap.wp_radius_m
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
            hx, hy, _ = ap.home_enu_m
            done = nav.on_ground and (self.run.landing or ap.rtl_phase_land) if self.is_copter \
                else cmd == R.MAV_CMD_NAV_RETURN_TO_LAUNCH and \
                math.hypot(hx - x, hy - y) <= ap.wp_radius_m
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
            self.ap.hold_enu_m = self._item_target(item, nav) \
                if item.command == mavlink.MAV_CMD_NAV_WAYPOINT else nav.pos_enu_m
            out += statustext(mavlink.MAV_SEVERITY_INFO, "Mission complete")
        else:
            self.run.current_seq = seq + 1
            self.start_item(nav)
        self.ap.rtl_phase_land = False
        return out + [self.mission_current()]

    def landing_and_disarm(self, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """Disarm after a landing, or after ``disarm_delay_s`` armed on the ground."""
        ap = self.ap
        if not nav.on_ground or ap.taking_off_to_m is not None:
            ap.landed_since_s = None
            return []
        mode_name = ap.mode_name
        landing = mode_name in ("LAND", "RTL") or self.run.landing or \
            (mode_name == "AUTO" and self.run.complete and ap.rtl_phase_land)
        if mode_name == "AUTO" and not self.run.complete and self.current_item() is not None \
                and self.current_item().command == mavlink.MAV_CMD_NAV_TAKEOFF:
            ap.landed_since_s = None
            return []
        if landing and nav.vel_enu_mps[2] >= -1e-3:
            return ap.commands.disarm("Land complete: disarming")
        if ap.landed_since_s is None:
            ap.landed_since_s = t_s
        if ap.disarm_delay_s > 0 and t_s - ap.landed_since_s >= ap.disarm_delay_s:
            return ap.commands.disarm("Auto disarmed")
        return []

    def take_reached(self) -> list[int]:
        """Mission items reached since the last call (for harness bookkeeping)."""
        out, self._reached_now = self._reached_now, []
        return out
