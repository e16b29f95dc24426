"""An ArduPilot-style autopilot for a simulated quadrotor or rover (DESIGN section 4).

Modes in ArduPilot numbering, arming, COMMAND_LONG / COMMAND_INT with COMMAND_ACK, take-off, land,
RTL, the mission protocol (:mod:`sitl.vehicle.mission`) and mission execution with MISSION_CURRENT and
MISSION_ITEM_REACHED, GUIDED position and velocity targets (velocity targets expire after 3 s),
message streams settable with SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM, STATUSTEXT events and
the GCS failsafe. Every time is simulated seconds.

No I/O: the :class:`Autopilot` is fed decoded MAVLink messages and the vehicle's navigation state
with the simulated time, and returns the messages to send and the setpoint the low-level
controller should track.
"""

from __future__ import annotations

import enum
import math
import zlib
from dataclasses import dataclass

from vehicles.frames import (enu_to_geodetic, enu_to_ned, geodetic_to_enu, ned_to_enu,
                             yaw_enu_to_heading)
from vehicles.mavlink import (IGNORE_POSITION, IGNORE_VELOCITY, CopterMode,
                              MAVLinkMessage, RoverMode, mav_type, mavlink, message_id,
                              message_name)
from vehicles.scenario import GeoOrigin, VehicleKind, VehicleSpec, World
from sitl.vehicle.mission import ARENA_TOLERANCE_M, MissionItem, MissionServer
from sitl.vehicle.params import ParamServer

SW_VERSION = (0, 1, 0)
FORCE_ARM_MAGIC = 21196
VELOCITY_TARGET_TIMEOUT_S = 3.0



class SetpointKind(enum.Enum):
    IDLE = "idle"            # disarmed, or landed and waiting: no motion
    POSITION = "position"    # go to target_enu_m (rover: its x, y)
    VELOCITY = "velocity"    # track vel_enu_mps
    LAND = "land"            # quadrotor: descend over target_enu_m's x, y


@dataclass(frozen=True)
class Setpoint:
    kind: SetpointKind
    target_enu_m: tuple[float, float, float] | None = None
    vel_enu_mps: tuple[float, float, float] | None = None
    speed_mps: float | None = None


IDLE = Setpoint(SetpointKind.IDLE)


@dataclass(frozen=True)
class NavState:
    """What the autopilot knows of its vehicle (its EKF output on a real one)."""

    pos_enu_m: tuple[float, float, float]
    vel_enu_mps: tuple[float, float, float]
    yaw_rad: float
    yaw_rate_radps: float
    on_ground: bool


@dataclass(frozen=True)
class AutopilotConfig:
    sysid: int
    gcs_timeout_s: float = 5.0
    gcs_failsafe_rtl: bool = False
    wp_radius_m: float = 0.1
    disarm_delay_s: float = 10.0
    rtl_alt_m: float | None = None
    velocity_target_timeout_s: float = VELOCITY_TARGET_TIMEOUT_S


#: Streamed messages and their default intervals (simulated seconds; 0 = off).
DEFAULT_INTERVALS_S: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "GPS_RAW_INT": 1.0,
    "MISSION_CURRENT": 1.0,
    "GLOBAL_POSITION_INT": 0.25,
    "LOCAL_POSITION_NED": 0.25,
    "ATTITUDE": 0.25,
    "VFR_HUD": 0.5,
    "HOME_POSITION": 0.0,
    "GPS_GLOBAL_ORIGIN": 0.0,
}

#: REQUEST_DATA_STREAM groups, as ArduPilot maps them.
DATA_STREAMS: dict[int, tuple[str, ...]] = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "GPS_RAW_INT", "MISSION_CURRENT"),
    mavlink.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    mavlink.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    mavlink.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
}
DATA_STREAMS[mavlink.MAV_DATA_STREAM_ALL] = tuple(
    name for group in list(DATA_STREAMS.values()) for name in group)

#: The messages this vehicle can send, by id, and the method suffix that builds each.
_BUILDERS: dict[int, str] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: "heartbeat",
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: "sys_status",
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: "gps_raw_int",
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: "mission_current",
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: "global_position_int",
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: "local_position_ned",
    mavlink.MAVLINK_MSG_ID_ATTITUDE: "attitude",
    mavlink.MAVLINK_MSG_ID_VFR_HUD: "vfr_hud",
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: "home_position",
    mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: "gps_global_origin",
    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: "autopilot_version",
}

COPTER_ARMABLE = {CopterMode.STABILIZE, CopterMode.GUIDED, CopterMode.LOITER, CopterMode.BRAKE}
COPTER_HOLD_MODES = {CopterMode.STABILIZE, CopterMode.LOITER, CopterMode.BRAKE}
ROVER_HOLD_MODES = {RoverMode.MANUAL, RoverMode.HOLD, RoverMode.LOITER}


def statustext(severity: int, text: str) -> list[MAVLinkMessage]:
    """STATUSTEXT messages for ``text``: one, or 50-character chunks with a common id."""
    data = text.encode("utf-8", "replace")
    if len(data) <= 50:
        return [mavlink.MAVLink_statustext_message(severity, data)]
    ident = (zlib.crc32(data) & 0xFFFE) + 1
    chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
    if len(chunks[-1]) == 50:
        chunks.append(b"")  # a full last chunk is followed by an empty one that ends the text
    return [mavlink.MAVLink_statustext_message(severity, c, ident, n) for n, c in enumerate(chunks)]


@dataclass
class _Counters:
    commands: int = 0
    unsupported_commands: int = 0
    collisions: int = 0
    failsafes: int = 0


@dataclass
class _MissionRun:
    """Progress through the stored mission in AUTO."""

    current_seq: int = 0          # 0: no mission; 1..n: the item being flown
    complete: bool = False
    item_start_pos: tuple[float, float, float] | None = None
    hold_until_s: float | None = None
    landing: bool = False


@dataclass
class _Guided:
    target_enu_m: tuple[float, float, float] | None = None
    vel_enu_mps: tuple[float, float, float] | None = None
    vel_expiry_s: float = 0.0


class Autopilot:
    """The autopilot state machine of one simulated vehicle."""

    def __init__(self, spec: VehicleSpec, world: World, config: AutopilotConfig,
                 home_enu_m: tuple[float, float, float] | None = None) -> None:
        self.spec = spec
        self.kind = spec.kind
        self.world = world
        self.origin: GeoOrigin = world.origin
        self.config = config
        self.mav_type = mav_type(spec.kind)
        self.is_copter = spec.kind is VehicleKind.QUADROTOR
        self.mode = CopterMode.STABILIZE if self.is_copter else RoverMode.MANUAL
        self.armed = False
        self.home_enu_m = home_enu_m or (spec.start_m[0], spec.start_m[1], 0.0)
        self.mission = MissionServer(spec.kind, world, self.origin)
        rtl_alt_m = config.rtl_alt_m or spec.altitude_m or 1.0
        self.params = ParamServer(spec.kind, {
            "SYSID_THISMAV": config.sysid, "FS_GCS_TIMEOUT": config.gcs_timeout_s,
            "WPNAV_RADIUS": config.wp_radius_m * 100.0, "WP_RADIUS": config.wp_radius_m,
            "RTL_ALT": rtl_alt_m * 100.0, "DISARM_DELAY": config.disarm_delay_s})
        self.run = _MissionRun()
        self.guided = _Guided()
        self.hold_enu_m: tuple[float, float, float] | None = None
        self.taking_off_to_m: float | None = None
        self.speed_override_mps: float | None = None
        self.rtl_phase_land = False
        self.gcs_last_heartbeat_s: float | None = None
        self.failsafe = False
        self.landed_since_s: float | None = None
        self.counters = _Counters()
        self.intervals_s = {message_id(n): v for n, v in DEFAULT_INTERVALS_S.items()}
        self.next_due_s: dict[int, float] = {}
        self._earliest_due_s = -math.inf
        self._reached_now: list[int] = []
        self._last_setpoint = IDLE  # see _setpoint
        self._target_memo: tuple[MissionItem, tuple, tuple[float, float, float]] | None = None
        #: Corrupt datagrams the owner of the link counted (reported in SYS_STATUS.errors_comm).
        self.bad_input_count = 0

    @property
    def mode(self) -> CopterMode | RoverMode:
        return self._mode

    @mode.setter
    def mode(self, mode: CopterMode | RoverMode) -> None:
        self._mode = mode
        self.mode_name = mode.name  # read every step, and an enum's name is a slow descriptor

    # -- parameters in force ------------------------------------------------------------------
    @property
    def gcs_timeout_s(self) -> float:
        return self.params["FS_GCS_TIMEOUT"]

    @property
    def wp_radius_m(self) -> float:
        return self.params["WPNAV_RADIUS"] / 100.0 if self.is_copter else self.params["WP_RADIUS"]

    @property
    def disarm_delay_s(self) -> float:
        return self.params["DISARM_DELAY"] if self.is_copter else 0.0

    @property
    def rtl_alt_m(self) -> float:
        return self.params["RTL_ALT"] / 100.0 if self.is_copter else 0.0

    # ==========================================================================================
    # Inputs
    def handle(self, msg: MAVLinkMessage, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """React to one received message; returns the messages to send in answer."""
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            return self._on_heartbeat(msg, t_s)
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, self.config.sysid):
            return []
        comp = getattr(msg, "target_component", 0)
        if kind not in ("SET_MODE",) and comp not in (0, 1):
            return []
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            return self._on_command(msg, t_s, nav)
        if kind == "SET_MODE":
            ok, note = self.set_mode(int(msg.custom_mode), t_s, nav)
            result = mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_FAILED
            ack = mavlink.MAVLink_command_ack_message(mavlink.MAVLINK_MSG_ID_SET_MODE, result)
            return self._note(note, ok) + [ack]
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and msg.current == 2 \
                and not self.mission.uploading:
            return self._guided_mission_item(msg, t_s, nav)
        if kind.startswith("MISSION_"):
            return self._on_mission(msg, t_s, nav)
        if kind.startswith("PARAM_"):
            return self.params.handle(msg)
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            return self._on_position_target_local(msg, t_s, nav)
        if kind == "SET_POSITION_TARGET_GLOBAL_INT":
            return self._on_position_target_global(msg, t_s, nav)
        if kind == "REQUEST_DATA_STREAM":
            self._on_request_data_stream(msg, t_s)
        return []

    def _on_heartbeat(self, msg: MAVLinkMessage, t_s: float) -> list[MAVLinkMessage]:
        if msg.type != mavlink.MAV_TYPE_GCS:
            return []
        self.gcs_last_heartbeat_s = t_s
        if self.failsafe:
            self.failsafe = False
            return statustext(mavlink.MAV_SEVERITY_INFO, "GCS Failsafe Cleared")
        return []

    # -- modes --------------------------------------------------------------------------------
    def set_mode(self, number: int, t_s: float, nav: NavState) -> tuple[bool, str]:
        """Change mode by ArduPilot number; returns (accepted, the reason or announcement)."""
        modes = CopterMode if self.is_copter else RoverMode
        try:
            mode = modes(number)
        except ValueError:
            return False, f"Mode change to {number} failed: unknown mode"
        if mode == self.mode:
            return True, ""
        if mode.name == "AUTO":
            ok, why = self._can_enter_auto(nav)
            if not ok:
                return False, why
        self.mode = mode
        self._enter(mode, t_s, nav)
        return True, f"Mode {mode.name}"

    def _can_enter_auto(self, nav: NavState) -> tuple[bool, str]:
        if not self.mission.items:
            return False, "Mode change to AUTO failed: no mission"
        if self.is_copter and self.armed and nav.on_ground:
            seq = 1 if self.run.complete or self.run.current_seq == 0 else self.run.current_seq
            if self.mission.items[seq - 1].command != mavlink.MAV_CMD_NAV_TAKEOFF:
                return False, "Auto: Missing Takeoff Cmd"
        return True, ""

    def _enter(self, mode: CopterMode | RoverMode, t_s: float, nav: NavState) -> None:
        self.guided = _Guided()
        self.rtl_phase_land = False
        self.hold_enu_m = nav.pos_enu_m
        if mode.name != "GUIDED":
            self.taking_off_to_m = None
        if mode.name == "AUTO":
            if self.run.complete or self.run.current_seq == 0:
                self.run = _MissionRun(current_seq=1)
            self._start_item(nav)

    def _hold_setpoint(self, nav: NavState) -> Setpoint:
        """Copter: hover where the hold began; rover: stop (ArduPilot Rover HOLD)."""
        if not self.armed or not self.is_copter or (nav.on_ground and self.taking_off_to_m is None):
            return IDLE
        target = self.hold_enu_m or nav.pos_enu_m
        return self._setpoint(SetpointKind.POSITION, target)

    # -- commands -----------------------------------------------------------------------------
    def _on_command(self, msg: MAVLinkMessage, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        self.counters.commands += 1
        cmd = int(msg.command)
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.get_type() == "COMMAND_INT":
            lat, lon, alt, frame = msg.x * 1e-7, msg.y * 1e-7, msg.z, int(msg.frame)
        else:
            lat, lon, alt, frame = msg.param5, msg.param6, msg.param7, \
                mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
        result, extra = self._command(cmd, p, (lat, lon, alt, frame), t_s, nav)
        if result == mavlink.MAV_RESULT_UNSUPPORTED:
            self.counters.unsupported_commands += 1
        ack = mavlink.MAVLink_command_ack_message(cmd, result, 0, 0, msg.get_srcSystem(),
                                                  msg.get_srcComponent())
        texts = [m for m in extra if m.get_type() == "STATUSTEXT"]  # the reason before the ACK,
        rest = [m for m in extra if m.get_type() != "STATUSTEXT"]   # as ArduPilot sends it
        return texts + [ack] + rest

    def _command(self, cmd: int, p: list[float], pos: tuple[float, float, float, int], t_s: float,
                 nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        R = mavlink
        if cmd == R.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm_disarm(p[0] > 0.5, int(p[1]) == FORCE_ARM_MAGIC, t_s, nav)
        if cmd == R.MAV_CMD_DO_SET_MODE:
            ok, note = self.set_mode(int(p[1]), t_s, nav)
            return (R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED), self._note(note, ok)
        if cmd == R.MAV_CMD_NAV_TAKEOFF:
            return self._takeoff(pos[2], nav)
        if cmd == R.MAV_CMD_NAV_LAND:
            if not self.is_copter:
                return R.MAV_RESULT_UNSUPPORTED, []
            ok, note = self.set_mode(CopterMode.LAND, t_s, nav)
            return (R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED), self._note(note, ok)
        if cmd == R.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            ok, note = self.set_mode(CopterMode.RTL if self.is_copter else RoverMode.RTL, t_s, nav)
            return (R.MAV_RESULT_ACCEPTED if ok else R.MAV_RESULT_FAILED), self._note(note, ok)
        if cmd == R.MAV_CMD_MISSION_START:
            return self._mission_start(int(p[0]), t_s, nav)
        if cmd == R.MAV_CMD_DO_SET_MISSION_CURRENT:
            return self._set_current(int(p[0]), nav)
        if cmd == R.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(int(p[0]), p[1], t_s), []
        if cmd == R.MAV_CMD_GET_MESSAGE_INTERVAL:
            mid = int(p[0])
            if message_name(mid) is None:
                return R.MAV_RESULT_FAILED, []
            iv = self.intervals_s.get(mid)  # MESSAGE_INTERVAL: -1 off, 0 not sent by this vehicle
            us = 0 if iv is None else (-1 if iv <= 0 else int(iv * 1e6))
            return R.MAV_RESULT_ACCEPTED, [R.MAVLink_message_interval_message(mid, us)]
        if cmd == R.MAV_CMD_REQUEST_MESSAGE:
            msg = self.build(int(p[0]), t_s, nav)
            return (R.MAV_RESULT_ACCEPTED, [msg]) if msg is not None else (R.MAV_RESULT_UNSUPPORTED, [])
        if cmd == R.MAV_CMD_GET_HOME_POSITION:
            return R.MAV_RESULT_ACCEPTED, [self.build(R.MAVLINK_MSG_ID_HOME_POSITION, t_s, nav)]
        if cmd == R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return R.MAV_RESULT_ACCEPTED, [self.build(R.MAVLINK_MSG_ID_AUTOPILOT_VERSION, t_s, nav)]
        if cmd == R.MAV_CMD_DO_REPOSITION:
            return self._reposition(pos, nav)
        if cmd == R.MAV_CMD_DO_CHANGE_SPEED:
            if p[1] <= 0:
                return R.MAV_RESULT_DENIED, []
            self.speed_override_mps = float(p[1])
            return R.MAV_RESULT_ACCEPTED, []
        return R.MAV_RESULT_UNSUPPORTED, []

    def _note(self, note: str, ok: bool) -> list[MAVLinkMessage]:
        if not note:
            return []
        sev = mavlink.MAV_SEVERITY_INFO if ok else mavlink.MAV_SEVERITY_WARNING
        return statustext(sev, note)

    def _arm_disarm(self, arm: bool, force: bool, t_s: float,
                    nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        R = mavlink
        if arm == self.armed:
            return R.MAV_RESULT_ACCEPTED, []
        if arm:
            if self.is_copter and self.mode not in COPTER_ARMABLE and not force:
                return R.MAV_RESULT_FAILED, statustext(R.MAV_SEVERITY_CRITICAL,
                                                       "Arm: Mode not armable")
            self.armed = True
            self.landed_since_s = t_s
            self.hold_enu_m = nav.pos_enu_m
            return R.MAV_RESULT_ACCEPTED, statustext(R.MAV_SEVERITY_INFO, "Arming motors")
        if self.is_copter and not nav.on_ground and not force:
            return R.MAV_RESULT_FAILED, statustext(R.MAV_SEVERITY_CRITICAL,
                                                   "Disarm: vehicle is flying")
        return R.MAV_RESULT_ACCEPTED, self._disarm("Disarming motors")

    def _disarm(self, why: str) -> list[MAVLinkMessage]:
        self.armed = False
        self.taking_off_to_m = None
        self.guided = _Guided()
        return statustext(mavlink.MAV_SEVERITY_INFO, why)

    def _takeoff(self, alt_m: float, nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        R = mavlink
        if not self.is_copter:
            return R.MAV_RESULT_UNSUPPORTED, []
        if self.mode != CopterMode.GUIDED or not self.armed:
            return R.MAV_RESULT_FAILED, statustext(R.MAV_SEVERITY_WARNING,
                                                   "Takeoff needs GUIDED and armed")
        if not nav.on_ground:
            return R.MAV_RESULT_FAILED, []
        alt = alt_m if alt_m > 0 else (self.spec.altitude_m or 1.0)
        self.taking_off_to_m = alt
        x, y, _ = nav.pos_enu_m
        self.guided = _Guided(target_enu_m=(x, y, alt))
        return R.MAV_RESULT_ACCEPTED, statustext(R.MAV_SEVERITY_INFO, f"Takeoff to {alt:.1f} m")

    def _mission_start(self, first: int, t_s: float,
                       nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        if first >= 1 and first <= len(self.mission.items):
            self.run = _MissionRun(current_seq=first)
        ok, note = self.set_mode(CopterMode.AUTO if self.is_copter else RoverMode.AUTO, t_s, nav)
        if ok and first >= 1:
            self._start_item(nav)
        return (mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_FAILED), \
            self._note(note, ok)

    def _set_current(self, seq: int, nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        if not 1 <= seq <= len(self.mission.items):
            return mavlink.MAV_RESULT_DENIED, []
        self.run = _MissionRun(current_seq=seq)
        self._start_item(nav)
        return mavlink.MAV_RESULT_ACCEPTED, [self._mission_current()]

    def _set_interval(self, msg_id: int, interval_us: float, t_s: float) -> int:
        name = message_name(msg_id)
        if name is None or (name not in DEFAULT_INTERVALS_S and not self._buildable(msg_id)):
            return mavlink.MAV_RESULT_UNSUPPORTED
        if interval_us < 0:
            self.intervals_s[msg_id] = 0.0
        elif interval_us == 0:
            self.intervals_s[msg_id] = DEFAULT_INTERVALS_S.get(name, 0.0)
        else:
            self.intervals_s[msg_id] = interval_us * 1e-6
        self.next_due_s[msg_id] = t_s
        self._earliest_due_s = t_s
        return mavlink.MAV_RESULT_ACCEPTED

    def _on_request_data_stream(self, msg: MAVLinkMessage, t_s: float) -> None:
        names = DATA_STREAMS.get(int(msg.req_stream_id), ())
        rate = float(msg.req_message_rate)
        for name in names:
            mid = message_id(name)
            if msg.start_stop == 0 or rate <= 0:
                self.intervals_s[mid] = 0.0
            else:
                self.intervals_s[mid] = 1.0 / rate
                self.next_due_s[mid] = t_s
                self._earliest_due_s = t_s

    def _reposition(self, pos: tuple[float, float, float, int],
                    nav: NavState) -> tuple[int, list[MAVLinkMessage]]:
        if self.mode_name != "GUIDED" or not self.armed:
            return mavlink.MAV_RESULT_DENIED, []
        target = self._global_target(pos[0], pos[1], pos[2], pos[3], nav)
        if target is None:
            return mavlink.MAV_RESULT_DENIED, statustext(mavlink.MAV_SEVERITY_WARNING,
                                                         "Reposition outside arena")
        self.guided = _Guided(target_enu_m=target)
        return mavlink.MAV_RESULT_ACCEPTED, []

    # -- GUIDED targets ----------------------------------------------------------------------
    def _guided_allowed(self, nav: NavState) -> bool:
        if self.mode_name != "GUIDED" or not self.armed:
            return False
        return not (self.is_copter and nav.on_ground and self.taking_off_to_m is None)

    def _global_target(self, lat: float, lon: float, alt: float, frame: int,
                       nav: NavState) -> tuple[float, float, float] | None:
        e, n, _ = geodetic_to_enu(self.origin, lat, lon)
        if frame in (mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT):
            up = alt - self.origin.alt_m
        else:
            up = alt
        if not self.is_copter or (alt == 0 and frame != mavlink.MAV_FRAME_GLOBAL_INT):
            up = nav.pos_enu_m[2] if self.is_copter else 0.0
        if not self.world.contains(e, n, margin_m=-ARENA_TOLERANCE_M):
            return None
        return e, n, up

    def _accept_position(self, target: tuple[float, float, float]) -> list[MAVLinkMessage]:
        if not self.world.contains(target[0], target[1], margin_m=-ARENA_TOLERANCE_M):
            return statustext(mavlink.MAV_SEVERITY_WARNING, "Guided target outside arena")
        self.guided = _Guided(target_enu_m=target)
        return []

    def _accept_velocity(self, vel: tuple[float, float, float], t_s: float) -> None:
        self.guided = _Guided(vel_enu_mps=vel,
                              vel_expiry_s=t_s + self.config.velocity_target_timeout_s)

    def _on_position_target_local(self, msg: MAVLinkMessage, t_s: float,
                                  nav: NavState) -> list[MAVLinkMessage]:
        if not self._guided_allowed(nav):
            return []
        mask, frame = int(msg.type_mask), int(msg.coordinate_frame)
        heading = yaw_enu_to_heading(nav.yaw_rad)
        body = frame in (mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED)
        offset = frame in (mavlink.MAV_FRAME_LOCAL_OFFSET_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED,
                           mavlink.MAV_FRAME_BODY_NED)
        if frame not in (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_OFFSET_NED,
                         mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED):
            return statustext(mavlink.MAV_SEVERITY_WARNING, f"Guided frame {frame} unsupported")

        def to_enu(n: float, e: float, d: float) -> tuple[float, float, float]:
            if body:  # body x forward, y right: rotate by the heading
                c, s = math.cos(heading), math.sin(heading)
                n, e = c * n - s * e, s * n + c * e
            return ned_to_enu(n, e, d)

        if mask & IGNORE_POSITION != IGNORE_POSITION:
            dx, dy, dz = to_enu(msg.x, msg.y, msg.z)
            if offset:
                x, y, z = nav.pos_enu_m
                target = (x + dx, y + dy, z + dz)
            else:
                target = (dx, dy, dz)
            if not self.is_copter:
                target = (target[0], target[1], 0.0)
            return self._accept_position(target)
        if mask & IGNORE_VELOCITY != IGNORE_VELOCITY:
            vel = to_enu(msg.vx, msg.vy, msg.vz)
            self._accept_velocity(vel if self.is_copter else (vel[0], vel[1], 0.0), t_s)
        return []

    def _on_position_target_global(self, msg: MAVLinkMessage, t_s: float,
                                   nav: NavState) -> list[MAVLinkMessage]:
        if not self._guided_allowed(nav):
            return []
        mask, frame = int(msg.type_mask), int(msg.coordinate_frame)
        if mask & IGNORE_POSITION != IGNORE_POSITION:
            e, n, _ = geodetic_to_enu(self.origin, msg.lat_int * 1e-7, msg.lon_int * 1e-7)
            up = msg.alt - self.origin.alt_m if frame in (mavlink.MAV_FRAME_GLOBAL,
                                                          mavlink.MAV_FRAME_GLOBAL_INT) else msg.alt
            return self._accept_position((e, n, up if self.is_copter else 0.0))
        if mask & IGNORE_VELOCITY != IGNORE_VELOCITY:
            vel = ned_to_enu(msg.vx, msg.vy, msg.vz)
            self._accept_velocity(vel if self.is_copter else (vel[0], vel[1], 0.0), t_s)
        return []

    def _guided_mission_item(self, msg: MAVLinkMessage, t_s: float,
                             nav: NavState) -> list[MAVLinkMessage]:
        """ArduPilot's "fly to here": a MISSION_ITEM(_INT) with current = 2 in GUIDED."""
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        scale = 1e-7 if msg.get_type() == "MISSION_ITEM_INT" else 1.0
        target = None
        if self._guided_allowed(nav):
            target = self._global_target(msg.x * scale, msg.y * scale, msg.z, int(msg.frame), nav)
        if target is None:
            return [mavlink.MAVLink_mission_ack_message(src[0], src[1], mavlink.MAV_MISSION_ERROR)]
        self.guided = _Guided(target_enu_m=target)
        return [mavlink.MAVLink_mission_ack_message(src[0], src[1], mavlink.MAV_MISSION_ACCEPTED)]

    # -- mission protocol ----------------------------------------------------------------------
    def _on_mission(self, msg: MAVLinkMessage, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        if msg.get_type() == "MISSION_SET_CURRENT":
            result, out = self._set_current(int(msg.seq), nav)
            return out
        out, replaced, note = self.mission.handle(msg, t_s, self.home_enu_m, self.run.current_seq)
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
        if self.mode_name == "AUTO":
            if n:
                self._start_item(nav)
            else:
                self.hold_enu_m = nav.pos_enu_m
        return out + [self._mission_current()]

    # ==========================================================================================
    # Per-step logic
    def setpoint(self, t_s: float, nav: NavState) -> Setpoint:
        """What the low-level controller tracks during the next physics step."""
        if not self.armed:
            return IDLE
        name = self.mode_name
        if name == "AUTO":
            return self._auto_setpoint(nav)
        if name == "GUIDED":
            return self._guided_setpoint(t_s, nav)
        if name == "RTL":
            return self._rtl_setpoint(nav)
        if name == "LAND":
            x, y, _ = self.hold_enu_m or nav.pos_enu_m
            return Setpoint(SetpointKind.LAND, (x, y, 0.0))
        return self._hold_setpoint(nav)

    def _setpoint(self, kind: SetpointKind, target_enu_m: tuple[float, float, float] | None = None,
                  vel_enu_mps: tuple[float, float, float] | None = None,
                  speed_mps: float | None = None) -> Setpoint:
        """The setpoint of these values: the previous one again when they are the very same
        objects, as they are for as long as a target holds (many steps)."""
        last = self._last_setpoint
        if last.kind is not kind or last.target_enu_m is not target_enu_m \
                or last.vel_enu_mps is not vel_enu_mps or last.speed_mps is not speed_mps:
            last = self._last_setpoint = Setpoint(kind, target_enu_m, vel_enu_mps, speed_mps)
        return last

    def _guided_setpoint(self, t_s: float, nav: NavState) -> Setpoint:
        g = self.guided
        if self.is_copter and nav.on_ground and self.taking_off_to_m is None:
            return IDLE
        if g.vel_enu_mps is not None:
            if t_s <= g.vel_expiry_s:
                return self._setpoint(SetpointKind.VELOCITY, vel_enu_mps=g.vel_enu_mps)
            self.guided = _Guided()
            self.hold_enu_m = nav.pos_enu_m
        if g.target_enu_m is not None:
            return self._setpoint(SetpointKind.POSITION, g.target_enu_m,
                                  speed_mps=self.speed_override_mps)
        return self._hold_setpoint(nav)

    def _rtl_setpoint(self, nav: NavState) -> Setpoint:
        hx, hy, _ = self.home_enu_m
        if not self.is_copter:
            return Setpoint(SetpointKind.POSITION, (hx, hy, 0.0))
        if nav.on_ground:
            return IDLE
        if self.rtl_phase_land or math.hypot(nav.pos_enu_m[0] - hx, nav.pos_enu_m[1] - hy) \
                <= self.wp_radius_m:
            self.rtl_phase_land = True
            return Setpoint(SetpointKind.LAND, (hx, hy, 0.0))
        alt = max(nav.pos_enu_m[2], self.rtl_alt_m) if self.hold_enu_m is None \
            else max(self.hold_enu_m[2], self.rtl_alt_m)
        return Setpoint(SetpointKind.POSITION, (hx, hy, alt))

    def _current_item(self) -> MissionItem | None:
        seq = self.run.current_seq
        if self.run.complete or not 1 <= seq <= len(self.mission.items):
            return None
        return self.mission.items[seq - 1]

    def _start_item(self, nav: NavState) -> None:
        self.run.item_start_pos = nav.pos_enu_m
        self.run.hold_until_s = None
        self.run.landing = False

    def _item_target(self, item: MissionItem, nav: NavState) -> tuple[float, float, float]:
        """Where ``item`` goes; the same tuple again while item and start hold, so that the
        setpoint made of it is reused (see _setpoint)."""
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

    def _auto_setpoint(self, nav: NavState) -> Setpoint:
        item = self._current_item()
        if item is None:
            return self._hold_setpoint(nav)
        cmd = item.command
        R = mavlink
        speed = self.speed_override_mps
        if cmd == R.MAV_CMD_NAV_TAKEOFF:
            x, y, _ = self.run.item_start_pos or nav.pos_enu_m
            alt = item.z if item.z > 0 else (self.spec.altitude_m or 1.0)
            return Setpoint(SetpointKind.POSITION, (x, y, alt))
        if cmd == R.MAV_CMD_NAV_WAYPOINT:
            if self.is_copter and nav.on_ground:
                return IDLE
            return self._setpoint(SetpointKind.POSITION, self._item_target(item, nav),
                                  speed_mps=speed)
        if cmd == R.MAV_CMD_NAV_LAND:
            x, y, z = self._item_target(item, nav)
            if self.run.landing or math.hypot(nav.pos_enu_m[0] - x, nav.pos_enu_m[1] - y) \
                    <= self.wp_radius_m:
                self.run.landing = True
                return Setpoint(SetpointKind.LAND, (x, y, 0.0))
            return Setpoint(SetpointKind.POSITION, (x, y, nav.pos_enu_m[2]), speed_mps=speed)
        if cmd == R.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._rtl_setpoint(nav)
        return self._hold_setpoint(nav)

    def update(self, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """After a physics step: mission progress, take-off and landing, expiries, failsafes."""
        out: list[MAVLinkMessage] = []
        retry, note = self.mission.tick(t_s)
        out += retry
        if note:
            out += statustext(mavlink.MAV_SEVERITY_WARNING, note)
        if self.taking_off_to_m is not None and nav.pos_enu_m[2] >= self.taking_off_to_m - 0.1:
            self.taking_off_to_m = None
        if self.armed and self.mode_name == "AUTO":
            out += self._auto_progress(t_s, nav)
        if self.armed and self.is_copter:
            out += self._landing_and_disarm(t_s, nav)
        out += self._gcs_failsafe(t_s, nav)
        return out

    def _auto_progress(self, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        item = self._current_item()
        if item is None:
            return []
        R = mavlink
        cmd = item.command
        x, y, z = nav.pos_enu_m
        if cmd == R.MAV_CMD_DO_CHANGE_SPEED:
            if item.params[1] > 0:
                self.speed_override_mps = item.params[1]
            return self._advance(t_s, nav, reached=False)
        if cmd == R.MAV_CMD_NAV_TAKEOFF:
            alt = item.z if item.z > 0 else (self.spec.altitude_m or 1.0)
            if not self.is_copter or z >= alt - 0.1:
                return self._advance(t_s, nav)
            return []
        if cmd == R.MAV_CMD_NAV_WAYPOINT:
            tx, ty, tz = self._item_target(item, nav)
            radius = item.params[1] if item.params[1] > 0 else self.wp_radius_m
            if math.hypot(tx - x, ty - y) > radius or (self.is_copter and abs(tz - z) > 0.2):
                return []
            if self.run.hold_until_s is None:
                self.run.hold_until_s = t_s + max(item.params[0], 0.0)
            if t_s >= self.run.hold_until_s:
                return self._advance(t_s, nav)
            return []
        if cmd in (R.MAV_CMD_NAV_LAND, R.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            hx, hy, _ = self.home_enu_m
            done = nav.on_ground and (self.run.landing or self.rtl_phase_land) if self.is_copter \
                else cmd == R.MAV_CMD_NAV_RETURN_TO_LAUNCH and \
                math.hypot(hx - x, hy - y) <= self.wp_radius_m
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
            self.hold_enu_m = self._item_target(item, nav) \
                if item.command == mavlink.MAV_CMD_NAV_WAYPOINT else nav.pos_enu_m
            out += statustext(mavlink.MAV_SEVERITY_INFO, "Mission complete")
        else:
            self.run.current_seq = seq + 1
            self._start_item(nav)
        self.rtl_phase_land = False
        return out + [self._mission_current()]

    def _landing_and_disarm(self, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """Disarm after a landing, or after ``disarm_delay_s`` armed on the ground."""
        if not nav.on_ground or self.taking_off_to_m is not None:
            self.landed_since_s = None
            return []
        landing = self.mode_name in ("LAND", "RTL") or self.run.landing or \
            (self.mode_name == "AUTO" and self.run.complete and self.rtl_phase_land)
        if self.mode_name == "AUTO" and not self.run.complete and self._current_item() is not None \
                and self._current_item().command == mavlink.MAV_CMD_NAV_TAKEOFF:
            self.landed_since_s = None
            return []
        if landing and nav.vel_enu_mps[2] >= -1e-3:
            return self._disarm("Land complete: disarming")
        if self.landed_since_s is None:
            self.landed_since_s = t_s
        if self.disarm_delay_s > 0 and t_s - self.landed_since_s >= self.disarm_delay_s:
            return self._disarm("Auto disarmed")
        return []

    def _gcs_failsafe(self, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        last = self.gcs_last_heartbeat_s
        if self.failsafe or last is None or t_s - last <= self.gcs_timeout_s:
            return []
        self.failsafe = True
        self.counters.failsafes += 1
        out = statustext(mavlink.MAV_SEVERITY_CRITICAL, "GCS Failsafe")
        if not self.armed:
            return out
        if self.is_copter:
            if nav.on_ground:
                return out + self._disarm("Disarming motors")
            mode = CopterMode.RTL if self.config.gcs_failsafe_rtl else CopterMode.LOITER
        else:
            mode = RoverMode.HOLD
        ok, note = self.set_mode(mode, t_s, nav)
        return out + self._note(note, ok)

    def collided(self, t_s: float, obstacle_indices: tuple[int, ...],
                 nav: NavState) -> list[MAVLinkMessage]:
        """A collision began: count it, say so (severity CRITICAL); a rover goes to HOLD."""
        self.counters.collisions += 1
        x, y, _ = nav.pos_enu_m
        names = ",".join(str(i) for i in obstacle_indices)
        out = statustext(mavlink.MAV_SEVERITY_CRITICAL,
                         f"Collision: obstacle {names} at ({x:.2f},{y:.2f})")
        if not self.is_copter and self.mode != RoverMode.HOLD:  # as ArduPilot's crash check
            ok, note = self.set_mode(RoverMode.HOLD, t_s, nav)
            out += self._note(note, ok)
        return out

    def take_reached(self) -> list[int]:
        """Mission items reached since the last call (for harness bookkeeping)."""
        out, self._reached_now = self._reached_now, []
        return out

    # ==========================================================================================
    # Telemetry
    def telemetry(self, t_s: float, nav: NavState) -> list[MAVLinkMessage]:
        """The streamed messages that are due at ``t_s``."""
        if t_s + 1e-9 < self._earliest_due_s:
            return []
        out = []
        earliest = math.inf
        for mid, interval in self.intervals_s.items():
            if interval <= 0:
                continue
            due = self.next_due_s.get(mid, t_s)
            if t_s + 1e-9 >= due:
                msg = self.build(mid, t_s, nav)
                if msg is not None:
                    out.append(msg)
                due = due + interval if due + interval > t_s else t_s + interval
                self.next_due_s[mid] = due
            if due < earliest:
                earliest = due
        self._earliest_due_s = earliest
        return out

    def _buildable(self, msg_id: int) -> bool:
        return msg_id in _BUILDERS

    def build(self, msg_id: int, t_s: float, nav: NavState) -> MAVLinkMessage | None:
        """The current value of one message by id (None if this vehicle does not send it)."""
        name = _BUILDERS.get(msg_id)
        if name is None:
            return None
        if name == "mission_current":
            return self._mission_current()
        return getattr(self, f"_msg_{name}")(t_s, nav)

    def _msg_heartbeat(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        R = mavlink
        base = R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= R.MAV_MODE_FLAG_SAFETY_ARMED
        if self.mode_name in ("AUTO", "GUIDED", "RTL", "LAND"):
            base |= R.MAV_MODE_FLAG_GUIDED_ENABLED | R.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode_name == "AUTO":
            base |= R.MAV_MODE_FLAG_AUTO_ENABLED
        if self.failsafe:
            status = R.MAV_STATE_CRITICAL
        else:
            status = R.MAV_STATE_ACTIVE if self.armed else R.MAV_STATE_STANDBY
        return R.MAVLink_heartbeat_message(self.mav_type, R.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
                                           int(self.mode), status, 3)

    def _mission_current(self) -> MAVLinkMessage:
        R = mavlink
        n = len(self.mission.items)
        if n == 0:
            state = R.MISSION_STATE_NO_MISSION
        elif self.run.complete:
            state = R.MISSION_STATE_COMPLETE
        elif self.mode_name == "AUTO":
            state = R.MISSION_STATE_ACTIVE
        else:
            state = R.MISSION_STATE_PAUSED if self.run.current_seq > 1 else R.MISSION_STATE_NOT_STARTED
        seq = self.run.current_seq if n else 0
        return R.MAVLink_mission_current_message(seq, n + 1, state,
                                                 1 if self.mode_name == "AUTO" else 2)

    def _time_boot_ms(self, t_s: float) -> int:
        return int(t_s * 1000) & 0xFFFFFFFF

    def _msg_sys_status(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        R = mavlink
        sensors = R.MAV_SYS_STATUS_SENSOR_GPS | R.MAV_SYS_STATUS_SENSOR_3D_GYRO | \
            R.MAV_SYS_STATUS_AHRS
        errors = min(self.bad_input_count, 0xFFFF)
        return R.MAVLink_sys_status_message(sensors, sensors, sensors, 0, 0xFFFF, -1, -1, 0,
                                            errors, 0, 0, 0, 0)

    def _geodetic(self, nav: NavState) -> tuple[float, float, float]:
        return enu_to_geodetic(self.origin, *nav.pos_enu_m)

    def _msg_global_position_int(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        lat, lon, alt = self._geodetic(nav)
        vn, ve, vd = enu_to_ned(*nav.vel_enu_mps)
        hdg = int(round(math.degrees(yaw_enu_to_heading(nav.yaw_rad)) * 100)) % 36000
        rel = nav.pos_enu_m[2] - self.home_enu_m[2]
        return mavlink.MAVLink_global_position_int_message(
            self._time_boot_ms(t_s), int(round(lat * 1e7)), int(round(lon * 1e7)),
            int(round(alt * 1000)), int(round(rel * 1000)), int(round(vn * 100)),
            int(round(ve * 100)), int(round(vd * 100)), hdg)

    def _msg_local_position_ned(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        n, e, d = enu_to_ned(*nav.pos_enu_m)
        vn, ve, vd = enu_to_ned(*nav.vel_enu_mps)
        return mavlink.MAVLink_local_position_ned_message(self._time_boot_ms(t_s), n, e, d,
                                                          vn, ve, vd)

    def _msg_gps_raw_int(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        lat, lon, alt = self._geodetic(nav)
        vx, vy, _ = nav.vel_enu_mps
        speed = math.hypot(vx, vy)
        cog = int(round(math.degrees(math.atan2(vx, vy)) * 100)) % 36000 if speed > 0.01 else 0
        return mavlink.MAVLink_gps_raw_int_message(
            int(t_s * 1e6), mavlink.GPS_FIX_TYPE_3D_FIX, int(round(lat * 1e7)),
            int(round(lon * 1e7)), int(round(alt * 1000)), 30, 50, int(round(speed * 100)), cog, 12)

    def _msg_attitude(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        yaw_ned = math.atan2(math.sin(yaw_enu_to_heading(nav.yaw_rad)),
                             math.cos(yaw_enu_to_heading(nav.yaw_rad)))
        return mavlink.MAVLink_attitude_message(self._time_boot_ms(t_s), 0.0, 0.0, yaw_ned,
                                                0.0, 0.0, -nav.yaw_rate_radps)

    def _msg_vfr_hud(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        vx, vy, vz = nav.vel_enu_mps
        speed = math.hypot(vx, vy)
        heading = int(round(math.degrees(yaw_enu_to_heading(nav.yaw_rad)))) % 360
        throttle = 0 if not self.armed else min(100, int(30 + 70 * speed /
                                                         max(self.spec.max_speed_mps, 1e-6)))
        return mavlink.MAVLink_vfr_hud_message(speed, speed, heading, throttle,
                                               self.origin.alt_m + nav.pos_enu_m[2], vz)

    def _msg_home_position(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        lat, lon, alt = enu_to_geodetic(self.origin, *self.home_enu_m)
        n, e, d = enu_to_ned(*self.home_enu_m)
        return mavlink.MAVLink_home_position_message(
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)), n, e, d,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(t_s * 1e6))

    def _msg_gps_global_origin(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        o = self.origin
        return mavlink.MAVLink_gps_global_origin_message(
            int(round(o.lat_deg * 1e7)), int(round(o.lon_deg * 1e7)), int(round(o.alt_m * 1000)),
            int(t_s * 1e6))

    def _msg_autopilot_version(self, t_s: float, nav: NavState) -> MAVLinkMessage:
        R = mavlink
        caps = (R.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | R.MAV_PROTOCOL_CAPABILITY_MISSION_INT |
                R.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT |
                R.MAV_PROTOCOL_CAPABILITY_COMMAND_INT |
                R.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED |
                R.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT |
                R.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
        major, minor, patch = SW_VERSION
        version = (major << 24) | (minor << 16) | (patch << 8) | R.FIRMWARE_VERSION_TYPE_DEV
        return R.MAVLink_autopilot_version_message(caps, version, 0, 0, 0, [0] * 8, [0] * 8,
                                                   [0] * 8, 0, 0, self.config.sysid)
